"""Promises of docs/cli.md that no other test holds the command line to: bad input that writes
nothing, flags a resume must match, links and special files in a run's places, the size bounds of
what a command reads, what a resume checks of its history and snapshots, signals during a resume's
start-up and SIGTERM during a new run's, temporary files a killed process left, when checkpoints
are written, the history's columns, the progress lines, atomic writes (fsync, then rename), strict
JSON, the policy's text bounds, replay's checks of joints, control period and OpenGL, and
robustness.json written whole. Each test names the promise it checks; the tasks are the example's
(tests/test_run_safety.py's DWELL), whose iteration the persistent compilation cache holds."""

import contextlib
import csv
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from pi2jax import train
from pi2jax.files import checkpoint, rundir
from pi2jax.files import recorder as rc
from pi2jax.learner import iteration as it
from test_resume import history, same_policy
from test_run_safety import (COMMON, DWELL, Sentinel, copy, edit_checkpoint, env, files, one_error,
                             one_line, run, temporaries)

ROOT = Path(__file__).resolve().parent.parent
POLICY = ROOT / "docs" / "phantom_viapoint" / "policy.npz"


@contextlib.contextmanager
def deadline(seconds):
    """Fail, instead of hanging, when the block blocks (on a FIFO) for longer than ``seconds``."""
    def expired(signum, frame):
        raise AssertionError(f"blocked for more than {seconds} s")

    previous = signal.signal(signal.SIGALRM, expired)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


# "Bad input gets one line on stderr, exit code 2, and nothing written" (docs/cli.md, Errors)

@pytest.mark.parametrize("args, message", [
    (["--task", "no_such_task"], "unknown task 'no_such_task'; known tasks: "),
    (["--task", "no_module_by_this_name:make_task"], "cannot import no_module_by_this_name"),
    ([*COMMON, "--updates", "0"], "--updates: must be >= 1"),
    ([*COMMON, "--rollouts", "1"], "--rollouts: must be >= 2"),
    ([*COMMON, "--elites", "7"], "n_elite = 7 exceeds n_rollouts = 6"),  # found after the lock is taken
    ([*COMMON, "--seed", "-1"], "--seed: must be >= 0"),
], ids=["unknown-task", "no-module", "updates-0", "rollouts-1", "more-elites", "negative-seed"])
def test_bad_input_is_one_line_exit_2_and_writes_nothing(tmp_path, capsys, args, message):
    out = tmp_path / "new"
    code, err = run([*args, "--out", out], capsys)
    assert code == 2 and one_line(err) and message in err, err
    assert not out.exists()  # neither the directory nor its lock


def test_a_bad_task_in_an_existing_directory_leaves_it_as_it_was(tmp_path, capsys):
    """'A new run that stops before it wrote anything ... removes [its lock] again, and the
    directory if it made it; otherwise it stays.'"""
    out = tmp_path / "mine"
    out.mkdir()
    code, err = run([*COMMON, "--elites", "7", "--out", out], capsys)
    assert code == 2 and one_line(err), err
    assert out.is_dir() and list(out.iterdir()) == []


def test_a_finished_run_keeps_its_lock_file_with_its_process_id(runs):
    """'it holds an exclusive lock (flock) on DIR/.lock, a file that holds its process id ...
    otherwise it stays.'"""
    lock = runs / "three" / rundir.LOCK
    assert lock.is_file() and lock.read_text().strip() == str(os.getpid())


def test_an_existing_run_and_a_file_as_out_are_refused_and_left_alone(runs, tmp_path, capsys):
    done = copy(runs, "three", tmp_path)
    before = files(done)
    code, err = run([*COMMON, "--updates", "2", "--out", done], capsys)
    assert code == 2 and one_line(err) and f"{done} already holds a run" in err, err
    assert files(done) == before
    target = tmp_path / "afile"
    target.write_text("mine")
    code, err = run([*COMMON, "--out", target], capsys)
    assert code == 2 and one_line(err) and "exists and is not a directory" in err, err
    assert target.read_text() == "mine"


