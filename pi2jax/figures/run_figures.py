"""The figures of a training run (``python -m pi2jax.train``): which of :mod:`pi2jax.figures.plots`'
figures a task's run gets, drawn from its history rows, its snapshots and what the task declares
in ``info.display`` (:mod:`pi2jax.learner.display`). Imports no task and reads no cost parameter.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pi2jax.figures.plots import Figure  # matplotlib stays in the figures layer

from pi2jax.figures.plots import (Snapshot, end_effector_paths, gain_schedules, learning_curve,
                                  learning_curve_seeds, object_angle, trajectories)
from pi2jax.learner.display import ObjectAngle, SuccessTerm, ViaPoints


def write_run_figures(out, dirs, task, rows, snapshots, seeds) -> dict[Path, Figure]:
    """The figures of a run of S = len(dirs) learners. One learner: its figures in ``out``
    (:func:`write_figures`). S learners: the median and interquartile learning curve in ``out``,
    and each learner's figures in its own directory. rows: (S,) lists of history rows;
    snapshots: (S,) dicts {update: snapshot}; seeds: (S,). Returns {path: saved figure}."""
    if len(dirs) == 1:
        return write_figures(out, task, rows[0], snapshots[0])
    n = min(len(r) for r in rows)
    costs = np.array([[row["cost"] for row in r[:n]] for r in rows])
    path = Path(out) / "learning_curve.png"
    figs = {path: learning_curve_seeds(np.arange(n), costs, path, title=task.info.name,
                                       seeds=seeds)}
    for d, r, snaps in zip(dirs, rows, snapshots):
        figs.update(write_figures(d, task, r, snaps))
    return figs


def write_figures(out, task, rows, snapshots) -> dict[Path, Figure]:
    """One learner's figures in ``out``: the learning curve of its history rows and, per
    ``info.figures``, the figures of its snapshots {update: :func:`pi2jax.files.recorder.snapshot`}
    ("q", "q_d", "kp" (N, D), "sites" (N, n_sites, 3), "qpos" (N, nq), the last optional).
    What they show of the task comes from ``info.display`` (:mod:`pi2jax.learner.display`): the via-points,
    the object whose angle ``object_angle.png`` draws (only if declared, and only from snapshots
    with "qpos") and the success term of the learning curve. Returns {path: saved figure}."""
    out = Path(out)
    spec, info, dt = task.spec, task.info, task.spec.dmp.dt
    history = {k: np.array([r[k] for r in rows]) for k in rows[0]}
    figs = {}
    path = out / "learning_curve.png"
    figs[path] = learning_curve(history, path, components=info.components, title=info.name,
                                success=_success_column(info, history))
    t = np.arange(spec.dmp.n_steps) * dt
    ups = sorted(snapshots)
    styles = _snapshot_styles(ups)
    snaps = [Snapshot(f"update {u}", snapshots[u]["q"], snapshots[u]["q_d"],
                      snapshots[u]["kp"], styles[u]) for u in ups]
    vias = _declared(info, ViaPoints)
    obj = next(iter(_declared(info, ObjectAngle)), None)
    angles = _object_angles(obj, snapshots) if obj else {}
    onsets = _onset_marks(obj, angles, styles, dt) if obj else []
    marks = _via_marks(vias) + onsets[-1:]  # the joint panels: the last snapshot's onset alone
    if "trajectories" in info.figures:
        path = out / "trajectories.png"
        figs[path] = trajectories(t, snaps, path, joint_names=info.joint_names,
                                  via_points=_joint_via_points(vias), title=info.name,
                                  marks=marks, limits=_joint_limits(task))
    if "gain_schedules" in info.figures:
        path = out / "gain_schedules.png"
        figs[path] = gain_schedules(t, snaps, path, joint_names=info.joint_names,
                                    title=info.name, marks=marks)
    if "end_effector_paths" in info.figures:
        paths = [(f"update {u}", snapshots[u]["sites"][:, 0], styles[u]) for u in ups]
        positions = [p for v in vias for p in v.positions]
        path = out / "end_effector_paths.png"
        figs[path] = end_effector_paths(paths, path, title=info.name,
                                        via_point=np.array(positions) if positions else None)
    if "object_angle" in info.figures and angles:
        curves = [(f"update {u}", angles[u], styles[u]) for u in sorted(angles)]
        path = out / "object_angle.png"
        figs[path] = object_angle(t, curves, path, threshold=obj.threshold,
                                  threshold_label=obj.threshold_label, ylabel=obj.ylabel,
                                  marks=onsets, title=info.name)
    return figs


def _snapshot_styles(ups) -> dict:
    """{update: line style} of the sorted snapshot updates: the first thin, the last thick, the
    ones between dashed and dotted in turn."""
    middle = {u: ("dashed", "dotted")[i % 2] for i, u in enumerate(ups[1:-1])}
    return {ups[0]: "thin", **middle, ups[-1]: "thick"}


def _declared(info, kind) -> list:
    """The declarations of type ``kind`` in the task's ``info.display``, in order."""
    return [d for d in info.display if isinstance(d, kind)]


