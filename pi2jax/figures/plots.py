"""Figures in the style of Buchli et al. (2011), "Learning Variable Impedance Control".

The figures layer is the only one of :mod:`pi2jax` that imports matplotlib (this module, its
shared styles and helpers in :mod:`pi2jax.figures.canvas`, and the benchmarks' figures in
:mod:`pi2jax.figures.benchmark_plots`). It draws on
:class:`matplotlib.figure.Figure` objects of its own, without pyplot, so importing it
changes no matplotlib setting (no backend switch); it takes plain NumPy
arrays (no JAX), validates array shapes before drawing anything, writes PNG
files at 120 dpi, at most :data:`MAX_WIDTH_IN` inches wide (at most four panels
per row), and closes every figure it creates. Each function returns the (closed)
:class:`matplotlib.figure.Figure` it saved, for inspection: its data lines carry the
snapshot's label as ``gid`` (references ``"<label> reference"``), event lines the mark's
label, joint limits ``"joint limit"``, success markers ``"achieved"``/``"not achieved"``.

Functions
---------
learning_curve      Figures 3, 5, 9, 11 (right): cost per update, linear and log axis, and
                    a strip of per-update success markers for tasks with a success term.
learning_curve_seeds  the learning curve of S learners: median and interquartile band.
trajectories        Figures 4, 12: joint angles and gain schedules, per joint one angle
                    panel above one gain panel.
gain_schedules      Figures 7, 10, 12: gain schedules only, one panel per joint.
object_angle        Figures 9, 11: an object's angle (the lever's, the door's) against time.
end_effector_paths  Figure 6: end-effector path projected on the x-y, x-z and y-z planes.

The benchmarks' figures (throughput, the optimizers' curves, success against a model error) are
:mod:`pi2jax.figures.benchmark_plots`.

A training run's figures, which of these a task gets and with what of the task, are
:mod:`pi2jax.figures.run_figures`'; this module knows no task, cost key or component name.

Line styles follow the paper: ``"thin"`` (initial policy), ``"dashed"`` (intermediate
update) and ``"thick"`` (final policy). The thick line is drawn lowest and in colour, the
thin black line on top of it, so that the initial policy stays visible where the two agree.
Vertical lines (:class:`TimeMark`) mark task events: the via-point time (grey, dotted) and
when an object starts to move in a snapshot's roll-out (dash-dotted, in that snapshot's
colour).
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Mapping, Sequence
from typing import NamedTuple

import matplotlib
import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from pi2jax.figures.canvas import (COLUMN_WIDTH_IN, DPI, EVENT_STYLE, FAILURE_STYLE, MAX_WIDTH_IN,
                                   ROW_HEIGHT_IN, STYLES, SUCCESS_STYLE, SUCCESS_TOL, Snapshot,
                                   THRESHOLD_STYLE, TimeMark, VIA_POINT_STYLE, X_LABELS, _array,
                                   _by_zorder, _draw_limits, _draw_marks, _figure, _grid,
                                   _joint_names, _labels, _legend, _limits, _marks, _panel_width,
                                   _positive, _reference_style, _select_joints, _snapshot_arrays,
                                   _snapshot_handles, _style, _time)

__all__ = [
    "DPI",
    "MAX_WIDTH_IN",
    "STYLES",
    "SeedPanel",
    "Snapshot",
    "TimeMark",
    "end_effector_paths",
    "gain_schedules",
    "learning_curve",
    "learning_curve_seeds",
    "object_angle",
    "trajectories",
]


# --------------------------------------------------------------------------- learning curve


def _history_columns(history: Mapping[str, np.ndarray], keys: Sequence[str]) -> dict:
    """{key: (U,) array} of the given columns, checked 1-D, non-empty and of equal length."""
    missing = [k for k in keys if k not in history]
    if missing:
        raise ValueError(f"history lacks column(s) {missing}; has {sorted(history)}")
    cols = {k: _array(f"history[{k!r}]", history[k], 1) for k in keys}
    lengths = {k: v.shape[0] for k, v in cols.items()}
    if len(set(lengths.values())) != 1:
        raise ValueError(f"history columns must have equal length U, got {lengths}")
    if lengths[keys[0]] == 0:
        raise ValueError("history columns are empty (U=0)")
    return cols


def _draw_log_panel(ax, xs, cols, components, marker) -> None:
    """Total cost and its components (U,) each on a log axis; non-positive values masked."""
    ax.set_yscale("log")
    v = _positive(cols["cost"])
    ax.plot(xs, v, color="black", linewidth=1.8, marker=marker, markersize=3,
            label="total" if np.any(np.isfinite(v)) else "total (all $\\leq$ 0)")
    colors = matplotlib.rcParams["axes.prop_cycle"].by_key()["color"]
    anything = np.any(np.isfinite(v))
    for i, c in enumerate(components):
        v = _positive(cols[f"cost_{c}"])
        anything = anything or np.any(np.isfinite(v))
        label = c if np.any(np.isfinite(v)) else f"{c} (all $\\leq$ 0)"
        ax.plot(xs, v, color=colors[i % len(colors)], linewidth=1.2, marker=marker,
                markersize=2.5, label=label)
    if not anything:
        ax.set_ylim(0.1, 10.0)  # nothing positive to show; keep a valid log range
    ax.set_title("cost components (log)")
    ax.legend(fontsize="small")


def _draw_success_strip(ax, xs: np.ndarray, achieved: np.ndarray) -> None:
    """One marker per update (U,): filled green circle where achieved, red cross where not."""
    ax.plot(xs[achieved], np.zeros(int(achieved.sum())), gid="achieved", **SUCCESS_STYLE)
    ax.plot(xs[~achieved], np.zeros(int((~achieved).sum())), gid="not achieved",
            **FAILURE_STYLE)
    ax.set_ylim(-1.0, 1.0)
    ax.set_yticks([0.0], ["task achieved"])
    ax.tick_params(axis="y", length=0)
    ax.grid(True, axis="x", alpha=0.3)


def learning_curve(history: Mapping[str, np.ndarray], path: str | os.PathLike, *,
                   components: Sequence[str] = (), title: str = "", x: str = "update",
                   success: str | None = None) -> Figure:
    """Learning curve like the paper's Figure 3 (left: linear, right: log y axis).

    Args:
        history: 1-D columns of equal length U: ``"update"`` (0 = initial policy),
            ``"rollouts"`` (roll-outs executed so far), ``"cost"`` (total cost of the
            noiseless evaluation roll-out) and ``"cost_<name>"`` for every name in
            ``components``. Only the columns used (``x``, ``"cost"``, components,
            ``success``) are required.
        path: output PNG file.
        components: cost component names, e.g. ``("via", "gain", "acc")``, drawn with
            the total cost on the log panel. Non-positive / non-finite values are
            masked (not drawn) there.
        title: optional figure title.
        x: column used as abscissa, ``"update"`` or ``"rollouts"`` (any other column
            name is allowed and used verbatim as axis label).
        success: optional column of a success term (e.g. ``"cost_switch"``): where it is
            at most :data:`SUCCESS_TOL` the task was achieved. Drawn as a strip of one
            marker per update under the linear panel, labelled "task achieved".

    Returns:
        The saved and closed figure (axes: linear, log, then the strip if any).

    Raises:
        ValueError: on missing columns, non-1-D columns or columns of unequal length.
    """
    keys = ["cost", x] + [f"cost_{c}" for c in components] + ([success] if success else [])
    cols = _history_columns(history, list(dict.fromkeys(keys)))
    xs = cols[x]
    marker = "o" if xs.size <= 30 else None
    height = ROW_HEIGHT_IN + 0.5 + (0.7 if success else 0.0)
    with _figure(path, 2 * COLUMN_WIDTH_IN + 1, height) as fig:
        if success:
            grid = fig.add_gridspec(2, 2, height_ratios=(1.0, 0.16))
            ax_lin = fig.add_subplot(grid[0, 0])
            ax_log = fig.add_subplot(grid[:, 1], sharex=ax_lin)
            ax_ok = fig.add_subplot(grid[1, 0], sharex=ax_lin)
        else:
            ax_lin, ax_log = fig.subplots(1, 2, sharex=True)
        total = np.where(np.isfinite(cols["cost"]), cols["cost"], np.nan)
        ax_lin.plot(xs, total, color="black", linewidth=1.8, marker=marker, markersize=3)
        ax_lin.set_title("total cost (linear)")
        ax_lin.set_ylabel("cost")
        _draw_log_panel(ax_log, xs, cols, components, marker)
        for ax in (ax_lin, ax_log):
            ax.set_xlabel(X_LABELS.get(x, x))
            ax.grid(True, which="major", alpha=0.3)
        if success:
            achieved = np.isfinite(cols[success]) & (cols[success] <= SUCCESS_TOL)
            _draw_success_strip(ax_ok, xs, achieved)
            ax_lin.set_xlabel("")
            ax_lin.tick_params(labelbottom=False)
            ax_ok.set_xlabel(X_LABELS.get(x, x))
        if title:
            fig.suptitle(title)
    return fig


class SeedPanel(NamedTuple):
    """A third panel of :func:`learning_curve_seeds`: another quantity over the updates.

    Attributes:
        title: the panel's title, e.g. ``"via-point distance"``.
        ylabel: its axis label with the unit.
        values: (S, U) the quantity per seed and update.
        threshold: a horizontal line (a claim's criterion), or None.
        at_update: a vertical line (the update a claim is about), or None.
    """

    title: str
    ylabel: str
    values: np.ndarray
    threshold: float | None = None
    at_update: int | None = None


def _seed_band(ax, xs, c, pos=lambda v: v) -> None:
    """Each seed thin, the median and the interquartile band of c: (S, U)."""
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # an update where every seed failed
        q25, q50, q75 = np.nanpercentile(c, [25, 50, 75], axis=0)
    for row in c:
        ax.plot(xs, pos(row), color="0.75", linewidth=0.6)
    ax.fill_between(xs, pos(q25), pos(q75), color="C0", alpha=0.3, linewidth=0,
                    label="interquartile range")
    ax.plot(xs, pos(q50), color="C0", linewidth=1.8, label=f"median of {c.shape[0]} seeds")


def learning_curve_seeds(updates: np.ndarray, costs: np.ndarray, path: str | os.PathLike, *,
                         title: str = "", seeds: Sequence[int] | None = None,
                         panel: SeedPanel | None = None) -> Figure:
    """Learning curve of S independent learners: median and interquartile band over seeds,
    each seed thin.

    Args:
        updates: (U,) update index (0 = initial policy).
        costs: (S, U) cost of each learner's noiseless evaluation roll-out; non-finite
            entries are left out of the median and the quartiles.
        path: output PNG file.
        title: optional figure title.
        seeds: (S,) the seeds, for the legend (default 0..S-1).
        panel: a third panel of another quantity (the one a claim is about), or None.

    Returns:
        The saved and closed figure.

    Raises:
        ValueError: when the shapes do not agree or there are no updates.
    """
    xs = _array("updates", updates, 1)
    c = _array("costs", costs, 2)
    if c.shape[1] != xs.shape[0] or xs.shape[0] == 0:
        raise ValueError(
            f"costs must be (S, U) with U = len(updates) = {xs.shape[0]} > 0, got {c.shape}")
    c = np.where(np.isfinite(c), c, np.nan)
    seeds = list(range(c.shape[0])) if seeds is None else list(seeds)
    if panel is not None and np.shape(panel.values) != c.shape:
        raise ValueError(f"panel.values must be (S, U) = {c.shape}, got {np.shape(panel.values)}")
    n_panels = 2 if panel is None else 3
    with _figure(path, n_panels * COLUMN_WIDTH_IN + 1, ROW_HEIGHT_IN + 0.5) as fig:
        axes = fig.subplots(1, n_panels, sharex=True)
        if panel is not None:
            ax = axes[2]
            v = np.asarray(panel.values, float)
            _seed_band(ax, xs, np.where(np.isfinite(v), v, np.nan))
            if panel.threshold is not None:
                ax.axhline(panel.threshold, gid="criterion", **EVENT_STYLE)
            if panel.at_update is not None:
                ax.axvline(panel.at_update, gid="claim's update", **EVENT_STYLE)
            ax.set_title(panel.title)
            ax.set_xlabel(X_LABELS["update"])
            ax.set_ylabel(panel.ylabel)
            ax.grid(True, which="major", alpha=0.3)
        for ax, log in zip(axes, (False, True)):
            pos = _positive if log else (lambda v: v)
            _seed_band(ax, xs, c, pos)
            if log:
                ax.set_yscale("log")
            ax.set_title("total cost (log)" if log else "total cost (linear)")
            ax.set_xlabel(X_LABELS["update"])
            ax.set_ylabel("cost")
            ax.grid(True, which="major", alpha=0.3)
        seed_label = f"seeds {seeds[0]}-{seeds[-1]}" if len(seeds) > 1 else f"seed {seeds[0]}"
        axes[0].plot([], [], color="0.75", linewidth=0.6, label=seed_label)
        axes[0].legend(fontsize="small")
        if title:
            fig.suptitle(title)
    return fig


# --------------------------------------------------------------------------- joint space


def _draw_gains(ax, t, snapshots, arrays, j, marks=()) -> None:
    """Gain schedules kp[:, j] (N,) of every snapshot, the final one lowest."""
    for snap, arr in _by_zorder(snapshots, arrays):
        ax.plot(t, arr["kp"][:, j], gid=snap.label, **STYLES[snap.style])
    _draw_marks(ax, marks, j)
    ax.grid(True, alpha=0.3)


def _draw_angles(ax, t, snapshots, arrays, j, vias, limit, marks) -> bool:
    """Joint angle q[:, j] and faint reference q_d[:, j] (N,) of every snapshot, via-points
    (joint, t, q) of joint j, time marks and nearby joint limits; True if a limit was drawn."""
    for snap, arr in _by_zorder(snapshots, arrays):
        st = STYLES[snap.style]
        ax.plot(t, arr["q_d"][:, j], gid=f"{snap.label} reference", **_reference_style(st))
        ax.plot(t, arr["q"][:, j], gid=snap.label, **st)
    for jv, tv, qv in vias:
        if jv == j:
            ax.plot([tv], [qv], **VIA_POINT_STYLE)
    _draw_marks(ax, marks, j)
    data = np.concatenate([np.concatenate([a["q"][:, j], a["q_d"][:, j]]) for a in arrays])
    ax.grid(True, alpha=0.3)
    return _draw_limits(ax, limit, data)


def _via_points(via_points, d: int) -> list[tuple[int, float, float]]:
    vias = []
    for k, vp in enumerate(via_points):
        if len(vp) != 3:
            raise ValueError(
                f"via_points[{k}] must be (joint_index, time_s, angle_rad), got {vp!r}")
        j = int(vp[0])
        if not 0 <= j < d:
            raise ValueError(f"via_points[{k}] joint index {j} out of range for D={d}")
        vias.append((j, float(vp[1]), float(vp[2])))
    return vias


def _joint_axes(fig, n: int, nested: bool):
    """Axes of n joints on a grid of at most MAX_COLUMNS columns: a list of n (angle, gain)
    pairs (angle None unless nested: angle panel above gain panel), the spare panel of the
    grid for the legend (or None) and the number of columns."""
    nrow, ncol = _grid(n)
    per = 2 if nested else 1
    grid = fig.add_gridspec(per * nrow, ncol)
    first, pairs = None, []
    for i in range(n):
        r, c = divmod(i, ncol)
        ax_k = fig.add_subplot(grid[per * r + per - 1, c], sharex=first)
        first = first or ax_k
        ax_q = fig.add_subplot(grid[per * r, c], sharex=first) if nested else None
        pairs.append((ax_q, ax_k))
    spare = None
    if n < nrow * ncol:
        r, c = divmod(n, ncol)
        spare = fig.add_subplot(grid[per * r:, c:])
    return pairs, spare, ncol


def _label_joint_axes(pairs, names, ncol) -> None:
    """Titles (joint names), y labels on the first column, t [s] under the lowest panels;
    a gains-only panel with a panel below it shows no time tick labels."""
    n = len(pairs)
    for i, ((ax_q, ax_k), name) in enumerate(zip(pairs, names)):
        (ax_q or ax_k).set_title(name, fontweight="bold")
        if ax_q is not None:
            ax_q.tick_params(labelbottom=False)
        if i % ncol == 0:
            ax_k.set_ylabel("$K_P$ [Nm/rad]")
            if ax_q is not None:
                ax_q.set_ylabel("q [rad]")
        if i + ncol >= n:  # no panel below this one
            ax_k.set_xlabel("t [s]")
        elif ax_q is None:
            ax_k.tick_params(labelbottom=False)


def trajectories(t: np.ndarray, snapshots: Sequence[Snapshot], path: str | os.PathLike, *,
                 joint_names: Sequence[str],
                 via_points: Sequence[tuple[int, float, float]] = (),
                 joints: Sequence[int] | None = None, title: str = "",
                 marks: Sequence[TimeMark] = (),
                 limits: Sequence[tuple[float, float] | None] | None = None) -> Figure:
    """Joint trajectories and gain schedules like the paper's Figures 4 and 12.

    Per joint (or per entry of ``joints``) the joint angle q against time, with the
    reference q_d drawn faintly (alpha 0.45, at most 1.6 wide) in the same colour, above
    the gain schedule kp against time. Up to four joints per row; more wrap onto further
    rows (6 joints: 2 x 3, 7: 2 x 4 with the legend in the spare cell).

    Args:
        t: (N,) time [s].
        snapshots: each with q, q_d, kp of shape (N, D) and a style in
            ``"thin"``/``"dashed"``/``"dotted"``/``"thick"``.
        path: output PNG file.
        joint_names: D names (defines D), used as panel titles.
        via_points: (joint_index, time_s, angle_rad) triples, drawn as yellow circles
            on the angle panel of that joint (skipped if that joint is not shown).
        joints: indices of the joints to show; default all D.
        title: optional figure title.
        marks: vertical lines at task events (via-point time, motion onset), on every panel.
        limits: D joint ranges (lo, hi) [rad] or None; a limit is drawn (grey, dashed) on
            the angle panel when within :data:`LIMIT_NEAR_RAD` of the plotted angles.

    Returns:
        The saved and closed figure.

    Raises:
        ValueError: on inconsistent shapes, unknown styles, bad joint indices, via-points,
            marks or limits.
    """
    t = _time(t)
    names = _joint_names(joint_names)
    d = len(names)
    arrays = _snapshot_arrays(snapshots, t.size, d, ("q", "q_d", "kp"))
    sel = _select_joints(joints, d)
    vias = _via_points(via_points, d)
    marks = _marks(marks)
    lims = _limits(limits, d)
    nrow, ncol = _grid(len(sel))
    height = (2.4 if nrow > 1 else 2.9) * 2 * nrow + 0.9
    with _figure(path, _panel_width(ncol), height) as fig:
        pairs, spare, ncol = _joint_axes(fig, len(sel), nested=True)
        limit_drawn = False
        for (ax_q, ax_k), j in zip(pairs, sel):
            limit_drawn |= _draw_angles(ax_q, t, snapshots, arrays, j, vias, lims[j], marks)
            _draw_gains(ax_k, t, snapshots, arrays, j, marks)
        _label_joint_axes(pairs, [names[j] for j in sel], ncol)
        handles = _snapshot_handles(_labels(snapshots), reference=True,
                                    via=any(jv in sel for jv, _, _ in vias), marks=marks,
                                    limit=limit_drawn)
        _legend(fig, handles, spare)
        if title:
            fig.suptitle(title)
    return fig


def gain_schedules(t: np.ndarray, snapshots: Sequence[Snapshot], path: str | os.PathLike, *,
                   joint_names: Sequence[str], joints: Sequence[int] | None = None,
                   title: str = "", marks: Sequence[TimeMark] = ()) -> Figure:
    """Gain schedules only, one panel per joint (paper's Figures 7, 10 and 12).

    Up to four panels are placed in one row; more are wrapped onto two or more rows
    (e.g. six joints: 2 x 3; seven: 2 x 4 with the legend in the spare cell).

    Args:
        t: (N,) time [s].
        snapshots: only ``kp`` (N, D) and ``style`` are used; ``q`` and ``q_d`` are
            ignored (not validated) here.
        path: output PNG file.
        joint_names: D names (defines D), used as panel titles.
        joints: indices of the joints to show; default all D.
        title: optional figure title.
        marks: vertical lines at task events (via-point time, motion onset).

    Returns:
        The saved and closed figure.

    Raises:
        ValueError: on inconsistent shapes, unknown styles, bad joint indices or marks.
    """
    t = _time(t)
    names = _joint_names(joint_names)
    d = len(names)
    arrays = _snapshot_arrays(snapshots, t.size, d, ("kp",))
    sel = _select_joints(joints, d)
    marks = _marks(marks)
    nrow, ncol = _grid(len(sel))
    height = (2.6 if nrow > 1 else ROW_HEIGHT_IN) * nrow + 0.9
    with _figure(path, _panel_width(ncol), height) as fig:
        pairs, spare, ncol = _joint_axes(fig, len(sel), nested=False)
        for (_, ax_k), j in zip(pairs, sel):
            _draw_gains(ax_k, t, snapshots, arrays, j, marks)
        _label_joint_axes(pairs, [names[j] for j in sel], ncol)
        _legend(fig, _snapshot_handles(_labels(snapshots), marks=marks), spare)
        if title:
            fig.suptitle(title)
    return fig


# --------------------------------------------------------------------------- objects


def object_angle(t: np.ndarray, curves: Sequence[tuple[str, np.ndarray, str]],
                 path: str | os.PathLike, *, threshold: float, threshold_label: str,
                 ylabel: str = "angle [rad]", marks: Sequence[TimeMark] = (),
                 title: str = "") -> Figure:
    """An object's angle against time (the lever of the switch, the door), one curve per
    snapshot, with the success threshold (paper's Figures 9 and 11).

    Args:
        t: (N,) time [s].
        curves: entries (label, angle, style) with angle of shape (N,) [rad] and a snapshot
            style; drawn with the final (thick) curve lowest.
        path: output PNG file.
        threshold: the angle of success [rad], drawn as a horizontal red dashed line.
        threshold_label: its legend text, e.g. ``"switch threshold"``.
        ylabel: y axis label.
        marks: vertical lines, e.g. when the object starts to move in each snapshot.
        title: optional figure title.

    Returns:
        The saved and closed figure.

    Raises:
        ValueError: if there is no curve, an angle is not (N,) or a style is unknown.
    """
    t = _time(t)
    if len(curves) == 0:
        raise ValueError("curves must not be empty")
    entries = []
    for i, entry in enumerate(curves):
        if len(entry) != 3:
            raise ValueError(f"curves[{i}] must be (label, angle, style), got {len(entry)} items")
        label, angle, style = entry
        who = f"curves[{i}] ({label!r})"
        angle = _array(f"{who} angle", angle, 1)
        if angle.shape != t.shape:
            raise ValueError(f"{who} angle has shape {angle.shape}, expected (N,) = {t.shape}")
        entries.append((str(label), angle, style, _style(who, style)))
    marks = _marks(marks)
    with _figure(path, 2 * COLUMN_WIDTH_IN, ROW_HEIGHT_IN + 1.2) as fig:
        ax = fig.subplots()
        for label, angle, _, st in sorted(entries, key=lambda e: e[3]["zorder"]):
            ax.plot(t, angle, gid=label, **st)
        ax.axhline(float(threshold), gid="threshold", **THRESHOLD_STYLE)
        _draw_marks(ax, marks)
        ax.set_xlabel("t [s]")
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        handles = _snapshot_handles([(label, style) for label, _, style, _ in entries],
                                    marks=marks)
        handles.append(Line2D([], [], label=threshold_label, **THRESHOLD_STYLE))
        ax.legend(handles=handles, loc="center left", bbox_to_anchor=(1.0, 0.5), frameon=False)
        if title:
            fig.suptitle(title)
    return fig


# --------------------------------------------------------------------------- task space


def _xyz_entries(snapshots_xyz) -> list:
    """Validated (label, (N, 3) positions, style, line properties) entries."""
    if len(snapshots_xyz) == 0:
        raise ValueError("snapshots_xyz must not be empty")
    entries = []
    for i, entry in enumerate(snapshots_xyz):
        if len(entry) != 3:
            raise ValueError(
                f"snapshots_xyz[{i}] must be (label, x, style), got {len(entry)} items")
        label, xyz, style = entry
        who = f"snapshots_xyz[{i}] ({label!r})"
        xyz = _array(f"{who} positions", xyz, 2)
        if xyz.shape[1] != 3 or xyz.shape[0] < 1:
            raise ValueError(f"{who} positions have shape {xyz.shape}, expected (N, 3)")
        entries.append((str(label), xyz, style, _style(who, style)))
    return entries


def end_effector_paths(snapshots_xyz: Sequence[tuple[str, np.ndarray, str]],
                       path: str | os.PathLike, *, via_point: np.ndarray | None = None,
                       title: str = "") -> Figure:
    """End-effector paths projected on the x-y, x-z and y-z planes (paper's Figure 6).

    Args:
        snapshots_xyz: entries (label, x, style) with x of shape (N, 3) end-effector
            positions [m] (N may differ between entries) and style
            ``"thin"``/``"dashed"``/``"thick"``. The start of each path is marked by a
            small square.
        path: output PNG file.
        via_point: optional (3,) task-space via-point [m], or (V, 3) several, drawn as yellow
            circles.
        title: optional figure title.

    Returns:
        The saved and closed figure.

    Raises:
        ValueError: if an entry is not (label, (N, 3) array, style) or via_point is not (3,)
            or (V, 3).
    """
    entries = _xyz_entries(snapshots_xyz)
    if via_point is not None:
        via_point = np.asarray(via_point, dtype=float)
        if via_point.shape != (3,) and (via_point.ndim != 2 or via_point.shape[1] != 3):
            raise ValueError(f"via_point must have shape (3,) or (V, 3), got {via_point.shape}")
        via_point = via_point.reshape(-1, 3)

    planes = [(0, 1), (0, 2), (1, 2)]
    axis_names = "xyz"
    with _figure(path, 3 * COLUMN_WIDTH_IN, COLUMN_WIDTH_IN + 0.6) as fig:
        axes = fig.subplots(1, 3)
        for ax, (a, b) in zip(axes, planes):
            for _, xyz, _, st in sorted(entries, key=lambda e: e[3]["zorder"]):
                ax.plot(xyz[:, a], xyz[:, b], **st)
                ax.plot(xyz[:1, a], xyz[:1, b], marker="s", markersize=4, color="black",
                        linestyle="none", zorder=5)
            if via_point is not None:
                ax.plot(via_point[:, a], via_point[:, b], **VIA_POINT_STYLE)
            ax.set_xlabel(f"{axis_names[a]} [m]")
            ax.set_ylabel(f"{axis_names[b]} [m]")
            ax.set_title(f"{axis_names[a]}-{axis_names[b]}")
            ax.set_aspect("equal", adjustable="datalim")
            ax.grid(True, alpha=0.3)
        handles = _snapshot_handles([(label, style) for label, _, style, _ in entries],
                                    via=via_point is not None)
        handles.append(Line2D([], [], marker="s", markersize=4, color="black",
                              linestyle="none", label="start"))
        _legend(fig, handles)
        if title:
            fig.suptitle(title)
    return fig