def test_the_default_out_is_runs_task(tmp_path, capsys, monkeypatch):
    """'--out: output directory (default runs/TASK)': a run already there is what is refused."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "runs" / "phantom_viapoint").mkdir(parents=True)
    (tmp_path / "runs" / "phantom_viapoint" / "summary.json").write_text("{}")
    code, err = run(["--task", "phantom_viapoint", "--updates", "1", "--no-plots"], capsys)
    assert code == 2 and one_line(err), err
    assert f"{Path('runs') / 'phantom_viapoint'} already holds a run" in err


def test_pibb_refuses_a_task_with_noise_per_time_step(tmp_path, capsys, monkeypatch):
    """'--method ... pibb refuses a task that draws its noise per time step'."""
    (tmp_path / "per_step_task.py").write_text(
        "from examples.planar_dwell import make_task as _make\n\n\n"
        "def make_task(**options):\n"
        "    task = _make(**options)\n"
        "    return task.replace(spec=task.spec.replace(noise_per_step=True))\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    out = tmp_path / "new"
    code, err = run(["--task", "per_step_task:make_task", "--method", "pibb", "--no-plots",
                     "--out", out], capsys)
    assert code == 2 and one_line(err) and "not noise per time step" in err, err
    assert not out.exists()


# "--resume DIR ... The task and its settings come from the run; any given must match it"

@pytest.mark.parametrize("flag, message", [
    (["--elites", "1"], "holds a run with n_elite = 2, not 1"),
    (["--bound-gain-weights"], "holds a run with bound_gain_weights = False, not True"),
    (["--engine", "mujoco"], "holds a run with engine = 'mjx', not 'mujoco'"),
    (["--seeds", "2"], "holds a run with seeds = 1, not 2"),
    (["--randomize", "mass=0.2"], "holds a run with randomize = 'none', not 'mass=0.2'"),
], ids=["elites", "bound-gain-weights", "engine", "seeds", "randomize"])
def test_a_resume_refuses_any_flag_that_does_not_match_the_run(runs, tmp_path, capsys, monkeypatch, flag, message):
    done = copy(runs, "three", tmp_path)
    before = files(done)
    sentinel = Sentinel(monkeypatch)
    code, err = run(["--resume", done, "--task", DWELL, "--updates", "5", *flag], capsys)
    assert code == 2 and one_line(err) and message in err, err
    assert files(done) == before and not sentinel.called


def test_a_resume_of_an_engine_that_is_not_registered_needs_engine(runs, tmp_path, capsys, monkeypatch):
    """'--resume of a run whose engine is not registered needs --engine again, as a task of your own
    needs --task': the checkpoint never decides which code runs."""
    (tmp_path / "engine_canary.py").write_text("open(__file__ + '.imported', 'w').close()\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    done = copy(runs, "three", tmp_path)
    edit_checkpoint(done, lambda m: {**m, "config": {**m["config"], "engine": "engine_canary:Engine"}})
    before = files(done)
    code, err = run(["--resume", done, "--task", DWELL, "--updates", "5"], capsys)
    assert code == 2 and one_line(err), err
    assert "has engine 'engine_canary:Engine', which is not registered; pass --engine engine_canary:Engine" in err
    assert files(done) == before and not (tmp_path / "engine_canary.py.imported").exists()


# "Files stand for nothing but themselves"

def test_a_link_or_a_fifo_in_place_of_the_lock_is_refused_by_the_command(runs, tmp_path, capsys):
    victim = tmp_path / "victim"
    victim.write_bytes(b"precious")
    new = tmp_path / "new"
    new.mkdir()
    (new / rundir.LOCK).symlink_to(victim)
    code, err = run([*COMMON, "--updates", "2", "--out", new], capsys)
    assert code == 2 and one_line(err) and "is a symbolic link" in err, err
    (new / rundir.LOCK).unlink()
    (new / rundir.LOCK).symlink_to(tmp_path / "nowhere")  # dangling: its target is not made
    code, err = run([*COMMON, "--updates", "2", "--out", new], capsys)
    assert code == 2 and one_line(err) and "is a symbolic link" in err, err
    assert not (tmp_path / "nowhere").exists()
    (new / rundir.LOCK).unlink()
    os.mkfifo(new / rundir.LOCK)
    with deadline(60):
        code, err = run([*COMMON, "--updates", "2", "--out", new], capsys)
    assert code == 2 and one_line(err) and "is a FIFO" in err, err
    done = copy(runs, "three", tmp_path)
    (done / rundir.LOCK).unlink()
    (done / rundir.LOCK).symlink_to(victim)
    before = files(done)
    code, err = run(["--resume", done, "--task", DWELL, "--updates", "4", "--no-plots"], capsys)
    assert code == 2 and one_line(err) and "is a symbolic link" in err, err
    assert victim.read_bytes() == b"precious" and files(done) == before


def test_a_dangling_link_in_place_of_a_new_runs_history_is_never_written_through(tmp_path, capsys):
    out = tmp_path / "new"
    out.mkdir()
    (out / "history.csv").symlink_to(tmp_path / "nowhere.csv")
    code, err = run([*COMMON, "--updates", "2", "--out", out], capsys)
    assert code == 2 and one_error(err) and "history.csv is a symbolic link" in err, err
    assert not (tmp_path / "nowhere.csv").exists() and (out / "history.csv").is_symlink()


def test_a_dangling_link_in_place_of_a_new_runs_history_writes_nothing(tmp_path, capsys, monkeypatch):
    """'Bad input gets one line on stderr, exit code 2, and nothing written'; 'A new run that stops
    before it wrote anything ... removes [its lock] again'."""
    out = tmp_path / "new"
    out.mkdir()
    (out / "history.csv").symlink_to(tmp_path / "nowhere.csv")
    sentinel = Sentinel(monkeypatch)
    code, err = run([*COMMON, "--updates", "2", "--out", out], capsys)
    assert code == 2, err
    assert sorted(p.name for p in out.iterdir()) == ["history.csv"]  # no lock, no checkpoint
    assert not sentinel.called and one_line(err), err  # refused before compiling


def test_a_fifo_in_place_of_the_history_or_the_checkpoint_is_one_line_at_once(runs, tmp_path, capsys):
    done = copy(runs, "three", tmp_path)
    (done / "history.csv").unlink()
    os.mkfifo(done / "history.csv")
    with deadline(60):
        code, err = run(["--resume", done, "--task", DWELL, "--updates", "4", "--no-plots"], capsys)
    assert code == 2 and one_line(err) and "it is a FIFO, not a regular file" in err, err
    other = copy(runs, "three", tmp_path, "other")
    (other / checkpoint.FILE).unlink()
    os.mkfifo(other / checkpoint.FILE)
    with deadline(60):
        code, err = run(["--resume", other, "--task", DWELL, "--updates", "4", "--no-plots"], capsys)
    assert code == 2 and one_line(err) and "holds no checkpoint" in err, err


def test_a_checkpoint_that_is_a_link_is_read_as_its_file_and_never_written_through(runs, tmp_path, capsys):
    """'a link to a regular file is read as that file'; every file 'renamed over the old one'."""
    done = copy(runs, "three", tmp_path)
    victim = tmp_path / "elsewhere.npz"
    shutil.move(done / checkpoint.FILE, victim)
    (done / checkpoint.FILE).symlink_to(victim)
    before = victim.read_bytes()
    code, err = run(["--resume", done, "--task", DWELL, "--updates", "4", "--no-plots"], capsys)
    assert code == 0 and "resumed at update 3" in err, err
    assert victim.read_bytes() == before  # its checkpoint before call 4 replaced the link
    assert not (done / checkpoint.FILE).is_symlink() and checkpoint.read_meta(done)["next_call"] == 4


def sparse(path, size):
    with open(path, "wb") as f:
        f.truncate(size)
    if os.stat(path).st_blocks * 512 > 2**20:
        pytest.skip("no sparse files on this file system")


def test_a_history_or_a_checkpoint_past_its_size_bound_is_refused_before_it_is_read(runs, tmp_path, capsys):
    """'a history 256 MiB', 'a checkpoint 8 GiB': 'a regular file of bounded size ... checked
    before it is opened'."""
    done = copy(runs, "three", tmp_path)
    (done / "history.csv").unlink()
    sparse(done / "history.csv", 256 * 2**20 + 1)
    start = time.perf_counter()
    code, err = run(["--resume", done, "--task", DWELL, "--updates", "4", "--no-plots"], capsys)
    assert code == 2 and one_line(err) and "more than the 256 MiB" in err, err
    other = copy(runs, "three", tmp_path, "other")
    (other / checkpoint.FILE).unlink()
    sparse(other / checkpoint.FILE, 8 * 2**30 + 1)
    code, err = run(["--resume", other, "--task", DWELL, "--updates", "4", "--no-plots"], capsys)
    assert code == 2 and one_line(err) and "more than the 8192 MiB" in err, err
    assert time.perf_counter() - start < 30


def test_a_policy_past_2_gib_is_refused_before_it_is_read(tmp_path, capsys):
    from pi2jax import replay

    big = tmp_path / "policy.npz"
    sparse(big, 2 * 2**30 + 1)
    assert replay.main(["--policy", str(big)]) == 2
    err = capsys.readouterr().err
    assert one_line(err) and "cannot read --policy" in err and "more than the 2048 MiB" in err, err


# what a resume checks of the history and the snapshots

def test_a_history_whose_line_ends_were_changed_still_resumes(runs, tmp_path, capsys):
    """'a resume refuses a history whose rows were edited (their line ends aside)'."""
    done = copy(runs, "three", tmp_path)
    path = done / "history.csv"
    assert b"\r\n" in path.read_bytes()
    path.write_bytes(path.read_bytes().replace(b"\r\n", b"\n"))
    code, err = run(["--resume", done, "--task", DWELL, "--updates", "6", "--no-plots"], capsys)
    assert code == 0, err
    assert history(done) == history(runs / "six") and same_policy(done, runs / "six")


@pytest.mark.parametrize("edit, message", [
    (lambda t: t.replace("cost_acc", "acceleration", 1), "does not start with a history's header"),
    (lambda t: t.replace("\n1,6,", "\n1,six,", 1), "has a row 2 that is not update 1's"),
    (lambda t: t.replace("\n1,6,", "\n1,7,", 1), "has a row 2 that is not update 1's"),
], ids=["columns", "a number", "roll-out count"])
def test_a_history_of_other_columns_or_numbers_is_refused(runs, tmp_path, capsys, monkeypatch, edit, message):
    """'A resume reads the rows before its checkpoint's update from it, checked (columns, numbers,
    one row per update, in order)'."""
    done = copy(runs, "three", tmp_path)
    path = done / "history.csv"
    path.write_bytes(edit(path.read_bytes().decode()).encode())
    before = files(done)
    sentinel = Sentinel(monkeypatch)
    code, err = run(["--resume", done, "--task", DWELL, "--updates", "5"], capsys)
    assert code == 2 and one_line(err) and message in err, err
    assert files(done) == before and not sentinel.called


@pytest.mark.parametrize("field, shape", [("q", lambda n, d: (n + 1, d)), ("kp", lambda n, d: (n, d + 1))],
                         ids=["steps", "joints"])
def test_a_snapshot_of_another_step_or_joint_count_is_refused(runs, tmp_path, capsys, field, shape):
    """'its snapshots must have the task's step, joint and site counts'."""
    done = copy(runs, "three", tmp_path)
    name = f"snap_0_{field}"

    def change(arrays):
        assert name in arrays
        arrays[name] = np.zeros(shape(*arrays[name].shape), arrays[name].dtype)

    edit_checkpoint(done, arrays_fn=change)
    code, err = run(["--resume", done, "--task", DWELL, "--updates", "4", "--no-plots"], capsys)
    assert code == 2 and one_line(err) and f"snapshot member {name} has shape" in err, err


def test_a_checkpoint_of_other_versions_resumes_with_a_note(runs, tmp_path, capsys):
    """'A checkpoint written by another version of pi2jax, JAX or MuJoCo resumes with a note that the
    result may differ.'"""
    done = copy(runs, "three", tmp_path)
    edit_checkpoint(done, lambda meta: {**meta, "runtime": {
        **meta["runtime"], "versions": {**meta["runtime"]["versions"], "jax": "0.0.1", "mujoco": "0.0.2"}}})
    code, err = run(["--resume", done, "--task", DWELL, "--updates", "6", "--no-plots"], capsys)
    assert code == 0, err
    note = [line for line in err.splitlines() if "note:" in line]
    assert len(note) == 1 and "other versions (jax 0.0.1 -> " in note[0] and "mujoco 0.0.2 -> " in note[0]
    assert "may differ" in note[0]
    assert history(done) == history(runs / "six")


# signals during start-up

def stop_while_compiling(monkeypatch, sig):
    real = it.CompiledIteration

    def compile_(*args, **kw):
        os.kill(os.getpid(), sig)
        time.sleep(0.5)
        return real(*args, **kw)

    monkeypatch.setattr(it, "CompiledIteration", compile_)


def test_a_signal_during_a_resumes_start_up_leaves_its_files_as_they_were(runs, tmp_path, capsys, monkeypatch):
    """'a resumed run's files are as they were'."""
    done = copy(runs, "three", tmp_path)
    before = files(done)
    stop_while_compiling(monkeypatch, signal.SIGINT)
    code, err = run(["--resume", done, "--task", DWELL, "--updates", "6", "--no-plots"], capsys)
    assert code == 130 and one_line(err), err
    assert f"SIGINT during start-up: stopped before the first update; continue with --resume {done}" in err
    assert files(done) == before and (done / rundir.LOCK).is_file() and temporaries(done) == []


def test_sigterm_during_start_up_stops_with_one_line_and_130(tmp_path, capsys, monkeypatch):
    """'Ctrl-C (SIGINT) or SIGTERM ... during start-up and compilation the command stops at once'."""
    stop_while_compiling(monkeypatch, signal.SIGTERM)
    out = tmp_path / "run"
    code, err = run([*COMMON, "--updates", "3", "--out", out], capsys)
    assert code == 130 and one_line(err), err
    assert "SIGTERM during start-up: stopped before the first update" in err
    assert not out.exists()


def test_sigterm_after_the_lock_is_taken_in_a_real_process_leaves_no_directory(tmp_path):
    """'A new run that stops before it wrote anything (... a signal while compiling, also in a real
    process stopped by SIGINT or SIGTERM) removes it again, and the directory if it made it'."""
    out = tmp_path / "run"
    fresh = {**env(), "PI2JAX_CACHE_DIR": str(tmp_path / "cache")}  # an empty cache: a long compilation
    proc = subprocess.Popen([sys.executable, "-m", "pi2jax.train", *COMMON, "--updates", "2", "--out", str(out)],
                            stderr=subprocess.PIPE, text=True, env=fresh)
    limit = time.monotonic() + 120
    while not (out / rundir.LOCK).exists() and time.monotonic() < limit and proc.poll() is None:
        time.sleep(0.02)
    assert (out / rundir.LOCK).exists(), "the run never took its lock"
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130 and one_line(err) and "SIGTERM during start-up" in err, err
    assert not out.exists()


# files written whole

def test_the_next_run_removes_temporary_files_a_killed_process_left(runs, tmp_path, capsys):
    done = copy(runs, "three", tmp_path)
    left = [done / ".checkpoint.npz.k3j_x9a2.tmp.npz", done / ".history.csv.0abcdefg.tmp",
            done / ".summary.json.zz99zz99.tmp"]
    for p in left:
        p.write_bytes(b"half a file of a killed process")
    code, err = run(["--resume", done, "--task", DWELL, "--updates", "3", "--no-plots"], capsys)
    assert code == 0, err
    assert not any(p.exists() for p in left) and temporaries(done) == []


def test_a_file_is_flushed_to_disk_before_it_is_renamed(tmp_path, monkeypatch):
    """'Every file is written under a unique temporary name in its own directory
    (.NAME.XXXXXXXX.tmp), flushed to disk and renamed over the old one'."""
    events = []
    real_fsync, real_replace = os.fsync, os.replace

    def fsync(fd):
        events.append(("fsync", os.readlink(f"/proc/self/fd/{fd}")))
        return real_fsync(fd)

    def replace(a, b):
        events.append(("replace", os.fspath(a), os.fspath(b)))
        return real_replace(a, b)

    monkeypatch.setattr(os, "fsync", fsync)
    monkeypatch.setattr(os, "replace", replace)
    target = tmp_path / "summary.json"
    rundir.write_text(target, "{}\n")
    (_, synced), (_, tmp, to) = events[:2]
    assert synced == tmp and to == str(target) and target.read_text() == "{}\n"
    assert os.path.dirname(tmp) == str(tmp_path) and re.fullmatch(r"\.summary\.json\.[a-z0-9_]{8}\.tmp",
                                                                    os.path.basename(tmp))


def test_overwrite_moves_the_old_run_aside_under_its_date_and_time(tmp_path):
    """'the old directory is first renamed, whole, to DIR.old-<date>-<time> beside it'."""
    old = tmp_path / "run"
    (old / "seed_1").mkdir(parents=True)
    (old / "seed_1" / "history.csv").write_text("rows")
    aside = rundir.move_aside(old)
    assert aside.parent == tmp_path and re.fullmatch(r"run\.old-\d{8}-\d{6}", aside.name), aside
    assert (aside / "seed_1" / "history.csv").read_text() == "rows" and not old.exists()


# when checkpoints are written; what the history and the checkpoint hold

@pytest.mark.parametrize("every, updates, expected", [(["--checkpoint-every", "2"], 5, [0, 2, 4, 5]),
                                                      ([], 12, [0, 10, 12])], ids=["every-2", "default-10"])
def test_checkpoints_come_every_c_updates_and_before_the_last_call(tmp_path, capsys, monkeypatch, every,
                                                                   updates, expected):
    """'--checkpoint-every: write DIR/checkpoint.npz every C updates (default 10), and before the last
    call'; the history is 'flushed to disk before each checkpoint'."""
    events = []
    real_save, real_sync = checkpoint.save, rc._History.sync

    def save(*args, next_call, **kw):
        events.append(("save", next_call))
        return real_save(*args, next_call=next_call, **kw)

    def sync(self):
        events.append(("sync", None))
        return real_sync(self)

    monkeypatch.setattr(checkpoint, "save", save)
    monkeypatch.setattr(rc._History, "sync", sync)
    code, err = run([*COMMON, "--updates", updates, *every, "--out", tmp_path / "run"], capsys)
    assert code == 0, err
    assert [n for e, n in events if e == "save"] == expected
    assert all(events[i - 1][0] == "sync" for i, (e, _) in enumerate(events) if e == "save")


def test_the_history_has_the_documented_columns(runs):
    """'Row 0 is the initial policy. Columns: update, rollouts (noisy roll-outs so far), cost,
    cost_... (its components ... in the order of their names), n_failed, skipped, wall_s'."""
    with open(runs / "six" / "history.csv", newline="") as f:
        header, *rows = list(csv.reader(f))
    components = header[3:-3]
    assert header[:3] == ["update", "rollouts", "cost"] and header[-3:] == ["n_failed", "skipped", "wall_s"]
    assert len(components) >= 2 and components == sorted(components) and all(c.startswith("cost_") for c in components)
    assert [int(r[0]) for r in rows] == list(range(7)) and [int(r[1]) for r in rows] == [6 * u for u in range(7)]
    for r in rows:
        total, parts = float(r[2]), sum(float(x) for x in r[3:-3])
        assert np.isclose(total, parts, rtol=1e-4)


def test_the_checkpoint_holds_what_the_next_update_needs_and_no_history(runs):
    meta = checkpoint.read_meta(runs / "three")
    assert {"task", "seed", "seeds", "n_rollouts", "n_elite", "bound_gain_weights", "engine", "updates",
            "method"} <= set(meta["config"])
    assert {"devices", "platform", "x64", "versions"} <= set(meta["runtime"])
    assert meta["next_call"] == 3 and {"n_failed", "skipped", "snapshots"} <= set(meta) and "rows" not in meta
    with np.load(runs / "three" / checkpoint.FILE) as z:
        assert {"theta_traj", "theta_gain", "elite_valid", "key"} <= set(z.files)
        assert not any("history" in name or "rows" in name for name in z.files)


def test_a_summary_is_strict_json_with_null_for_a_number_that_is_not_finite(tmp_path, capsys, monkeypatch):
    """'summary.json ... Strict JSON: a number that is not finite (a cost that is NaN) is null'."""
    real = rc.run_summary
    monkeypatch.setattr(rc, "run_summary", lambda *a, **kw: {**real(*a, **kw), "cost_final": float("nan")})
    out = tmp_path / "run"
    code, err = run([*COMMON, "--updates", "1", "--out", out], capsys)
    assert code == 0, err

    def refuse(constant):
        raise AssertionError(f"not strict JSON: {constant}")

    summary = json.loads((out / "summary.json").read_text(), parse_constant=refuse)
    assert summary["cost_final"] is None and isinstance(summary["cost_initial"], float)


def test_progress_is_a_line_per_tenth_of_the_run_in_a_log_and_redrawn_on_a_terminal():
    """'The progress bar shows the evaluation cost and its components. It redraws in place on a
    terminal and prints one line per tenth of the run in a log.'"""
    import io

    class Terminal(io.StringIO):
        def isatty(self):
            return True

    log = io.StringIO()
    for u in range(41):
        train._progress(u, 40, 100.0 - u, {"acc": 0.5, "via": 1.5}, stream=log)
    lines = log.getvalue().splitlines()
    assert [int(line.split()[1].split("/")[0]) for line in lines] == list(range(0, 41, 4))
    assert all("cost" in line and "acc 0.5" in line and "via 1.5" in line for line in lines)
    tty = Terminal()
    for u in range(3):
        train._progress(u, 2, 1.0, {"acc": 0.5}, stream=tty)
    assert "\n" not in tty.getvalue() and tty.getvalue().count("\r") == 3 and "acc 0.5" in tty.getvalue()


# policy.npz, replay and robustness

def fake_policy(tmp_path, name="fake", **members):
    path = tmp_path / f"{name}.npz"
    np.savez(path, **{**dict(np.load(POLICY)), **members})
    return path


def test_a_policys_text_is_at_most_1024_characters_and_q_sim_may_be_nan(tmp_path, capsys):
    """'text for the five strings, at most 1024 characters each'; 'refuses NaN or infinite values
    (q_sim aside, which records what the simulation measured)'."""
    from pi2jax import replay
    from pi2jax.files import policy

    long = fake_policy(tmp_path, "long", pi2jax_version="1" * 1025)
    assert replay.main(["--policy", str(long)]) == 2
    err = capsys.readouterr().err
    assert one_line(err) and str(long) in err and "not text of at most 1024" in err, err
    policy.load(fake_policy(tmp_path, "at_most", pi2jax_version="1" * 1024))
    q_sim = np.load(POLICY)["q_sim"].copy()
    q_sim[5:] = np.nan  # the simulation blew up
    assert np.isnan(policy.load(fake_policy(tmp_path, "blown", q_sim=q_sim))["q_sim"]).any()


@pytest.mark.parametrize("members", [
    {"joint_names": np.array(["SR", "SFE", "wrist"])},
    {"dt": 0.001, "control_rate_hz": 1000.0},
], ids=["joints", "control-period"])
def test_replay_refuses_a_policy_of_other_joints_or_control_period(tmp_path, capsys, members):
    """'It must then be the task the policy was learned on: the same name (the file's task),
    joints, control period and MJCF.'"""
    from pi2jax import replay

    path = fake_policy(tmp_path, **members)
    assert replay.main(["--policy", str(path)]) == 2
    err = capsys.readouterr().err
    assert one_line(err) and "joints or control period differ" in err, err


def test_render_without_opengl_names_the_packages_and_simulates_nothing(tmp_path, capsys, monkeypatch):
    """'On a machine without EGL or OSMesa it says so in one line, names the Debian packages
    (libegl1, libosmesa6), and exits with code 2 before simulating'."""
    import mujoco

    from pi2jax import replay

    def no_gl(*args, **kw):
        raise mujoco.FatalError("gladLoadGL error")

    simulated = []
    monkeypatch.setattr(mujoco, "Renderer", no_gl)
    monkeypatch.setattr(replay, "simulate_in_c", lambda *a, **kw: simulated.append(1))
    gif = tmp_path / "replay.gif"
    assert replay.main(["--policy", str(POLICY), "--render", str(gif)]) == 2
    err = capsys.readouterr().err
    assert one_line(err) and "libegl1" in err and "libosmesa6" in err, err
    assert simulated == [] and not gif.exists()


def test_robustness_json_is_written_whole_or_not_at_all(tmp_path, capsys, monkeypatch):
    """'writes robustness.json beside the policy (or to --out FILE.json), atomically'."""
    from pi2jax import robustness as rb

    out = tmp_path / "r.json"
    out.write_text('{"old": "results"}\n')

    def full(a, b):  # the new file is complete under its temporary name; the rename fails
        assert json.loads(Path(a).read_text())["task"] == "phantom_viapoint"
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", full)
    assert rb.main(["--policy", str(POLICY), "--trials", "1", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert one_line(err) and "cannot write --out" in err and "No space left on device" in err, err
    assert out.read_text() == '{"old": "results"}\n' and temporaries(tmp_path) == []
