"""A policy.npz is checked before it is trusted: names, shapes, types and sizes before any data is
read, finite values, and no code that the file names is imported. Every refusal is one line and
exit 2 from python -m pi2jax.replay and python -m pi2jax.robustness."""

import io
import math
import os
import sys
import tracemalloc
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pytest

from pi2jax.files import policy
from pi2jax import replay
from pi2jax import robustness as rb

POLICY = Path(__file__).parent.parent / "docs" / "phantom_viapoint" / "policy.npz"
SOURCE = dict(np.load(POLICY))  # (N, D) = (1000, 3)
CLIS = {"replay": (replay.main, replay.PROG), "robustness": (rb.main, rb.PROG)}


def fake(tmp_path, name="fake", drop=(), **members) -> Path:
    """The committed Phantom policy with some members replaced or dropped."""
    path = tmp_path / f"{name}.npz"
    np.savez(path, **{k: v for k, v in {**SOURCE, **members}.items() if k not in drop})
    return path


def one_line_error(capsys, prog) -> str:
    out, err = capsys.readouterr()
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert err.startswith(f"{prog}: error: "), err
    return err


def write_npy_member(zf, name, shape, dtype, data_bytes=None, chunk=2**20):
    """A .npy member written in chunks (of zeros), so that a large one costs the test no memory.
    data_bytes: how much data follows the header (default: what the header describes)."""
    dtype = np.dtype(dtype)
    header = {"descr": np.lib.format.dtype_to_descr(dtype), "fortran_order": False, "shape": shape}
    left = math.prod(shape) * dtype.itemsize if data_bytes is None else data_bytes
    with zf.open(f"{name}.npy", "w", force_zip64=True) as f:
        np.lib.format.write_array_header_1_0(f, header)
        zeros = bytes(chunk)
        while left > 0:
            f.write(zeros[:min(left, chunk)])
            left -= chunk


def crafted(tmp_path, name, **members) -> Path:
    """A compressed copy of the committed policy with members written by write_npy_member:
    {name: (shape, dtype, data_bytes)}."""
    path = tmp_path / f"{name}.npz"
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        for k, v in SOURCE.items():
            if k not in members:
                with zf.open(f"{k}.npy", "w") as f:
                    np.lib.format.write_array(f, np.asarray(v), allow_pickle=False)
        for k, (shape, dtype, data_bytes) in members.items():
            write_npy_member(zf, k, shape, dtype, data_bytes)
    return path


N, D = SOURCE["q_d"].shape

MALFORMED = {  # name: (members, what the line says)
    "kp of one row": ({"kp": np.zeros(D)}, "kp has shape (3,) and q_d (1000, 3); a policy's kp is (N, D)"),
    "kp as text": ({"kp": "stiff"}, "kp has shape ()"),
    "kp of integers": ({"kp": SOURCE["kp"].astype(np.int64)}, "kp is of type int64, not floating point"),
    "kp of complex numbers": ({"kp": SOURCE["kp"] + 0j}, "kp is of type complex64, not floating point"),
    "kp one step short": ({"kp": SOURCE["kp"][:-1]}, "kp has shape (999, 3)"),
    "kp negative": ({"kp": -SOURCE["kp"]}, "kp holds negative gains"),
    "kd infinite": ({"kd": SOURCE["kd"] + np.inf}, "holds non-finite values (in kd)"),
    "dt as text": ({"dt": "0.002"}, "dt is of type <U5, not floating point"),
    "dt a vector": ({"dt": np.full(3, 0.002)}, "dt has shape (3,) and q_d (1000, 3); a policy's dt is a scalar"),
    "dt zero": ({"dt": 0.0, "control_rate_hz": np.inf}, "holds non-finite values (in control_rate_hz)"),
    "dt negative": ({"dt": -0.002, "control_rate_hz": -500.0}, "dt must be > 0 s, not -0.002"),
    "dt NaN": ({"dt": np.nan}, "holds non-finite values (in dt)"),
    "dt not the rate's": ({"dt": 0.004}, "control_rate_hz 500 is not 1 / dt = 250"),
    "joint names as numbers": ({"joint_names": np.arange(3.0)},
                               "joint_names is of type float64, not text"),
    "task of two lines": ({"task_ref": "phantom_viapoint\nsecond line"}, "task_ref holds characters"),
    "theta of too many basis functions": ({"theta_traj": np.zeros((D, 5000), np.float32)},
                                          "theta_traj has shape (3, 5000)"),
}


