"""Importing pi2jax changes no setting; ``pi2jax.configure_cpu()`` does, once, and keeps the user's."""

import os
import subprocess
import sys

import pytest

CLEAN = ("XLA_FLAGS", "JAX_NUM_CPU_DEVICES")
CHILD = "import os, subprocess, sys; print(subprocess.run([sys.executable, '-c', " \
        "'import os; print(os.environ.get(\"XLA_FLAGS\"), os.environ.get(\"JAX_NUM_CPU_DEVICES\"))'], " \
        "capture_output=True, text=True).stdout.strip())"


def _python(code, **env):
    base = {k: v for k, v in os.environ.items() if k not in CLEAN}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env={**base, **env}, timeout=120)
    assert r.returncode == 0, r.stderr
    return r.stdout.strip().splitlines()


@pytest.mark.parametrize("module", ["pi2jax", "pi2jax.pi2", "pi2jax.iteration", "pi2jax.tasks.phantom_viapoint",
                                    "pi2jax.train", "pi2jax.optimizer"])
def test_importing_changes_nothing(module):
    """No environment variable, no jax.config, in this process or a child, whatever is imported.
    (jax and mujoco are imported first: their own settings, e.g. mujoco's PYOPENGL_PLATFORM from a
    MUJOCO_GL, are theirs.)"""
    out = _python(f"import os, jax, mujoco; before = dict(os.environ); import {module}; "
                  "print(dict(os.environ) == before, jax.config.jax_num_cpu_devices); "
                  "print(jax.device_count()); " + CHILD)
    assert out == ["True -1", "1", "None None"]


def test_a_users_one_device_stays_one_device():
    """Set by jax.config or by XLA_FLAGS before importing pi2jax: one device, and the child sees what
    the user gave it."""
    out = _python("import jax; jax.config.update('jax_num_cpu_devices', 1); import pi2jax, pi2jax.iteration; "
                  "print(jax.devices()); " + CHILD)
    assert out == ["[CpuDevice(id=0)]", "None None"]
    flag = "--xla_force_host_platform_device_count=1"
    out = _python("import jax, pi2jax, pi2jax.iteration; print(jax.device_count()); " + CHILD, XLA_FLAGS=flag)
    assert out == ["1", f"{flag} None"]


def test_configure_cpu_sets_devices_and_flags():
    out = _python("import os, pi2jax, jax; s = pi2jax.configure_cpu(); print(jax.device_count(), s.devices, "
                  "sorted(s.changed)); print(os.environ['XLA_FLAGS'])")
    n = os.cpu_count() or 1
    assert out == [f"{n} {n} ['XLA_FLAGS', 'jax_num_cpu_devices']", "--xla_cpu_use_fusion_emitters=false"]
    out = _python("import jax, pi2jax; pi2jax.configure_cpu(devices=3); print(jax.device_count())")
    assert out == ["3"]


def test_configure_cpu_keeps_what_the_user_set():
    out = _python("import os, pi2jax, jax; s = pi2jax.configure_cpu(devices=3); print(jax.device_count(), s.changed); "
                  "print(os.environ['XLA_FLAGS'])",
                  XLA_FLAGS="--xla_cpu_use_fusion_emitters=true", JAX_NUM_CPU_DEVICES="1")
    assert out == ["1 ()", "--xla_cpu_use_fusion_emitters=true"]
    out = _python("import jax; jax.config.update('jax_num_cpu_devices', 2); import pi2jax; "
                  "s = pi2jax.configure_cpu(devices=3); print(jax.device_count(), s.changed)")
    assert out == ["2 ('XLA_FLAGS',)"]


def test_configure_cpu_keeps_a_device_count_given_late_or_as_an_xla_flag():
    out = _python("import jax, pi2jax; s = pi2jax.configure_cpu(); print(jax.device_count(), s.devices)",
                  XLA_FLAGS="--xla_force_host_platform_device_count=3")
    assert out == ["3 3"]
    out = _python("import os, jax, pi2jax; os.environ['JAX_NUM_CPU_DEVICES'] = '3'; s = pi2jax.configure_cpu(); "
                  "print(jax.device_count(), s.devices)")
    assert out == ["3 3"]


def test_configure_cpu_refuses_once_jax_started():
    out = _python("import jax, pi2jax; jax.numpy.zeros(1)\n"
                  "try:\n    pi2jax.configure_cpu()\nexcept RuntimeError as e:\n    print(e)\nprint(jax.device_count())")
    assert out[0].startswith("configure_cpu: JAX has already started") and out[1] == "1"
    out = _python("import pi2jax\ntry:\n    pi2jax.configure_cpu()\nexcept ValueError as e:\n    print(e)",
                  JAX_NUM_CPU_DEVICES="abc")
    assert out == ["JAX_NUM_CPU_DEVICES must be a positive integer, got 'abc'"]


def test_the_library_compiles_with_the_safe_option_without_configure_cpu():
    """The library's jits carry the fusion-emitter option themselves, read at their first call (not
    at import); a user's XLA_FLAGS choice wins."""
    from pi2jax import _runtime

    assert _runtime.compiler_options() == ({} if "xla_cpu_use_fusion_emitters" in os.environ.get("XLA_FLAGS", "")
                                          else {"xla_cpu_use_fusion_emitters": False})
    out = _python("import os; from pi2jax import _runtime, learning; "
                  "os.environ['XLA_FLAGS'] = '--xla_cpu_use_fusion_emitters=true'; "
                  "print(_runtime.compiler_options(), learning.jit_learn._jitted is None)")
    assert out == ["{} True"]  # jit_learn is made at its first call, with the flags of then
    f = _runtime.jit(lambda x: x + 1)
    assert int(f(1)) == 2 and f._cache_size() == 1 and f.__name__ == "<lambda>"


def test_only_the_runtime_module_sets_xla_flags():
    from pathlib import Path

    import pi2jax

    root = Path(pi2jax.__file__).parent
    setters = [p.name for p in root.rglob("*.py") if "XLA_FLAGS\"] =" in p.read_text() or "XLA_FLAGS'] =" in p.read_text()]
    assert setters == ["_runtime.py"]
