"""Shared fixtures. The persistent compilation cache makes the suite's second run much faster."""

import os

os.environ.setdefault("JAX_NUM_CPU_DEVICES", "2")  # the sharding tests need 2 devices on any machine

import pi2jax  # noqa: F401  (sets XLA flags before JAX initialises)
from pi2jax import _runtime

_runtime.enable_compilation_cache(os.environ.get("PI2JAX_CACHE_DIR"))

import jax  # noqa: E402
import pytest  # noqa: E402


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
