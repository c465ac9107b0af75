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


MODULES = ["pi2jax", "pi2jax.maths.pi2", "pi2jax.learner.optimizer", "pi2jax.tasks.phantom_viapoint", "pi2jax.learner.iteration",
           "pi2jax.train"]


def test_importing_changes_nothing():
    """No environment variable, no jax.config, in this process or a child, whatever is imported.
    One process imports the modules in turn and compares after each with what it had before the
    first, so a module that changes a setting is caught when it is first imported. (jax and
    mujoco are imported first: their own settings, e.g. mujoco's PYOPENGL_PLATFORM from a
    MUJOCO_GL, are theirs.)"""
    out = _python("import importlib, os, jax, mujoco; before = dict(os.environ)\n"
                  f"for name in {MODULES!r}:\n"
                  "    importlib.import_module(name)\n"
                  "    print(name, dict(os.environ) == before, jax.config.jax_num_cpu_devices)\n"
                  "print(jax.device_count()); " + CHILD)
    assert out == [f"{name} True -1" for name in MODULES] + ["1", "None None"]


@pytest.mark.slow  # full tier: a fresh interpreter per case
def test_a_users_one_device_stays_one_device():
    """Set by jax.config or by XLA_FLAGS before importing pi2jax: one device, and the child sees what
    the user gave it."""
    out = _python("import jax; jax.config.update('jax_num_cpu_devices', 1); import pi2jax, pi2jax.learner.iteration; "
                  "print(jax.devices()); " + CHILD)
    assert out == ["[CpuDevice(id=0)]", "None None"]
    flag = "--xla_force_host_platform_device_count=1"
    out = _python("import jax, pi2jax, pi2jax.learner.iteration; print(jax.device_count()); " + CHILD, XLA_FLAGS=flag)
    assert out == ["1", f"{flag} None"]


@pytest.mark.slow  # full tier: a fresh interpreter per case
def test_configure_cpu_sets_devices_and_flags():
    out = _python("import os, pi2jax, jax; s = pi2jax.configure_cpu(); print(jax.device_count(), s.devices, "
                  "sorted(s.changed)); print(os.environ['XLA_FLAGS'])")
    n = os.cpu_count() or 1
    assert out == [f"{n} {n} ['XLA_FLAGS', 'jax_num_cpu_devices']", "--xla_cpu_use_fusion_emitters=false"]
    out = _python("import jax, pi2jax; pi2jax.configure_cpu(devices=3); print(jax.device_count())")
    assert out == ["3"]


@pytest.mark.slow  # full tier: a fresh interpreter per case
def test_configure_cpu_keeps_what_the_user_set():
    out = _python("import os, pi2jax, jax; s = pi2jax.configure_cpu(devices=3); print(jax.device_count(), s.changed); "
                  "print(os.environ['XLA_FLAGS'])",
                  XLA_FLAGS="--xla_cpu_use_fusion_emitters=true", JAX_NUM_CPU_DEVICES="1")
    assert out == ["1 ()", "--xla_cpu_use_fusion_emitters=true"]
    out = _python("import jax; jax.config.update('jax_num_cpu_devices', 2); import pi2jax; "
                  "s = pi2jax.configure_cpu(devices=3); print(jax.device_count(), s.changed)")
    assert out == ["2 ('XLA_FLAGS',)"]


@pytest.mark.slow  # full tier: a fresh interpreter per case
def test_configure_cpu_keeps_a_device_count_given_late_or_as_an_xla_flag():
    out = _python("import jax, pi2jax; s = pi2jax.configure_cpu(); print(jax.device_count(), s.devices)",
                  XLA_FLAGS="--xla_force_host_platform_device_count=3")
    assert out == ["3 3"]
    out = _python("import os, jax, pi2jax; os.environ['JAX_NUM_CPU_DEVICES'] = '3'; s = pi2jax.configure_cpu(); "
                  "print(jax.device_count(), s.devices)")
    assert out == ["3 3"]


@pytest.mark.slow  # full tier: a fresh interpreter per case
def test_configure_cpu_refuses_once_jax_started():
    out = _python("import jax, pi2jax; jax.numpy.zeros(1)\n"
                  "try:\n    pi2jax.configure_cpu()\nexcept RuntimeError as e:\n    print(e)\nprint(jax.device_count())")
    assert out[0].startswith("configure_cpu: JAX has already started") and out[1] == "1"
    out = _python("import pi2jax\ntry:\n    pi2jax.configure_cpu()\nexcept ValueError as e:\n    print(e)",
                  JAX_NUM_CPU_DEVICES="abc")
    assert out == ["JAX_NUM_CPU_DEVICES must be a positive integer, got 'abc'"]


