"""Shared fixtures. The suite runs with the CLI's CPU settings (two JAX CPU devices on any machine, for
the sharding tests) and the persistent compilation cache, which makes its second run much faster."""

import os

import pi2jax

pi2jax.configure_cpu(devices=2)  # before JAX starts; an XLA_FLAGS or JAX_NUM_CPU_DEVICES you set wins
pi2jax.enable_compilation_cache(os.environ.get("PI2JAX_CACHE_DIR"))

import jax  # noqa: E402
import pytest  # noqa: E402


def pytest_addoption(parser):
    parser.addoption("--full", action="store_true",
                     help="the full tier: also the tests marked slow (what CI runs)")


def pytest_collection_modifyitems(config, items):
    """The default tier leaves out the tests marked ``slow``; ``--full`` (or any ``-m``) keeps them."""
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
    from pi2jax.tasks import make_task

    return make_task("phantom_viapoint")
