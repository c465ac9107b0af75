"""The benchmarks' figures: roll-out throughput against K (``benchmarks/throughput.py``), the
optimizers' cost and exploration against roll-outs spent (``benchmarks/optimizers.py``), and
success against a model error (``benchmarks/randomized.py``). Styles and helpers are
:mod:`pi2jax.figures.canvas`'s; the same rules as :mod:`pi2jax.figures.plots` (shapes checked
before anything is drawn, a one-line ValueError otherwise, the saved and closed figure returned).
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Mapping, Sequence

import numpy as np
from matplotlib.figure import Figure

from pi2jax.figures.canvas import (ROW_HEIGHT_IN, _array, _figure, _finish_panels, _grid,
                                   _panel_width, _positive)


#: Line properties of the throughput benchmark's methods.
METHOD_STYLES: dict[str, dict] = {
    "pi2jax-mjx": dict(color="tab:blue", marker="o", linestyle="-"),
    "pi2jax-mujoco": dict(color="tab:green", marker="s", linestyle="-"),
    "numpy-loop": dict(color="tab:red", marker="v", linestyle="--"),
    "c-floor": dict(color="black", marker="D", linestyle=":"),
}


def _tasks_and_methods(entries: Sequence[Mapping], keys: Sequence[str], figure: str, noun: str):
    """(tasks, methods) of a benchmark figure's entries, each in order of first appearance;
    ValueError (one line) when there are none or one lacks a key."""
    if not entries:
        raise ValueError(f"{figure}: no {noun}s to plot")
    for key in keys:
        if any(key not in e for e in entries):
            raise ValueError(f"{figure}: every {noun} needs {key!r}")
    return list(dict.fromkeys(e["task"] for e in entries)), list(dict.fromkeys(e["method"] for e in entries))


def throughput(rows: Sequence[Mapping], path: str | os.PathLike, *,
               title: str | None = None) -> Figure:
    """Roll-out steps/s against K (log-log), one panel per task, one line per method.

    rows: dicts with "task", "method", "K" and "steps_per_s" (benchmarks/throughput.py's
    results). Returns the saved and closed figure.
    """
    tasks, methods = _tasks_and_methods(rows, ("task", "method", "K", "steps_per_s"), "throughput", "row")
    n_rows, n_cols = _grid(len(tasks))
    with _figure(path, _panel_width(n_cols), ROW_HEIGHT_IN * n_rows + 0.4) as fig:
        axes = fig.subplots(n_rows, n_cols, squeeze=False)
        for ax, task in zip(axes.flat, tasks):
            for method in methods:
                pts = sorted((r["K"], r["steps_per_s"]) for r in rows
                             if r["task"] == task and r["method"] == method)
                if pts:
                    k, sps = zip(*pts)
                    ax.loglog(k, sps, label=method, **METHOD_STYLES.get(method, {}))
            ax.set_title(task)
            ax.set_xlabel("roll-outs per update K")
            ax.set_ylabel("roll-out steps / s")
            ax.grid(True, which="both", alpha=0.3)
        _finish_panels(fig, axes, len(tasks), title)
    return fig


def _optimizer_panels(curves, path, title, required, name, ylabel, draw) -> Figure:
    """One log-scale panel per task of benchmarks/optimizers.py's curves, one colour per method,
    dotted lines at each curve's "budget" marks; ``draw(ax, curve, xs, color)`` draws a curve."""
    tasks, methods = _tasks_and_methods(curves, required, name, "curve")
    colors = {m: f"C{i % 10}" for i, m in enumerate(methods)}
    n_rows, n_cols = _grid(len(tasks), 3)
    with _figure(path, _panel_width(n_cols), ROW_HEIGHT_IN * n_rows + 0.6) as fig:
        axes = fig.subplots(n_rows, n_cols, squeeze=False)
        for ax, task in zip(axes.flat, tasks):
            for c in (c for c in curves if c["task"] == task):
                draw(ax, c, _array("counts", c["counts"], 1), colors[c["method"]])
                for mark in np.atleast_1d(c.get("budget") or []):
                    ax.axvline(mark, color="0.5", linestyle=":", linewidth=0.8)
            ax.set_yscale("log")
            ax.set_title(task)
            ax.set_xlabel("roll-outs spent")
            ax.set_ylabel(ylabel)
            ax.grid(True, which="major", alpha=0.3)
        _finish_panels(fig, axes, len(tasks), title)
    return fig