@pytest.mark.slow  # full tier: a fresh interpreter per case
def test_the_library_compiles_with_the_safe_option_without_configure_cpu():
    """The library's jits carry the fusion-emitter option themselves, read at their first call (not
    at import); a user's XLA_FLAGS choice wins."""
    from pi2jax.base import runtime as _runtime

    assert _runtime.compiler_options() == ({} if "xla_cpu_use_fusion_emitters" in os.environ.get("XLA_FLAGS", "")
                                          else {"xla_cpu_use_fusion_emitters": False})
    out = _python("import os; from pi2jax.base import runtime as _runtime; from pi2jax.learner import learning; "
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
    assert setters == ["runtime.py"]  # pi2jax/base/runtime.py


# One line, exit 2, for an environment JAX cannot start in, from every command, before anything
# imports jax (which raises a traceback of its own on import).
POLICY = os.path.join(os.path.dirname(__file__), "..", "docs", "phantom_viapoint", "policy.npz")
FULL = pytest.mark.slow  # full tier: a fresh interpreter per case; the training command's is in both tiers
BAD_ENVIRONMENTS = [
    pytest.param("pi2jax.replay", ["--policy", POLICY], {"JAX_NUM_CPU_DEVICES": "abc"}, marks=FULL),
    pytest.param("pi2jax.robustness", ["--policy", POLICY], {"JAX_NUM_CPU_DEVICES": "abc"}, marks=FULL),
    pytest.param("benchmarks.throughput", ["--tasks", "phantom_viapoint", "--reps", "1"],
                 {"JAX_NUM_CPU_DEVICES": "0"}, marks=FULL),
    pytest.param("pi2jax.replay", ["--policy", POLICY], {"JAX_ENABLE_X64": "maybe"}, marks=FULL),
    ("pi2jax.train", ["--task", "phantom_viapoint"], {"JAX_NUM_CPU_DEVICES": "abc"}),
]
ENVIRONMENT_IDS = ["replay", "robustness", "throughput", "replay-x64", "train"]


@pytest.mark.parametrize("module,args,env", BAD_ENVIRONMENTS, ids=ENVIRONMENT_IDS)
def test_an_environment_jax_cannot_start_in_is_one_line(module, args, env, tmp_path):
    base = {k: v for k, v in os.environ.items() if k not in CLEAN}
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    base["PYTHONPATH"] = os.pathsep.join([root, *filter(None, [base.get("PYTHONPATH")])])
    r = subprocess.run([sys.executable, "-m", module, *args], capture_output=True, text=True,
                       cwd=tmp_path, env={**base, **env}, timeout=120)
    (name, value), = env.items()
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert lines[0].startswith(f"python -m {module}: error: "), lines
    assert name in lines[0] and repr(value) in lines[0], lines
    assert os.listdir(tmp_path) == []


@pytest.fixture
def cache_settings():
    """Restore JAX's compilation-cache settings after a test that calls enable_compilation_cache.
    JAX sets its cache up at the first compilation, once per process: one is made first, so that
    the session's cache is the one set up (a new directory then only changes the setting)."""
    import jax

    jax.jit(lambda x: x + 1)(1.0)
    names = ("jax_compilation_cache_dir", "jax_persistent_cache_min_compile_time_secs",
             "jax_persistent_cache_min_entry_size_bytes")
    before = {n: getattr(jax.config, n) for n in names}
    yield
    for n, v in before.items():
        jax.config.update(n, v)


def _unusable_caches(tmp_path):
    """(environment, what the warning names) of cache directories and homes that cannot be used."""
    a_file = tmp_path / "a_file"
    a_file.write_text("")
    cases = [({"PI2JAX_CACHE_DIR": str(a_file)}, str(a_file)),
             ({"PI2JAX_CACHE_DIR": str(a_file / "below")}, str(a_file / "below")),
             ({"PI2JAX_CACHE_DIR": None, "HOME": str(a_file)},
              str(a_file / ".cache" / "pi2jax" / "jax")),
             ({"PI2JAX_CACHE_DIR": None, "HOME": ""}, "HOME='' is not an absolute path"),
             ({"PI2JAX_CACHE_DIR": None, "HOME": "relative/home"},
              "HOME='relative/home' is not an absolute path")]
    if os.geteuid() != 0:  # root writes into a read-only directory
        read_only = tmp_path / "read_only"
        read_only.mkdir(mode=0o500)
        cases.append(({"PI2JAX_CACHE_DIR": str(read_only)}, str(read_only)))
    return cases


def test_an_unusable_cache_directory_is_a_one_line_warning(tmp_path, monkeypatch, capsys,
                                                           cache_settings):
    """The run goes on without a persistent cache: a temporary directory, removed at exit."""
    import jax

    from pi2jax.base import runtime as _runtime

    for env, named in _unusable_caches(tmp_path):
        with monkeypatch.context() as m:
            for k, v in env.items():
                m.delenv(k, raising=False) if v is None else m.setenv(k, v)
            used = _runtime.enable_compilation_cache()
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1 and named in err, (env, err)
        assert err.startswith("pi2jax: warning: cannot use the compilation cache directory"), err
        assert "without a persistent cache" in err
        assert os.path.isdir(used) and os.access(used, os.W_OK)
        assert jax.config.jax_compilation_cache_dir == used and not used.startswith(str(tmp_path))


def test_training_goes_on_with_an_unusable_cache_directory(tmp_path, monkeypatch, capsys,
                                                           cache_settings):
    from pi2jax import train

    monkeypatch.setenv("PI2JAX_CACHE_DIR", str(tmp_path / "a_file"))
    (tmp_path / "a_file").write_text("")
    code = train.main(["--task", "examples.planar_dwell:make_task", "--updates", "1",
                       "--rollouts", "2", "--elites", "0", "--engine", "mujoco",
                       "--out", str(tmp_path / "run"), "--no-plots"])
    err = capsys.readouterr().err
    assert code == 0 and (tmp_path / "run" / "policy.npz").is_file(), err
    warnings = [line for line in err.splitlines() if "warning" in line]
    assert len(warnings) == 1 and "cannot use the compilation cache directory" in warnings[0]


@pytest.mark.slow  # full tier: a compilation of its own (float64)
def test_the_scan_of_updates_runs_in_float64(x64):
    """With jax_enable_x64 the costs are float64 and the state keeps its dtypes, as lax.scan's
    carry must (the elites' costs used to come back float64 and stop the scan)."""
    import jax
    import numpy as np

    from pi2jax.learner import iteration as it
    from pi2jax.learner import learning
    from pi2jax.tasks import make_task

    task = make_task("examples.planar_dwell:make_task", n_rollouts=2, n_elite=1, duration=0.2)
    state = it.init(task)
    end, _, metrics = learning.jit_learn(task, state, jax.random.PRNGKey(0), n_updates=2)
    assert metrics.cost.dtype == np.float64 and np.all(np.isfinite(metrics.cost))
    assert jax.tree.map(lambda a: a.dtype, end) == jax.tree.map(lambda a: a.dtype, state)
    assert int(end.update) == 2 and not np.array_equal(end.theta["traj"], state.theta["traj"])


@pytest.mark.slow
def test_the_suites_optimization_level_gives_the_defaults_numbers():
    """conftest compiles at XLA's backend optimization level 1 (faster compilation); the iteration
    it compiles gives the numbers of XLA's default level, 2, to float32 rounding."""
    import jax
    import numpy as np

    from pi2jax import compiler_options
    from pi2jax.learner import iteration as it
    from pi2jax.tasks import make_task

    task = make_task("examples.planar_dwell:make_task", duration=0.2, n_elite=1)
    args = (task, it.init(task), jax.random.PRNGKey(0))
    lowered = it.jit_iteration.lower(*args)
    results = []
    for level in (1, 2):
        options = {**compiler_options(), "xla_backend_optimization_level": level}
        compiled = lowered.compile(compiler_options=options)
        state, metrics = compiled(*args)
        state, metrics = compiled(task, state, args[2])  # with elites
        results.append(jax.device_get((state, metrics.rollout_costs)))
    (s1, c1), (s2, c2) = results
    np.testing.assert_allclose(c1, c2, rtol=1e-5)
    for g in s1.theta:
        np.testing.assert_allclose(s1.theta[g], s2.theta[g], rtol=1e-5, atol=1e-5)
