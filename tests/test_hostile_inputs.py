"""What stands in a file's place cannot hurt a run: links and special files are refused in one
line, never written through, never read without end; an optional side file that is malformed is a
warning."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from pi2jax.base import safe_paths
from pi2jax.files import rundir

ROOT = Path(__file__).resolve().parent.parent
POLICY = ROOT / "docs" / "phantom_viapoint" / "policy.npz"


def command(module, *args, cwd=None):
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    return subprocess.run([sys.executable, "-m", module, *args], capture_output=True, text=True,
                          env=env, timeout=300, cwd=cwd)


def one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    return lines[0]


def test_the_lock_is_never_written_through_a_link_or_a_special_file(tmp_path):
    victim = tmp_path / "victim.npz"
    victim.write_bytes(b"precious")
    run = tmp_path / "run"
    run.mkdir()
    (run / ".lock").symlink_to(victim)
    with pytest.raises(ValueError, match="is a symbolic link"):
        rundir.Lock(run).acquire()
    assert victim.read_bytes() == b"precious"
    (run / ".lock").unlink()
    (run / ".lock").symlink_to(tmp_path / "nowhere")  # a dangling link: its target is not made
    with pytest.raises(ValueError, match="is a symbolic link"):
        rundir.Lock(run).acquire()
    assert not (tmp_path / "nowhere").exists()
    (run / ".lock").unlink()
    os.mkfifo(run / ".lock")
    with pytest.raises(ValueError, match="is a FIFO"):
        rundir.Lock(run).acquire()


def test_special_files_are_not_readable_inputs(tmp_path):
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    cases = [(fifo, "it is a FIFO"), (Path("/dev/zero"), "it is a character device"),
             (tmp_path, "it is a directory"), (tmp_path / "missing", "no such file")]
    for path, message in cases:
        with pytest.raises(ValueError, match=message):
            safe_paths.check_readable(path, safe_paths.MiB)
    big = tmp_path / "big"
    big.write_bytes(b"0" * 2048)
    with pytest.raises(ValueError, match="more than"):
        safe_paths.check_readable(big, 1024)
    link = tmp_path / "link"
    link.symlink_to(big)
    assert safe_paths.check_readable(link, 4096) == 2048  # a link to a regular file is that file


@pytest.mark.parametrize("module", ["pi2jax.replay", "pi2jax.robustness"])
def test_a_special_policy_is_one_line_and_exit_2_without_blocking(tmp_path, module):
    fifo = tmp_path / "policy.npz"
    os.mkfifo(fifo)
    for policy, kind in [(fifo, "FIFO"), ("/dev/zero", "character device"), (tmp_path, "directory")]:
        out = ["--out", str(tmp_path / "r.json")] if module == "pi2jax.robustness" else []
        run = command(module, "--policy", str(policy), *out)
        assert run.returncode == 2 and f"it is a {kind}, not a regular file" in one_line(run.stderr)


def test_a_resume_never_appends_to_a_history_through_a_link(tmp_path, capsys):
    from pi2jax import train

    task = "examples.planar_dwell:make_task"
    out = tmp_path / "run"
    assert train.main(["--task", task, "--updates", "2", "--out", str(out), "--no-plots"]) == 0
    victim = tmp_path / "victim.csv"
    shutil.copy(out / "history.csv", victim)
    before = victim.read_bytes()
    (out / "history.csv").unlink()
    (out / "history.csv").symlink_to(victim)
    capsys.readouterr()
    assert train.main(["--resume", str(out), "--task", task, "--updates", "3", "--no-plots"]) == 2
    assert "is a symbolic link" in one_line(capsys.readouterr().err)
    assert victim.read_bytes() == before


def test_a_malformed_summary_beside_a_policy_is_a_warning(tmp_path):
    for text in ("not json", json.dumps({"cost_final": "high"}), json.dumps([1, 2])):
        d = tmp_path / f"p{len(text)}"
        d.mkdir()
        shutil.copy(POLICY, d / "policy.npz")
        (d / "summary.json").write_text(text)
        run = command("pi2jax.replay", "--policy", str(d / "policy.npz"))
        assert run.returncode == 0, run.stderr
        assert "warning:" in run.stderr and "Traceback" not in run.stderr
        assert "no comparison with MJX" in run.stderr


def test_a_summary_is_strict_json():
    from pi2jax.files import recorder

    assert recorder.strict({"a": float("nan"), "b": [1.0, float("inf")], "c": "x"}) == \
        {"a": None, "b": [1.0, None], "c": "x"}


@pytest.mark.parametrize("env,message", [
    ({"JAX_PLATFORMS": "cuda"}, "JAX cannot start its backend (JAX_PLATFORMS='cuda')"),
    ({"XLA_FLAGS": "--bogus_flag"}, "Unknown flag in XLA_FLAGS: --bogus_flag"),
])
def test_a_platform_or_xla_flag_jax_refuses_is_one_line_and_leaves_nothing(tmp_path, env, message):
    out = tmp_path / "run"
    train = ["--task", "phantom_viapoint", "--updates", "1", "--no-plots", "--out", str(out)]
    for args in (["pi2jax.train", *train], ["pi2jax.replay", "--policy", str(POLICY)],
                 ["pi2jax.launch", "--processes", "2", "--", *train],
                 ["pi2jax.train", *train, "--coordinator", "127.0.0.1:1", "--num-processes", "2",
                  "--process-id", "1"]):
        run = subprocess.run([sys.executable, "-m", *args], capture_output=True, text=True,
                             timeout=300, env={**os.environ, "PYTHONWARNINGS": "ignore", **env})
        assert run.returncode == 2 and message in one_line(run.stderr), run.stderr
        assert not out.exists()


def test_a_run_that_cannot_fit_in_memory_is_refused_before_compiling(tmp_path, capsys):
    from pi2jax import train
    from pi2jax.learner import memory
    from pi2jax.tasks import make_task

    task = make_task("phantom_viapoint")
    memory.check_fits(task, 1, available=10**9)
    with pytest.raises(ValueError, match=r"need about .* more than this machine.s 1\.0 MB"):
        memory.check_fits(task, 4, available=10**6)
    out = tmp_path / "run"
    assert train.main(["--task", "phantom_viapoint", "--rollouts", "100000000", "--out", str(out),
                       "--no-plots"]) == 2
    assert "more than this machine's" in one_line(capsys.readouterr().err)
    assert not out.exists()


def _deep_size(x) -> int:
    if isinstance(x, dict):
        return sys.getsizeof(x) + sum(_deep_size(k) + _deep_size(v) for k, v in x.items())
    return sys.getsizeof(x)


def test_what_a_run_keeps_of_every_update_is_bounded_before_compiling(tmp_path, capsys):
    from pi2jax import train
    from pi2jax.files import recorder
    from pi2jax.learner import memory
    from pi2jax.tasks import make_task

    task = make_task("phantom_switch")
    components = {k: 1.0 for k in ("gain", "accel", "switch", "limits")}
    kept = recorder.row(10**9, 40, 1.5, components, 3, 1, 12.34567)
    assert memory.ROW_BYTES >= _deep_size(kept)  # the estimate covers a real row
    assert memory.run_bytes(task, 2, 1000) > memory.run_bytes(task, 1, 1000) > \
        memory.run_bytes(task, 1, 10)
    with pytest.raises(ValueError, match=r"10000000 updates x 3 learner.* fewer updates"):
        memory.check_fits(task, 3, updates=10**7, available=10**10)
    # a task asking for a snapshot at every update keeps them all: counted too
    many = task.replace_info(snapshots=tuple(range(10**4)))
    assert memory.run_bytes(many, 1, 10**4) > memory.run_bytes(task, 1, 10**4) + \
        10**4 * memory.snapshot_floats(task) * memory.BYTES // 2
    out = tmp_path / "run"
    assert train.main(["--task", "phantom_viapoint", "--updates", str(10**15), "--out", str(out),
                       "--no-plots"]) == 2
    assert "fewer updates or learners" in one_line(capsys.readouterr().err)
    assert not out.exists()


def test_a_signal_after_the_lock_is_taken_leaves_no_directory(tmp_path):
    """A new run stopped during start-up, once its directory and lock exist (compiling, with an
    empty cache): both are removed, as docs/cli.md says."""
    import signal
    import time

    out = tmp_path / "run"
    env = {**os.environ, "PYTHONWARNINGS": "ignore", "PI2JAX_CACHE_DIR": str(tmp_path / "cache")}
    proc = subprocess.Popen([sys.executable, "-m", "pi2jax.train", "--task", "phantom_viapoint",
                             "--updates", "2", "--no-plots", "--out", str(out)],
                            stderr=subprocess.PIPE, text=True, env=env)
    deadline = time.monotonic() + 120
    while not (out / ".lock").exists() and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.05)
    assert (out / ".lock").exists(), "the run never took its lock"
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130 and "SIGINT during start-up" in one_line(err)
    assert not out.exists()


def test_a_task_function_without_keywords_resumes(tmp_path, monkeypatch, capsys):
    from pi2jax import train

    (tmp_path / "kwless_task.py").write_text(
        "from examples.planar_dwell import make_task as _make\n\n\ndef make_task():\n    return _make()\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    task, out = "kwless_task:make_task", tmp_path / "run"
    assert train.main(["--task", task, "--updates", "2", "--out", str(out), "--no-plots"]) == 0
    assert train.main(["--resume", str(out), "--task", task, "--updates", "3", "--no-plots"]) == 0
    capsys.readouterr()
    assert train.main(["--task", task, "--rollouts", "3", "--updates", "2", "--no-plots",
                       "--out", str(tmp_path / "other")]) == 2
    assert "takes no n_rollouts, so --rollouts cannot be set" in one_line(capsys.readouterr().err)


def test_an_edited_history_is_refused_on_resume(tmp_path, capsys):
    from pi2jax import train

    task = "examples.planar_dwell:make_task"
    out = tmp_path / "run"
    assert train.main(["--task", task, "--updates", "3", "--out", str(out), "--no-plots"]) == 0
    path = out / "history.csv"
    lines = path.read_text().splitlines()
    fields = lines[2].split(",")
    fields[2] = str(float(fields[2]) * 0.5)  # update 1's cost, halved
    path.write_text("\n".join([*lines[:2], ",".join(fields), *lines[3:]]) + "\n")
    before = path.read_bytes()
    capsys.readouterr()
    assert train.main(["--resume", str(out), "--task", task, "--updates", "4", "--no-plots"]) == 2
    assert "is not the history its checkpoint wrote" in one_line(capsys.readouterr().err)
    assert path.read_bytes() == before


def test_a_checkpoint_snapshot_of_another_site_count_is_refused(tmp_path, capsys):
    import numpy as np

    from pi2jax import train

    task = "examples.planar_dwell:make_task"
    out = tmp_path / "run"
    assert train.main(["--task", task, "--updates", "2", "--out", str(out), "--no-plots"]) == 0
    path = out / "checkpoint.npz"
    with np.load(path) as z:
        members = {k: z[k] for k in z.files}
    name = next(k for k in members if k.startswith("snap") and k.endswith("_sites"))
    n = members[name].shape[0]
    members[name] = np.zeros((n, 400, 3), members[name].dtype)  # 400 sites: the task has fewer
    np.savez(path, **members)
    capsys.readouterr()
    assert train.main(["--resume", str(out), "--task", task, "--updates", "3", "--no-plots"]) == 2
    assert f"snapshot member {name} has shape [{n}, 400, 3]" in one_line(capsys.readouterr().err)


def test_a_coordinator_port_in_use_is_one_line(tmp_path):
    import socket

    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        run = command("pi2jax.train", "--task", "phantom_viapoint", "--updates", "1", "--no-plots",
                      "--out", str(tmp_path / "run"), "--coordinator", f"127.0.0.1:{port}",
                      "--num-processes", "2", "--process-id", "0", "--timeout", "10")
    assert run.returncode == 2 and "the port is in use" in one_line(run.stderr)
    assert not (tmp_path / "run").exists()


@pytest.mark.slow
def test_a_killed_launcher_takes_its_workers_with_it(tmp_path):
    """SIGKILL of ``python -m pi2jax.launch``: its workers get SIGTERM (they stop after their
    update, with a checkpoint) instead of running on to the end."""
    import signal
    import time

    out = tmp_path / "run"
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    launcher = subprocess.Popen([sys.executable, "-m", "pi2jax.launch", "--processes", "2", "--",
                                 "--task", "examples.planar_dwell:make_task", "--updates", "100000",
                                 "--no-plots", "--out", str(out)], env=env,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 300
    while not (out / "history.csv").exists() and time.monotonic() < deadline:
        time.sleep(0.2)  # the workers are updating
    assert (out / "history.csv").exists()
    def running_with(text):  # the processes whose command line holds ``text`` (/proc: no pgrep)
        found = []
        for entry in Path("/proc").iterdir():
            if entry.name.isdigit():
                try:
                    found += [int(entry.name)] * (text in (entry / "cmdline").read_bytes())
                except OSError:
                    pass
        return found

    pids = [p for p in running_with(str(out).encode()) if p != launcher.pid]
    assert len(pids) >= 2, pids
    launcher.send_signal(signal.SIGKILL)
    launcher.wait(timeout=30)
    deadline = time.monotonic() + 120
    alive = pids
    while alive and time.monotonic() < deadline:
        time.sleep(0.5)
        alive = [p for p in alive if os.path.exists(f"/proc/{p}") and
                 open(f"/proc/{p}/stat").read().split()[2] != "Z"]
    assert not alive, f"workers {alive} outlived their launcher"


@pytest.mark.parametrize("process_id,message", [
    (0, "process(es) 1 of 2 did not join the run"),
    (1, "could not reach process 0 of the run"),
])
def test_a_process_whose_peer_never_comes_ends_with_one_line(tmp_path, process_id, message):
    from pi2jax.launch import _free_port

    run = command("pi2jax.train", "--task", "phantom_viapoint", "--updates", "1", "--no-plots",
                  "--out", str(tmp_path / "run"), "--coordinator", f"127.0.0.1:{_free_port()}",
                  "--num-processes", "2", "--process-id", str(process_id), "--timeout", "3")
    assert run.returncode == 2 and message in one_line(run.stderr)
    assert not (tmp_path / "run").exists()


def test_an_mjcf_path_that_is_a_special_file_is_one_line(tmp_path):
    from pi2jax.physics import model_source

    fifo = tmp_path / "robot.xml"
    os.mkfifo(fifo)
    for source in (fifo, "/dev/zero", tmp_path):
        with pytest.raises(ValueError, match="not a regular file"):
            model_source.open_model(source)
    assert model_source.open_model("<mujoco/>").nq == 0  # MJCF text is not a path
