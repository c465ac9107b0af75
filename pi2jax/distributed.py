"""One run over several processes, on JAX's distributed runtime (docs/cluster.md).

``python -m pi2jax.train --coordinator HOST:PORT --num-processes P --process-id I`` (or
``--coordinator auto``, which lets :func:`jax.distributed.initialize` read SLURM's or Open MPI's
variables) starts process I of P. Every process runs the same program on the same task, state and
key; the roll-outs of one learner (or the S learners of ``--seeds``) are split over the devices of
all of them (``jax.devices()``), and CPU collectives go over gloo. Process 0 alone takes the run
directory's lock, prints and writes; the others read (a checkpoint, on ``--resume``) and compute.

A process that ends (killed, its host gone) must not leave the others waiting:

- in a collective, gloo fails at once when a peer's connection closes; :func:`lost_peer` turns that
  error into one line, and :func:`finish` ends the process without JAX's shutdown barrier (which
  would wait for the dead process, then abort with a C++ stack trace);
- anywhere else (compiling, waiting to connect), a watchdog thread sees it: every process bumps a
  counter of its own in the runtime's key-value store each second, and a process whose counter has
  not moved for ``--timeout`` seconds ends the run on the others with one line (exit 1). JAX's own
  heartbeat timeout is set longer, so that the watchdog speaks first; start-up waits at most
  ``--timeout`` seconds for every process to connect.

Each process writes its compiled iteration to JAX's persistent cache (:func:`own_cache_entries`),
so a warm run compiles it on none of them; ``--cores`` binds a process's XLA threads to its share of a
machine's cores (``python -m pi2jax.launch`` gives each process its share).

Nothing here runs at import; :func:`initialize` is the CLI's explicit call, made before JAX starts.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
import threading
import time
from typing import NamedTuple

DEFAULT_TIMEOUT = 60
_HEARTBEAT_MARGIN = 30  # JAX's heartbeat timeout is the watchdog's plus this: the watchdog speaks first
_KEY = "pi2jax/alive/"


class Setup(NamedTuple):
    """How this process joins a run: ``coordinator`` "HOST:PORT" (None with "auto": JAX finds it),
    ``num_processes`` P, ``process_id`` I (None with "auto"), ``timeout`` seconds."""

    coordinator: str | None
    num_processes: int | None
    process_id: int | None
    timeout: int
    cores: tuple[int, ...] | None = None


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The flags of a run over several processes (all optional; none: one process)."""
    from pi2jax import cli

    g = parser.add_argument_group("one run over several processes (docs/cluster.md)")
    g.add_argument("--coordinator", metavar="HOST:PORT", default=None,
                   help="address of process 0, which every process connects to; 'auto': read SLURM's "
                        "or Open MPI's variables (jax.distributed.initialize's cluster detection)")
    g.add_argument("--num-processes", type=cli.bounded_int(1), default=None, metavar="P",
                   help="number of processes of the run")
    g.add_argument("--process-id", type=cli.bounded_int(0), default=None, metavar="I",
                   help="this process's index, 0 to P-1; process 0 prints and writes")
    g.add_argument("--timeout", type=cli.bounded_int(1), default=None, metavar="SECONDS",
                   help=f"how long the processes wait for one that does not connect or stops "
                        f"answering before they end the run (default {DEFAULT_TIMEOUT})")
    g.add_argument("--cores", type=cli.core_list, default=None, metavar="LIST",
                   help="the CPU cores this process computes on, e.g. 0-3 or 0,2 (XLA's threads, one "
                        "per core, bound to them); default: every core it may use")


