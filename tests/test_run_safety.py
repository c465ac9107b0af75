"""Runs that cannot lose each other's results: a locked run directory, files replaced whole, signals
at any moment (start-up, updates, final writes), exact --resume bounds, the devices a run ran on,
--overwrite, the history appended as the run goes, a checkpoint loader that trusts nothing, and
one-line errors for read-only directories and a full disk. Each case checks the message, the exit
code and that no file is lost or corrupted; the soak test (full tier) runs, resumes and signals
runs at random moments."""

import contextlib
import io
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time
import zipfile

import numpy as np
import pytest

from pi2jax.files import checkpoint, rundir
from pi2jax import train
from pi2jax.learner import iteration as it
from pi2jax.files import policy as policy_file
from pi2jax.files import recorder as rc
from test_resume import history, same_policy  # the history without wall_s; policies bit for bit

DWELL = "examples.planar_dwell:make_task"
COMMON = ["--task", DWELL, "--no-plots"]


def run(args, capsys):
    """train.main(args) in this process: (exit code, stderr)."""
    try:
        code = train.main([str(a) for a in args])
    except SystemExit as exit_:
        code = exit_.code
    return code, capsys.readouterr().err


def env():
    """A CLI process's environment: the device count of this one (tests/conftest.py: 2)."""
    return {**os.environ, "PYTHONWARNINGS": "ignore", "JAX_NUM_CPU_DEVICES": "2"}


def cli(*args, extra_env=None, file_size_limit=None):
    """``python -m pi2jax.train ARGS`` in a process of its own; with a file size limit (bytes),
    past which writes fail with EFBIG (SIGXFSZ ignored), set in a small launcher before exec."""
    command = [sys.executable, "-m", "pi2jax.train", *map(str, args)]
    if file_size_limit is not None:
        launcher = ("import os, resource, signal, sys; signal.signal(signal.SIGXFSZ, signal.SIG_IGN); "
                    "resource.setrlimit(resource.RLIMIT_FSIZE, (int(sys.argv[1]),) * 2); "
                    "os.execv(sys.executable, sys.argv[2:])")
        command = [sys.executable, "-c", launcher, str(file_size_limit), *command]
    return subprocess.run(command, capture_output=True, text=True, env={**env(), **(extra_env or {})},
                          timeout=300)


def one_line(err):
    lines = err.strip().splitlines()
    return len(lines) == 1 and "Traceback" not in err


def one_error(err):
    """An error that comes after the run has started: its progress lines, then one error line."""
    lines = err.strip().splitlines()
    return "Traceback" not in err and [x for x in lines if "error:" in x] == lines[-1:]


def files(directory):
    """{relative path: bytes} of every file in a directory, its lock aside."""
    return {str(p.relative_to(directory)): p.read_bytes() for p in sorted(directory.rglob("*"))
            if p.is_file() and p.name != rundir.LOCK}


def temporaries(directory):
    return [p.name for p in directory.rglob(".*") if ".tmp" in p.name]


def copy(runs, name, tmp_path, to="run"):
    shutil.copytree(runs / name, tmp_path / to, symlinks=True)
    return tmp_path / to


class Sentinel:
    """A stand-in for it.CompiledIteration that records whether anything got as far as compiling."""

    def __init__(self, monkeypatch):
        self.called = False
        real = it.CompiledIteration

        def compile_(*args, **kw):
            self.called = True
            return real(*args, **kw)

        monkeypatch.setattr(it, "CompiledIteration", compile_)


# 1. one process per run directory

