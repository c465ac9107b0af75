"""Figures in the style of Buchli et al. (2011), "Learning Variable Impedance Control".

This is the only module of :mod:`pi2jax` that imports matplotlib. It selects the
non-interactive ``Agg`` backend before pyplot is imported, takes plain NumPy
arrays (no JAX), validates array shapes before drawing anything, writes PNG
files at 120 dpi and closes every figure it creates.

Functions
---------
learning_curve      Figures 3, 5, 9, 11 (right): cost per update, linear and log axis.
trajectories        Figures 4, 12: joint angles (top row) and gain schedules (bottom row).
gain_schedules      Figures 7, 10: gain schedules only, one panel per joint.
end_effector_paths  Figure 6: end-effector path projected on the x-y, x-z and y-z planes.
throughput          benchmarks/throughput.py: roll-out steps/s against K per method, log-log, one panel per task.

Line styles follow the paper: ``"thin"`` (initial policy, thin black line),
``"dashed"`` (intermediate update) and ``"thick"`` (final policy, thick solid line).
"""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Mapping, Sequence
from typing import NamedTuple

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.lines import Line2D

__all__ = [
    "STYLES",
    "Snapshot",
    "end_effector_paths",
    "gain_schedules",
    "learning_curve",
    "throughput",
    "trajectories",
]

DPI = 120
COLUMN_WIDTH_IN = 4.0
ROW_HEIGHT_IN = 3.0

#: Line properties of the snapshot styles of the paper's figures (plus "dotted" for a second intermediate).
STYLES: dict[str, dict] = {
    "thin": dict(color="black", linestyle="-", linewidth=0.9),
    "dashed": dict(color="black", linestyle="--", linewidth=1.4),
    "dotted": dict(color="0.35", linestyle=":", linewidth=1.8),  # a second intermediate update
    "thick": dict(color="black", linestyle="-", linewidth=2.6),
}
REFERENCE_ALPHA = 0.4
VIA_POINT_STYLE = dict(
    marker="o", markersize=9, markerfacecolor="yellow", markeredgecolor="black",
    markeredgewidth=1.2, linestyle="none", zorder=5,
)
X_LABELS = {"update": "number of updates", "rollouts": "number of roll-outs"}


class Snapshot(NamedTuple):
    """Joint-space trajectory of one noiseless evaluation roll-out.

    Attributes:
        label: legend text, e.g. ``"update 0"``.
        q: (N, D) measured joint angles [rad].
        q_d: (N, D) reference (DMP) joint angles [rad].
        kp: (N, D) proportional gains [Nm/rad].
        style: ``"thin"`` (initial), ``"dashed"`` (intermediate) or ``"thick"`` (final).
    """

    label: str
    q: np.ndarray
    q_d: np.ndarray
    kp: np.ndarray
    style: str = "thick"


# --------------------------------------------------------------------------- helpers


def _array(name: str, value, ndim: int) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a numeric array: {exc}") from exc
    if arr.ndim != ndim:
        raise ValueError(f"{name} must be {ndim}-D, got shape {arr.shape}")
    return arr


def _style(name: str, style: str) -> dict:
    if style not in STYLES:
        raise ValueError(f"{name}: unknown style {style!r}, expected one of {sorted(STYLES)}")
    return STYLES[style]


def _time(t) -> np.ndarray:
    t = _array("t", t, 1)
    if t.size < 1:
        raise ValueError("t must contain at least one sample")
    return t


def _select_joints(joints: Sequence[int] | None, d: int) -> list[int]:
    if joints is None:
        return list(range(d))
    sel = [int(j) for j in joints]
    if not sel:
        raise ValueError("joints must not be empty")
    bad = [j for j in sel if not 0 <= j < d]
    if bad:
        raise ValueError(f"joints {bad} out of range for D={d} joints")
    return sel


def _joint_names(joint_names: Sequence[str]) -> list[str]:
    names = [str(n) for n in joint_names]
    if not names:
        raise ValueError("joint_names must not be empty (it defines D, the number of joints)")
    return names


def _snapshot_arrays(snapshots: Sequence[Snapshot], n: int, d: int, fields: Sequence[str]):
    """Validate that the given fields of every snapshot have shape (n, d)."""
    if len(snapshots) == 0:
        raise ValueError("snapshots must not be empty")
    out = []
    for i, snap in enumerate(snapshots):
        who = f"snapshot {i} ({snap.label!r})"
        _style(who, snap.style)
        arrays = {}
        for field in fields:
            arr = _array(f"{who}.{field}", getattr(snap, field), 2)
            if arr.shape != (n, d):
                raise ValueError(
                    f"{who}.{field} has shape {arr.shape}, expected (N, D) = ({n}, {d}) "
                    f"with N = len(t) and D = len(joint_names)"
                )
            arrays[field] = arr
        out.append(arrays)
    return out


