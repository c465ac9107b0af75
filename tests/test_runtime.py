"""XLA flags and CPU devices are set by ``import pi2jax`` before JAX starts, in one place."""

import os
import subprocess
import sys


def _python(code, **env):
    base = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "JAX_NUM_CPU_DEVICES")}
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env={**base, **env}, timeout=120)


def test_flags_are_set_before_jax_starts():
    r = _python("import os, pi2jax, jax; jax.numpy.zeros(1); print(os.environ['XLA_FLAGS']); print(jax.device_count())")
    assert r.returncode == 0, r.stderr
    flags, devices = r.stdout.split("\n")[:2]
    assert "--xla_cpu_use_fusion_emitters=false" in flags
    assert int(devices) == (os.cpu_count() or 1)


def test_user_settings_are_kept():
    r = _python("import os, pi2jax, jax; print(os.environ['XLA_FLAGS']); print(jax.device_count())",
                XLA_FLAGS="--xla_cpu_use_fusion_emitters=true", JAX_NUM_CPU_DEVICES="1")
    assert r.returncode == 0, r.stderr
    flags, devices = r.stdout.split("\n")[:2]
    assert flags == "--xla_cpu_use_fusion_emitters=true" and devices == "1"


def test_importing_after_jax_started_is_harmless():
    r = _python("import jax; jax.numpy.zeros(1); import pi2jax; print(jax.device_count())")
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "1"


def test_only_the_runtime_module_sets_xla_flags():
    from pathlib import Path

    import pi2jax

    root = Path(pi2jax.__file__).parent
    setters = [p.name for p in root.rglob("*.py") if "XLA_FLAGS\"] =" in p.read_text() or "XLA_FLAGS'] =" in p.read_text()]
    assert setters == ["_runtime.py"]