def test_a_locked_directory_refuses_a_second_run_and_a_resume(runs, tmp_path, capsys, monkeypatch):
    sentinel = Sentinel(monkeypatch)
    fresh = tmp_path / "fresh"
    with rundir.Lock(fresh, create=True):  # another process's run, still compiling
        code, err = run([*COMMON, "--updates", "2", "--out", fresh], capsys)
        assert code == 2 and one_line(err), err
        assert f"{fresh} is in use by another run (process {os.getpid()})" in err
        assert [p.name for p in fresh.iterdir()] == [rundir.LOCK]
    done = copy(runs, "three", tmp_path)
    before = files(done)
    with rundir.Lock(done):
        code, err = run(["--resume", done, "--task", DWELL, "--updates", "5"], capsys)
        assert code == 2 and one_line(err) and "is in use by another run" in err, err
    assert files(done) == before and not sentinel.called
    # released: the resume goes ahead
    code, err = run(["--resume", done, "--task", DWELL, "--updates", "3", "--no-plots"], capsys)
    assert code == 0, err


def test_the_lock_is_released_when_its_process_dies(tmp_path):
    holder = ("import sys, time; from pi2jax.files import rundir; rundir.Lock(sys.argv[1], create=True).acquire(); "
              "print('locked', flush=True); time.sleep(60)")
    proc = subprocess.Popen([sys.executable, "-c", holder, str(tmp_path / "d")], stdout=subprocess.PIPE,
                            text=True, env=env())
    try:
        assert proc.stdout.readline().strip() == "locked"
        with pytest.raises(rundir.Busy, match=f"process {proc.pid}"):
            rundir.Lock(tmp_path / "d").acquire()
    finally:
        proc.kill()
        proc.wait()
    with rundir.Lock(tmp_path / "d") as lock:  # SIGKILL released it
        assert lock.held


def test_temporary_names_are_unique_and_a_failed_write_leaves_the_old_file(tmp_path):
    target = tmp_path / "policy.npz"
    target.write_bytes(b"old")
    with rundir.atomic_path(target, keep_suffix=True) as a, rundir.atomic_path(target, keep_suffix=True) as b:
        assert a != b and a.endswith(".npz") and os.path.dirname(a) == str(tmp_path)
        open(a, "wb").write(b"first")
        open(b, "wb").write(b"second")
    assert target.read_bytes() == b"first" and temporaries(tmp_path) == []  # the last renamed wins
    for failure in (OSError(28, "No space left on device"), KeyboardInterrupt()):
        with pytest.raises(type(failure)) as raised, rundir.atomic_file(target) as f:
            f.write(b"half")
            raise failure
        assert target.read_bytes() == b"first" and temporaries(tmp_path) == []
    assert raised.type is KeyboardInterrupt
    with pytest.raises(OSError) as raised, rundir.atomic_file(target) as f:
        raise OSError(28, "No space left on device")
    assert raised.value.filename == str(target)  # the file meant, not its temporary name


# 2. exact bounds of --resume --updates

def test_resume_refuses_fewer_updates_than_done_and_redoes_the_last_with_as_many(runs, tmp_path, capsys,
                                                                               monkeypatch):
    done = copy(runs, "three", tmp_path)
    before = files(done)
    sentinel = Sentinel(monkeypatch)
    for updates in ("2", "1"):
        code, err = run(["--resume", done, "--task", DWELL, "--updates", updates], capsys)
        assert code == 2 and one_line(err), err
        assert f"--resume {done} has made 3 updates already; pass --updates 3" in err
    assert files(done) == before and not sentinel.called
    # as many as done: the last evaluation and the final files again, the same run
    (done / "policy.npz").unlink()
    code, err = run(["--resume", done, "--task", DWELL, "--updates", "3", "--no-plots"], capsys)
    assert code == 0, err
    assert history(done) == history(runs / "three") and same_policy(done, runs / "three")


# 3. signals at any moment