def _save(fig, path: str | os.PathLike) -> None:
    parent = os.path.dirname(os.fspath(path))
    if parent:
        os.makedirs(parent, exist_ok=True)
    fig.savefig(path, dpi=DPI, format="png")


def _grid(n_panels: int, max_cols: int = 4) -> tuple[int, int]:
    """(rows, cols): a single row up to max_cols panels, otherwise two or more rows."""
    if n_panels <= max_cols:
        return 1, n_panels
    cols = min(max_cols, math.ceil(n_panels / 2))
    return math.ceil(n_panels / cols), cols


def _snapshot_handles(styles_labels, reference: bool = False, via: bool = False):
    handles = [Line2D([], [], label=label, **_style(label, style)) for label, style in styles_labels]
    if reference:
        handles.append(Line2D([], [], color="black", alpha=REFERENCE_ALPHA, linewidth=1.4,
                              label="reference $q_d$ (faint)"))
    if via:
        handles.append(Line2D([], [], label="via-point", **VIA_POINT_STYLE))
    return handles


def _figure_legend(fig, handles) -> None:
    fig.legend(handles=handles, loc="outside lower center", ncol=min(len(handles), 5),
               frameon=False)


# --------------------------------------------------------------------------- learning curve


def learning_curve(history: Mapping[str, np.ndarray], path: str | os.PathLike, *,
                   components: Sequence[str] = (), title: str = "", x: str = "update") -> None:
    """Learning curve like the paper's Figure 3 (left: linear, right: log y axis).

    Args:
        history: 1-D columns of equal length U: ``"update"`` (0 = initial policy),
            ``"rollouts"`` (roll-outs executed so far), ``"cost"`` (total cost of the
            noiseless evaluation roll-out) and ``"cost_<name>"`` for every name in
            ``components``. Only the columns used (``x``, ``"cost"``, components) are
            required.
        path: output PNG file.
        components: cost component names, e.g. ``("via", "gain", "acc")``, drawn with
            the total cost on the log panel. Non-positive / non-finite values are
            masked (not drawn) there.
        title: optional figure title.
        x: column used as abscissa, ``"update"`` or ``"rollouts"`` (any other column
            name is allowed and used verbatim as axis label).

    Raises:
        ValueError: on missing columns, non-1-D columns or columns of unequal length.
    """
    keys = [x, "cost"] + [f"cost_{c}" for c in components]
    missing = [k for k in keys if k not in history]
    if missing:
        raise ValueError(f"history lacks column(s) {missing}; has {sorted(history)}")
    cols = {k: _array(f"history[{k!r}]", history[k], 1) for k in keys}
    lengths = {k: v.shape[0] for k, v in cols.items()}
    if len(set(lengths.values())) != 1:
        raise ValueError(f"history columns must have equal length U, got {lengths}")
    if lengths["cost"] == 0:
        raise ValueError("history columns are empty (U=0)")

    xs = cols[x]
    marker = "o" if xs.size <= 30 else None
    total = np.where(np.isfinite(cols["cost"]), cols["cost"], np.nan)

    def positive(v):
        return np.where(np.isfinite(v) & (v > 0), v, np.nan)

    fig, (ax_lin, ax_log) = plt.subplots(
        1, 2, figsize=(2 * COLUMN_WIDTH_IN + 1, ROW_HEIGHT_IN + 0.5), sharex=True,
        layout="constrained")
    try:
        ax_lin.plot(xs, total, color="black", linewidth=1.8, marker=marker, markersize=3)
        ax_lin.set_title("total cost (linear)")
        ax_lin.set_ylabel("cost")

        ax_log.set_yscale("log")
        v = positive(cols["cost"])
        ax_log.plot(xs, v, color="black", linewidth=1.8, marker=marker, markersize=3,
                    label="total" if np.any(np.isfinite(v)) else "total (all $\\leq$ 0)")
        colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
        for i, c in enumerate(components):
            v = positive(cols[f"cost_{c}"])
            label = c if np.any(np.isfinite(v)) else f"{c} (all $\\leq$ 0)"
            ax_log.plot(xs, v, color=colors[i % len(colors)], linewidth=1.2, marker=marker,
                        markersize=2.5, label=label)
        if not np.any(np.isfinite(positive(cols["cost"]))) and not any(
                np.any(np.isfinite(positive(cols[f"cost_{c}"]))) for c in components):
            ax_log.set_ylim(0.1, 10.0)  # nothing positive to show; keep a valid log range
        ax_log.set_title("cost components (log)")
        ax_log.legend(fontsize="small")

        for ax in (ax_lin, ax_log):
            ax.set_xlabel(X_LABELS.get(x, x))
            ax.grid(True, which="major", alpha=0.3)
        if title:
            fig.suptitle(title)
        _save(fig, path)
    finally:
        plt.close(fig)


