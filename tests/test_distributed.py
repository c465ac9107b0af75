"""Runs over several processes (pi2jax/distributed.py, pi2jax/launch.py), on JAX's distributed
runtime over loopback: 2 processes x 1 CPU device give the files of 1 process x 2 devices, bit for
bit (the same mesh size, the same programs), and so does a resume of each; a process killed mid-run
ends the other with one line;
the flags' and the launcher's bad arguments are one line, exit 2."""

from __future__ import annotations

import csv
import os
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from test_docs import LAUNCH_DEMO, all_commands

ROOT = Path(__file__).resolve().parents[1]
TRAIN = [sys.executable, "-m", "pi2jax.train", "--task", "phantom_viapoint", "--no-plots"]


def _env(devices: int, **extra) -> dict:
    env = dict(os.environ, JAX_NUM_CPU_DEVICES=str(devices), **extra)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), *filter(None, [env.get("PYTHONPATH")])])
    return env


def _run(cmd, devices, timeout=600, **env):
    return subprocess.run(cmd, cwd=ROOT, env=_env(devices, **env), capture_output=True, text=True,
                          timeout=timeout)


def _history(path: Path) -> list[dict]:
    with open(path) as f:  # every column but the wall-clock time
        return [{k: v for k, v in r.items() if k != "wall_s"} for r in csv.DictReader(f)]


def _same_files(a: Path, b: Path) -> None:
    assert _history(a / "history.csv") == _history(b / "history.csv")
    pa, pb = np.load(a / "policy.npz"), np.load(b / "policy.npz")
    assert pa.files == pb.files
    for k in pa.files:
        assert np.array_equal(pa[k], pb[k]), k