@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_during_the_final_writes_finishes_them(runs, tmp_path, capsys, monkeypatch, sig):
    real = policy_file.save

    def save(*args, **kw):  # the signal comes as policy.npz is being written
        os.kill(os.getpid(), sig)
        return real(*args, **kw)

    monkeypatch.setattr(policy_file, "save", save)
    out = tmp_path / "run"
    code, err = run([*COMMON, "--updates", "3", "--out", out], capsys)
    assert code == 130, err
    assert f"{signal.Signals(sig).name} during the last update or the final writes: finished them" in err
    assert "Traceback" not in err
    assert history(out) == history(runs / "three") and same_policy(out, runs / "three")
    assert json.loads((out / "summary.json").read_text())["cost_final"] == \
        json.loads((runs / "three" / "summary.json").read_text())["cost_final"]
    assert temporaries(out) == []


@pytest.mark.parametrize("swallowed", [False, True])
def test_a_signal_during_compilation_stops_with_one_line_and_130(tmp_path, capsys, monkeypatch, swallowed):
    real = it.CompiledIteration

    def compile_(*args, **kw):
        try:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.5)
        except BaseException:
            if not swallowed:
                raise  # a library that swallows the interruption: the run must still stop
        return real(*args, **kw)

    monkeypatch.setattr(it, "CompiledIteration", compile_)
    out = tmp_path / "run"
    code, err = run([*COMMON, "--updates", "3", "--out", out], capsys)
    assert code == 130 and one_line(err), err
    assert "SIGINT during start-up: stopped before the first update" in err
    assert not out.exists()  # nothing of the run written: not even its directory is left


def test_sigint_while_importing_in_a_real_process(tmp_path):
    # an empty compilation cache: start-up (imports, then compiling) outlasts the 2 s below also
    # on a fast machine, where a warm cache loads the lowered iteration in half a second
    fresh = {**env(), "PI2JAX_CACHE_DIR": str(tmp_path / "cache")}
    proc = subprocess.Popen([sys.executable, "-m", "pi2jax.train", *COMMON, "--updates", "3", "--out",
                             str(tmp_path / "run")], stderr=subprocess.PIPE, text=True, env=fresh)
    time.sleep(2.0)  # importing JAX and MuJoCo, inside main, or compiling
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130 and one_line(err), err
    assert "SIGINT during start-up" in err
    assert not (tmp_path / "run").exists()  # neither the new directory nor its lock is left


def test_policy_npz_is_replaced_whole(runs, tmp_path, capsys, monkeypatch):
    done = copy(runs, "three", tmp_path)
    before = files(done)

    def save(path, *args, **kw):  # half a file, then the disk is full
        open(path, "wb").write(b"PK\x03\x04 half a policy")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(policy_file, "save", save)
    code, err = run(["--resume", done, "--task", DWELL, "--updates", "3", "--no-plots"], capsys)
    assert code == 1 and one_error(err), err
    assert f"cannot write {done / 'policy.npz'}: No space left on device" in err
    assert (done / "policy.npz").read_bytes() == before["policy.npz"] and temporaries(done) == []
    policy_file.load(done / "policy.npz")


# 4. what a run ran on

@pytest.mark.parametrize("edit, message", [
    ({"devices": 3, "local_devices": 3}, "split its roll-outs over 3 JAX devices and this process would split "
                                          "them over 2 (of its 2), which changes the results; resume it with "
                                          "JAX_NUM_CPU_DEVICES=3"),
    ({"x64": True}, "ran with jax_enable_x64 = True, this process with False; resume it with JAX_ENABLE_X64=1"),
    ({"platform": "gpu"}, "ran on JAX platform 'gpu', this process on 'cpu'"),
])
def test_resume_refuses_other_devices(runs, tmp_path, capsys, monkeypatch, edit, message):
    done = copy(runs, "three", tmp_path)
    edit_checkpoint(done, lambda meta: {**meta, "runtime": {**meta["runtime"], **edit}})
    before = files(done)
    sentinel = Sentinel(monkeypatch)
    code, err = run(["--resume", done, "--task", DWELL, "--updates", "5"], capsys)
    assert code == 2 and one_line(err) and message in err, err
    assert files(done) == before and not sentinel.called