def learning_curve_seeds(updates: np.ndarray, costs: np.ndarray, path: str | os.PathLike, *,
                         title: str = "", seeds: Sequence[int] | None = None) -> None:
    """Learning curve of S independent learners: median and interquartile band over seeds, each seed thin.

    Args:
        updates: (U,) update index (0 = initial policy).
        costs: (S, U) cost of each learner's noiseless evaluation roll-out; non-finite entries are
            left out of the median and the quartiles.
        path: output PNG file.
        title: optional figure title.
        seeds: (S,) the seeds, for the legend (default 0..S-1).

    Raises:
        ValueError: when the shapes do not agree or there are no updates.
    """
    xs = _array("updates", updates, 1)
    c = _array("costs", costs, 2)
    if c.shape[1] != xs.shape[0] or xs.shape[0] == 0:
        raise ValueError(f"costs must be (S, U) with U = len(updates) = {xs.shape[0]} > 0, got {c.shape}")
    c = np.where(np.isfinite(c), c, np.nan)
    seeds = list(range(c.shape[0])) if seeds is None else list(seeds)
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # an update where every seed failed: NaN
        q25, q50, q75 = np.nanpercentile(c, [25, 50, 75], axis=0)
    fig, axes = plt.subplots(1, 2, figsize=(2 * COLUMN_WIDTH_IN + 1, ROW_HEIGHT_IN + 0.5), sharex=True,
                             layout="constrained")
    try:
        for ax, log in zip(axes, (False, True)):
            pos = (lambda v: np.where(v > 0, v, np.nan)) if log else (lambda v: v)
            for row in c:
                ax.plot(xs, pos(row), color="0.75", linewidth=0.6)
            ax.fill_between(xs, pos(q25), pos(q75), color="C0", alpha=0.3, linewidth=0,
                            label="interquartile range")
            ax.plot(xs, pos(q50), color="C0", linewidth=1.8, label=f"median of {c.shape[0]} seeds")
            if log:
                ax.set_yscale("log")
            ax.set_title("total cost (log)" if log else "total cost (linear)")
            ax.set_xlabel(X_LABELS["update"])
            ax.set_ylabel("cost")
            ax.grid(True, which="major", alpha=0.3)
        axes[0].plot([], [], color="0.75", linewidth=0.6, label=f"seeds {seeds[0]}-{seeds[-1]}" if len(seeds) > 1 else f"seed {seeds[0]}")
        axes[0].legend(fontsize="small")
        if title:
            fig.suptitle(title)
        _save(fig, path)
    finally:
        plt.close(fig)


# --------------------------------------------------------------------------- joint space


def _draw_gains(ax, t, snapshots, arrays, j) -> None:
    for snap, arr in zip(snapshots, arrays):
        ax.plot(t, arr["kp"][:, j], **STYLES[snap.style])
    ax.set_xlabel("t [s]")
    ax.grid(True, alpha=0.3)


