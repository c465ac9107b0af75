"""Experiment 3 (Section 5.2.1): the Phantom flips a light switch.

The trajectory is a kinesthetic-style demonstration, low-pass filtered with a Butterworth filter
(tasks/switch_demo.py), fitted by DMPs with 20 basis functions per DOF. Only the gain schedules are
learned, as in the paper. Gains start at, and are bounded below by, [0.2, 0.5, 0.3] Nm/rad, too low to
flip the switch. Cost: terminal phi = 0 if the lever ends past its threshold angle, else 500;
r_t = (1/N) sum_i K_P,i. K = 4 new + 4 elite roll-outs per update.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from pi2jax.learner.display import ObjectAngle, SuccessTerm
from pi2jax.physics.robot_files import robot_path
from pi2jax.learner.task import Task
from pi2jax.tasks import build, mjcf
from pi2jax.tasks.switch_demo import filtered_demonstration

JOINTS = ("SR", "SFE", "EB")
K_MIN = (0.2, 0.5, 0.3)  # Nm/rad: the paper's start and minimum gains
LEVER_MOVES = 0.02  # rad: the lever counts as moving (touched and pushed) this far from rest

# Choices where the paper is silent or gives numbers for another basis (REPRODUCTION.md):
K_MAX = 30.0
SIGMA2_TRAJ = 0.0  # the paper learns the gains only
SIGMA2_GAIN, GAMMA = 1.0, 0.98  # the paper: 1e-4 gamma^n, gamma = 0.98; ours kept by the held-out sweep (docs/sweeps.md)


def cost(record, plan, c, dt):
    """Gain cost per step (N,) and the boolean terminal cost of the switch: 0 when the lever ends
    ``margin`` past its threshold angle, else w_switch."""
    lever = record.qpos[:, c["switch_qpos"]]
    flipped = lever[-1] > c["threshold"] + c["margin"]
    terminal = {"switch": jnp.where(flipped, 0.0, c["w_switch"]).astype(lever.dtype)}
    return {"gain": c["w_gain"] * jnp.sum(plan.kp, axis=1)}, terminal


def summary(evaluation, hyper, dt) -> dict:
    """Whether the lever ends past its threshold (success, 1/0), its final angle and its margin over
    the threshold [rad], when it starts to move (LEVER_MOVES from rest) [s], the EB gain's peak time [s]
    and the mean gain [Nm/rad]."""
    c = hyper.cost
    lever = np.asarray(evaluation.record.qpos)[:, int(c["switch_qpos"])]
    kp = np.asarray(evaluation.plan.kp)
    moving = np.flatnonzero(np.abs(lever - lever[0]) > LEVER_MOVES)
    flipped = float(lever[-1] > float(c["threshold"]))
    return {"switch_flipped": flipped, "success": flipped, "switch_angle_final": float(lever[-1]),
            "switch_margin_rad": float(lever[-1] - float(c["threshold"])),
            "lever_moves_at_s": float(moving[0] * dt) if moving.size else float("nan"),
            "kp_peak_time_EB_s": float(np.argmax(kp[:, 2]) * dt), "kp_mean": float(np.mean(kp))}


def make_task(n_rollouts: int = 4, n_elite: int = 4, n_basis: int = 20, n_basis_gain: int = 20,
              noise_per_step: bool = False, sigma2_traj: float = SIGMA2_TRAJ,
              sigma2_gain: float = SIGMA2_GAIN, gamma: float = GAMMA, margin: float = 0.0,
              xml=None) -> Task:
    """margin [rad]: the cost counts the switch as flipped only this far past its threshold (the
    success measure of the summary does not change)."""
    dt = 0.002
    xml = str(xml or robot_path("phantom_switch.xml"))
    demo = filtered_demonstration(dt=dt)
    n = demo.shape[0]
    switch_qpos = mjcf.joint_qpos_index(xml, "switch")
    threshold = float(mjcf.custom_numeric(xml, "switch_threshold")[0])
    task = build.make(
        name="phantom_switch",
        model=build.Model(xml, JOINTS, sites=("ee",)),
        motion=build.Motion(dt, demo=demo, n_basis=n_basis),
        gains=build.Gains(initial=K_MIN, k_min=K_MIN, k_max=K_MAX, n_basis=n_basis_gain),
        cost=build.Cost(cost, {"switch_qpos": np.int32(switch_qpos), "threshold": threshold,
                               "margin": margin, "w_switch": 500.0, "w_gain": 1.0 / n},
                        components=("gain", "switch"), summary_fn=summary),
        exploration=build.Exploration(sigma2_traj, sigma2_gain, gamma, n_rollouts, n_elite=n_elite,
                                      noise_per_step=noise_per_step),
    )
    lever = ObjectAngle("lever", switch_qpos, threshold, LEVER_MOVES, ylabel="lever angle [rad]",
                        threshold_label="switch threshold")
    return task.replace_info(snapshots=(0, 4, 30), figures=("gain_schedules", "trajectories", "object_angle"),
                             display=(lever, SuccessTerm("switch")))