def test_the_devices_are_recorded_and_an_older_checkpoint_gets_a_note(runs, tmp_path, capsys):
    runtime = checkpoint.read_meta(runs / "three")["runtime"]
    assert runtime["devices"] == 2 and runtime["x64"] is False and runtime["platform"] == "cpu"
    assert {"jax", "mujoco", "pi2jax"} <= set(runtime["versions"])
    done = copy(runs, "three", tmp_path)
    edit_checkpoint(done, lambda meta: {k: v for k, v in meta.items() if k != "runtime"})
    code, err = run(["--resume", done, "--task", DWELL, "--updates", "6", "--no-plots"], capsys)
    assert code == 0 and "does not record the JAX devices it ran on" in err, err
    assert history(done) == history(runs / "six")


@pytest.mark.slow  # full tier: the same refusal in-process is in the default tier
def test_resume_with_another_device_count_in_a_real_process(runs, tmp_path):
    done = copy(runs, "three", tmp_path)
    before = files(done)
    r = cli("--resume", done, "--task", DWELL, "--updates", "5", extra_env={"JAX_NUM_CPU_DEVICES": "1"})
    assert r.returncode == 2 and one_line(r.stderr), r.stderr
    assert "split its roll-outs over 2 JAX devices and this process would split them over 1" in r.stderr
    assert "JAX_NUM_CPU_DEVICES=2" in r.stderr and files(done) == before


# 5. --overwrite

def test_overwrite_moves_the_old_run_aside_before_writing(runs, tmp_path, capsys, monkeypatch):
    out = copy(runs, "three", tmp_path)
    (out / "seed_9").mkdir()
    (out / "seed_9" / "policy.npz").write_bytes((out / "policy.npz").read_bytes())
    (out / "notes.txt").write_text("mine")
    old = files(out)

    def compile_(*args, **kw):  # stopped while compiling: the old run is already aside
        assert [p.name for p in out.iterdir()] == [rundir.LOCK]
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.5)

    monkeypatch.setattr(it, "CompiledIteration", compile_)
    code, err = run([*COMMON, "--updates", "2", "--out", out, "--overwrite"], capsys)
    assert code == 130, err
    (aside,) = tmp_path.glob("run.old-*")
    assert f"moved the run in {out} aside to {aside}" in err
    assert files(aside) == old and files(out) == {}
    monkeypatch.undo()
    out2 = copy(runs, "six", tmp_path, "run2")
    (out2 / "seed_9").mkdir()
    (out2 / "seed_9" / "summary.json").write_text("{}")
    code, err = run([*COMMON, "--updates", "3", "--out", out2, "--overwrite"], capsys)
    assert code == 0, err
    (aside2,) = tmp_path.glob("run2.old-*")
    assert (aside2 / "seed_9" / "summary.json").exists() and len(history(aside2)) == 7
    assert sorted(files(out2)) == ["checkpoint.npz", "history.csv", "policy.npz", "summary.json"]
    assert history(out2) == history(runs / "three") and same_policy(out2, runs / "three")


# 6. the history as the run goes; the checkpoint without it

def test_the_history_is_appended_and_a_resume_cuts_it_back(runs, tmp_path, capsys, monkeypatch):
    real = rc.Recorder.record

    def record(self, u, *args, **kw):
        if u == 1:  # read by the loop after call 2: it stops there
            os.kill(os.getpid(), signal.SIGTERM)
            assert len(history(self.out)) == 1  # row 0 on disk already
        return real(self, u, *args, **kw)

    monkeypatch.setattr(rc.Recorder, "record", record)
    out = tmp_path / "run"
    code, err = run([*COMMON, "--updates", "6", "--out", out], capsys)
    assert code == 130 and "SIGTERM: stopped after update 3 of 6" in err, err
    monkeypatch.undo()
    meta = checkpoint.read_meta(out)
    assert meta["next_call"] == 3 and "rows" not in meta and len(history(out)) == 3
    # a process killed after its checkpoint: more rows, and a line cut short
    text = (out / "history.csv").read_text()
    (out / "history.csv").write_text(text + text.splitlines()[-1] + "\n3,18,1.0,0,0")
    code, err = run(["--resume", out, "--task", DWELL, "--updates", "6", "--no-plots"], capsys)
    assert code == 0, err
    assert history(out) == history(runs / "six") and same_policy(out, runs / "six")


