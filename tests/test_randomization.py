"""Randomised roll-outs: each noisy roll-out draws its own model and actuator errors.

Checked: zero ranges are bit for bit the nominal task (MJX and the C engine); the draws are per
roll-out, reproducible from the key, exactly 1 where a range is 0, and the evaluation row is
nominal; the errors act alike in MJX, in the C engine and in the step-by-step C replay (the slow
reference); a new range runs the same compiled iteration; bad ranges are one-line errors.
"""

import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from pi2jax.base import error_spec
from pi2jax.learner import iteration as it
from pi2jax.learner import randomization as rz
from pi2jax.physics import model_errors as me

ALL_ROBOT = dict(mass=0.2, joint_damping=0.5, joint_friction=0.5, torque=0.1, delay=2)


def _equal(a, b) -> bool:
    return all(bool(jnp.array_equal(x, y, equal_nan=True))
               for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)))


def test_kinds_are_one_list():
    assert me.Ranges._fields == (*error_spec.KINDS, "shared")


def test_zero_ranges_are_the_nominal_task_bit_for_bit(phantom_task):
    key = jax.random.PRNGKey(3)
    state = it.init(phantom_task)
    zero = phantom_task.replace(hyper=phantom_task.hyper._replace(randomize=me.Ranges.of()))
    nominal = it.jit_iteration(phantom_task, state, key)
    assert _equal(it.jit_iteration(zero, state, key), nominal)
    errors = it.rollout_errors(zero, key, 4)
    assert _equal(errors, jax.tree.map(lambda x: jnp.broadcast_to(x, (5, *x.shape)),
                                       me.nominal(me.Layout.of(zero.model, zero.spec.wiring))))


def test_draws_are_per_rollout_reproducible_and_nominal_in_the_evaluation(phantom_task):
    task = rz.randomized(phantom_task, **ALL_ROBOT)
    key = jax.random.PRNGKey(7)
    errors = jax.device_get(it.rollout_errors(task, key, 4))
    again = jax.device_get(it.rollout_errors(task, key, 4))
    assert _equal(errors, again)
    other = jax.device_get(it.rollout_errors(task, jax.random.PRNGKey(8), 4))
    assert not np.array_equal(errors.mass, other.mass)
    for name in ("mass", "damping", "frictionloss", "torque"):
        x = getattr(errors, name)
        assert len({row.tobytes() for row in x[:4]}) == 4, name  # each roll-out its own
        np.testing.assert_array_equal(x[4], 1.0)  # the evaluation: nominal
    assert errors.delay[4] == 0 and set(errors.delay[:4].tolist()) <= {0, 1, 2}
    np.testing.assert_array_equal(errors.stiffness, 1.0)  # no object joints, no object range
    np.testing.assert_array_equal(errors.gravity, 1.0)
    lo, hi = 1 - 0.2, 1 + 0.2
    assert np.all((errors.mass >= lo) & (errors.mass <= hi))


def test_one_draw_per_update_is_shared_by_the_rollouts(phantom_task):
    task = rz.randomized(phantom_task, per="update", **ALL_ROBOT)
    key = jax.random.PRNGKey(7)
    shared = jax.device_get(it.rollout_errors(task, key, 4))
    own = jax.device_get(it.rollout_errors(rz.randomized(phantom_task, **ALL_ROBOT), key, 4))
    for name in ("mass", "damping", "torque", "delay"):
        x = getattr(shared, name)
        assert all(np.array_equal(x[0], row) for row in x[1:4]), name  # one draw for all K
        np.testing.assert_array_equal(x[0], getattr(own, name)[0])  # the per-roll-out run's first
        np.testing.assert_array_equal(x[4], 1 if name != "delay" else 0)  # the evaluation: nominal
    other = jax.device_get(it.rollout_errors(task, jax.random.PRNGKey(8), 4))
    assert not np.array_equal(other.mass[0], shared.mass[0])  # a new draw each update
    assert rz.half_widths(task)["per"] == "update"
    assert error_spec.canonical("per=update,mass=0.2") == "mass=0.2,per=update"
    assert error_spec.canonical("mass=0.2,per=rollout") == "mass=0.2"