def from_args(args) -> Setup | None:
    """The :class:`Setup` the flags give, None for a run in one process; ValueError (one line) for
    flags that do not fit together."""
    given = [f for f, v in (("--num-processes", args.num_processes), ("--process-id", args.process_id),
                            ("--timeout", args.timeout), ("--cores", args.cores)) if v is not None]
    if args.coordinator is None:
        if given:
            raise ValueError(f"{given[0]} needs --coordinator HOST:PORT (or --coordinator auto)")
        return None
    timeout = args.timeout or DEFAULT_TIMEOUT
    if args.coordinator == "auto":
        return Setup(None, args.num_processes, args.process_id, timeout, args.cores)
    host, sep, port = args.coordinator.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"--coordinator must be HOST:PORT with a port 1-65535 (or auto), got {args.coordinator!r}")
    if args.num_processes is None or args.process_id is None:
        raise ValueError("--coordinator HOST:PORT needs --num-processes P and --process-id I")
    if args.process_id >= args.num_processes:
        raise ValueError(f"--process-id must be below --num-processes {args.num_processes}, got {args.process_id}")
    return Setup(args.coordinator, args.num_processes, args.process_id, timeout, args.cores)


class _State:
    setup: Setup | None = None
    watchdog: _Watchdog | None = None


def initialize(setup: Setup | None, prog: str) -> None:
    """Join the run ``setup`` describes (nothing for None): gloo for the CPU collectives,
    :func:`jax.distributed.initialize` with the timeouts, and the watchdog. Call it before JAX
    starts its backends. ValueError (one line) when the processes do not all connect in time."""
    if setup is None:
        return
    allowed = check_cores(setup.cores)
    import jax

    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    kwargs = {} if setup.coordinator is None else dict(
        coordinator_address=setup.coordinator, num_processes=setup.num_processes, process_id=setup.process_id)
    if setup.coordinator is None:
        kwargs.update({k: v for k, v in (("num_processes", setup.num_processes),
                                         ("process_id", setup.process_id)) if v is not None})
    if setup.coordinator is not None and setup.process_id == 0:
        busy = _port_in_use(setup.coordinator)
        if busy:
            raise ValueError(f"process 0 cannot serve the run at {setup.coordinator}: {busy}; pick "
                             "another port")
    if setup.coordinator is not None:
        rendezvous(setup)  # every process there, or one line: JAX's own wait ends in an abort
    import signal

    on_term = signal.getsignal(signal.SIGTERM)
    try:
        jax.distributed.initialize(**kwargs, initialization_timeout=setup.timeout,
                                   heartbeat_timeout_seconds=setup.timeout + _HEARTBEAT_MARGIN)
        if setup.cores:
            # XLA's CPU client makes one compute thread per core this thread may use, and its
            # threads inherit this thread's affinity: bound to the cores given. Threads made
            # later (Python's, gRPC's) may run anywhere again.
            os.sched_setaffinity(0, setup.cores)
            jax.devices()
    except Exception as err:  # a timeout, an address in use, no cluster found: one line
        _State.setup = None
        text = str(err).strip().splitlines()
        where = setup.coordinator or "the cluster's coordinator"
        raise ValueError(f"could not start process {setup.process_id if setup.process_id is not None else '?'} "
                         f"of a run with {where} within {setup.timeout} s: "
                         f"{text[0] if text else type(err).__name__}") from None
    finally:
        if allowed is not None:
            os.sched_setaffinity(0, allowed)
    if on_term is not None and threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, on_term)  # JAX's preemption notifier took SIGTERM: the CLI's again
    _State.setup = setup._replace(num_processes=jax.process_count(), process_id=jax.process_index())
    _State.watchdog = _Watchdog(prog, _State.setup)
    _State.watchdog.start()


def check_cores(cores: tuple[int, ...] | None) -> set[int] | None:
    """The cores this process may use now, when ``cores`` is given and all of them are among
    those; None without ``cores``. ValueError (one line) otherwise, before anything starts."""
    if not cores:
        return None
    if not hasattr(os, "sched_getaffinity"):
        raise ValueError("--cores needs a system that binds threads to cores (Linux)")
    allowed = os.sched_getaffinity(0)
    outside = sorted(set(cores) - allowed)
    if outside:
        raise ValueError(f"--cores {_ranges(list(cores))}: this process may not use core(s) "
                         f"{_ranges(outside)}; it may use {_ranges(sorted(allowed))}")
    return allowed