def _success_column(info, history) -> str | None:
    """The history column of the declared success term (``cost_<component>``: zero, or at most
    1e-6, when the task is achieved), or None when none is declared or the history lacks it."""
    return next((f"cost_{d.component}" for d in _declared(info, SuccessTerm)
                 if f"cost_{d.component}" in history), None)


def _joint_via_points(vias) -> list:
    """(joint, t [s], angle [rad]) of the declared per-joint via-points, drawn as circles."""
    return [(j, t, a) for v in vias for j, t, a in zip(v.joints, v.times, v.angles)]


def _via_marks(vias) -> list:
    """Time marks (label, t [s], None[, joint]) at the declared via-point times: labelled by the
    declaration, else "via-point" for a single time and "via-point times" for several; a
    per-joint via-point's ("via-point time") only in that joint's panels."""
    marks = []
    for v in vias:
        if v.joints:  # joint i's via-point at times[i]: its own panels only
            marks += [(v.label or "via-point time", t, None, j) for j, t in zip(v.joints, v.times)]
        else:
            label = v.label or ("via-point" if len(v.times) == 1 else "via-point times")
            marks += [(label, t, None) for t in v.times]
    return marks


def _object_angles(obj, snapshots) -> dict:
    """{update: (N,) the object's angle [rad]} of the snapshots that kept "qpos" (N, nq); a
    snapshot from an older checkpoint without it is left out."""
    return {u: np.asarray(s["qpos"])[:, obj.qpos_address] for u, s in snapshots.items()
            if "qpos" in s}


def _onset_marks(obj, angles, styles, dt) -> list:
    """Time marks (label, t [s], style) of when the object starts to move in each snapshot."""
    marks = []
    for u in sorted(angles):
        step = obj.onset(angles[u])
        if step is not None:
            marks.append((f"{obj.name} moves (update {u})", step * dt, styles[u]))
    return marks


def _joint_limits(task) -> list | None:
    """(D,) range (lo, hi) [rad] of each controlled joint from the model, None for a joint
    without limits; None when the model does not say."""
    m = task.model
    try:
        adr, kind, limited, rng = (np.asarray(getattr(m, k)) for k in
                                   ("jnt_qposadr", "jnt_type", "jnt_limited", "jnt_range"))
    except AttributeError:
        return None
    out = []
    for q in task.spec.wiring.qpos_idx:
        ids = np.flatnonzero((adr == q) & ((kind == 2) | (kind == 3)))  # mjJNT_SLIDE, mjJNT_HINGE
        ok = ids.size and bool(limited[ids[0]])
        out.append((float(rng[ids[0], 0]), float(rng[ids[0], 1])) if ok else None)
    return out