def test_delays_cover_their_range():
    layout = me.Layout(2, 1, 1, (True,), (False,), (0,))
    ranges = me.Ranges.of(delay=3.0)
    keys = jax.random.split(jax.random.PRNGKey(0), 400)
    delays = jax.vmap(lambda k: me.draw(k, ranges, layout, 3).delay)(keys)
    assert set(np.asarray(delays).tolist()) == {0, 1, 2, 3}
    clipped = jax.vmap(lambda k: me.draw(k, ranges, layout, 1).delay)(keys)
    assert set(np.asarray(clipped).tolist()) == {0, 1}


def test_object_ranges_reach_the_other_joints_only():
    from pi2jax.tasks import make_task

    task = make_task("phantom_switch")
    ranges = me.Ranges.of(object_damping=0.3, object_friction=0.3, object_stiffness=0.3)
    layout = me.Layout.of(task.model, task.spec.wiring)
    e = jax.device_get(me.draw(jax.random.PRNGKey(1), ranges, layout, 0))
    controlled = np.asarray(layout.controlled_dofs)
    objects = np.asarray(layout.object_joints)
    assert objects.any() and controlled.any()
    np.testing.assert_array_equal(e.damping[controlled], 1.0)
    assert np.all(e.damping[~controlled] != 1.0) and np.all(e.frictionloss[~controlled] != 1.0)
    np.testing.assert_array_equal(e.stiffness[~objects], 1.0)
    assert np.all(e.stiffness[objects] != 1.0)


def test_mjx_and_mujoco_models_get_the_same_fields():
    """:func:`apply` (an ``mjx.Model``) and :func:`apply_to_mjmodel` (an ``MjModel``) scale the same
    fields by the same factors (the door: robot, door body and hinge)."""
    import mujoco
    from mujoco import mjx

    from pi2jax.tasks import make_task

    task = make_task("cbi_door")
    m = mujoco.MjModel.from_xml_path(task.info.model_file)
    w = task.spec.wiring
    ranges = me.Ranges.of(mass=0.2, joint_damping=0.3, object_damping=0.3, object_friction=0.3,
                          object_stiffness=0.3, torque=0.1)
    e = jax.device_get(me.draw(jax.random.PRNGKey(2), ranges, me.Layout.of(m, w), 0))
    a = me.apply(mjx.put_model(m), e, w)
    b = me.apply_to_mjmodel(m, e, w)
    for field in ("body_mass", "body_inertia", "body_gravcomp", "dof_damping", "dof_frictionloss",
                  "jnt_stiffness", "actuator_gear", "jnt_actfrcrange"):
        np.testing.assert_allclose(np.asarray(getattr(a, field)), getattr(b, field), rtol=1e-6,
                                   err_msg=field)
    assert not np.array_equal(b.dof_frictionloss, m.dof_frictionloss)
    np.testing.assert_array_equal(m.body_mass, mujoco.MjModel.from_xml_path(task.info.model_file).body_mass)


def test_mjx_rollout_with_errors_follows_the_step_by_step_c_replay(phantom_task):
    """One roll-out's masses, damping, torque factors and a one-step delay in MJX against the same
    errors in the C replay (``mj_step`` one step at a time, the slow reference): the two agree 20
    times more closely than the errors move the arm. (A longer delay makes the stiff Phantom ring,
    and the engines' float32 and float64 roundings part faster.)"""
    from pi2jax import replay

    task = rz.randomized(phantom_task, **ALL_ROBOT)
    errors = jax.tree.map(lambda x: x[0], it.rollout_errors(task, jax.random.PRNGKey(11), 4))
    errors = errors._replace(delay=jnp.asarray(1, jnp.int32))
    p, record, _, _ = jax.jit(it.roll_out)(task, task.theta0, errors)
    plan = [np.asarray(x, float) for x in p]
    rec = replay.simulate_in_c(task, *plan, errors=jax.device_get(errors))
    nominal = replay.simulate_in_c(task, *plan)
    gap = np.abs(rec["q"] - np.asarray(record.q)).max()
    effect = np.abs(nominal["q"] - rec["q"]).max()
    assert gap < 1e-5 and effect > 20 * gap, (gap, effect)
    np.testing.assert_allclose(rec["sites"], np.asarray(record.sites), atol=1e-5)
    # the torque recorded is the one commanded (the one applied is a step older)
    pd = -plan[2] * (rec["q"] - plan[0]) - plan[3] * (rec["qdot"] - plan[1])
    lim = np.asarray(task.hyper.tau_limit)
    np.testing.assert_allclose(rec["torque"], np.clip(pd, -lim, lim))
    np.testing.assert_allclose(np.asarray(record.torque), rec["torque"], atol=1e-2)


