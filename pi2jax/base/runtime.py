"""JAX settings for a CPU, applied only when asked: :func:`configure_cpu` and
:func:`enable_compilation_cache`. Importing pi2jax changes nothing: no environment variable, no
``jax.config``.

Two settings matter for MJX on a CPU (docs/architecture.md):

- ``xla_cpu_use_fusion_emitters=False``: with XLA's default CPU emitters a vmapped 7-DOF kinematic
  chain did not finish compiling in 17 minutes on a 2-core CPU (LLVM register allocation of one huge
  fusion); without them it compiles in seconds and the 3-DOF arm runs 1.2-1.8x faster. pi2jax's own
  jit-compiled functions pass it as a compile option (:func:`compiler_options`), which touches
  nothing else; :func:`configure_cpu` also puts it in ``XLA_FLAGS`` for the functions you jit.
- one JAX CPU device per core, so that the K roll-outs can be split over the cores
  (pi2jax/base/sharding.py): MJX on one CPU device uses about 1.3 cores.
"""

from __future__ import annotations

import atexit
import contextlib
import functools
import io
import os
import re
import shutil
import sys
import tempfile
from typing import NamedTuple

FUSION_EMITTERS = "xla_cpu_use_fusion_emitters"


def _user_xla_flags() -> str:
    return os.environ.get("XLA_FLAGS", "")


def compiler_options() -> dict:
    """The compile options pi2jax's jits use: fusion emitters off, unless ``XLA_FLAGS`` already says
    how to set them (the user's choice wins). A no-op on other backends."""
    return {} if FUSION_EMITTERS in _user_xla_flags() else {FUSION_EMITTERS: False}


class _Jit:
    """``jax.jit(fun, compiler_options=compiler_options(), **kwargs)``, made at the first use, so that
    an ``XLA_FLAGS`` set after importing pi2jax (by :func:`configure_cpu` or by you) is still read."""

    def __init__(self, fun, kwargs):
        self._fun, self._kwargs, self._jitted = fun, kwargs, None
        functools.update_wrapper(self, fun)

    def _get(self):
        if self._jitted is None:
            import jax

            self._jitted = jax.jit(self._fun, compiler_options=compiler_options() or None, **self._kwargs)
        return self._jitted

    def __call__(self, *args, **kwargs):
        return self._get()(*args, **kwargs)

    def __getattr__(self, name):  # lower, trace, eval_shape, _cache_size, ...
        return getattr(self._get(), name)


def jit(fun=None, **kwargs):
    """pi2jax's ``jax.jit``: with :func:`compiler_options`, read at the first call."""
    if fun is None:
        return functools.partial(jit, **kwargs)
    return _Jit(fun, kwargs)


class CpuSettings(NamedTuple):
    """What :func:`configure_cpu` left in place. devices: JAX CPU devices; xla_flags: ``XLA_FLAGS``;
    changed: the settings it changed (empty when the user had set them all)."""

    devices: int
    xla_flags: str
    changed: tuple[str, ...]


def backend_started() -> bool:
    """Whether JAX has created its backends (after which device counts and XLA flags are fixed)."""
    if "jax" not in sys.modules:
        return False
    from jax._src import xla_bridge

    return xla_bridge.backends_are_initialized()


def device_count_problem() -> str | None:
    """Why ``JAX_NUM_CPU_DEVICES`` is unusable (one line), or None when it is unset or a positive
    integer. Reads the environment only (JAX itself refuses such a value when it is imported)."""
    env = os.environ.get("JAX_NUM_CPU_DEVICES")
    if env is not None and not (env.strip().isdigit() and int(env) > 0):
        return f"JAX_NUM_CPU_DEVICES must be a positive integer, got {env!r}"
    return None


