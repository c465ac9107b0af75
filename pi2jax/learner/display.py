"""What a task's figures show, declared by the task: via-points, an object, the success term.

A task lists these declarations in ``TaskInfo.display`` (display only: they recompile nothing).
:mod:`pi2jax.figures.plots` draws the task-specific parts of a run's figures from them alone. Each is a
small frozen dataclass of plain numbers and strings, hashable, checked when it is made (one-line
ValueErrors). This module imports NumPy only.

ViaPoints    when the movement must pass its via-points, and where: per joint or in task space
ObjectAngle  an object the task moves (a lever, a door): its qpos address, success threshold, the
             distance from rest that counts as moving, and the figure's texts
SuccessTerm  the cost component that is zero when the task is achieved
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["ObjectAngle", "SuccessTerm", "ViaPoints", "check"]


def _floats(name: str, values) -> tuple[float, ...]:
    out = tuple(float(v) for v in np.asarray(values, dtype=float).reshape(-1))
    if not all(math.isfinite(v) for v in out):
        raise ValueError(f"{name} must be finite, got {out}")
    return out


@dataclass(frozen=True)
class ViaPoints:
    """Via-points of the movement, for the figures: a vertical line at each time on every time
    panel; with ``joints`` and ``angles``, a circle on that joint's angle panel; with
    ``positions``, a circle on the end-effector paths.

    times: (V,) when [s]; joints: (V,) the index, among the D controlled joints, of the joint each
    via-point is for, or empty; angles: (V,) its angle there [rad], given with ``joints``;
    positions: (V, 3) task-space (end-effector) points [m], or empty; label: legend text of the
    time lines ("": "via-point" for one time, "via-point times" for more). Arrays are accepted
    and kept as tuples.
    """

    times: tuple[float, ...]
    joints: tuple[int, ...] = ()
    angles: tuple[float, ...] = ()
    positions: tuple[tuple[float, float, float], ...] = ()
    label: str = ""

    def __post_init__(self):
        times = _floats("ViaPoints.times", self.times)
        joints = tuple(int(j) for j in np.asarray(self.joints).reshape(-1))
        angles = _floats("ViaPoints.angles", self.angles)
        pos = np.asarray(self.positions, dtype=float)
        if not times:
            raise ValueError("ViaPoints.times must not be empty")
        if len(joints) != len(angles) or len(joints) not in (0, len(times)):
            raise ValueError(f"ViaPoints: joints and angles need one entry per time ({len(times)}),"
                             f" or none; got {len(joints)} joints and {len(angles)} angles")
        if any(j < 0 for j in joints):
            raise ValueError(f"ViaPoints.joints must be >= 0, got {joints}")
        if pos.size and pos.shape != (len(times), 3):
            raise ValueError(f"ViaPoints.positions must be (V, 3) with V = {len(times)} times, "
                             f"or empty; got shape {pos.shape}")
        positions = tuple(_floats("ViaPoints.positions", p) for p in pos.reshape(-1, 3))
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "joints", joints)
        object.__setattr__(self, "angles", angles)
        object.__setattr__(self, "positions", positions)
        object.__setattr__(self, "label", str(self.label))


@dataclass(frozen=True)
class ObjectAngle:
    """An object the task moves, seen through one qpos entry (the angle of a lever or a door).

    name: what it is, e.g. "lever" (legend: "lever moves (update 30)"); qpos_address: its index in
    the model's qpos; threshold: the angle of success [rad], drawn as a horizontal line; moves: the
    distance from rest [rad] from which the object counts as moving (its motion onset, marked on
    every time panel); ylabel, threshold_label: the object figure's y label and the threshold's
    legend text; increasing_only: only motion in the positive direction counts (a door that
    opens), else either way.
    """

    name: str
    qpos_address: int
    threshold: float
    moves: float
    ylabel: str = "angle [rad]"
    threshold_label: str = "success threshold"
    increasing_only: bool = False

    def __post_init__(self):
        if int(self.qpos_address) < 0:
            raise ValueError(f"ObjectAngle.qpos_address must be >= 0, got {self.qpos_address}")
        (threshold,) = _floats("ObjectAngle.threshold", [self.threshold])
        (moves,) = _floats("ObjectAngle.moves", [self.moves])
        if moves < 0:
            raise ValueError(f"ObjectAngle.moves must be >= 0, got {moves}")
        for field, value in (("name", str(self.name)), ("qpos_address", int(self.qpos_address)),
                             ("threshold", threshold), ("moves", moves),
                             ("ylabel", str(self.ylabel)),
                             ("threshold_label", str(self.threshold_label)),
                             ("increasing_only", bool(self.increasing_only))):
            object.__setattr__(self, field, value)

    def onset(self, angle) -> int | None:
        """The first step at which the angle (N,) [rad] is further than ``moves`` from its start
        (in the positive direction only, with increasing_only); None if it never is."""
        angle = np.asarray(angle, dtype=float)
        moved = angle - angle[0]
        steps = np.flatnonzero((moved if self.increasing_only else np.abs(moved)) > self.moves)
        return int(steps[0]) if steps.size else None


@dataclass(frozen=True)
class SuccessTerm:
    """The cost component (one of ``TaskInfo.components``) that is zero, or at most 1e-6, when
    the task is achieved: the learning curve marks each update achieved or not."""

    component: str

    def __post_init__(self):
        object.__setattr__(self, "component", str(self.component))


DECLARATIONS = (ViaPoints, ObjectAngle, SuccessTerm)


def check(declarations) -> tuple:
    """The declarations as a tuple, checked: each a :data:`DECLARATIONS` instance, at most one
    ObjectAngle and one SuccessTerm. ValueError (one line) otherwise."""
    out = tuple(declarations)
    bad = [type(d).__name__ for d in out if not isinstance(d, DECLARATIONS)]
    if bad:
        raise ValueError(f"TaskInfo.display takes ViaPoints, ObjectAngle, SuccessTerm; got {bad}")
    for kind in (ObjectAngle, SuccessTerm):
        if sum(isinstance(d, kind) for d in out) > 1:
            raise ValueError(f"TaskInfo.display holds at most one {kind.__name__}")
    return out
