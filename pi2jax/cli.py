"""What the command lines share: a parser whose errors are one line, integer arguments with bounds,
one-line errors, the check of the environment and the CPU set-up a command makes before JAX
starts, and the rule for the task a file names (built-in tasks only, else ``--task``)."""

from __future__ import annotations

import argparse
import sys


class Parser(argparse.ArgumentParser):
    """argparse with its errors on one line and exit status 2."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message}\n")


def bounded_int(minimum: int, maximum: int | None = None):
    """An argparse type: an integer in [minimum, maximum]."""

    def parse(text):
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be >= {minimum}, got {value}")
        if maximum is not None and value > maximum:
            raise argparse.ArgumentTypeError(f"must be <= {maximum}, got {value}")
        return value

    return parse


def core_list(text):
    """An argparse type: CPU core numbers as "0-3", "0,2" or "0-1,4" -> (0, 1, 4)."""
    cores = set()
    for part in text.split(","):
        first, dash, last = part.strip().partition("-")
        if not first.isdigit() or (dash and not last.isdigit()):
            raise argparse.ArgumentTypeError(f"expected core numbers like 0-3 or 0,2, got {text!r}")
        a, b = int(first), int(last) if dash else int(first)
        if b < a:
            raise argparse.ArgumentTypeError(f"a range must go up, got {part.strip()!r}")
        cores.update(range(a, b + 1))
    return tuple(sorted(cores))


def registered(registry):
    """An argparse type: a name of ``registry`` (:class:`pi2jax.base.registry.Registry`) or a
    ``module.path:Class``, checked without importing anything."""

    def parse(text):
        if not registry.knows(text):
            raise argparse.ArgumentTypeError(f"invalid choice: {text!r} (choose from {registry.choices()})")
        return text

    return parse


def randomization(text):
    """An argparse type: a randomisation's text (:mod:`pi2jax.base.error_spec`), returned in its
    canonical form."""
    from pi2jax.base import error_spec

    try:
        return error_spec.canonical(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err).removeprefix("randomize: ")) from None


def error(prog: str, message: str) -> int:
    """Print ``prog: error: message`` on stderr, on one line (a message's first); returns 2."""
    lines = str(message).strip().splitlines()
    print(f"{prog}: error: {lines[0] if lines else 'failed'}", file=sys.stderr)
    return 2


def environment_problem() -> str | None:
    """Why JAX cannot start in this environment (one line), or None. An unusable
    ``JAX_NUM_CPU_DEVICES`` is named without importing jax; any other setting jax refuses on import
    (e.g. ``JAX_ENABLE_X64=maybe``) by importing it here, once."""
    from pi2jax.base.runtime import device_count_problem

    problem = device_count_problem()
    if problem is None and "jax" not in sys.modules:
        try:
            import jax  # noqa: F401
        except Exception as err:  # jax's own ValueError for a setting it cannot parse
            text = str(err).strip()
            problem = f"cannot import jax: {text.splitlines()[0] if text else type(err).__name__}"
    return problem


def check_environment(prog: str) -> None:
    """Exit with ``prog: error: ...`` on one line and status 2 when JAX cannot start in this
    environment (:func:`environment_problem`). A command calls it first, before anything it does
    imports jax: jax refuses e.g. ``JAX_NUM_CPU_DEVICES=abc`` with a traceback on import."""
    problem = environment_problem()
    if problem is not None:
        raise SystemExit(error(prog, problem))


def setup_cpu(prog: str | None = None, start_backend: bool = True) -> None:
    """The commands' JAX settings (:func:`pi2jax.configure_cpu`), made before JAX starts. Called from
    a process where JAX already runs (a test, a notebook), it keeps that process's settings.
    Raises ValueError (one line) for an unusable JAX_NUM_CPU_DEVICES; given ``prog``, it exits
    instead, with that line and status 2 (:func:`check_environment`). start_backend: also start
    JAX's backend, so that a platform or XLA flag it refuses is that one line
    (:func:`backend_problem`); False for a run over several processes, whose backend starts after
    ``jax.distributed.initialize`` (the trainer checks it then)."""
    from pi2jax.base.runtime import backend_started, configure_cpu

    if prog is not None:
        check_environment(prog)
    if not backend_started():
        configure_cpu()  # its one ValueError, a bad JAX_NUM_CPU_DEVICES, check_environment has told
        problem = backend_problem() if start_backend else None
        if problem is not None:
            if prog is not None:
                raise SystemExit(error(prog, problem))
            raise ValueError(problem)


# XLA flags pi2jax sets or documents: others are tried in a child process first, since XLA ends the
# process (an abort, no exception) on a flag it does not know
KNOWN_XLA_FLAGS = ("xla_cpu_use_fusion_emitters", "xla_backend_optimization_level",
                   "xla_force_host_platform_device_count", "xla_cpu_multi_thread_eigen",
                   "xla_dump_to", "xla_dump_hlo_as_text")


def _backend_message(platforms: str, why: str) -> str:
    hint = ("; JAX_PLATFORMS names a platform this installation cannot start: unset it or set it "
            "to cpu") if platforms else ""
    return f"JAX cannot start its backend (JAX_PLATFORMS={platforms!r}): {why}{hint}"


def _probe_in_child() -> str | None:
    """The last line a child process with this environment prints when ``jax.devices()`` fails
    there, or None when it starts."""
    import subprocess

    probe = subprocess.run([sys.executable, "-c", "import jax; jax.devices()"], capture_output=True,
                           text=True, timeout=300)
    if probe.returncode == 0:
        return None
    last = [line for line in probe.stderr.strip().splitlines() if line.strip()]
    return last[-1].split("] ", 1)[-1] if last else f"exit status {probe.returncode}"


def backend_problem(in_child: bool = False) -> str | None:
    """Why JAX's backend cannot start with this environment's ``JAX_PLATFORMS`` and ``XLA_FLAGS``
    (one line), or None once it has started. An XLA flag outside KNOWN_XLA_FLAGS is tried in a
    child process first (about a second), as XLA aborts a process on a flag it does not know.
    in_child: try everything in a child process and start nothing here (a process whose backend
    must start later, after ``jax.distributed.initialize``; the launcher, before its workers);
    the CPU alone, with known flags, always starts and is not tried."""
    import os
    import re

    flags = os.environ.get("XLA_FLAGS", "")
    platforms = os.environ.get("JAX_PLATFORMS", "")
    unknown = any(n not in KNOWN_XLA_FLAGS for n in re.findall(r"--([A-Za-z0-9_]+)", flags))
    if unknown or (in_child and platforms.strip().lower() not in ("", "cpu")):
        why = _probe_in_child()
        if why is not None:
            return f"JAX cannot start with XLA_FLAGS={flags!r}: {why}" if unknown else \
                _backend_message(platforms, why)
    if in_child:
        return None
    try:
        import jax

        jax.devices()
    except Exception as err:  # an unknown or absent platform: RuntimeError, AssertionError, ...
        text = str(err).strip()
        return _backend_message(platforms, text.splitlines()[0] if text else type(err).__name__)
    return None


def task_to_build(path, task_ref: str, task_name: str | None = None) -> str:
    """The task to build for a file (a policy, a checkpoint: ``path``) that records ``task_ref``:
    ``task_name`` (what the user gave, ``--task``) when given, else ``task_ref`` if it is one of
    the built-in tasks (a key or a value of ``pi2jax.tasks.TASKS``). Code that a file names is
    never imported: for any other ``task_ref`` this raises ValueError (one line) asking for
    ``--task``."""
    from pi2jax.tasks import TASKS

    if task_name:
        return task_name
    if task_ref in TASKS or task_ref in TASKS.values():
        return task_ref
    raise ValueError(f"{path} names the task {task_ref!r}, which is not a built-in one, and code a "
                     f"file names is not imported: give --task {task_ref} to run it, if you trust it")
