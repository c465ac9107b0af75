"""Experiment 2 (Section 5.1.2): the 6-DOF KUKA LWR passes an end-effector via-point.

Cost (Eqs. 23, 25): r_t = W_gain sum_i K_P,i + W_acc ||xdd_ee|| + W_via delta(t - 0.5) ||x_ee - [0.7, 0.3, 0.1]||,
W_via = 2000, W_gain = W_acc = 1/N. 1.0 s at 500 Hz (N = 500); minimum-jerk joint trajectories between
the model's "start" and "goal" keyframes; gains start at [60, 60, 60, 60, 25, 6] Nm/rad; 100 updates of 4
new roll-outs, plus (our choice) the 2 best of the previous update reused, K = 6.

Gravity: the feed-forward term T_ff of Eq. 20 is the model's gravity torque times
``gravity_compensation`` (1 = a perfect gravity model, 0 = the PD law alone holds the arm up), applied
by MuJoCo as ``gravcomp`` on every moving body. REPRODUCTION.md gives the measurements behind the
default.
"""

from __future__ import annotations

import re
from pathlib import Path

import jax.numpy as jnp
import mujoco
import numpy as np

from pi2jax.maths import dmp
from pi2jax.learner.display import ViaPoints
from pi2jax.physics.robot_files import robot_path
from pi2jax.learner.task import Task
from pi2jax.tasks import build, joint_limits, mjcf
from pi2jax.tasks.costs import end_effector_acceleration

JOINTS = ("GA1", "GA2", "GA3", "GA4", "GA5", "GA6")
VIA_POINT = (0.7, 0.3, 0.1)  # m, world frame
VIA_TIME = 0.5  # s
INITIAL_GAINS = (60.0, 60.0, 60.0, 60.0, 25.0, 6.0)  # Nm/rad

# Choices where the paper is silent (REPRODUCTION.md):
K_MIN, K_MAX = 40.0, 300.0  # Nm/rad; K_min chosen on held-out seeds (docs/sweeps.md)
SIGMA2_TRAJ, SIGMA2_GAIN, GAMMA = 200.0, 1600.0, 0.95  # chosen on held-out seeds (docs/sweeps.md)
GRAVITY_COMPENSATION = 1.0  # fraction of the model's gravity torque fed forward (T_ff of Eq. 20)


def model_with_gravity_compensation(fraction: float, xml=None) -> str:
    """The KUKA model (a path, or MJCF text) with ``gravcomp = fraction`` on every moving body: the
    source itself when it already says so, else its MJCF text with each body's gravcomp attribute
    rewritten (every other number kept exactly as written)."""
    from pi2jax.physics.model_source import is_xml_text, open_model, open_spec

    xml = str(xml or robot_path("kuka_lwr.xml"))
    if not (np.isfinite(fraction) and 0.0 <= fraction <= 1.0):
        raise ValueError(f"kuka_viapoint: gravity_compensation must be in [0, 1], got {fraction}")
    if np.all(open_model(xml).body_gravcomp[1:] == fraction):
        return xml
    text = xml if is_xml_text(xml) else Path(xml).read_text()
    edited = re.sub(r'(<body\b[^>]*?\s)gravcomp="[^"]*"', rf'\g<1>gravcomp="{float(fraction)!r}"',
                    text)  # the attribute of body elements only, not comments or actuatorgravcomp
    if np.all(open_model(edited).body_gravcomp[1:] == fraction):
        return edited
    spec = open_spec(xml)  # bodies without a gravcomp attribute: MuJoCo writes the model anew
    for body in spec.bodies[1:]:
        body.gravcomp = fraction
    return spec.to_xml()


def _pose_numbers(xml, goal) -> dict:
    """Joint ranges (D,) [rad] and the end-effector position (3,) [m] at the goal pose (summary)."""
    from pi2jax.physics.model_source import open_model

    m = open_model(xml)
    d = mujoco.MjData(m)
    ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j) for j in JOINTS]
    d.qpos[[int(m.jnt_qposadr[j]) for j in ids]] = goal
    mujoco.mj_forward(m, d)
    ee = d.site_xpos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "ee")].copy()
    return {"q_lo": m.jnt_range[ids, 0], "q_hi": m.jnt_range[ids, 1], "goal_ee": ee}


def cost(record, plan, c, dt):
    """Per-step cost terms (N,) of Eqs. 23 and 25; no terminal cost."""
    n = record.q.shape[0]
    x = record.sites[:, 0]
    err = jnp.linalg.norm(x[c["via_step"]] - c["via_point"])
    via = jnp.zeros((n,), x.dtype).at[c["via_step"]].set(c["w_via"] * err)
    gain = c["w_gain"] * jnp.sum(plan.kp, axis=1)
    acc = c["w_acc"] * jnp.linalg.norm(end_effector_acceleration(x, dt), axis=1)
    return {"via": via, "gain": gain, "acc": acc}, {}