@pytest.mark.parametrize("case", MALFORMED)
def test_a_malformed_member_is_one_line_and_exit_2(tmp_path, capsys, case):
    members, message = MALFORMED[case]
    path = fake(tmp_path, **members)
    assert replay.main(["--policy", str(path)]) == 2
    err = one_line_error(capsys, replay.PROG)
    assert f"{path}" in err and message in err, err


def test_a_large_q_d_is_named_beside_the_member_it_disagrees_with(tmp_path, capsys):
    path = crafted(tmp_path, "large", q_d=((5592405, 3), "<f8", None))  # 128 MiB of zeros
    assert replay.main(["--policy", str(path)]) == 2
    err = one_line_error(capsys, replay.PROG)
    assert "t has shape (1000,) and q_d (5592405, 3); a policy's t is (N) with N = 5592405" in err


@pytest.mark.parametrize("cli", CLIS)
def test_both_commands_check_the_policy(tmp_path, capsys, cli):
    main, prog = CLIS[cli]
    for members, message in (MALFORMED["kp of one row"], MALFORMED["dt as text"]):
        assert main(["--policy", str(fake(tmp_path, **members))]) == 2
        assert message in one_line_error(capsys, prog)


def test_files_that_are_not_policies(tmp_path, capsys):
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(POLICY.read_bytes()[:5000])
    npy = tmp_path / "plain.npz"
    np.save(npy.with_suffix(".npy"), SOURCE["kp"])
    npy.with_suffix(".npy").rename(npy)
    empty = tmp_path / "empty.npz"
    empty.write_bytes(b"")
    pickled = tmp_path / "pickled.npz"
    np.savez(pickled, **{**SOURCE, "q_sim": np.array([{"a": 1}] * 3, dtype=object)})
    twice = tmp_path / "twice.npz"
    with zipfile.ZipFile(twice, "w") as zf, warnings.catch_warnings():
        warnings.simplefilter("ignore")  # zipfile's own "Duplicate name"
        for k, v in [*SOURCE.items(), ("kp", SOURCE["kp"])]:
            with zf.open(f"{k}.npy", "w") as f:
                np.lib.format.write_array(f, np.asarray(v))
    version_3 = tmp_path / "version_3.npz"
    with zipfile.ZipFile(version_3, "w") as zf:
        for k, v in SOURCE.items():
            buf = io.BytesIO()
            np.lib.format.write_array(buf, np.asarray(v), version=(2, 0))
            data = buf.getvalue()
            zf.writestr(f"{k}.npy", data[:6] + b"\x03" + data[7:] if k == "kd" else data)
    cases = [
        (version_3, "kd is a .npy of version (3, 0), not 1.0 or 2.0"),
        (truncated, "cannot read --policy"), (npy, "cannot read --policy"),
        (empty, "cannot read --policy"), (tmp_path, "cannot read --policy"),
        (pickled, "q_sim holds Python objects"), (twice, "holds kp more than once"),
        (fake(tmp_path, "lacks", drop=("kp", "dt")), "is not a pi2jax policy (it lacks dt, kp)"),
    ]
    for path, message in cases:
        assert replay.main(["--policy", str(path)]) == 2, path
        assert message in one_line_error(capsys, replay.PROG), path


def test_a_member_larger_than_its_shape_is_refused_before_it_is_read(tmp_path, capsys):
    """A 128 MiB member compressed to a small file (the loader used to read it whole), a header
    that describes more data than its entry holds, and one that describes less: refused, with
    next to no memory used."""
    big = crafted(tmp_path, "big", q_sim=((N, 32768), np.float32, None))
    assert big.stat().st_size < 2**20
    lying = crafted(tmp_path, "lying", kp=((10**5, 10**4), np.float64, 800))
    short = crafted(tmp_path, "short", q_sim=((N, D), np.float32, 2**27))
    huge_q = crafted(tmp_path, "huge_q", q_d=((2**20, 32), np.float32, None))
    cases = [(big, "q_sim has shape (1000, 32768)"),
             (lying, "kp is damaged: its header describes 8000000000 bytes of data, "
                     "its zip entry holds 800"),
             (short, "q_sim is damaged: its header describes 12000 bytes"),
             (huge_q, "q_d has shape (1048576, 32), not (N, D)")]
    for path, message in cases:
        tracemalloc.start()
        try:
            with pytest.raises(ValueError) as refused:
                policy.load(path)
            peak = tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()
        assert message in str(refused.value) and peak < 2**23, (path, str(refused.value), peak)
        assert replay.main(["--policy", str(path)]) == 2
        assert message in one_line_error(capsys, replay.PROG)