def trajectories(t: np.ndarray, snapshots: Sequence[Snapshot], path: str | os.PathLike, *,
                 joint_names: Sequence[str],
                 via_points: Sequence[tuple[int, float, float]] = (),
                 joints: Sequence[int] | None = None, title: str = "") -> None:
    """Joint trajectories and gain schedules like the paper's Figure 4.

    One column per joint (or per entry of ``joints``); top row joint angle q against
    time, with the reference q_d drawn faintly (alpha 0.4) in the same style; bottom
    row the gain schedule kp against time.

    Args:
        t: (N,) time [s].
        snapshots: each with q, q_d, kp of shape (N, D) and a style in
            ``"thin"``/``"dashed"``/``"thick"``.
        path: output PNG file.
        joint_names: D names (defines D), used as column titles.
        via_points: (joint_index, time_s, angle_rad) triples, drawn as yellow circles
            on the angle panel of that joint (skipped if that joint is not shown).
        joints: indices of the joints to show; default all D.
        title: optional figure title.

    Raises:
        ValueError: on inconsistent shapes, unknown styles, bad joint indices.
    """
    t = _time(t)
    names = _joint_names(joint_names)
    d = len(names)
    arrays = _snapshot_arrays(snapshots, t.size, d, ("q", "q_d", "kp"))
    sel = _select_joints(joints, d)
    vias = []
    for k, vp in enumerate(via_points):
        if len(vp) != 3:
            raise ValueError(f"via_points[{k}] must be (joint_index, time_s, angle_rad), got {vp!r}")
        j = int(vp[0])
        if not 0 <= j < d:
            raise ValueError(f"via_points[{k}] joint index {j} out of range for D={d}")
        vias.append((j, float(vp[1]), float(vp[2])))

    ncol = len(sel)
    fig, axes = plt.subplots(2, ncol, figsize=(COLUMN_WIDTH_IN * ncol, 2 * ROW_HEIGHT_IN + 0.6),
                             sharex=True, squeeze=False, layout="constrained")
    try:
        for c, j in enumerate(sel):
            ax_q, ax_k = axes[0, c], axes[1, c]
            for snap, arr in zip(snapshots, arrays):
                st = STYLES[snap.style]
                ax_q.plot(t, arr["q_d"][:, j], alpha=REFERENCE_ALPHA, **st)
                ax_q.plot(t, arr["q"][:, j], **st)
            for jv, tv, qv in vias:
                if jv == j:
                    ax_q.plot([tv], [qv], **VIA_POINT_STYLE)
            ax_q.set_title(names[j])
            ax_q.grid(True, alpha=0.3)
            _draw_gains(ax_k, t, snapshots, arrays, j)
        axes[0, 0].set_ylabel("q [rad]")
        axes[1, 0].set_ylabel("$K_P$ [Nm/rad]")
        labels = [(s.label, s.style) for s in snapshots]
        _figure_legend(fig, _snapshot_handles(labels, reference=True,
                                              via=any(jv in sel for jv, _, _ in vias)))
        if title:
            fig.suptitle(title)
        _save(fig, path)
    finally:
        plt.close(fig)


def gain_schedules(t: np.ndarray, snapshots: Sequence[Snapshot], path: str | os.PathLike, *,
                   joint_names: Sequence[str], joints: Sequence[int] | None = None,
                   title: str = "") -> None:
    """Gain schedules only, one panel per joint (paper's Figures 7 and 10).

    Up to four panels are placed in one row; more are wrapped onto two or more rows
    (e.g. six joints: 2 x 3).

    Args:
        t: (N,) time [s].
        snapshots: only ``kp`` (N, D) and ``style`` are used; ``q`` and ``q_d`` are
            ignored (not validated) here.
        path: output PNG file.
        joint_names: D names (defines D), used as panel titles.
        joints: indices of the joints to show; default all D.
        title: optional figure title.

    Raises:
        ValueError: on inconsistent shapes, unknown styles, bad joint indices.
    """
    t = _time(t)
    names = _joint_names(joint_names)
    d = len(names)
    arrays = _snapshot_arrays(snapshots, t.size, d, ("kp",))
    sel = _select_joints(joints, d)

    nrow, ncol = _grid(len(sel))
    fig, axes = plt.subplots(nrow, ncol, figsize=(COLUMN_WIDTH_IN * ncol, ROW_HEIGHT_IN * nrow + 0.6),
                             squeeze=False, layout="constrained")
    try:
        flat = axes.ravel()
        for c, j in enumerate(sel):
            _draw_gains(flat[c], t, snapshots, arrays, j)
            flat[c].set_title(names[j])
            if c % ncol == 0:
                flat[c].set_ylabel("$K_P$ [Nm/rad]")
        for ax in flat[len(sel):]:
            ax.set_visible(False)
        _figure_legend(fig, _snapshot_handles([(s.label, s.style) for s in snapshots]))
        if title:
            fig.suptitle(title)
        _save(fig, path)
    finally:
        plt.close(fig)


# --------------------------------------------------------------------------- task space


