"""python -m pi2jax.robustness: a policy re-run in MuJoCo C under timing, gain and sensor errors."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from pi2jax import replay
from pi2jax import robustness as rb


def run(*args):
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    return subprocess.run([sys.executable, "-m", "pi2jax.robustness", *args], capture_output=True,
                          text=True, env=env, timeout=600)


def _simulate_before(task, q_d, qd_d, kp, kd) -> dict:
    """replay.simulate_in_c as it was before the noise options (no renderer): the reference."""
    import mujoco

    from pi2jax.physics.model_source import open_model

    w = task.spec.wiring
    m = open_model(task.info.model_file)
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:] = np.asarray(task.data.qpos, float), np.asarray(task.data.qvel, float)
    mujoco.mj_forward(m, d)
    qi, di, ai, si = list(w.qpos_idx), list(w.dof_idx), list(w.act_idx), list(w.site_ids)
    lim = np.asarray(task.hyper.tau_limit, float)
    n = q_d.shape[0]
    rec = {"q": np.empty((n, len(qi))), "qdot": np.empty((n, len(qi))), "qpos": np.empty((n, m.nq)),
           "qvel": np.empty((n, m.nv)), "sites": np.empty((n, len(si), 3)),
           "torque": np.empty((n, len(qi)))}
    for i in range(n):
        q, qdot = d.qpos[qi], d.qvel[di]
        ff = (d.qfrc_bias - d.qfrc_gravcomp)[di] if w.feedforward == "bias" else 0.0
        tau = np.clip(-kp[i] * (q - q_d[i]) - kd[i] * (qdot - qd_d[i]) + ff, -lim, lim)
        rec["q"][i], rec["qdot"][i], rec["qpos"][i], rec["qvel"][i] = q, qdot, d.qpos, d.qvel
        rec["torque"][i] = tau
        d.ctrl[ai] = tau
        for _ in range(w.n_substeps):
            mujoco.mj_step(m, d)
        rec["sites"][i] = d.site_xpos[si]
    return rec


@pytest.fixture(scope="module")
def initial_arrays(phantom_task):
    """(q_d, qd_d, kp, kd), (N, D) float64 each: the Phantom's initial policy."""
    from pi2jax.learner import iteration as it

    return tuple(np.asarray(x, float) for x in it.plan(phantom_task, phantom_task.theta0))


@pytest.fixture(scope="module")
def trained_policy(tmp_path_factory):
    """A policy.npz from a 2-update phantom_viapoint run."""
    from pi2jax import train

    out = tmp_path_factory.mktemp("run") / "phantom"
    code = train.main(["--task", "phantom_viapoint", "--updates", "2", "--out", str(out),
                       "--no-plots"])
    assert code == 0
    return out / "policy.npz"


def _assert_same(a: dict, b: dict):
    assert set(a) == set(b)
    for k in a:
        assert a[k].shape == b[k].shape and np.array_equal(a[k], b[k]), k


def test_simulate_defaults_are_bit_identical_to_before(phantom_task, initial_arrays):
    before = _simulate_before(phantom_task, *initial_arrays)
    _assert_same(replay.simulate_in_c(phantom_task, *initial_arrays), before)
    zero = replay.simulate_in_c(phantom_task, *initial_arrays, q_noise=0.0, qdot_noise=np.zeros(3),
                           rng=np.random.default_rng(5))
    _assert_same(zero, before)


def test_sensor_noise_is_reproducible_and_reaches_the_torque_only(phantom_task, initial_arrays):
    def noisy(seed, **std):
        rng = np.random.default_rng(seed)
        return replay.simulate_in_c(phantom_task, *initial_arrays, rng=rng, **std)

    clean = replay.simulate_in_c(phantom_task, *initial_arrays)
    a, b, c = noisy(1, q_noise=0.001), noisy(1, q_noise=0.001), noisy(2, q_noise=0.001)
    _assert_same(a, b)
    assert not np.array_equal(a["torque"], c["torque"])
    assert not np.array_equal(a["torque"][0], clean["torque"][0])  # the first torque differs
    np.testing.assert_array_equal(a["q"][0], clean["q"][0])  # the recorded state is the true one
    # the record is the true state, its torque the PD law on a reading off by N(0, 0.05^2) rad/s
    d = noisy(3, qdot_noise=0.05)
    q_d, qd_d, kp, kd = initial_arrays
    pd = -kp * (d["q"] - q_d) - kd * (d["qdot"] - qd_d)
    lim = np.asarray(phantom_task.hyper.tau_limit)
    free = np.abs(d["torque"]) < 0.999 * lim  # not clipped
    reading_error = (pd - d["torque"])[free] / kd[free]
    assert free.mean() > 0.5 and np.isclose(np.std(reading_error), 0.05, rtol=0.1)
    assert abs(np.mean(reading_error)) < 0.01
    with pytest.raises(ValueError, match="q_noise must be finite and >= 0"):
        replay.simulate_in_c(phantom_task, *initial_arrays, q_noise=-1.0)


