"""Process-wide JAX/XLA settings. Imported first by ``pi2jax/__init__.py``; the only place they are set.

XLA reads ``XLA_FLAGS`` once, when JAX initialises its CPU backend, so these must be in the
environment before the first array is created. ``--xla_cpu_use_fusion_emitters=false``: with the
default emitters a vmapped 7-DOF kinematic chain did not finish compiling in 17 minutes on a 2-core
CPU (LLVM register allocation of one huge fusion); without them it compiles in seconds and the
3-DOF arm runs 1.2-1.8x faster (docs/performance.md).

``JAX_NUM_CPU_DEVICES``: one JAX CPU device per core (unless already set), so that the K roll-outs
can be split over the cores (pi2jax/sharding.py); MJX on one CPU device uses about 1.3 cores.
"""

from __future__ import annotations

import contextlib
import io
import os
import sys

_XLA_FLAGS = ("--xla_cpu_use_fusion_emitters=false",)


def _set_xla_flags() -> None:
    flags = os.environ.get("XLA_FLAGS", "")
    for flag in _XLA_FLAGS:
        name = flag.split("=")[0]
        if name not in flags:
            flags = f"{flags} {flag}".strip()
    os.environ["XLA_FLAGS"] = flags


def _set_cpu_devices() -> None:
    if "JAX_NUM_CPU_DEVICES" in os.environ:
        return
    n = os.cpu_count() or 1
    if "jax" not in sys.modules:
        os.environ["JAX_NUM_CPU_DEVICES"] = str(n)
        return
    import jax

    with contextlib.suppress(RuntimeError):  # the backend already started: keep its devices
        jax.config.update("jax_num_cpu_devices", n)


_set_xla_flags()
_set_cpu_devices()


def import_mjx():
    """Import ``mujoco.mjx`` without its "Failed to import warp" banner (printed to stdout)."""
    with contextlib.redirect_stdout(io.StringIO()):
        from mujoco import mjx
    return mjx


def enable_compilation_cache(directory: str | os.PathLike | None = None) -> str:
    """Turn on JAX's persistent compilation cache (for the CLI and the tests, never the core).

    Default directory: ``$PI2JAX_CACHE_DIR`` or ``~/.cache/pi2jax/jax``.
    """
    import jax

    directory = os.fspath(
        directory or os.environ.get("PI2JAX_CACHE_DIR") or os.path.expanduser("~/.cache/pi2jax/jax")
    )
    os.makedirs(directory, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", directory)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return directory