@pytest.mark.parametrize("damage, message", [
    (lambda p: p.unlink(), "history.csv is missing; its checkpoint needs its rows of updates 0-2"),
    (lambda p: p.write_bytes(b"".join(p.read_bytes().splitlines(True)[:2])), "has 1 complete rows"),
    (lambda p: p.write_text("update,rollouts,cost\n"), "has 0 complete rows"),
    (lambda p: p.write_text(p.read_text().replace("\n1,6,", "\n7,6,")), "has a row 2 that is not update 1's"),
])
def test_a_missing_or_shorter_history_is_refused(runs, tmp_path, capsys, monkeypatch, damage, message):
    done = copy(runs, "three", tmp_path)
    damage(done / "history.csv")
    before = files(done)
    sentinel = Sentinel(monkeypatch)
    code, err = run(["--resume", done, "--task", DWELL, "--updates", "5"], capsys)
    assert code == 2 and one_line(err) and message in err, err
    assert "the run cannot be resumed" in err and files(done) == before and not sentinel.called


def test_a_checkpoint_with_its_rows_still_resumes(runs, tmp_path, capsys):
    """Checkpoints written before the history was appended held its rows (and no format)."""
    done = copy(runs, "three", tmp_path)
    rows, _, _ = rc.read_history(done / "history.csv", 3, 6)
    edit_checkpoint(done, lambda meta: {**{k: v for k, v in meta.items() if k not in ("format", "runtime")},
                                        "rows": rows})
    (done / "history.csv").unlink()
    code, err = run(["--resume", done, "--task", DWELL, "--updates", "6", "--no-plots"], capsys)
    assert code == 0, err
    assert history(done) == history(runs / "six") and same_policy(done, runs / "six")
    assert "rows" not in checkpoint.read_meta(done)



def test_a_checkpoint_from_before_the_method_option_resumes_as_pi2(runs, tmp_path, capsys):
    """Checkpoints written before --method had no "method" in their config: PI² runs."""
    done = copy(runs, "three", tmp_path)
    assert checkpoint.read_meta(done)["config"]["method"] == "pi2"
    edit_checkpoint(done, lambda meta: {**meta, "config": {k: v for k, v in meta["config"].items() if k != "method"}})
    code, err = run(["--resume", done, "--method", "pibb", "--no-plots"], capsys)
    assert code == 2 and one_line(err) and "holds a run with method = 'pi2', not 'pibb'" in err, err
    code, err = run(["--resume", done, "--task", DWELL, "--updates", "6", "--no-plots"], capsys)
    assert code == 0, err
    assert history(done) == history(runs / "six") and same_policy(done, runs / "six")


# 7. the checkpoint loader

def edit_checkpoint(directory, meta_fn=None, arrays_fn=None):
    """Rewrite directory/checkpoint.npz with its meta and arrays changed."""
    path = directory / checkpoint.FILE
    with np.load(path) as z:
        data = {k: z[k] for k in z.files}
    meta = json.loads(str(data.pop("meta")))
    meta = meta_fn(meta) if meta_fn else meta
    if arrays_fn:
        arrays_fn(data)
    np.savez(path, meta=np.array(json.dumps(meta)), **data)


def rezip(path, change):
    """Rewrite the zip at path with change(members: {name: bytes}) applied."""
    with zipfile.ZipFile(path) as z:
        members = {n: z.read(n) for n in z.namelist()}
    change(members)
    with zipfile.ZipFile(path, "w") as z:
        for n, b in members.items():
            z.writestr(n, b)


def npy(array, allow_pickle=False):
    buf = io.BytesIO()
    np.save(buf, array, allow_pickle=allow_pickle)
    return buf.getvalue()


@pytest.mark.parametrize("change, message", [
    (lambda m: m.__setitem__("theta_traj.npy", m["theta_traj.npy"] + b"\0" * 4096),
     "member theta_traj is damaged: its header describes"),
    (lambda m: m.__setitem__("theta_traj.npy", m["theta_traj.npy"][:-8]), "member theta_traj is damaged: its header describes"),
    (lambda m: m.__setitem__("evil.npy", npy(np.zeros(2))), "unexpected member 'evil'"),
    (lambda m: m.__setitem__("theta_traj.npy", npy(np.array([print], object), allow_pickle=True)),
     "member theta_traj holds Python objects or records"),
    (lambda m: m.pop("elite_valid.npy"), "lacks member elite_valid"),
    (lambda m: m.__setitem__("theta_traj.npy", npy(np.zeros((2, 10), np.int64))),
     "member theta_traj has dtype int64"),
    (lambda m: m.__setitem__("meta.npy", npy(np.array("x" * 100))), "its meta is not readable JSON"),
    (lambda m: m.__setitem__("meta.npy", npy(np.zeros(3))), "member meta is not a JSON string"),
])
def test_the_loader_checks_members_before_reading_them(runs, tmp_path, change, message):
    done = copy(runs, "three", tmp_path)
    rezip(done / checkpoint.FILE, change)
    with pytest.raises(ValueError) as raised:
        checkpoint.load(done)
    assert message in str(raised.value) and "\n" not in str(raised.value), raised.value


def test_the_loader_checks_shapes_against_the_task_before_reading(runs, tmp_path, capsys, monkeypatch):
    done = copy(runs, "three", tmp_path)
    state = checkpoint.load(done)["state"]
    expect = checkpoint.expected_members(state, np.zeros(2, np.uint32))
    assert checkpoint.load(done, expect=expect)["next_call"] == 3
    d, b = state["theta"]["traj"].shape
    wrong = {**expect, "theta_traj": ((d, b + 1), np.dtype(np.float32))}
    with pytest.raises(ValueError, match=rf"member theta_traj is float32\[{d}, {b}\], this task's run needs "
                                         rf"float32\[{d}, {b + 1}\]"):
        checkpoint.load(done, expect=wrong)
    edit_checkpoint(done, arrays_fn=lambda d: d.__setitem__("theta_gain", np.zeros((2, 4), np.float32)))
    before = files(done)
    sentinel = Sentinel(monkeypatch)
    code, err = run(["--resume", done, "--task", DWELL, "--updates", "5"], capsys)
    assert code == 2 and one_line(err) and "does not fit the task as configured" in err, err
    assert files(done) == before and not sentinel.called


@pytest.mark.parametrize("edit, message", [
    ((None, lambda d: d["theta_traj"].__setitem__((0, 0), np.nan)), "holds non-finite parameters (theta_traj)"),
    ((None, lambda d: d.__setitem__("elite_state_costs", np.full_like(d["elite_state_costs"], np.inf))),
     "non-finite values in elite_state_costs of a valid elite"),
    ((lambda m: {k: v for k, v in m.items() if k != "next_call"}, None), "lacks the field 'next_call'"),
    ((lambda m: {**m, "next_call": "3"}, None), "field 'next_call' is not what a checkpoint holds"),
    ((lambda m: {**m, "n_failed": [0, 0]}, None), "its learners do not match its config's seeds = 1"),
    ((lambda m: {**m, "config": {k: v for k, v in m["config"].items() if k != "seed"}}, None),
     "its config lacks 'seed'"),
    ((lambda m: {**m, "config": {**m["config"], "n_rollouts": 6.0}}, None), "its config has n_rollouts = 6.0"),
    ((lambda m: {**m, "snapshots": [0, 2]}, None), "lacks member snap_2_"),
    ((None, lambda d: d.__setitem__("elite_valid", d["elite_valid"].astype(np.int8))),
     "member elite_valid has dtype int8"),
])
def test_edited_checkpoints_give_one_line_errors(runs, tmp_path, capsys, edit, message):
    done = copy(runs, "three", tmp_path)
    edit_checkpoint(done, *edit)
    before = files(done)
    code, err = run(["--resume", done, "--task", DWELL, "--updates", "5"], capsys)
    assert code == 2 and one_line(err) and message in err, err
    assert files(done) == before


