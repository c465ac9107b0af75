"""``python -m pi2jax.launch --processes P -- TRAIN-ARGUMENTS``: one run of ``python -m pi2jax.train``
over P processes on this machine (docs/cluster.md).

The processes talk over loopback (127.0.0.1) on a free port, each with ``JAX_NUM_CPU_DEVICES`` set to
``--devices-per-process`` and, unless ``--no-bind-cores``, its share of the cores
(:func:`core_shares`, passed as ``--cores``); process 0's output is this command's, the others'
is kept and shown only
when one of them fails. SIGINT and SIGTERM are passed on to every process (each is in a session of
its own, so a terminal's Ctrl-C reaches them through here only). When one process ends with a
non-zero status, the others are stopped (SIGTERM, then SIGKILL after a few seconds), one line says
which ended and how, and the command exits with that status (128 + N for signal N).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import socket
import subprocess
import sys
import threading
import time

from pi2jax import cli

PROG = "python -m pi2jax.launch"
# set here for each process, not in TRAIN-ARGUMENTS
OWN = ("--coordinator", "--num-processes", "--process-id", "--timeout", "--cores")
GRACE_S = 5.0  # between SIGTERM and SIGKILL for the processes left when one has failed


def parser() -> argparse.ArgumentParser:
    p = cli.Parser(prog=PROG, description="Run python -m pi2jax.train over several processes on this machine.",
                   usage=f"{PROG} [-h] [--processes P] [--devices-per-process D] [--port PORT] "
                         "[--timeout SECONDS] [--no-bind-cores] -- TRAIN-ARGUMENTS")
    p.add_argument("--processes", type=cli.bounded_int(1, 1024), default=2, metavar="P",
                   help="number of processes (default 2)")
    p.add_argument("--devices-per-process", type=cli.bounded_int(1, 1024), default=1, metavar="D",
                   help="JAX CPU devices of each process (JAX_NUM_CPU_DEVICES; default 1)")
    p.add_argument("--port", type=cli.bounded_int(1, 65535), default=None,
                   help="port of process 0, the coordinator, on 127.0.0.1 (default: a free one)")
    p.add_argument("--timeout", type=cli.bounded_int(1), default=None, metavar="SECONDS",
                   help="how long the processes wait for one that does not connect or stops answering "
                        "(python -m pi2jax.train --timeout; default its own)")
    p.add_argument("--bind-cores", action=argparse.BooleanOptionalAction, default=True,
                   help="give each process its share of this machine's cores (python -m pi2jax.train "
                        "--cores; default), as a cluster's scheduler binds its tasks")
    p.add_argument("train", nargs=argparse.REMAINDER, metavar="TRAIN-ARGUMENTS",
                   help="after --: the arguments of python -m pi2jax.train")
    return p


def _free_port() -> int:
    """A port that is free, and so is the next one (the run's rendezvous)."""
    for _ in range(100):
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
            with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as after:
                try:
                    after.bind(("127.0.0.1", port + 1))
                except OSError:
                    continue
        return port
    raise OSError("no two free ports in a row on 127.0.0.1")


def _train_args(p: argparse.ArgumentParser, rest: list[str]) -> list[str]:
    if rest[:1] == ["--"]:
        rest = rest[1:]
    elif rest:
        p.error(f"unrecognized arguments: {' '.join(rest)} (put python -m pi2jax.train's arguments after --)")
    if not rest:
        p.error("give python -m pi2jax.train's arguments after --, e.g. -- --task phantom_viapoint")
    for token in rest:
        name = token.split("=", 1)[0]
        if name in OWN:
            p.error(f"{name} is set by {PROG} for each process; leave it out of the train arguments")
    return rest


def core_shares(cores: list[int], processes: int) -> list[list[int]]:
    """Each process's cores: ``cores`` cut into ``processes`` runs as even as they go; with more
    processes than cores, process i shares core i mod n with the others given it."""
    n = len(cores)
    if processes > n:
        return [[cores[i % n]] for i in range(processes)]
    return [cores[i * n // processes:(i + 1) * n // processes] for i in range(processes)]


def _status(code: int) -> str:
    return f"signal {signal.Signals(-code).name}" if code < 0 else f"exit status {code}"


def _exit_code(code: int) -> int:
    return 128 - code if code < 0 else code


def _keep(stream, lines: list[str]) -> None:
    for line in iter(stream.readline, ""):
        lines.append(line)
    stream.close()


def main(argv=None) -> int:
    p = parser()
    args = p.parse_args(argv)
    train = _train_args(p, args.train)
    cli.check_environment(PROG)
    problem = cli.backend_problem(in_child=True)  # the workers' environment, before any starts
    if problem is not None:
        raise SystemExit(cli.error(PROG, problem))
    port = args.port or _free_port()
    env = {**os.environ, "JAX_NUM_CPU_DEVICES": str(args.devices_per_process)}
    extra = ["--timeout", str(args.timeout)] if args.timeout else []
    procs, outputs, readers = [], [], []
    received: list[int] = []

    def forward(signum, frame):
        received.append(signum)
        for proc in procs:
            with contextlib.suppress(ProcessLookupError):
                proc.send_signal(signum)

    previous = {s: signal.signal(s, forward) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        bind = args.bind_cores and hasattr(os, "sched_getaffinity")  # Linux; elsewhere unbound
        shares = core_shares(sorted(os.sched_getaffinity(0)), args.processes) if bind else None
        for i in range(args.processes):
            cmd = [sys.executable, "-m", "pi2jax.train", *train, "--coordinator", f"127.0.0.1:{port}",
                   "--num-processes", str(args.processes), "--process-id", str(i), *extra]
            if shares is not None:
                cmd += ["--cores", ",".join(map(str, shares[i]))]
            quiet = {} if i == 0 else dict(stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
            procs.append(subprocess.Popen(cmd, env=env, start_new_session=True,
                                          preexec_fn=_die_with_parent, **quiet))
            outputs.append([])
            if i:
                readers.append(threading.Thread(target=_keep, args=(procs[i].stdout, outputs[i]), daemon=True))
                readers[-1].start()
        return _watch(procs, outputs, readers, received)
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        for proc in procs:
            if proc.poll() is None:
                proc.kill()


def _die_with_parent() -> None:
    """In a worker, before it runs: SIGTERM when the launcher dies, however it dies (SIGKILL
    included), so that no worker outlives it; a SIGTERM stops a run after its current update, with
    its checkpoint (Linux's PR_SET_PDEATHSIG; elsewhere nothing)."""
    import ctypes

    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGTERM))  # PR_SET_PDEATHSIG = 1


def _watch(procs, outputs, readers, received) -> int:
    """Wait for every process; stop the others when one fails. The exit code."""
    n = len(procs)
    while True:
        codes = [proc.poll() for proc in procs]
        failed = [(i, c) for i, c in enumerate(codes) if c not in (None, 0)]
        if failed:
            i, code = failed[0]
            break
        if all(c == 0 for c in codes):
            return 0
        time.sleep(0.05)
    left = [proc for proc in procs if proc.poll() is None]
    for proc in left:
        with contextlib.suppress(ProcessLookupError):
            proc.terminate()
    deadline = time.monotonic() + GRACE_S
    for proc in left:
        try:
            proc.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    for reader in readers:
        reader.join(timeout=1.0)
    if received and all(c in (130, -signal.SIGINT, -signal.SIGTERM) or c == 0 for c in (p.poll() for p in procs)):
        return 130  # stopped by the user: each process has said what it did
    last = next((line.strip() for line in reversed(outputs[i]) if line.strip()), "") if i else ""
    said = f": {last}" if last.startswith("python -m pi2jax.train") else ""
    stopped = f"; stopped the other {len(left)}" if left else ""
    print(f"{PROG}: error: process {i} of {n} ended with {_status(code)}{said}{stopped}", file=sys.stderr)
    return _exit_code(code)


if __name__ == "__main__":
    sys.exit(main())