def test_shift_delays_and_advances_with_edge_padding():
    rng = np.random.default_rng(0)
    arrays = tuple(rng.normal(size=(7, 2)) for _ in range(4))
    for a, b in zip(rb.shift(arrays, 0), arrays):
        np.testing.assert_array_equal(a, b)
    k = 3
    late = rb.shift(arrays, k)
    for i, (a, b) in enumerate(zip(late, arrays)):
        assert a.shape == (7, 2)
        np.testing.assert_array_equal(a[k:], b[:-k])
        head = np.zeros((k, 2)) if i == 1 else np.repeat(b[:1], k, axis=0)  # qd_d = 0: at rest
        np.testing.assert_array_equal(a[:k], head)
    early = rb.shift(arrays, -2)
    for a, b in zip(early, arrays):
        np.testing.assert_array_equal(a[:-2], b[2:])
        np.testing.assert_array_equal(a[-2:], np.repeat(b[-1:], 2, axis=0))
    assert rb.shift_steps(-0.020, 0.002) == -10 and rb.shift_steps(0.010, 0.002) == 5
    with pytest.raises(ValueError, match="whole number"):
        rb.shift_steps(0.003, 0.002)


def test_scale_gains_keeps_the_damping_ratio():
    kp = np.linspace(1.0, 30.0, 12).reshape(4, 3)
    kd = 0.7 * np.sqrt(kp)
    for factor in (0.9, 1.1):
        kp2, kd2 = rb.scale_gains(kp, kd, factor)
        np.testing.assert_allclose(kp2, factor * kp)
        np.testing.assert_allclose(kd2 / np.sqrt(kp2), kd / np.sqrt(kp))
    kp2, kd2 = rb.scale_gains(kp, kd, 0.9, joint=2)
    np.testing.assert_array_equal(kp2[:, :2], kp[:, :2])
    np.testing.assert_allclose(kp2[:, 2], 0.9 * kp[:, 2])
    np.testing.assert_allclose(kd2 / np.sqrt(kp2), kd / np.sqrt(kp))
    with pytest.raises(ValueError, match="gain factor"):
        rb.scale_gains(kp, kd, 0.0)


def test_default_set_and_evaluate_rows(phantom_task, initial_arrays):
    import jax.numpy as jnp

    from pi2jax.physics.rollout import Plan

    ps = rb.default_perturbations(phantom_task.info.joint_names, trials=2)
    names = [p.name for p in ps]
    assert names[:4] == ["shift -20 ms", "shift -10 ms", "shift +10 ms", "shift +20 ms"]
    assert {"gains -10%", "gains +10%", "gain EB -10%"} <= set(names)
    assert sum(p.noisy for p in ps) == 2 and all(p.trials == 2 for p in ps if p.noisy)
    chosen = [ps[0], next(p for p in ps if p.noisy), next(p for p in ps if p.gain_joint == "EB")]
    rows = rb.evaluate(phantom_task, initial_arrays, chosen, seed=0)
    assert [r["name"] for r in rows] == ["nominal"] + [p.name for p in chosen]
    assert [r["trials"] for r in rows] == [1, 1, 2, 1]
    for r in rows:
        assert r["successes"] in range(r["trials"] + 1)
        assert r["median_cost"] == np.median(r["costs"]) and np.isfinite(r["median_cost"])
    plan = Plan(*(jnp.asarray(a, jnp.float32) for a in initial_arrays))
    clean = replay.simulate_in_c(phantom_task, *initial_arrays)
    nominal_cost = replay.score(phantom_task, clean, plan)[0]
    assert np.isclose(rows[0]["median_cost"], nominal_cost, rtol=1e-6)
    assert len(set(rows[2]["costs"])) == 2  # two noise seeds, two different runs
    again = rb.evaluate(phantom_task, initial_arrays, chosen[1:2], seed=0)
    assert again[1]["costs"] == rows[2]["costs"]  # a fixed seed is reproducible