def test_a_checkpoints_task_is_imported_only_when_named(runs, tmp_path, capsys, monkeypatch):
    (tmp_path / "canary.py").write_text("open(__file__ + '.imported', 'w').close()\n"
                                        "from examples.planar_dwell import make_task\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    done = copy(runs, "three", tmp_path)
    for task in ("canary:make_task", "os:abort"):
        edit_checkpoint(done, lambda m, task=task: {**m, "config": {**m["config"], "task": task}})
        code, err = run(["--resume", done, "--updates", "5"], capsys)
        assert code == 2 and one_line(err), err
        assert f"is of task {task!r}, which is not built in; pass --task {task} to import its module" in err
    assert not (tmp_path / "canary.py.imported").exists()


# 8. read-only directories and a full disk

@contextlib.contextmanager
def read_only(path):
    """Make directory ``path`` read-only: its mode, or as root (whom modes do not stop) a
    read-only bind mount of it; skip where neither can be had."""
    if os.geteuid() != 0:
        dirs = [path, *(p for p in path.rglob("*") if p.is_dir())]
        modes = [d.stat().st_mode for d in dirs]
        for d in dirs:
            d.chmod(0o555)
        try:
            yield
        finally:
            for d, mode in zip(dirs, modes):
                d.chmod(mode)
        return
    if subprocess.run(["mount", "--bind", str(path), str(path)], capture_output=True).returncode:
        pytest.skip("running as root without the right to mount: no read-only directory to test")
    try:
        if subprocess.run(["mount", "-o", "remount,ro,bind", str(path)], capture_output=True).returncode:
            pytest.skip("running as root without the right to remount read-only")
        yield
    finally:
        subprocess.run(["umount", str(path)], capture_output=True)


def test_read_only_directories_are_refused_before_compiling(runs, tmp_path, capsys, monkeypatch):
    sentinel = Sentinel(monkeypatch)
    locked = tmp_path / "ro"
    locked.mkdir()
    done = copy(runs, "three", locked, "done")
    before = files(done)
    with read_only(locked):
        for args in ([*COMMON, "--out", locked / "new"], [*COMMON, "--out", locked],
                     ["--resume", done, "--task", DWELL, "--updates", "5"]):
            code, err = run(args, capsys)
            assert code == 2 and one_line(err) and "cannot write to" in err, (args, err)
            assert "Read-only file system" in err or "Permission denied" in err, err
    assert not sentinel.called and files(done) == before and not (locked / "new").exists()


def test_a_full_disk_stops_with_one_line_and_leaves_the_files_whole(runs, tmp_path, capsys):
    done = copy(runs, "three", tmp_path)
    before = files(done)
    limit = 12_000  # the history's rows fit, a checkpoint (about 19 kB) does not
    assert len(before["history.csv"]) < limit < len(before["checkpoint.npz"])
    r = cli("--resume", done, "--task", DWELL, "--updates", "6", "--no-plots", file_size_limit=limit)
    assert r.returncode == 1 and one_error(r.stderr), r.stderr
    last = r.stderr.strip().splitlines()[-1]
    assert f"cannot write {done / checkpoint.FILE}: File too large; the run's files were left whole" in last, r.stderr
    assert f"continue with --resume {done}" in last and "Traceback" not in r.stderr
    # the old checkpoint and policy, whole; the rows made since, whole; no temporary file
    assert files(done)["checkpoint.npz"] == before["checkpoint.npz"] and temporaries(done) == []
    assert files(done)["policy.npz"] == before["policy.npz"]
    assert history(done) == history(runs / "six")[:6]
    code, err = run(["--resume", done, "--task", DWELL, "--updates", "6", "--no-plots"], capsys)
    assert code == 0, err
    assert history(done) == history(runs / "six") and same_policy(done, runs / "six")


@pytest.mark.slow  # a second process; the case above is the default tier's
def test_a_full_disk_before_the_first_checkpoint_leaves_nothing(tmp_path):
    # a new run whose first checkpoint (no snapshot yet, about 8 kB) does not fit: nothing left
    r = cli(*COMMON, "--updates", "3", "--out", tmp_path / "new", file_size_limit=4000)
    assert r.returncode == 1 and one_error(r.stderr), r.stderr
    assert r.stderr.strip().endswith("File too large; the run's files were left whole")
    assert files(tmp_path / "new") == {} and temporaries(tmp_path / "new") == []


# the soak test: runs, resumes and signals at random moments

@pytest.mark.slow
def test_runs_resumes_and_signals_at_random_moments_lose_nothing(runs, tmp_path):
    """Rounds of CLI processes on two directories, two at once on the first, each a new run or a
    resume, signalled (SIGINT, SIGTERM, SIGKILL) or not at a random moment; then each directory is
    finished with a resume. Each ends holding the uninterrupted run, bit for bit."""
    rng = random.Random(20240611)
    dirs = [tmp_path / "a", tmp_path / "b"]
    args = ["--updates", "6", "--checkpoint-every", "2", "--no-plots"]
    finished = {d: False for d in dirs}

    def start(d):  # a resume where there is a checkpoint, else a new run
        return ["--resume", d, "--task", DWELL] if (d / checkpoint.FILE).exists() else [*COMMON, "--out", d]

    outcomes = []
    t_end = time.time() + 25
    while time.time() < t_end:
        procs = []
        for d in (dirs[0], dirs[0], dirs[1]):
            how = start(d)
            proc = subprocess.Popen([sys.executable, "-m", "pi2jax.train", *map(str, how), *args],
                                    stderr=subprocess.PIPE, text=True, env=env())
            sig = rng.choice([signal.SIGINT, signal.SIGTERM, signal.SIGKILL, None])
            procs.append((d, proc, sig, time.time() + rng.uniform(1.0, 12.0)))
        pending = {i for i, (_, _, sig, _) in enumerate(procs) if sig is not None}
        while any(p.poll() is None for _, p, _, _ in procs):
            for i, (_, p, sig, at) in enumerate(procs):
                if i in pending and time.time() >= at:
                    pending.discard(i)
                    if p.poll() is None:
                        p.send_signal(sig)
            time.sleep(0.05)
        for d, p, sig, _ in procs:
            err = p.stderr.read()
            outcomes.append((d.name, sig, p.returncode))
            assert "Traceback" not in err, err
            assert p.returncode in (0, 2, 130, -signal.SIGKILL, -signal.SIGTERM), (p.returncode, err)
            if p.returncode == 2:
                assert "is in use by another run" in err or "already holds a run" in err, err
            finished[d] = p.returncode == 0 or (finished[d] and p.returncode == 2)
    for d in dirs:
        if not finished[d]:
            assert train.main([*map(str, start(d)), *args]) == 0, outcomes
        assert history(d) == history(runs / "six"), outcomes
        assert same_policy(d, runs / "six") and (d / "summary.json").is_file()
        assert checkpoint.load(d)["next_call"] == 6 and temporaries(d) == []
    assert not list(tmp_path.glob("*.old-*"))
    assert len(outcomes) >= 6