def configure_cpu(devices: int | None = None) -> CpuSettings:
    """Set up JAX on a CPU for pi2jax: ``devices`` JAX CPU devices (default: one per core) and
    fusion emitters off in ``XLA_FLAGS``. Call it once, first, before JAX runs anything: the CLI,
    the benchmarks and the tests do.

    It never overrides a choice already made: a ``JAX_NUM_CPU_DEVICES`` in the environment, a
    ``jax_num_cpu_devices`` set in ``jax.config`` or an ``--xla_force_host_platform_device_count`` in
    ``XLA_FLAGS`` keeps its device count, and an ``XLA_FLAGS`` that mentions the fusion emitters
    keeps its value; so does what an earlier call set (a second call changes nothing: the returned
    settings say what holds, and ``changed`` is empty). Raises RuntimeError (one line) once JAX has
    started, when these can no longer change. The device count goes to ``jax.config`` (this
    process only); the flag to ``XLA_FLAGS``, which child processes inherit.
    """
    if devices is not None and (not isinstance(devices, int) or devices < 1):
        raise ValueError(f"configure_cpu: devices must be a positive integer, got {devices!r}")
    problem = device_count_problem()
    if problem:
        raise ValueError(problem)
    env = os.environ.get("JAX_NUM_CPU_DEVICES")
    if backend_started():
        raise RuntimeError("configure_cpu: JAX has already started (an array was created or a function "
                           "ran), so its devices and XLA flags are fixed; call it first")
    import jax

    changed = []
    flags = _user_xla_flags()
    if FUSION_EMITTERS not in flags:
        flags = f"{flags} --{FUSION_EMITTERS}=false".strip()
        os.environ["XLA_FLAGS"] = flags
        changed.append("XLA_FLAGS")
    forced = re.search(r"--xla_force_host_platform_device_count=(\d+)", flags)
    configured = int(jax.config.jax_num_cpu_devices)
    if configured > 0:  # set in jax.config, or JAX_NUM_CPU_DEVICES read when jax was imported
        n = configured
    elif env is not None:  # set after jax was imported, which read the environment before: apply it
        n = int(env)
        jax.config.update("jax_num_cpu_devices", n)
    elif forced:  # the user's XLA flag, which jax_num_cpu_devices would override
        n = int(forced.group(1))
    else:
        n = devices or os.cpu_count() or 1
        jax.config.update("jax_num_cpu_devices", n)
        changed.append("jax_num_cpu_devices")
    return CpuSettings(n, flags, tuple(changed))


def import_mjx():
    """Import ``mujoco.mjx`` without its "Failed to import warp" banner (printed to stdout)."""
    with contextlib.redirect_stdout(io.StringIO()):
        from mujoco import mjx
    return mjx


def _default_cache_dir() -> str:
    """``$PI2JAX_CACHE_DIR``, or ``~/.cache/pi2jax/jax``; ValueError when neither can be named (no
    usable HOME: unset with no home in the password database, empty or relative)."""
    directory = os.environ.get("PI2JAX_CACHE_DIR")
    if directory:
        return directory
    home = os.environ.get("HOME")
    if home is not None and not os.path.isabs(home):
        raise ValueError(f"HOME={home!r} is not an absolute path")
    directory = os.path.expanduser("~/.cache/pi2jax/jax")
    if not os.path.isabs(directory):
        raise ValueError("HOME is not set and the user has no home directory")
    return directory


def _usable_dir(directory: str) -> None:
    """Make ``directory`` and write a file in it; OSError when that fails (a file in its way, a
    read-only directory or file system, no permission)."""
    from pi2jax.base.writable import check_writable

    os.makedirs(directory, exist_ok=True)
    check_writable(directory)


def enable_compilation_cache(directory: str | os.PathLike | None = None) -> str:
    """Turn on JAX's persistent compilation cache (for the CLI and the tests, never the core).
    Returns the directory it uses.

    Default directory: ``$PI2JAX_CACHE_DIR`` or ``~/.cache/pi2jax/jax``. One that cannot be used (a
    file, a read-only directory, no usable HOME) is no reason to stop a run: it prints one line,
    ``pi2jax: warning: ...``, on stderr, and uses a temporary directory instead, removed when the
    process ends (nothing is kept for a later process).
    """
    import jax

    try:
        directory = os.fspath(directory or _default_cache_dir())
        _usable_dir(directory)
    except (OSError, ValueError) as err:
        reason = err.strerror if isinstance(err, OSError) and err.strerror else str(err)
        where = f" {directory}" if isinstance(directory, str) else ""
        directory = _temporary_cache_dir()
        print(f"pi2jax: warning: cannot use the compilation cache directory{where} ({reason}); "
              f"this process compiles without a persistent cache", file=sys.stderr)
        if directory is None:  # no temporary directory either: no cache; a path nothing is made in
            return os.path.join(os.devnull, "pi2jax-cache")
    jax.config.update("jax_compilation_cache_dir", directory)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return directory


def _temporary_cache_dir() -> str | None:
    """A fresh temporary directory, removed at exit, or None where none can be made."""
    try:
        directory = tempfile.mkdtemp(prefix="pi2jax-cache-")
    except OSError:
        return None
    atexit.register(shutil.rmtree, directory, ignore_errors=True)
    return directory