def end_effector_paths(snapshots_xyz: Sequence[tuple[str, np.ndarray, str]],
                       path: str | os.PathLike, *, via_point: np.ndarray | None = None,
                       title: str = "") -> None:
    """End-effector paths projected on the x-y, x-z and y-z planes (paper's Figure 6).

    Args:
        snapshots_xyz: entries (label, x, style) with x of shape (N, 3) end-effector
            positions [m] (N may differ between entries) and style
            ``"thin"``/``"dashed"``/``"thick"``. The start of each path is marked by a
            small square.
        path: output PNG file.
        via_point: optional (3,) task-space via-point [m], drawn as a yellow circle.
        title: optional figure title.

    Raises:
        ValueError: if an entry is not (label, (N, 3) array, style) or via_point is not (3,).
    """
    if len(snapshots_xyz) == 0:
        raise ValueError("snapshots_xyz must not be empty")
    entries = []
    for i, entry in enumerate(snapshots_xyz):
        if len(entry) != 3:
            raise ValueError(f"snapshots_xyz[{i}] must be (label, x, style), got {len(entry)} items")
        label, xyz, style = entry
        who = f"snapshots_xyz[{i}] ({label!r})"
        xyz = _array(f"{who} positions", xyz, 2)
        if xyz.shape[1] != 3 or xyz.shape[0] < 1:
            raise ValueError(f"{who} positions have shape {xyz.shape}, expected (N, 3)")
        entries.append((str(label), xyz, style, _style(who, style)))
    if via_point is not None:
        via_point = np.asarray(via_point, dtype=float)
        if via_point.shape != (3,):
            raise ValueError(f"via_point must have shape (3,), got {via_point.shape}")

    planes = [(0, 1), (0, 2), (1, 2)]
    axis_names = "xyz"
    fig, axes = plt.subplots(1, 3, figsize=(3 * COLUMN_WIDTH_IN, COLUMN_WIDTH_IN + 0.6),
                             layout="constrained")
    try:
        for ax, (a, b) in zip(axes, planes):
            for _, xyz, _, st in entries:
                ax.plot(xyz[:, a], xyz[:, b], **st)
                ax.plot(xyz[:1, a], xyz[:1, b], marker="s", markersize=4, color="black",
                        linestyle="none")
            if via_point is not None:
                ax.plot([via_point[a]], [via_point[b]], **VIA_POINT_STYLE)
            ax.set_xlabel(f"{axis_names[a]} [m]")
            ax.set_ylabel(f"{axis_names[b]} [m]")
            ax.set_title(f"{axis_names[a]}-{axis_names[b]}")
            ax.set_aspect("equal", adjustable="datalim")
            ax.grid(True, alpha=0.3)
        handles = _snapshot_handles([(label, style) for label, _, style, _ in entries],
                                    via=via_point is not None)
        handles.append(Line2D([], [], marker="s", markersize=4, color="black",
                              linestyle="none", label="start"))
        _figure_legend(fig, handles)
        if title:
            fig.suptitle(title)
        _save(fig, path)
    finally:
        plt.close(fig)


#: Line properties of the throughput benchmark's methods.
METHOD_STYLES: dict[str, dict] = {
    "pi2jax-mjx": dict(color="tab:blue", marker="o", linestyle="-"),
    "pi2jax-mujoco": dict(color="tab:green", marker="s", linestyle="-"),
    "numpy-loop": dict(color="tab:red", marker="v", linestyle="--"),
    "c-floor": dict(color="black", marker="D", linestyle=":"),
}


def throughput(rows: Sequence[Mapping], path: str | os.PathLike, *, title: str | None = None) -> None:
    """Roll-out steps/s against K (log-log), one panel per task, one line per method.

    rows: dicts with "task", "method", "K" and "steps_per_s" (benchmarks/throughput.py's results).
    """
    if not rows:
        raise ValueError("throughput: no rows to plot")
    for key in ("task", "method", "K", "steps_per_s"):
        if any(key not in r for r in rows):
            raise ValueError(f"throughput: every row needs {key!r}")
    tasks = list(dict.fromkeys(r["task"] for r in rows))
    n_rows, n_cols = _grid(len(tasks))
    fig, axes = plt.subplots(n_rows, n_cols, figsize=(COLUMN_WIDTH_IN * n_cols, ROW_HEIGHT_IN * n_rows), squeeze=False)
    for ax, task in zip(axes.flat, tasks):
        for method in dict.fromkeys(r["method"] for r in rows):
            pts = sorted((r["K"], r["steps_per_s"]) for r in rows if r["task"] == task and r["method"] == method)
            if pts:
                k, sps = zip(*pts)
                ax.loglog(k, sps, label=method, **METHOD_STYLES.get(method, {}))
        ax.set_title(task)
        ax.set_xlabel("roll-outs per update K")
        ax.set_ylabel("roll-out steps / s")
        ax.grid(True, which="both", alpha=0.3)
    for ax in list(axes.flat)[len(tasks):]:
        ax.set_visible(False)
    axes.flat[0].legend(fontsize=8)
    if title:
        fig.suptitle(title)
    _save(fig, path)