def test_a_new_range_runs_the_same_compiled_iteration(phantom_task):
    task = rz.randomized(phantom_task, **ALL_ROBOT)
    state, key = it.init(task), jax.random.PRNGKey(0)
    it.jit_iteration(task, state, key)
    size = it.jit_iteration._cache_size()
    wider = task.with_hyper(randomize=me.Ranges.of(mass=0.1, torque=0.2, delay=1))
    _, metrics = it.jit_iteration(wider, state, key)
    assert it.jit_iteration._cache_size() == size
    assert np.all(np.isfinite(np.asarray(metrics.rollout_costs)))


@pytest.mark.slow
def test_the_c_engine_runs_the_same_errors_as_mjx(phantom_task):
    """A randomised update in MuJoCo's C engine (a model per roll-out) against MJX: the same
    errors, the same roll-out costs to float32 rounding; zero ranges: the C engine's nominal
    update bit for bit."""
    from pi2jax.engines import use_engine

    robot = {k: v for k, v in ALL_ROBOT.items() if k != "delay"}
    key, state = jax.random.PRNGKey(5), it.init(phantom_task)
    mjx_task = rz.randomized(phantom_task, **robot)
    c_task = rz.randomized(use_engine(phantom_task, "mujoco"), **robot)
    _, m_mjx = it.jit_iteration(mjx_task, state, key)
    _, m_c = it.jit_iteration(c_task, state, key)
    np.testing.assert_allclose(np.asarray(m_c.rollout_costs), np.asarray(m_mjx.rollout_costs),
                               rtol=2e-3)
    nominal = use_engine(phantom_task, "mujoco")
    zero = nominal.replace(hyper=nominal.hyper._replace(randomize=me.Ranges.of()))
    assert _equal(it.jit_iteration(zero, state, key), it.jit_iteration(nominal, state, key))


def test_bad_ranges_are_one_line_errors(phantom_task):
    from pi2jax.engines import use_engine

    cases = [
        (dict(mass=1.0), "in [0, 1)"),
        (dict(mass=-0.1), "in [0, 1)"),
        (dict(torque=float("nan")), "in [0, 1)"),
        (dict(delay=1.5), "whole number of control steps"),
        (dict(delay=51), "whole number of control steps"),
        (dict(masses=0.1), "no model error 'masses'"),
    ]
    for ranges, message in cases:
        with pytest.raises(ValueError, match=re.escape(message)) as err:
            rz.randomized(phantom_task, **ranges)
        assert "\n" not in str(err.value)
    with pytest.raises(ValueError, match="cannot delay the PD law"):
        rz.randomized(use_engine(phantom_task, "mujoco"), delay=1)
    from examples.planar_dwell import make_task as dwell

    with pytest.raises(ValueError, match="feeds nothing forward"):
        rz.randomized(dwell(), gravity=0.1)
    task = rz.randomized(phantom_task, mass=0.1)
    with pytest.raises(ValueError, match=r"hyper.randomize.mass must be in \[0, 1\)"):
        task.with_hyper(randomize=me.Ranges.of(mass=1.5))
    assert rz.half_widths(task) == {"mass": pytest.approx(0.1)}
    assert rz.half_widths(rz.randomized(task)) == {}


def test_the_text_of_a_randomisation():
    assert error_spec.canonical(" delay=2, mass=0.2 ") == "mass=0.2,delay=2"
    assert error_spec.canonical("none") == error_spec.canonical("") == "none"
    assert error_spec.canonical("mass=0,torque=0.1") == "torque=0.1"
    for bad, message in [("mass", "is not KIND=VALUE"), ("mass=0.1,mass=0.2", "given twice"),
                         ("mass=x", "must be a number"), ("speed=1", "no model error 'speed'"),
                         ("mass=0.1,per=batch", "per must be one of rollout, update")]:
        with pytest.raises(ValueError, match=message):
            error_spec.parse(bad)