def test_members_the_loader_does_not_know_are_not_read(tmp_path):
    path = crafted(tmp_path, "extra", notes=((2**27,), np.uint8, None))
    loaded = policy.load(path)
    assert "notes" not in loaded and set(loaded) == set(SOURCE)
    assert policy.task_names(path) == ("phantom_viapoint", "phantom_viapoint")


@pytest.mark.parametrize("cli", CLIS)
@pytest.mark.parametrize("ref", ["os:abort", "sys:exit", "planted_task:make_task"])
def test_code_a_file_names_is_not_imported(tmp_path, capsys, monkeypatch, cli, ref):
    ran = []
    monkeypatch.setattr(os, "abort", lambda *a: ran.append("os.abort"))
    monkeypatch.setattr(sys, "exit", lambda *a: ran.append("sys.exit"))
    marker = _planted_module(tmp_path, monkeypatch)
    main, prog = CLIS[cli]
    for members, drop in (({"task_ref": ref}, ()), ({"task": ref}, ("task_ref",))):
        assert main(["--policy", str(fake(tmp_path, **members, drop=drop))]) == 2
        err = one_line_error(capsys, prog)
        assert f"names the task {ref!r}, which is not a built-in one" in err
        assert f"give --task {ref} to run it" in err
    assert ran == [] and not marker.exists() and "planted_task" not in sys.modules


def _planted_module(tmp_path, monkeypatch) -> Path:
    """A module on sys.path that leaves a file when imported and builds the Phantom task; returns
    the file's path."""
    marker = tmp_path / "imported"
    module = tmp_path / "mods" / "planted_task.py"
    module.parent.mkdir(exist_ok=True)
    module.write_text("import pathlib\n"
                      f"pathlib.Path({str(marker)!r}).touch()\n"
                      "def make_task(**options):\n"
                      "    from pi2jax.tasks import make_task as make\n"
                      "    return make('phantom_viapoint', **options)\n")
    monkeypatch.syspath_prepend(str(module.parent))
    monkeypatch.delitem(sys.modules, "planted_task", raising=False)
    return marker


def test_the_task_given_on_the_command_line_is_the_one_built(tmp_path, monkeypatch, capsys):
    """--task names what is imported: the user's module:function, or a built-in task in place of
    the file's module:function. The task it builds must still be the one the policy was learned on."""
    ran = []
    monkeypatch.setattr(os, "abort", lambda *a: ran.append("os.abort"))
    marker = _planted_module(tmp_path, monkeypatch)
    named = fake(tmp_path, task_ref="os:abort")
    _, task, _ = replay.load_checked(named, "phantom_viapoint")
    assert task.info.name == "phantom_viapoint" and ran == [] and not marker.exists()
    planted = fake(tmp_path, "planted", task_ref="planted_task:make_task")
    _, task, _ = replay.load_checked(planted, "planted_task:make_task")
    assert task.info.name == "phantom_viapoint" and marker.exists()
    assert replay.main(["--policy", str(named), "--task", "cbi_door"]) == 2
    err = one_line_error(capsys, replay.PROG)
    assert "was learned on task 'phantom_viapoint', not 'cbi_door'" in err


def test_built_in_tasks_load_by_name_or_by_their_module_function():
    from pi2jax import cli
    from pi2jax.tasks import TASKS

    _, task, arrays = replay.load_checked(POLICY)
    assert task.info.name == "phantom_viapoint" and arrays[2].shape == (N, D)
    assert cli.task_to_build(POLICY, TASKS["cbi_door"]) == TASKS["cbi_door"]
    assert cli.task_to_build(POLICY, "os:abort", "cbi_door") == "cbi_door"
    with pytest.raises(ValueError, match="not a built-in one"):
        cli.task_to_build(POLICY, "examples.planar_dwell:make_task")


def test_render_into_a_missing_directory_is_one_line(tmp_path, capsys):
    gif = tmp_path / "no" / "such" / "replay.gif"
    assert replay.main(["--policy", str(POLICY), "--render", str(gif)]) == 2
    err = one_line_error(capsys, replay.PROG)
    assert f"--render {gif}: no directory {gif.parent}" in err and not gif.parent.exists()
