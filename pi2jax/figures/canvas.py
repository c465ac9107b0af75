"""What every figure of :mod:`pi2jax.figures` shares: the line styles of the paper (Buchli et
al. 2011), the figure size and font settings, the validated inputs (:class:`Snapshot`,
:class:`TimeMark`), and the helpers that make, lay out, label and save a figure.

The figures layer is the only one of :mod:`pi2jax` that imports matplotlib; a figure is drawn on a
:class:`matplotlib.figure.Figure` of its own, without pyplot, so nothing here changes a matplotlib
setting. Figures are PNG files at :data:`DPI`, at most :data:`MAX_WIDTH_IN` inches wide, written
atomically; the paper's figures are :mod:`pi2jax.figures.plots`, the benchmarks' are
:mod:`pi2jax.figures.benchmark_plots`.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import NamedTuple

import matplotlib
import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

DPI = 120
MAX_WIDTH_IN = 12.0  # 1440 px at DPI: legible when shown ~900 px wide
MAX_COLUMNS = 4
COLUMN_WIDTH_IN = 4.0
ROW_HEIGHT_IN = 3.0
LIMIT_NEAR_RAD = 0.3  # a joint limit is drawn when it lies within this of the plotted data
SUCCESS_TOL = 1e-6  # a success-term cost at or below this counts as "task achieved"

#: Matplotlib settings of every figure: fonts that stay legible at README width.
RC = {
    "font.size": 12, "axes.titlesize": 13, "axes.labelsize": 12, "xtick.labelsize": 11,
    "ytick.labelsize": 11, "legend.fontsize": 11, "figure.titlesize": 14,
    "axes.axisbelow": True,
}

#: Line properties of the snapshot styles (plus "dotted" for a second intermediate update).
#: zorder: the final (thick) line lowest, the initial (thin) line on top.
STYLES: dict[str, dict] = {
    "thin": dict(color="black", linestyle="-", linewidth=1.1, zorder=4.0),
    "dashed": dict(color="tab:orange", linestyle="--", linewidth=1.7, zorder=3.0),
    "dotted": dict(color="tab:green", linestyle=":", linewidth=2.0, zorder=3.0),
    "thick": dict(color="tab:blue", linestyle="-", linewidth=3.4, zorder=2.0),
}
REFERENCE_ALPHA = 0.45
REFERENCE_WIDTH = 1.6
REFERENCE_ZORDER = 1.5  # the faint references below every measured line
MARK_ZORDER = 1.2  # vertical event lines and joint limits below the data
VIA_POINT_STYLE = dict(
    marker="o", markersize=9, markerfacecolor="yellow", markeredgecolor="black",
    markeredgewidth=1.2, linestyle="none", zorder=5,
)
EVENT_STYLE = dict(color="0.3", linestyle=":", linewidth=1.6, zorder=MARK_ZORDER)
MARK_WIDTHS = {"thin": 1.0, "dashed": 1.3, "dotted": 1.3, "thick": 2.0}
LIMIT_STYLE = dict(color="0.5", linestyle="--", linewidth=1.0, zorder=MARK_ZORDER)
THRESHOLD_STYLE = dict(color="tab:red", linestyle="--", linewidth=1.3, zorder=MARK_ZORDER)
SUCCESS_STYLE = dict(marker="o", markersize=6, color="tab:green", linestyle="none")
FAILURE_STYLE = dict(marker="x", markersize=6, color="tab:red", linestyle="none",
                     markeredgewidth=1.6)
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


class TimeMark(NamedTuple):
    """A vertical line at a time on every time-axis panel.

    Attributes:
        label: legend text, e.g. ``"via-point"`` or ``"lever moves (update 100)"``; marks
            sharing a label share one legend entry.
        t: time [s].
        style: ``None`` for an event of the task (grey, dotted), or the snapshot style of
            the roll-out the event belongs to (dash-dotted, in that style's colour).
        joint: the one joint whose panels show it (a joint's own via-point time), or
            ``None`` for every panel.
    """

    label: str
    t: float
    style: str | None = None
    joint: int | None = None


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
    """Validate that the given fields of every snapshot have shape (n, d); a list of
    {field: (n, d) array}, one per snapshot."""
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


def _marks(marks: Sequence[TimeMark]) -> list[TimeMark]:
    """Validate the time marks: a list of TimeMark with float t."""
    out = []
    for k, m in enumerate(marks):
        if not 2 <= len(m) <= 4:
            raise ValueError(f"marks[{k}] must be (label, t[, style[, joint]]), got {m!r}")
        mark = TimeMark(*m)
        if mark.style is not None:
            _style(f"marks[{k}]", mark.style)
        joint = None if mark.joint is None else int(mark.joint)
        out.append(mark._replace(label=str(mark.label), t=float(mark.t), joint=joint))
    return out


def _limits(limits, d: int) -> list[tuple[float, float] | None]:
    """Validate D joint limits: (lo, hi) [rad] or None (unlimited) per joint."""
    if limits is None:
        return [None] * d
    if len(limits) != d:
        raise ValueError(f"limits must have D = {d} entries ((lo, hi) or None), got {len(limits)}")
    out = []
    for j, lim in enumerate(limits):
        if lim is None:
            out.append(None)
            continue
        if len(lim) != 2:
            raise ValueError(f"limits[{j}] must be (lo, hi) or None, got {lim!r}")
        out.append((float(lim[0]), float(lim[1])))
    return out


@contextmanager
def _figure(path: str | os.PathLike, width_in: float, height_in: float) -> Iterator[Figure]:
    """A constrained-layout figure under :data:`RC`, saved to path and closed on exit."""
    with matplotlib.rc_context(RC):
        fig = Figure(figsize=(min(width_in, MAX_WIDTH_IN), height_in), dpi=DPI, layout="constrained")
        yield fig
        _save(fig, path)  # a pyplot-free Figure: nothing to close, garbage-collected like any object


def _save(fig, path: str | os.PathLike) -> None:
    """Save ``fig`` as a PNG atomically (a unique temporary file renamed over ``path``): a reader
    or a killed process finds the old figure or the new one, whole."""
    from pi2jax.files import rundir

    parent = os.path.dirname(os.fspath(path))
    if parent:
        os.makedirs(parent, exist_ok=True)
    with rundir.atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=DPI, format="png")


def _grid(n_panels: int, max_cols: int = MAX_COLUMNS) -> tuple[int, int]:
    """(rows, cols): a single row up to max_cols panels, otherwise two or more rows
    (5 or 6 panels: 2 x 3, 7 or 8: 2 x 4)."""
    if n_panels <= max_cols:
        return 1, n_panels
    cols = min(max_cols, math.ceil(n_panels / 2))
    return math.ceil(n_panels / cols), cols


def _panel_width(ncol: int) -> float:
    """Width of a row of ncol panels [in], at most MAX_WIDTH_IN."""
    return min(COLUMN_WIDTH_IN * ncol, MAX_WIDTH_IN)


def _by_zorder(snapshots, arrays):
    """(snapshot, arrays) pairs, the lowest zorder (thick, final) first."""
    pairs = list(zip(snapshots, arrays))
    return sorted(pairs, key=lambda p: STYLES[p[0].style]["zorder"])


def _mark_style(style: str | None) -> dict:
    if style is None:
        return EVENT_STYLE
    return dict(color=STYLES[style]["color"], linestyle="-.", linewidth=MARK_WIDTHS[style],
                zorder=MARK_ZORDER)


def _draw_marks(ax, marks: Sequence[TimeMark], j: int | None = None) -> None:
    """The marks of joint j's panel (those of every joint, and j's own), or of a panel of no
    joint (j None: every mark)."""
    for m in marks:
        if j is None or m.joint is None or m.joint == j:
            ax.axvline(m.t, gid=m.label, **_mark_style(m.style))


def _draw_limits(ax, limit: tuple[float, float] | None, data: np.ndarray) -> bool:
    """Horizontal lines at the joint limits within LIMIT_NEAR_RAD of data (any shape);
    True when one was drawn."""
    finite = data[np.isfinite(data)]
    if limit is None or finite.size == 0:
        return False
    lo, hi = finite.min() - LIMIT_NEAR_RAD, finite.max() + LIMIT_NEAR_RAD
    near = [v for v in limit if lo <= v <= hi]
    for v in near:
        ax.axhline(v, gid="joint limit", **LIMIT_STYLE)
    return bool(near)


def _snapshot_handles(styles_labels, reference: bool = False, via: bool = False,
                      marks: Sequence[TimeMark] = (), limit: bool = False):
    """Legend handles: the snapshots (initial first), then the reference, via-points,
    time marks (one per label) and joint limits."""
    handles = [Line2D([], [], label=label, **_style(label, style))
               for label, style in styles_labels]
    if reference:
        seen_in_legend = {**_reference_style(STYLES["thick"]), "alpha": 0.75, "linewidth": 2.5}
        handles.append(Line2D([], [], label="reference $q_d$ (faint)", **seen_in_legend))
    if via:
        handles.append(Line2D([], [], label="via-point", **VIA_POINT_STYLE))
    seen = set()
    for m in marks:
        if m.label not in seen:
            seen.add(m.label)
            handles.append(Line2D([], [], label=m.label, **_mark_style(m.style)))
    if limit:
        handles.append(Line2D([], [], label="joint limit", **LIMIT_STYLE))
    return handles


def _legend(fig, handles, spare=None) -> None:
    """The legend in the spare axis (a hidden panel of the grid) if given, else below."""
    if spare is not None:
        spare.axis("off")
        spare.legend(handles=handles, loc="center", frameon=False)
        return
    fig.legend(handles=handles, loc="outside lower center", ncol=min(len(handles), 4),
               frameon=False)


def _labels(snapshots) -> list[tuple[str, str]]:
    return [(s.label, s.style) for s in snapshots]


def _finish_panels(fig: Figure, axes, n_used: int, title: str | None) -> None:
    """A grid of per-task panels: the unused ones hidden, the legend on the first, the title above."""
    for ax in list(axes.flat)[n_used:]:
        ax.set_visible(False)
    axes.flat[0].legend(fontsize=8)
    if title:
        fig.suptitle(title)


def _positive(v: np.ndarray) -> np.ndarray:
    return np.where(np.isfinite(v) & (v > 0), v, np.nan)


def _reference_style(st: dict) -> dict:
    """The faint reference line of a snapshot style: same colour and dashes, at most 1.6
    wide, below every measured line."""
    return {**st, "alpha": REFERENCE_ALPHA, "linewidth": min(st["linewidth"], REFERENCE_WIDTH),
            "zorder": REFERENCE_ZORDER}