def _ranges(cores: list[int]) -> str:
    """[0, 1, 2, 5] -> "0-2,5"."""
    parts, start = [], None
    for i, c in enumerate(cores):
        if start is None:
            start = c
        if i + 1 == len(cores) or cores[i + 1] != c + 1:
            parts.append(f"{start}" if start == c else f"{start}-{c}")
            start = None
    return ",".join(parts)


RENDEZVOUS_OFFSET = 1  # the rendezvous listens on the coordinator's port + 1


def rendezvous(setup: Setup) -> None:
    """Wait until all P processes are there, within ``setup.timeout`` seconds, before JAX's
    coordinator starts: process 0 listens on the coordinator's port + 1 and answers when every
    other process has said its index; they connect until it answers. ValueError (one line) for a
    process that does not come in time (JAX's own wait for a missing process ends the process with
    SIGABRT and a C++ stack trace)."""
    import socket

    host, _, port = setup.coordinator.rpartition(":")
    address = (host.strip("[]") or "127.0.0.1", int(port) + RENDEZVOUS_OFFSET)
    deadline = time.monotonic() + setup.timeout
    n = setup.num_processes
    if setup.process_id == 0:
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as server:
            server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                server.bind(("", address[1]))
            except OSError as err:
                raise ValueError(f"process 0 cannot listen on port {address[1]} (the coordinator's "
                                 f"port + 1) for the run's rendezvous: {err.strerror}") from None
            server.listen(n)
            peers, seen = [], set()
            try:
                while len(seen) < n - 1:
                    server.settimeout(max(0.01, deadline - time.monotonic()))
                    try:
                        conn, _ = server.accept()
                    except TimeoutError:
                        missing = sorted(set(range(1, n)) - seen)
                        raise ValueError(f"process(es) {', '.join(map(str, missing))} of {n} did not "
                                         f"join the run at {setup.coordinator} within {setup.timeout} s "
                                         "(start every process, or raise --timeout)") from None
                    conn.settimeout(5)
                    try:
                        seen.add(int(conn.recv(16).decode().strip()))
                        peers.append(conn)
                    except (OSError, ValueError):
                        conn.close()
                for conn in peers:
                    with contextlib.suppress(OSError):
                        conn.sendall(b"go\n")
            finally:
                for conn in peers:
                    conn.close()
        return
    while True:
        try:
            with socket.create_connection(address, timeout=max(0.01, deadline - time.monotonic())) as c:
                c.sendall(f"{setup.process_id}\n".encode())
                c.settimeout(max(0.01, deadline - time.monotonic()))
                if c.recv(16).startswith(b"go"):
                    return
        except OSError:
            pass
        if time.monotonic() > deadline:
            raise ValueError(f"process {setup.process_id} could not reach process 0 of the run at "
                             f"{setup.coordinator} within {setup.timeout} s (is it started?)")
        time.sleep(0.2)


def _port_in_use(address: str) -> str:
    """Why process 0 could not listen on ``address``'s port (e.g. "the port is in use"), or "".
    Checked before JAX's coordinator tries, which fails there with a C++ log line or a crash."""
    import errno
    import socket

    port = address.rpartition(":")[2]
    if not port.isdigit():
        return ""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as gRPC: TIME_WAIT is free
        try:
            sock.bind(("", int(port)))
        except OSError as err:
            return "the port is in use" if err.errno == errno.EADDRINUSE else (err.strerror or str(err))
    return ""


def active() -> bool:
    """Whether this process is one of a run over several processes."""
    return _State.setup is not None


def is_main() -> bool:
    """Whether this process prints and writes: process 0, or the only one."""
    return _State.setup is None or _State.setup.process_id == 0


def devices():
    """The devices to split the work over: every process's (``jax.devices()``) in a distributed run,
    None (a mesh's default, the local ones) otherwise."""
    if _State.setup is None:
        return None
    import jax

    return jax.devices()


def mesh(n: int):
    """The mesh to split ``n`` roll-outs (or learners) over (:func:`pi2jax.base.sharding.rollout_mesh`): at
    most ``n`` local devices in one process; in a distributed run every process's devices (fewer
    would leave a process out of the computation: the work is padded instead)."""
    from pi2jax.base.sharding import rollout_mesh

    return rollout_mesh(n) if _State.setup is None else rollout_mesh(None, devices=devices())