def test_bad_input_is_one_line_and_exit_2(tmp_path):
    for args, message in [
        (["--policy", str(tmp_path / "missing.npz")], "cannot read --policy"),
        (["--policy", str(tmp_path / "missing.npz"), "--trials", "0"], "--trials: must be >= 1"),
    ]:
        r = run(*args)
        assert r.returncode == 2, (args, r.stderr)
        assert r.stderr.startswith("python -m pi2jax.robustness: error: ") and message in r.stderr
        assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr


def test_not_a_policy_is_one_line(tmp_path, capsys):
    fake = tmp_path / "fake.npz"
    np.savez(fake, q_d=np.zeros((3, 3)))
    assert rb.main(["--policy", str(fake)]) == 2
    err = capsys.readouterr().err
    assert "is not a pi2jax policy" in err and len(err.strip().splitlines()) == 1


def test_cli_end_to_end_on_a_trained_policy(trained_policy, tmp_path, capsys):
    assert rb.main(["--policy", str(trained_policy), "--trials", "2"]) == 0
    out = capsys.readouterr().out
    result = json.loads((trained_policy.parent / "robustness.json").read_text())
    assert result["task"] == "phantom_viapoint" and result["policy"] == str(trained_policy)
    assert {"mujoco", "numpy", "python"} <= set(result["versions"])
    rows = result["rows"]
    assert rows[0]["name"] == "nominal" and rows[0]["params"]["shift_s"] == 0.0
    # shifts, all-joint gains, noise levels, each joint's gain; then the model errors that reach the
    # Phantom: mass (2 magnitudes x 2 signs), its joints' damping (1 x 2), torque (2 x 2), its gravity
    # compensation (2 x 2), delay (3); not its joints' friction (it has none), nor object errors
    assert len(rows) == 1 + 4 + 2 + 2 + 3 + 4 + 2 + 4 + 4 + 3
    assert [r["name"] for r in rows[-3:]] == ["delay 1 step", "delay 2 steps", "delay 4 steps"]
    assert all(r["trials"] == (2 if r["params"]["q_noise"] > 0 else 1) for r in rows)
    lines = out.strip().splitlines()
    assert any(line.startswith("nominal") and f"{rows[0]['successes']}/1" in line for line in lines)
    assert lines[-1] == f"wrote {trained_policy.parent / 'robustness.json'}"
    # the nominal row is what replay reports
    replay.main(["--policy", str(trained_policy)])
    replayed = capsys.readouterr().out
    assert f"cost {rows[0]['median_cost']:.6g}" in replayed
    custom = tmp_path / "r.json"
    assert rb.main(["--policy", str(trained_policy), "--trials", "1", "--out", str(custom)]) == 0
    assert json.loads(custom.read_text())["trials"] == 1


def test_shifts_round_to_whole_control_steps():
    """At dt = 4 ms, 10 ms is 2.5 control steps: the default shifts are the nearest whole steps
    (halves away from zero), named by the shift they make, and the default set runs."""
    from examples.planar_dwell import make_task
    from pi2jax.learner import iteration as it

    task = make_task(duration=0.6)
    dt = task.spec.dmp.dt
    assert dt == 0.004
    arrays = tuple(np.asarray(x, float) for x in it.plan(task, task.theta0))
    ps = [p for p in rb.default_perturbations(task.info.joint_names, trials=1, dt=dt) if p.shift_s]
    assert [p.name for p in ps] == ["shift -20 ms", "shift -12 ms", "shift +12 ms", "shift +20 ms"]
    assert [rb.shift_steps(p.shift_s, dt) for p in ps] == [-5, -3, 3, 5]
    assert rb.nearest_steps(0.010, 0.002) == 5 and rb.nearest_steps(-0.003, 0.002) == -2
    rows = rb.evaluate(task, arrays, trials=1)  # the default set, as the command line runs it
    assert [r["name"] for r in rows[:5]] == ["nominal", *(p.name for p in ps)]
    assert rows[3]["params"]["shift_s"] == pytest.approx(0.012)
    assert all(np.isfinite(r["median_cost"]) for r in rows)
    late = rb.perturbed(task, arrays, ps[2])
    np.testing.assert_array_equal(late[0][3:], arrays[0][:-3])
    # a coarse step: shifts that round to the same steps, or to none, are left out
    coarse = rb.default_perturbations(("a",), trials=1, dt=0.02)
    assert [p.name for p in coarse if p.shift_s] == ["shift -20 ms", "shift +20 ms"]
    assert not [p for p in rb.default_perturbations(("a",), trials=1, dt=0.05) if p.shift_s]


