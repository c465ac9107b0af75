"""Every task's joints inside their ranges: what a summary reports, and what success requires.

The paper's costs say nothing of joint limits; a robot's joints have them. Every task built by
:func:`pi2jax.tasks.build.make` reports, for its noiseless evaluation (and for a replay in C):

- ``joint_limit_excess_rad``: how far any controlled joint went past its range [rad], 0 inside;
- ``time_at_joint_limit_s``: how long any joint was within :data:`LIMIT_MARGIN` of a limit, or
  past it [s].

and its ``success`` (where the task has one) also requires ``joint_limit_excess_rad`` to be at most
:data:`LIMIT_TOLERANCE`: a motion that only succeeds by driving a joint through its stop fails.
Joints without a range (``limited="false"``) are never at a limit.
"""

from __future__ import annotations

import numpy as np

LIMIT_MARGIN = 0.01  # rad: closer than this to a joint limit counts as being at it
LIMIT_TOLERANCE = 0.01  # rad: further past a limit than this fails the task's success


def ranges(m, qpos_idx) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) (D,) [rad] of the joints at ``qpos_idx`` of MjModel ``m``; -inf, inf where a
    joint has no range."""
    joint_of = {int(m.jnt_qposadr[j]): j for j in range(m.njnt)}
    lo, hi = [], []
    for adr in qpos_idx:
        j = joint_of[int(adr)]
        limited = bool(m.jnt_limited[j])
        lo.append(float(m.jnt_range[j, 0]) if limited else -np.inf)
        hi.append(float(m.jnt_range[j, 1]) if limited else np.inf)
    return np.asarray(lo), np.asarray(hi)


def measures(q, lo, hi, dt: float) -> dict:
    """``joint_limit_excess_rad`` and ``time_at_joint_limit_s`` of joint angles q: (N, D)."""
    q = np.asarray(q, float)
    margin = np.minimum(q - lo, hi - q).min(axis=1)  # (N,): < 0 past a limit
    return {"joint_limit_excess_rad": float(max(0.0, -margin.min())),
            "time_at_joint_limit_s": float(np.sum(margin < LIMIT_MARGIN) * dt)}


class WithJointLimits:
    """A task's summary function, plus the joint-limit measures; its success (when it has one)
    also requires the joints inside their ranges within LIMIT_TOLERANCE. Called as the task's
    ``summary_fn(evaluation, hyper, dt)``; ``inner`` None: the measures alone."""

    def __init__(self, inner, lo, hi):
        self.inner, self.lo, self.hi = inner, np.asarray(lo, float), np.asarray(hi, float)

    def __call__(self, evaluation, hyper, dt) -> dict:
        out = dict(self.inner(evaluation, hyper, dt)) if self.inner is not None else {}
        limits = measures(evaluation.record.q, self.lo, self.hi, dt)
        for k, v in limits.items():
            out.setdefault(k, v)  # a task's own (stricter) reading of the same name is kept
        if "success" in out:
            inside = limits["joint_limit_excess_rad"] <= LIMIT_TOLERANCE
            out["success"] = float(bool(out["success"]) and inside)
        return out
