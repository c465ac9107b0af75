"""python -m pi2jax.replay: a learned policy in MuJoCo's C engine scores as in MJX (sim-to-sim check)."""

import json
import os
import re
import subprocess
import sys

import numpy as np
import pytest

from pi2jax import replay

POLICY = str(__import__("pathlib").Path(__file__).parent.parent / "docs" / "phantom_viapoint" / "policy.npz")


def run(module, *args):
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    return subprocess.run([sys.executable, "-m", module, *args], capture_output=True, text=True, env=env, timeout=600)


# The whole path, train CLI then replay CLI, on the Phantom with the CLI's defaults (the compiled
# iteration the other CLI tests use). Every task's committed seed-0 policy is replayed in C against
# its summary.json in tests/test_reproduction.py.
@pytest.mark.parametrize("name", ["phantom_viapoint"])
def test_replayed_cost_is_within_10_percent_of_mjx(tmp_path, capsys, name):
    from pi2jax import train

    out = tmp_path / name
    code = train.main(["--task", name, "--updates", "2", "--out", str(out), "--no-plots"])
    assert code == 0, capsys.readouterr().err
    capsys.readouterr()
    assert replay.main(["--policy", str(out / "policy.npz")]) == 0
    printed = capsys.readouterr().out
    diff = float(re.search(r"replay differs by ([-+0-9.]+) %", printed).group(1))
    assert abs(diff) <= 10.0, printed
    mjx = json.loads((out / "summary.json").read_text())
    for key in ("switch_flipped", "door_open"):  # success is the same in both engines
        if key in mjx:
            assert re.search(rf"{key} {mjx[key]:.4g}\b", printed), (key, mjx[key], printed)


def test_replay_follows_the_numpy_pd_reference(phantom_task):
    """The replay loop is the PD law of Eq. 20 around mj_step: its torque is the clipped PD sum of what it recorded."""
    import jax

    from pi2jax.learner import iteration as it

    ev = jax.device_get(it.jit_evaluate(phantom_task, phantom_task.theta0))
    plan = [np.asarray(x, float) for x in ev.plan]
    rec = replay.simulate_in_c(phantom_task, *plan)
    np.testing.assert_allclose(rec["q"], np.asarray(ev.record.q), atol=5e-4)
    pd = -plan[2] * (rec["q"] - plan[0]) - plan[3] * (rec["qdot"] - plan[1])
    lim = np.asarray(phantom_task.hyper.tau_limit)
    np.testing.assert_allclose(rec["torque"], np.clip(pd, -lim, lim))
    np.testing.assert_allclose(rec["sites"], np.asarray(ev.record.sites), atol=5e-4)


def test_bad_policies_are_one_line_errors(tmp_path, capsys):
    fake = tmp_path / "fake.npz"
    np.savez(fake, q_d=np.zeros((3, 3)))
    source = dict(np.load(POLICY))
    other = tmp_path / "other.npz"
    np.savez(other, **{**source, "model_sha256": "0" * 64})
    nan = tmp_path / "nan.npz"
    np.savez(nan, **{**source, "kp": source["kp"] * np.nan})
    cases = [
        (["--policy", str(tmp_path / "missing.npz")], "cannot read --policy"),
        (["--policy", str(fake)], "is not a pi2jax policy"),
        (["--policy", POLICY, "--task", "cbi_door"], "was learned on task 'phantom_viapoint', not 'cbi_door'"),
        (["--policy", POLICY, "--task", "nope"], "unknown task 'nope'"),
        (["--policy", str(other)], "another version of phantom.xml"),
        (["--policy", str(nan)], "holds non-finite values"),
    ]
    for args, message in cases:
        assert replay.main(args) == 2, args
        err = capsys.readouterr().err
        assert message in err and len(err.strip().splitlines()) == 1, err


def test_render_writes_a_gif_or_says_why_not(tmp_path, capsys):
    gif = tmp_path / "replay.gif"
    code = replay.main(["--policy", POLICY, "--render", str(gif)])
    out, err = capsys.readouterr()
    if code == 0:
        assert gif.read_bytes()[:6] in (b"GIF87a", b"GIF89a") and f"wrote {gif} (50 frames" in out
    else:  # a machine without EGL or OSMesa: one clear line
        assert code == 2 and "--render needs an OpenGL backend" in err and len(err.strip().splitlines()) == 1
    assert replay.main(["--policy", POLICY, "--render", str(tmp_path / "replay.mp4")]) == 2
    assert "give a file name ending in .gif" in capsys.readouterr().err


@pytest.mark.slow  # full tier: the same errors in-process in the default tier
def test_bad_policy_in_a_real_process(tmp_path):
    r = run("pi2jax.replay", "--policy", str(tmp_path / "missing.npz"))
    assert r.returncode == 2 and r.stderr.startswith("python -m pi2jax.replay: error: cannot read --policy")
    assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr
