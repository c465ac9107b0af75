"""The KUKA task's gravity feed-forward (Eq. 20's T_ff) and its physical-sanity summary."""

from __future__ import annotations

import numpy as np
import pytest

from pi2jax.physics.model_source import open_model
from pi2jax.physics.robot_files import robot_path
from pi2jax.tasks import kuka_viapoint


def test_the_default_model_is_the_file_with_gravity_fed_forward_in_full():
    xml = kuka_viapoint.model_with_gravity_compensation(1.0)
    assert xml == str(robot_path("kuka_lwr.xml"))
    assert np.all(open_model(xml).body_gravcomp[1:] == 1.0)


@pytest.mark.parametrize("fraction", [0.0, 0.9])
def test_another_fraction_changes_gravcomp_and_nothing_else(fraction):
    base = open_model(str(robot_path("kuka_lwr.xml")))
    m = open_model(kuka_viapoint.model_with_gravity_compensation(fraction))
    assert np.all(m.body_gravcomp[1:] == fraction)
    for field in ("body_mass", "body_inertia", "body_pos", "body_quat", "jnt_range", "dof_damping",
                  "dof_armature", "actuator_ctrlrange"):
        np.testing.assert_array_equal(getattr(m, field), getattr(base, field), err_msg=field)


@pytest.mark.parametrize("fraction", [-0.1, 1.5, float("nan")])
def test_a_fraction_outside_0_1_is_a_one_line_error(fraction):
    with pytest.raises(ValueError, match="gravity_compensation must be in") as err:
        kuka_viapoint.model_with_gravity_compensation(fraction)
    assert "\n" not in str(err.value)


def test_the_summary_sees_a_joint_resting_on_its_limit():
    """A record whose GA2 sits on its lower limit for 0.1 s: limit time and success say so."""
    from types import SimpleNamespace

    task = kuka_viapoint.make_task()
    c, n, dt = task.hyper.cost, task.spec.dmp.n_steps, task.spec.dmp.dt
    q = np.tile(np.asarray(task.hyper.goal), (n, 1))
    sites = np.tile(np.asarray(c["goal_ee"]), (n, 1, 1))
    sites[int(c["via_step"]), 0] = np.asarray(c["via_point"])
    kp = np.full((n, 6), 10.0)
    ev = SimpleNamespace(record=SimpleNamespace(q=q, sites=sites), plan=SimpleNamespace(kp=kp))
    ok = kuka_viapoint.summary(ev, task.hyper, dt)
    assert ok["success"] == 1.0 and ok["time_at_joint_limit_s"] == 0.0
    assert ok["ee_goal_distance_m"] < 1e-6 and ok["via_distance_m"] < 1e-6
    q[-50:, 1] = float(c["q_lo"][1])
    bad = kuka_viapoint.summary(ev, task.hyper, dt)
    assert bad["success"] == 0.0
    assert bad["time_at_joint_limit_s"] == pytest.approx(50 * dt)
    assert bad["joint_limit_margin_rad"] == pytest.approx(0.0, abs=1e-6)