def summary(evaluation, hyper, dt) -> dict:
    """Distance to the via-point [m]; the end-effector's distance from its goal-pose position at the
    end [m]; the smallest distance of any joint from its limits over the motion [rad] and the time
    spent within joint_limits.LIMIT_MARGIN of one [s]; success (1/0): via-point within 1 cm and no
    joint on a limit; how many joints peak in the 0.25 s before the via-point, and how many stay within 10 % of
    K_min from 0.1 s after it to the end. Per joint: the time of its peak gain [s], its mean gain, its
    gain at the via-point time, and its mean gain just before the via-point (0.4-0.5 s) over its mean
    gain after it (0.6-1.0 s)."""
    c = hyper.cost
    x = np.asarray(evaluation.record.sites[:, 0])
    q = np.asarray(evaluation.record.q)
    via = int(c["via_step"])
    lo, hi = np.asarray(c["q_lo"]), np.asarray(c["q_hi"])
    out = {"via_distance_m": float(np.linalg.norm(x[via] - np.asarray(c["via_point"]))),
           "ee_goal_distance_m": float(np.linalg.norm(x[-1] - np.asarray(c["goal_ee"]))),
           "joint_limit_margin_rad": float(np.minimum(q - lo, hi - q).min()),
           "time_at_joint_limit_s": joint_limits.measures(q, lo, hi, dt)["time_at_joint_limit_s"]}
    out["success"] = float(out["via_distance_m"] < 0.01 and out["time_at_joint_limit_s"] == 0.0)
    kp = np.asarray(evaluation.plan.kp)
    t_via = via * dt
    peaks = np.argmax(kp, axis=0) * dt
    before = (peaks >= t_via - 0.25) & (peaks <= t_via)
    out["joints_peaking_0.25s_before_via"] = float(np.sum(before))
    late = kp[round((t_via + 0.1) / dt):]
    out["joints_at_kmin_0.1s_after_via"] = float(
        np.sum(np.max(late, axis=0) <= 1.1 * np.asarray(hyper.k_min)))
    for i, name in enumerate(JOINTS):
        out[f"kp_peak_time_{name}"] = float(np.argmax(kp[:, i]) * dt)
    for i, name in enumerate(JOINTS):
        out[f"kp_mean_{name}"] = float(np.mean(kp[:, i]))
    for i, name in enumerate(JOINTS):
        out[f"kp_at_via_{name}"] = float(kp[via, i])
    before, after = kp[round(0.4 / dt):round(0.5 / dt)], kp[round(0.6 / dt):]
    for i, name in enumerate(JOINTS):
        out[f"kp_before_over_after_{name}"] = float(np.mean(before[:, i]) / np.mean(after[:, i]))
    return out


def make_task(n_rollouts: int = 4, n_elite: int = 2, n_basis: int = 10, n_basis_gain: int = 10,
              noise_per_step: bool = False, sigma2_traj: float = SIGMA2_TRAJ,
              sigma2_gain: float = SIGMA2_GAIN, gamma: float = GAMMA,
              gravity_compensation: float = GRAVITY_COMPENSATION, k_min: float = K_MIN,
              xml=None) -> Task:
    """gravity_compensation: the fraction of the model's gravity torque fed forward, in [0, 1];
    k_min: K_min of every joint [Nm/rad] (initial gains below it start at it)."""
    dt, n = 0.002, 500
    xml = model_with_gravity_compensation(float(gravity_compensation), xml)
    start, goal = mjcf.keyframe(xml, "start", JOINTS), mjcf.keyframe(xml, "goal", JOINTS)
    via_step = round(VIA_TIME / dt)
    task = build.make(
        name="kuka_viapoint",
        model=build.Model(xml, JOINTS, sites=("ee",)),
        motion=build.Motion(dt, demo=np.asarray(dmp.minimum_jerk(start, goal, n, dt).q), n_basis=n_basis),
        gains=build.Gains(initial=tuple(max(float(k), float(k_min)) for k in INITIAL_GAINS),
                          k_min=float(k_min), k_max=K_MAX, n_basis=n_basis_gain),
        cost=build.Cost(cost, {"via_step": np.int32(via_step), "via_point": VIA_POINT, "w_via": 2000.0,
                               "w_gain": 1.0 / n, "w_acc": 1.0 / n, **_pose_numbers(xml, goal)},
                        components=("via", "gain", "acc"), summary_fn=summary),
        exploration=build.Exploration(sigma2_traj, sigma2_gain, gamma, n_rollouts, n_elite=n_elite,
                                      noise_per_step=noise_per_step),
    )
    return task.replace_info(snapshots=(0, 30), figures=("end_effector_paths", "gain_schedules", "trajectories"),
                             display=(ViaPoints(times=(via_step * dt,), positions=(VIA_POINT,)),))
