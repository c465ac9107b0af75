"""Shared fixtures. The suite runs with the CLI's CPU settings (two JAX CPU devices on any machine, for
the sharding tests) and the persistent compilation cache, which makes its second run much faster."""

import os

import pi2jax

# The suite compiles at XLA's backend optimization level 1 instead of its default, 2: the tasks'
# iterations compile in markedly less time and run about as fast; one update's numbers match the
# default's to float32 rounding (tests/test_runtime.py). Child processes inherit it; an XLA_FLAGS
# that names the level wins.
if "xla_backend_optimization_level" not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} --xla_backend_optimization_level=1".strip()
pi2jax.configure_cpu(devices=2)  # before JAX starts; an XLA_FLAGS or JAX_NUM_CPU_DEVICES you set wins
pi2jax.enable_compilation_cache(os.environ.get("PI2JAX_CACHE_DIR"))

import jax  # noqa: E402
import pytest  # noqa: E402


def pytest_addoption(parser):
    parser.addoption("--full", action="store_true",
                     help="the full tier: also the tests marked slow (what CI runs)")


SHARED_TASKS = ("phantom_task", "dwell_task")


def pytest_collection_modifyitems(config, items):
    """The default tier leaves out the tests marked ``slow``; ``--full`` (or any ``-m``) keeps them."""
    # the longest tests first: the two test processes then share out the short ones and end together
    items.sort(key=lambda item: item.get_closest_marker("long") is None)  # a stable sort
    # the tests of one shared task run in one test process (--dist loadgroup), so that the functions
    # they compile with it (the iteration, the evaluation) are compiled once, not once per process
    for item in items:
        for name in SHARED_TASKS:
            if name in getattr(item, "fixturenames", ()):
                item.add_marker(pytest.mark.xdist_group(name))
                break
    if config.getoption("--full") or config.getoption("markexpr"):
        return
    slow = [item for item in items if item.get_closest_marker("slow")]
    if slow:
        config.hook.pytest_deselected(items=slow)
        items[:] = [item for item in items if not item.get_closest_marker("slow")]


@pytest.fixture
def x64():
    """Run a test in float64, restoring the previous setting afterwards."""
    previous = jax.config.read("jax_enable_x64")
    jax.config.update("jax_enable_x64", True)
    yield
    jax.config.update("jax_enable_x64", previous)


@pytest.fixture(scope="session")
def phantom_task():
    """The Phantom with the CLI's settings (K = 4, no elites)."""
    from pi2jax.tasks import make_task

    return make_task("phantom_viapoint")


@pytest.fixture(scope="session")
def dwell_task():
    """The example's task as docs/library.md, README.md and the CLI build it (K = 6, E = 2 elites,
    N = 250): short to compile, with elites. Its programs (the iteration, a 3-update scan, 2 seeds,
    the sharded iteration) are those of the documents' examples, so the persistent compilation cache
    compiles each once for the tests and the documents."""
    from pi2jax.tasks import make_task

    return make_task("examples.planar_dwell:make_task")


# Where a test's time goes: with PI2JAX_TEST_COMPILE_LOG=FILE, each test process appends one JSON line
# per test to FILE.<worker>: seconds spent tracing, lowering and compiling in it (this process only),
# its wall time and the CPU time of this process and of the child processes it waited for.
_COMPILE_LOG = os.environ.get("PI2JAX_TEST_COMPILE_LOG")
_EVENTS = {"/jax/core/compile/jaxpr_trace_duration": "trace_s",
           "/jax/core/compile/jaxpr_to_mlir_module_duration": "lower_s",
           "/jax/core/compile/backend_compile_duration": "compile_s",
           "/jax/compilation_cache/cache_retrieval_time_sec": "cache_read_s"}
_current = {}

if _COMPILE_LOG:
    import json
    import resource
    import time

    def _cpu_s() -> float:
        own, children = (resource.getrusage(w) for w in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN))
        return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime

    def _listen(event, duration, **_):
        name = _EVENTS.get(event)
        if name and _current:
            _current[name] = _current.get(name, 0.0) + duration
            if name == "compile_s":
                _current["compiles"] = _current.get("compiles", 0) + 1

    jax.monitoring.register_event_duration_secs_listener(_listen)

    @pytest.hookimpl(hookwrapper=True)
    def pytest_runtest_protocol(item, nextitem):
        _current.clear()
        _current["test"], _current["start"] = item.nodeid, round(time.time(), 1)
        start, cpu = time.perf_counter(), _cpu_s()
        yield
        _current["wall_s"] = round(time.perf_counter() - start, 2)
        _current["cpu_s"] = round(_cpu_s() - cpu, 2)  # this process's and its finished children's
        worker = os.environ.get("PYTEST_XDIST_WORKER", "main")
        with open(f"{_COMPILE_LOG}.{worker}", "a") as f:
            f.write(json.dumps({k: round(v, 2) if isinstance(v, float) else v for k, v in _current.items()}) + "\n")
        _current.clear()


DWELL_COMMON = ["--task", "examples.planar_dwell:make_task", "--no-plots"]  # the fast example task


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Two finished runs of the example task, seed 0: "three" (3 updates, a checkpoint after
    each) and "six" (6 updates), made once per module."""
    from pi2jax import train

    root = tmp_path_factory.mktemp("runs")
    for name, updates in (("three", 3), ("six", 6)):
        args = [*DWELL_COMMON, "--updates", str(updates), "--checkpoint-every", "1"]
        assert train.main([*args, "--out", str(root / name)]) == 0
    return root