def optimizer_curves(curves: Sequence[Mapping], path: str | os.PathLike, *, title: str | None = None) -> Figure:
    """Learning curves of several optimizers on several tasks (benchmarks/optimizers.py): one panel
    per task, cost of the noiseless mean (log) against the roll-outs spent, median and interquartile
    band over seeds per method; dotted lines at the budgets.

    curves: dicts with "task", "method", "counts" (G + 1,) roll-outs spent, "costs" (S, G + 1) and
    optionally "budget" (one count or several: dotted lines). Returns the saved and closed figure.
    """
    def draw(ax, c, xs, color):
        cost = _array("costs", c["costs"], 2)
        if cost.shape[1] != xs.shape[0]:
            raise ValueError(f"optimizer_curves: costs must be (S, {xs.shape[0]}), got {cost.shape}")
        cost = np.where(np.isfinite(cost), cost, np.nan)
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            q25, q50, q75 = np.nanpercentile(cost, [25, 50, 75], axis=0)
        ax.fill_between(xs, _positive(q25), _positive(q75), color=color, alpha=0.2, linewidth=0)
        ax.plot(xs, _positive(q50), color=color, linewidth=1.5, label=c["method"])

    return _optimizer_panels(curves, path, title, ("task", "method", "counts", "costs"), "optimizer_curves",
                             "cost of the mean", draw)


def optimizer_exploration(curves: Sequence[Mapping], path: str | os.PathLike, *,
                          title: str | None = None) -> Figure:
    """The exploration of several optimizers on several tasks (benchmarks/optimizers.py): one panel
    per task, the variance each method explores with (log), over the task's sigma^2 of the group,
    against the roll-outs spent; one colour per method, a solid line for the trajectory group and
    a dashed one for the gains; dotted lines at the budgets.

    curves: dicts with "task", "method", "counts" (G + 1,), "exploration" {group: (G,)} (the
    median over seeds before each generation) and optionally "budget". Returns the saved and
    closed figure."""
    styles = {"traj": "-", "gain": "--"}

    def draw(ax, c, xs, color):
        for group, values in (c["exploration"] or {}).items():
            v = _array("exploration", values, 1)
            if v.shape[0] != xs.shape[0] - 1:
                raise ValueError(f"optimizer_exploration: exploration[{group!r}] must be "
                                 f"({xs.shape[0] - 1},), got {v.shape}")
            ax.plot(xs[:-1], _positive(v), color=color, linewidth=1.2, linestyle=styles.get(group, ":"),
                    label=f"{c['method']} {group}")

    return _optimizer_panels(curves, path, title, ("task", "method", "counts", "exploration"),
                             "optimizer_exploration", "exploration / task's σ²", draw)


def success_against_error(panels: Sequence[Mapping], path: str | os.PathLike, *,
                          title: str | None = None) -> Figure:
    """Success against error magnitude (benchmarks/randomized.py): one panel per kind of error,
    the share of policies that succeed against the error's value (0: the nominal model), one line
    per training (e.g. nominal, randomised).

    panels: dicts with "name" (the panel's title), "xlabel", "x" (P,) the error values and
    "series" {label: (P,) success shares in [0, 1]}. Returns the saved and closed figure."""
    if not panels:
        raise ValueError("success_against_error: no panels to plot")
    labels = list(dict.fromkeys(label for p in panels for label in p["series"]))
    styles = {label: dict(color=f"C{i % 10}", marker="os^v"[i % 4]) for i, label in enumerate(labels)}
    n_rows, n_cols = _grid(len(panels), 4)
    with _figure(path, _panel_width(n_cols), ROW_HEIGHT_IN * n_rows + 0.6) as fig:
        axes = fig.subplots(n_rows, n_cols, squeeze=False)
        for ax, panel in zip(axes.flat, panels):
            x = _array("x", panel["x"], 1)
            order = np.argsort(x)
            for label, values in panel["series"].items():
                y = _array(f"series[{label!r}]", values, 1)
                if y.shape != x.shape:
                    raise ValueError(f"success_against_error: series {label!r} of {panel['name']!r} "
                                     f"must be {x.shape}, got {y.shape}")
                ax.plot(x[order], y[order], label=label, linewidth=1.3, **styles[label])
            ax.set_ylim(-0.05, 1.05)
            ax.set_title(panel["name"])
            ax.set_xlabel(panel.get("xlabel", "error"))
            ax.set_ylabel("policies that succeed")
            ax.grid(True, alpha=0.3)
        _finish_panels(fig, axes, len(panels), title)
    return fig
