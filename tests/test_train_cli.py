"""End to end: the CLI writes its files and rejects bad arguments with one line and exit code 2."""

import csv
import os
import subprocess
import sys

import numpy as np
import pytest

from pi2jax import train

PNG = b"\x89PNG\r\n\x1a\n"


def cli(*args, cwd=None):
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    return subprocess.run([sys.executable, "-m", "pi2jax.train", *args], capture_output=True, text=True, cwd=cwd, env=env, timeout=600)


def test_cli_writes_history_policy_and_figures(tmp_path):
    out = tmp_path / "run"
    r = cli("--task", "phantom_viapoint", "--updates", "3", "--seed", "1", "--out", str(out), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "warp" not in r.stdout + r.stderr
    assert "compiled in" in r.stderr and "cost" in r.stderr
    with open(out / "history.csv") as f:
        rows = list(csv.DictReader(f))
    assert [int(row["update"]) for row in rows] == [0, 1, 2, 3]
    assert [int(row["rollouts"]) for row in rows] == [0, 4, 8, 12]
    for row in rows:
        total = float(row["cost"])
        parts = sum(float(row[f"cost_{c}"]) for c in ("via", "gain", "acc"))
        assert np.isclose(total, parts, rtol=1e-4)
    policy = np.load(out / "policy.npz")
    assert str(policy["task"]) == "phantom_viapoint"
    assert list(policy["joint_names"]) == ["SR", "SFE", "EB"]
    assert policy["t"].shape == (1000,) and np.isclose(float(policy["control_rate_hz"]), 500.0)
    for name in ("q_d", "qd_d", "kp", "kd"):
        assert policy[name].shape == (1000, 3) and np.all(np.isfinite(policy[name]))
    np.testing.assert_allclose(policy["kd"], policy["xi"] * np.sqrt(policy["kp"]), rtol=1e-5)
    assert policy["theta_traj"].shape == (3, 10) and policy["theta_gain"].shape == (3, 10)
    assert len(str(policy["model_sha256"])) == 64
    summary = __import__("json").loads((out / "summary.json").read_text())
    assert {"cost_initial", "cost_final", "via_error_SR", "via_error_SFE", "via_error_EB"} <= set(summary)
    assert policy["q_sim"].shape == (1000, 3)
    for png in ("learning_curve.png", "trajectories.png"):
        assert (out / png).read_bytes()[:8] == PNG
    # a second run into the same directory is refused
    again = cli("--task", "phantom_viapoint", "--updates", "1", "--out", str(out), cwd=tmp_path)
    assert again.returncode == 2 and "already holds a run" in again.stderr and len(again.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize(
    "args, message",
    [
        (["--task", "no_such_task"], "unknown task 'no_such_task'; known tasks: "),
        (["--task", "phantom_viapoint", "--updates", "0"], "--updates: must be >= 1"),
        (["--task", "phantom_viapoint", "--rollouts", "1"], "--rollouts: must be >= 2"),
        (["--task", "phantom_viapoint", "--seed", "-3"], "--seed: must be >= 0"),
        (["--task", "phantom_viapoint", "--elites", "-1"], "--elites: must be >= 0"),
        (["--task", "phantom_viapoint", "--updates", "ten"], "expected an integer"),
        ([], "the following arguments are required: --task"),
        (["--task", "phantom_viapoint", "--seed", str(2**64)], "--seed: must be <= 4294967295"),
    ],
)
def test_bad_arguments_exit_2_with_one_line(args, message, capsys):
    try:
        code = train.main(args)
    except SystemExit as exit_:
        code = exit_.code
    err = capsys.readouterr().err
    assert code == 2
    assert message in err
    assert len(err.strip().splitlines()) == 1, err


def test_bad_argument_in_a_real_process(tmp_path):
    r = cli("--task", "nope", cwd=tmp_path)
    assert r.returncode == 2 and r.stderr.startswith("python -m pi2jax.train: error: unknown task") and "Traceback" not in r.stderr


def test_help():
    r = cli("--help")
    assert r.returncode == 0 and "--task" in r.stdout and "phantom_viapoint" in r.stdout


def test_out_that_is_a_file_is_refused(tmp_path, capsys):
    target = tmp_path / "afile"
    target.write_text("x")
    assert train.main(["--task", "phantom_viapoint", "--out", str(target)]) == 2
    assert "exists and is not a directory" in capsys.readouterr().err