def _simulate_with_errors(task, q_d, qd_d, kp, kd, mass, torque, delay) -> dict:
    """The reference of a model error in the replay, written out by hand: every body's mass and
    inertia times ``mass`` (its gravity compensation, the nominal mass's), each controlled joint's motor gear and force range times ``torque``,
    each commanded torque applied ``delay`` steps late (the first one until then)."""
    import mujoco

    from pi2jax.physics.model_source import open_model

    w = task.spec.wiring
    m = open_model(task.info.model_file)
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:] = np.asarray(task.data.qpos, float), np.asarray(task.data.qvel, float)
    mujoco.mj_forward(m, d)
    m.body_mass[:] *= mass
    m.body_inertia[:] *= mass
    m.body_gravcomp[:] /= mass  # the gravity compensation stays the nominal model's
    joints = [int(m.dof_jntid[i]) for i in w.dof_idx]
    for a, j in zip(w.act_idx, joints):
        m.actuator_gear[a, 0] *= torque
        m.jnt_actfrcrange[j] *= torque
    qi, di, ai = list(w.qpos_idx), list(w.dof_idx), list(w.act_idx)
    lim = np.asarray(task.hyper.tau_limit, float)
    q_out, commands = [], []
    for i in range(q_d.shape[0]):
        q, qdot = d.qpos[qi].copy(), d.qvel[di]
        commands.append(np.clip(-kp[i] * (q - q_d[i]) - kd[i] * (qdot - qd_d[i]), -lim, lim))
        q_out.append(q)
        d.ctrl[ai] = commands[max(i - delay, 0)]
        mujoco.mj_step(m, d)
    return {"q": np.array(q_out), "torque": np.array(commands)}


def test_model_errors_in_the_replay_follow_the_hand_written_reference(phantom_task, initial_arrays):
    from pi2jax.physics import model_errors as me

    layout = me.Layout.of(phantom_task.model, phantom_task.spec.wiring)
    nominal = me.fixed(layout, "delay", 0)
    _assert_same(replay.simulate_in_c(phantom_task, *initial_arrays, errors=nominal),
                 _simulate_before(phantom_task, *initial_arrays))
    errors = me.fixed(layout, "mass", 0.3)._replace(torque=np.full(3, 0.8), delay=np.int32(2))
    rec = replay.simulate_in_c(phantom_task, *initial_arrays, errors=errors)
    ref = _simulate_with_errors(phantom_task, *initial_arrays, mass=1.3, torque=0.8, delay=2)
    np.testing.assert_array_equal(rec["q"], ref["q"])
    np.testing.assert_array_equal(rec["torque"], ref["torque"])


def test_model_error_perturbations_reach_what_each_task_has():
    from pi2jax.tasks import make_task

    def kinds(name):
        return {p.error_kind for p in rb.model_error_perturbations(make_task(name))}

    assert kinds("phantom_viapoint") == {"mass", "joint_damping", "torque", "gravity", "delay"}
    assert {"object_friction", "object_damping"} <= kinds("cbi_door")
    assert "gravity" in kinds("kuka_viapoint")
    from examples.planar_dwell import make_task as dwell  # no gravity compensation

    assert {p.error_kind for p in rb.model_error_perturbations(dwell())} == {
        "mass", "joint_damping", "torque", "delay"}
    names = [p.name for p in rb.model_error_perturbations()]
    assert "mass -20%" in names and "object_friction +30%" in names and "delay 1 step" in names


def test_several_policies_pool_their_successes(trained_policy, tmp_path, capsys):
    out = tmp_path / "pooled.json"
    code = rb.main(["--policy", str(trained_policy), str(trained_policy), "--trials", "1",
                    "--out", str(out)])
    assert code == 0, capsys.readouterr().err
    result = json.loads(out.read_text())
    one = result["per_policy"][0]["rows"]
    assert result["policy"] == [str(trained_policy)] * 2 and len(result["per_policy"]) == 2
    for pooled, row in zip(result["rows"], one):
        assert pooled["name"] == row["name"] and pooled["trials"] == 2 * row["trials"]
        if row["successes"] is not None:
            assert pooled["successes"] == 2 * row["successes"]
            assert pooled["policies_succeeding"] == 2 * (row["successes"] == row["trials"])
    assert "2 policies" in capsys.readouterr().out