def agree(flag: bool) -> bool:
    """Process 0's ``flag`` on every process (a broadcast; ``flag`` itself in one process), so that
    all stop after the same update."""
    if _State.setup is None:
        return flag
    import numpy as np
    from jax.experimental import multihost_utils

    return bool(np.asarray(multihost_utils.broadcast_one_to_all(np.asarray(flag, dtype=np.int32))))


def host_exchange():
    """The training loop's per-update exchange (:class:`pi2jax.host_exchange.HostExchange`) for this
    process: through the runtime's key-value store with several processes, a plain copy in one."""
    from pi2jax.host_exchange import HostExchange

    if _State.setup is None:
        return HostExchange()
    from jax._src import distributed as jd

    s = _State.setup
    return HostExchange(s.process_id, s.num_processes, jd.global_state.client)


def barrier(name: str) -> None:
    """Wait until every process has come here (nothing in one process). Through the runtime's
    key-value store, not a collective: gloo gives a peer 30 s to join a collective's first call, too
    little for a process still compiling; here a process waits as long as the others are alive (the
    watchdog ends the wait when one is not)."""
    if _State.setup is None:
        return
    from jax._src import distributed as jd

    client, s = jd.global_state.client, _State.setup
    client.key_value_set(f"pi2jax/barrier/{name}/{s.process_id}", "1")
    while len(client.key_value_dir_get(f"pi2jax/barrier/{name}/")) < s.num_processes:
        time.sleep(0.05)


@contextlib.contextmanager
def own_cache_entries():
    """Within the block, this process writes what it compiles to JAX's persistent cache, as
    process 0 does. JAX writes entries from process 0 only (``jax._src.compiler._cache_write``),
    but on a CPU each process's cache key is its own (the key hashes the devices' topology, whose
    fingerprint differs between the processes), so without this every process but 0 compiles the
    iteration again in every warm run while process 0 waits for it. The entries are distinct files:
    no two processes write one. Nothing in one process, or on process 0."""
    if _State.setup is None or _State.setup.process_id == 0:
        yield
        return
    from jax._src import distributed as jd

    saved, jd.global_state.process_id = jd.global_state.process_id, 0
    try:
        yield
    finally:
        jd.global_state.process_id = saved


class _NoLock:
    """What a process other than 0 holds instead of the run directory's lock: nothing."""

    held = True

    def acquire(self):
        return self

    def release(self, tidy: bool = False) -> None:
        pass


def run_lock(directory, create: bool = False):
    """The run directory's :class:`pi2jax.files.rundir.Lock` on process 0; a stand-in elsewhere, so that
    only one process of a run ever takes (or tidies) it."""
    from pi2jax.files import rundir

    return rundir.Lock(directory, create=create) if is_main() else _NoLock()


def recorder_class():
    """:class:`pi2jax.files.recorder.Recorder` on process 0; elsewhere the same record kept in memory
    only (it reads a resumed run's history, never writes)."""
    from pi2jax.files.recorder import Recorder

    if is_main():
        return Recorder

    class Follower(Recorder):
        def make_dirs(self):
            pass

        def open_histories(self):
            pass

        def write_histories(self):
            pass

        def save_checkpoint(self, **kwargs):
            return None

        def finish(self, task, theta, *, compile_s, updates_s, task_ref=""):
            from pi2jax.files.recorder import seeds_summary

            summaries = self.summaries(task, compile_s, updates_s)
            return seeds_summary(self.seeds, summaries) if self.batched else summaries[0]

    return Follower


@contextlib.contextmanager
def quiet():
    """Progress and notes of processes other than 0 go nowhere (their errors, printed after, do)."""
    if is_main():
        yield
        return
    saved = sys.stdout, sys.stderr
    with open(os.devnull, "w") as null:
        sys.stdout = sys.stderr = null
        try:
            yield
        finally:
            sys.stdout, sys.stderr = saved


def lost_peer(err: BaseException, prog: str) -> int | None:
    """For an error of a collective whose peer went away: print one line, return 1. None for any
    other error, or in one process."""
    from pi2jax.host_exchange import LostCoordinator

    if _State.setup is None:
        return None
    text = str(err)
    if isinstance(err, LostCoordinator):
        text = f"the run's key-value store failed: {text}"
    elif "Gloo" not in text and "gloo" not in text:
        return None
    reason = next((line.strip() for line in text.splitlines() if line.strip()), "")
    reason = reason.split("] ", 1)[-1] if "] " in reason else reason  # gloo's source location
    s = _State.setup
    print(f"{prog}: error: process {s.process_id} of {s.num_processes}: another process of the run "
          f"went away ({reason}); stopped", file=sys.stderr)
    return 1


def finish(code: int) -> int:
    """End this process's part of the run: on success, JAX's shutdown (a barrier: every process
    ends together), then the watchdog stopped and joined; on failure, at once (``os._exit``), since
    the others may be gone and the barrier would wait for them. Returns ``code`` in one process.

    The watchdog must be gone before Python finalizes: a daemon thread that comes back from a call
    into the runtime's C++ client during finalization is unwound by force, which aborts the process
    ("terminate called ... FATAL: exception not rethrown") after a successful run. If it does not
    stop in time, this process ends with ``os._exit`` too, its output flushed."""
    if _State.setup is None:
        return code
    watchdog, _State.watchdog = _State.watchdog, None
    if watchdog is not None:
        watchdog.checking = False  # its heartbeat goes on: others may still check this process
    if code == 0:
        import jax

        try:
            jax.distributed.shutdown()
        except Exception:  # a peer that failed during the barrier: it has said so
            code = 1
        else:
            _State.setup = None
            if watchdog is None or watchdog.stop(timeout=10.0):
                return code
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


class _Watchdog(threading.Thread):
    """Each second: this process's counter up by one in the key-value store of JAX's distributed
    runtime; and, while ``checking``, every other process's counter read. One that has not moved
    for ``setup.timeout`` seconds, or a store that cannot be reached (process 0 is gone), ends this
    process with one line and exit status 1."""

    def __init__(self, prog: str, setup: Setup):
        super().__init__(name="pi2jax-watchdog", daemon=True)
        self.prog, self.setup, self.checking = prog, setup, True
        self._stopped = threading.Event()

    def stop(self, timeout: float) -> bool:
        """Ask the thread to end after its current call and wait up to ``timeout`` seconds;
        whether it ended."""
        self._stopped.set()
        if self.is_alive():
            self.join(timeout)
        return not self.is_alive()

    def _end(self, why: str) -> None:
        s = self.setup
        os.write(2, f"{self.prog}: error: process {s.process_id} of {s.num_processes}: {why}; stopped\n".encode())
        os._exit(1)

    def run(self) -> None:
        from jax._src import distributed as jd  # the runtime's client: its key-value store

        client, s = jd.global_state.client, self.setup
        if client is None:
            return
        seen = {p: (None, time.monotonic()) for p in range(s.num_processes) if p != s.process_id}
        beat = 0
        while not self._stopped.is_set():
            beat += 1
            try:
                client.key_value_set(f"{_KEY}{s.process_id}", str(beat), allow_overwrite=True)
                values = dict(client.key_value_dir_get(_KEY)) if self.checking else {}
            except Exception:
                if jd.global_state.client is None or self._stopped.is_set():  # shut down
                    return
                if self.checking:
                    self._end("lost the connection to process 0, the run's coordinator")
                return
            now = time.monotonic()
            for p, (last, since) in seen.items():
                value = values.get(f"{_KEY}{p}")
                if value != last:
                    seen[p] = (value, now)
                elif self.checking and now - since > s.timeout:
                    what = "has not started or connected" if last is None else "has stopped answering"
                    self._end(f"process {p} {what} for {s.timeout} s (it ended, or its host went away)")
            self._stopped.wait(1.0)