@pytest.mark.slow
# the seeds on the example: its 2-learner program is docs/cli.md's --seeds 2 command's
@pytest.mark.parametrize("extra", [[], ["--task", "examples.planar_dwell:make_task", "--seeds", "2"]], ids=["rollouts", "seeds"])
def test_two_processes_give_the_files_of_two_devices(tmp_path, extra):
    """The K + 1 roll-outs (or the 2 learners) split over 2 processes of 1 device each, against
    one process of 2 devices: the same history (but its wall times) and policy, bit for bit. With
    the roll-outs split, the 2 processes then resume their run for one more update, and give the
    files of one process's uninterrupted run of 3 updates."""
    one = _run([*TRAIN, "--updates", "2" if extra else "3", *extra, "--out", str(tmp_path / "one")], devices=2)
    assert one.returncode == 0, one.stderr[-2000:]
    # docs/cluster.md's demo, as written but for its --out (and with --seeds 2 on the example)
    assert any(LAUNCH_DEMO == cmd for path, _, cmd in all_commands() if path == "docs/cluster.md")
    demo = shlex.split(LAUNCH_DEMO)
    assert demo[0] == "python" and demo[-2] == "--out"
    cache = tmp_path / "cache"  # empty: what the 2 processes compile is written there
    two = _run([sys.executable, *demo[1:-2], *extra, "--out", str(tmp_path / "two")], devices=1,
               PI2JAX_CACHE_DIR=str(cache))
    assert two.returncode == 0, two.stderr[-2000:]
    assert "(2 devices)" in two.stderr  # process 0's start-up line: the mesh spans both processes
    assert not list((tmp_path / "two").glob("**/.*.tmp"))
    # each process's compiled iteration in the cache (JAX alone writes process 0's only): a warm
    # run compiles on neither
    assert len(list(cache.glob("jit_call-*-cache"))) == 2, sorted(p.name for p in cache.iterdir())
    if extra:
        for d in ("seed_0", "seed_1"):
            _same_files(tmp_path / "one" / d, tmp_path / "two" / d)
        return
    rows = len(_history(tmp_path / "two" / "history.csv"))
    assert _history(tmp_path / "two" / "history.csv") == _history(tmp_path / "one" / "history.csv")[:rows]
    # --resume over 2 processes (each reads the checkpoint, process 0 writes) continues the run as
    # if it had not stopped
    two = _run([sys.executable, "-m", "pi2jax.launch", "--processes", "2", "--",
                "--resume", str(tmp_path / "two"), "--updates", "3", "--no-plots"], devices=1)
    assert two.returncode == 0, two.stderr[-2000:]
    assert len(_history(tmp_path / "two" / "history.csv")) == rows + 1  # one more update
    _same_files(tmp_path / "one", tmp_path / "two")


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_a_killed_process_ends_the_other_with_one_line(tmp_path):
    """Two train processes started by hand (no launcher); process 1 SIGKILLed once process 0 has
    made an update: process 0 ends within the timeout, exit 1, its last line says why."""
    port, timeout = _free_port(), 20
    cmd = [*TRAIN, "--updates", "1000", "--checkpoint-every", "5000", "--out", str(tmp_path / "run"),
           "--coordinator", f"127.0.0.1:{port}", "--num-processes", "2", "--timeout", str(timeout)]
    log = open(tmp_path / "p0.log", "w+")
    p0 = subprocess.Popen([*cmd, "--process-id", "0"], cwd=ROOT, env=_env(1), stderr=log, stdout=log)
    p1 = subprocess.Popen([*cmd, "--process-id", "1"], cwd=ROOT, env=_env(1), stderr=subprocess.DEVNULL,
                          stdout=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 400
        while "update    0/" not in (tmp_path / "p0.log").read_text() and time.monotonic() < deadline:
            assert p0.poll() is None, (tmp_path / "p0.log").read_text()[-2000:]
            time.sleep(0.2)
        p1.send_signal(signal.SIGKILL)
        killed = time.monotonic()
        code = p0.wait(timeout=timeout + 30)
        waited = time.monotonic() - killed
    finally:
        for p in (p0, p1):
            if p.poll() is None:
                p.kill()
                p.wait()
    text = (tmp_path / "p0.log").read_text()
    lines = [line for line in text.splitlines() if line.strip()]
    assert code == 1, text[-2000:]
    assert waited < timeout + 10
    assert lines[-1].startswith("python -m pi2jax.train: error: process 0 of 2: "), text[-2000:]
    assert "Traceback" not in text and "Check failure" not in text


@pytest.mark.parametrize("argv,says", [
    (["--processes", "0", "--", "--task", "phantom_viapoint"], "--processes: must be >= 1"),
    (["--processes", "2"], "after --"),
    (["--processes", "2", "--", "--task", "phantom_viapoint", "--process-id", "1"], "--process-id is set by"),
    (["--port", "70000", "--", "--task", "phantom_viapoint"], "--port: must be <= 65535"),
    (["--devices-per-process", "x", "--", "--task", "phantom_viapoint"], "expected an integer"),
    (["--processes", "2", "--task", "phantom_viapoint"], "unrecognized arguments"),
    (["--", "--task", "phantom_viapoint", "--cores", "1"], "--cores is set by"),
])
def test_launcher_bad_arguments(argv, says):
    run = _run([sys.executable, "-m", "pi2jax.launch", *argv], devices=1, timeout=60)
    assert run.returncode == 2
    assert run.stdout == ""
    assert run.stderr.count("\n") == 1 and run.stderr.startswith("python -m pi2jax.launch: error: ")
    assert says in run.stderr


@pytest.mark.parametrize("argv,says", [
    (["--num-processes", "2"], "--num-processes needs --coordinator"),
    (["--coordinator", "127.0.0.1:1234", "--num-processes", "2"], "needs --num-processes P and --process-id I"),
    (["--coordinator", "127.0.0.1:1234", "--num-processes", "2", "--process-id", "2"], "below --num-processes 2"),
    (["--coordinator", "localhost", "--num-processes", "2", "--process-id", "0"], "HOST:PORT"),
    (["--cores", "0"], "--cores needs --coordinator"),
    (["--coordinator", "127.0.0.1:1234", "--num-processes", "1", "--process-id", "0", "--cores", "0-x"],
     "expected core numbers like 0-3 or 0,2"),
    (["--coordinator", "127.0.0.1:1234", "--num-processes", "1", "--process-id", "0", "--cores", "3-1"],
     "a range must go up"),
])
def test_train_distributed_flag_errors(argv, says, capsys, tmp_path):
    from pi2jax import train

    try:
        code = train.main(["--task", "phantom_viapoint", "--out", str(tmp_path / "x"), *argv])
    except SystemExit as end:  # argparse's own errors
        code = end.code
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and says in err, err
    assert not (tmp_path / "x").exists()


def test_a_successful_end_stops_the_watchdog_before_python_finalizes(monkeypatch):
    """After JAX's shutdown, :func:`finish` stops and joins the watchdog thread, so that it never
    comes back from a call into the runtime's C++ client while Python finalizes (which aborts a
    process whose run succeeded). A fake client whose calls take time stands in for the runtime's."""
    import jax
    from jax._src import distributed as jd

    from pi2jax import distributed

    class SlowClient:
        calls = 0

        def key_value_set(self, key, value, allow_overwrite=False):
            SlowClient.calls += 1
            time.sleep(0.2)

        def key_value_dir_get(self, prefix):
            return []

    setup = distributed.Setup("127.0.0.1:1", 2, 1, 60)
    monkeypatch.setattr(jd.global_state, "client", SlowClient())
    monkeypatch.setattr(jax.distributed, "shutdown", lambda: None)
    monkeypatch.setattr(distributed._State, "setup", setup)
    watchdog = distributed._Watchdog("test", setup)
    monkeypatch.setattr(distributed._State, "watchdog", watchdog)
    watchdog.start()
    while SlowClient.calls == 0:
        time.sleep(0.01)
    assert distributed.finish(0) == 0
    assert not watchdog.is_alive()
    assert not distributed.active()


def test_core_lists_and_shares():
    from pi2jax import cli
    from pi2jax.launch import core_shares

    assert cli.core_list("0-2,5") == (0, 1, 2, 5) and cli.core_list("3,1,1") == (1, 3)
    assert core_shares([0, 1], 2) == [[0], [1]]
    assert core_shares([0, 1, 2, 3, 4], 2) == [[0, 1], [2, 3, 4]]
    assert core_shares([0, 1], 4) == [[0], [1], [0], [1]]  # oversubscribed: two share each core


@pytest.mark.slow
def test_a_core_this_process_may_not_use_is_one_line(tmp_path):
    """--cores naming a core outside the process's affinity: one line, exit 2, no run."""
    bad = max(os.sched_getaffinity(0)) + 1
    run = _run([*TRAIN, "--coordinator", f"127.0.0.1:{_free_port()}", "--num-processes", "1",
                "--process-id", "0", "--cores", str(bad), "--out", str(tmp_path / "x")], devices=1,
               timeout=120)
    assert run.returncode == 2, run.stderr[-2000:]
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and f"--cores {bad}: this process may not use core(s) {bad}" in lines[0], \
        run.stderr
    assert not (tmp_path / "x").exists()