@pytest.mark.slow
def test_the_command_line_trains_records_and_resumes_a_randomised_run(tmp_path, capsys):
    """``--randomize``: the run's config records the canonical text, a resume continues it bit for
    bit (the draws come from the update's key) and refuses another randomisation."""
    import csv
    import json

    from pi2jax import train
    from pi2jax.files import checkpoint

    def history(d):
        with open(d / "history.csv") as f:
            return [{k: v for k, v in r.items() if k != "wall_s"} for r in csv.DictReader(f)]

    task = "examples.planar_dwell:make_task"
    common = ["--task", task, "--seed", "2", "--no-plots", "--randomize", "delay=1, mass=0.3"]
    straight, split, plain = tmp_path / "straight", tmp_path / "split", tmp_path / "plain"
    assert train.main([*common, "--updates", "4", "--out", str(straight)]) == 0
    assert train.main([*common, "--updates", "2", "--out", str(split)]) == 0
    assert train.main(["--task", task, "--seed", "2", "--no-plots", "--updates", "4",
                       "--out", str(plain)]) == 0
    assert "randomised roll-outs (mass=0.3,delay=1)" in capsys.readouterr().err
    meta = checkpoint.read_meta(split)
    assert meta["config"]["randomize"] == "mass=0.3,delay=1"
    assert train.main(["--resume", str(split), "--task", task, "--updates", "4", "--no-plots"]) == 0
    assert history(split) == history(straight)
    rows, nominal = history(straight), history(plain)
    assert rows[0]["cost"] == nominal[0]["cost"]  # the evaluation roll-out is nominal
    assert rows[-1]["cost"] != nominal[-1]["cost"]  # the noisy ones were not
    capsys.readouterr()
    assert train.main(["--resume", str(split), "--task", task, "--updates", "5",
                       "--randomize", "mass=0.2"]) == 2
    err = capsys.readouterr().err.strip()
    assert "holds a run with randomize = 'mass=0.3,delay=1', not 'mass=0.2'" in err
    assert len(err.splitlines()) == 1
    with pytest.raises(SystemExit) as exit_:
        train.main(["--task", task, "--randomize", "mass=2", "--out", str(tmp_path / "x")])
    assert exit_.value.code == 2
    assert "mass is a relative half-width and must be in [0, 1)" in capsys.readouterr().err
    assert json.loads((straight / "summary.json").read_text())["cost_final"] > 0


def test_several_models_per_sample_weigh_it_by_its_mean_cost(phantom_task):
    """models=M: each sample runs in M models (K M rows, sample-major), and the update sees its
    mean cost over them: with no error, the M rows are the nominal roll-out, so the update is the
    nominal one; the draws are M per update, shared by the samples with per=update."""
    key, state = jax.random.PRNGKey(3), it.init(phantom_task)
    four = phantom_task.replace(spec=phantom_task.spec.replace(n_models=4),
                                hyper=phantom_task.hyper._replace(randomize=me.Ranges.of()))
    _, nominal = it.jit_iteration(phantom_task, state, key)
    _, metrics = it.jit_iteration(four, state, key)
    np.testing.assert_allclose(np.asarray(metrics.rollout_costs), np.asarray(nominal.rollout_costs),
                               rtol=1e-6)
    # the evaluation row, last, is nominal (a batch of 17 rows rounds a little apart from one of 5)
    np.testing.assert_allclose(float(metrics.cost), float(nominal.cost), rtol=1e-5)
    task = rz.randomized(phantom_task, per="update", models=4, mass=0.2)
    assert task.spec.n_models == 4 and rz.half_widths(task)["models"] == 4
    errors = jax.device_get(it.rollout_errors(task, key, 4, 4))
    by_sample = errors.mass[:16].reshape(4, 4, -1)
    assert all(np.array_equal(by_sample[0], by_sample[k]) for k in range(1, 4))  # shared
    assert len({row.tobytes() for row in by_sample[0]}) == 4  # four models
    np.testing.assert_array_equal(errors.mass[16], 1.0)
