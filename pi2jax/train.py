"""Command line: ``python -m pi2jax.train --task phantom_viapoint``.

The thin layer around the compiled core: arguments, progress, files. No maths here.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import signal
import sys
import time
from pathlib import Path
from typing import NamedTuple

import numpy as np

from pi2jax import _runtime, cli
from pi2jax.native_engine import ENGINES
from pi2jax.tasks import TASKS, factory

PROG = "python -m pi2jax.train"
OUTPUTS = ("history.csv", "policy.npz", "summary.json", "learning_curve.png")


def parser() -> argparse.ArgumentParser:
    p = cli.Parser(prog=PROG, description="Learn a trajectory and gain schedule with PI² (Buchli et al. 2011).")
    p.add_argument("--task", help=f"one of: {', '.join(sorted(TASKS))}, or module.path:function returning a Task "
                                  "(with --resume: taken from the run)")
    p.add_argument("--updates", type=cli.bounded_int(1), default=None, help="PI² updates (default 100; with --resume: the run's)")
    p.add_argument("--rollouts", type=cli.bounded_int(2), default=None, help="new noisy roll-outs per update (default: the task's)")
    p.add_argument("--elites", type=cli.bounded_int(0), default=None,
                   help="best roll-outs of the previous update reused in each update (default: the task's)")
    p.add_argument("--seed", type=cli.bounded_int(0, 2**32 - 1), default=None, help="PRNG seed (default 0)")
    p.add_argument("--seeds", type=cli.bounded_int(1, 4096), default=None,
                   help="train S independent learners, seeds SEED..SEED+S-1, in one compiled function (default 1)")
    p.add_argument("--out", type=Path, default=None, help="output directory (default runs/TASK)")
    p.add_argument("--overwrite", action="store_true", help="replace a run already in --out")
    p.add_argument("--bound-gain-weights", action="store_true", default=None,
                   help="also clip the gain weights to [K_min, K_max] (the gains always are)")
    p.add_argument("--checkpoint-every", type=cli.bounded_int(1), default=10,
                   help="write DIR/checkpoint.npz every this many updates (default 10), atomically")
    p.add_argument("--resume", type=Path, default=None, metavar="DIR",
                   help="continue the run in DIR from its checkpoint (same task and settings; --updates may extend it)")
    p.add_argument("--engine", choices=ENGINES, default=None,
                   help="roll-outs in MJX (default; all CPU cores as JAX devices) or in MuJoCo's C engine (mujoco.rollout)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    return p


def _progress(u, total, cost, components, stream=None, label="cost"):
    """A bar redrawn in place on a terminal; a line every tenth of the run in a log file."""
    stream = sys.stderr if stream is None else stream  # looked up now: sys.stderr may have been replaced
    parts = " ".join(f"{k} {v:.3g}" for k, v in components.items())
    parts = f" ({parts})" if parts else ""
    if stream.isatty():
        width = 24
        done = int(width * u / total)
        stream.write(f"\rupdate {u:4d}/{total} [{'#' * done}{'.' * (width - done)}] {label} {cost:10.4g}{parts}   ")
    elif u % max(1, total // 10) == 0 or u == total:
        stream.write(f"update {u:4d}/{total} {label} {cost:10.4g}{parts}\n")
    stream.flush()


def _row(update, rollouts, cost, components, n_failed, skipped, wall):
    row = {"update": update, "rollouts": rollouts, "cost": float(cost)}
    row.update({f"cost_{k}": float(v) for k, v in components.items()})
    row.update({"n_failed": int(n_failed), "skipped": int(skipped), "wall_s": round(wall, 4)})
    return row


def _snapshot_updates(info, total):
    return sorted({u for u in info.snapshots if u < total} | {0, total})


def _error(message: str) -> int:
    return cli.error(PROG, message)


def _resolve(args):
    """Settings of a new run, or of the run in --resume checked against what was given. Returns
    (settings dict, checkpoint or None, output directory); raises ValueError with a one-line message."""
    from pi2jax import checkpoint

    given = {"task": args.task, "seed": args.seed, "seeds": args.seeds, "n_rollouts": args.rollouts, "n_elite": args.elites,
             "bound_gain_weights": args.bound_gain_weights, "engine": args.engine}
    if args.resume is None:
        if args.task is None:
            raise ValueError("the following arguments are required: --task (or --resume DIR)")
        factory(args.task)  # unknown task or unimportable module: a one-line error before anything is written
        out = args.out or Path("runs") / args.task.replace(":", "_").split(".")[-1]
        if out.exists() and not out.is_dir():
            raise ValueError(f"--out {out} exists and is not a directory")
        if out.exists() and any((out / f).exists() for f in (*OUTPUTS, checkpoint.FILE)) and not args.overwrite:
            raise ValueError(f"{out} already holds a run; pass --resume {out}, --overwrite or another --out")
        seed, seeds = args.seed or 0, args.seeds or 1
        if seed + seeds - 1 > 2**32 - 1:
            raise ValueError(f"--seed {seed} with --seeds {seeds} goes past the largest seed, 4294967295")
        settings = {**given, "seed": seed, "seeds": seeds, "bound_gain_weights": bool(args.bound_gain_weights),
                    "engine": args.engine or "mjx", "updates": args.updates or 100}
        return settings, None, out
    if args.out is not None and args.out != args.resume:
        raise ValueError("give --resume DIR or --out DIR, not two different directories")
    ck = checkpoint.load(args.resume)
    cfg = {"seeds": 1, **ck["config"]}
    for name, value in given.items():
        if value is not None and value != cfg[name]:
            raise ValueError(f"--resume {args.resume} holds a run with {name} = {cfg[name]!r}, not {value!r}")
    settings = {**cfg, "updates": args.updates or cfg["updates"]}
    if ck["next_call"] > settings["updates"] + 1:
        raise ValueError(f"--resume {args.resume} is past update {settings['updates']} already; pass a larger --updates")
    return settings, ck, args.resume


def _snapshot(evaluation) -> dict:
    """What the figures need of one evaluation roll-out (NumPy): "q", "q_d", "kp" (N, D), "sites"
    (N, n_sites, 3) and "qpos" (N, nq), the whole model's positions (the lever's or door's angle)."""
    return {"q": np.asarray(evaluation.record.q), "q_d": np.asarray(evaluation.plan.q_d),
            "kp": np.asarray(evaluation.plan.kp), "sites": np.asarray(evaluation.record.sites),
            "qpos": np.asarray(evaluation.record.qpos)}


def _write_history(path, rows):
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def _build_task(settings):
    """The configured task; ValueError (one line) for anything that keeps it from being built."""
    from pi2jax.native_engine import use_engine
    from pi2jax.tasks import accepts, contract, make_task

    name = settings["task"]
    overrides = {k: settings[k] for k in ("n_rollouts", "n_elite") if settings[k] is not None}
    for k, flag in (("n_rollouts", "--rollouts"), ("n_elite", "--elites")):
        if k in overrides and not accepts(name, k):
            raise ValueError(f"task {name!r} takes no {k}, so {flag} cannot be set")
    try:
        task = make_task(name, **overrides)
    except (ValueError, FileNotFoundError):
        raise
    except Exception as err:  # a user's task function failed: say where, in one line
        raise ValueError(f"task {name!r} failed to build: {type(err).__name__}: {str(err).splitlines()[0] if str(err) else ''}") from None
    task = contract.check(task)  # a user's task built without tasks.build.make: its costs' shapes
    if settings["bound_gain_weights"]:
        task = task.replace(spec=task.spec.replace(bound_gain_weights=True))
    return use_engine(task, settings["engine"])


def main(argv=None) -> int:
    args = parser().parse_args(argv)
    try:
        cli.setup_cpu()
        settings, ck, out = _resolve(args)
    except ValueError as err:
        return _error(str(err))

    export_dir = os.path.join(_runtime.enable_compilation_cache(), "exported")
    import jax
    import jax.numpy as jnp

    from pi2jax import checkpoint
    from pi2jax import iteration as it
    from pi2jax import policy
    from pi2jax.pi2 import Elites
    from pi2jax.sharding import rollout_mesh

    try:
        task = _build_task(settings)
    except (ValueError, FileNotFoundError) as err:
        return _error(str(err))
    spec, info = task.spec, task.info
    settings |= {"n_rollouts": spec.n_rollouts, "n_elite": spec.n_elite}
    config = {k: settings[k] for k in ("task", "seed", "seeds", "n_rollouts", "n_elite", "bound_gain_weights", "engine", "updates")}
    updates, n_seeds = settings["updates"], settings["seeds"]
    batched = n_seeds > 1  # S learners: every array of state, key and metrics has a leading S axis
    seeds = [settings["seed"] + s for s in range(n_seeds)]
    dirs = [out / f"seed_{seed}" for seed in seeds] if batched else [out]
    try:
        for d in dirs:
            d.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        return _error(f"cannot create --out {out}: {err.strerror}")

    def learner(tree, s):
        return jax.tree.map(lambda x: x[s], tree) if batched else tree

    t_start = time.perf_counter()
    if ck is None:
        if batched:
            state, key = it.init_seeds(task, n_seeds), it.seed_keys(settings["seed"], n_seeds)
        else:
            state, key = it.init(task), jax.random.PRNGKey(settings["seed"])
        start, n_failed, rows, snapshots = 0, [0] * n_seeds, [[] for _ in seeds], [{} for _ in seeds]
        skipped = [0] * n_seeds
    else:
        fresh = it.init_seeds(task, n_seeds) if batched else it.init(task)
        saved = jax.tree.map(jnp.asarray, ck["state"])
        state = it.LearnerState(saved["theta"], saved["update"], Elites(**saved["elites"]))
        if jax.tree.structure(state) != jax.tree.structure(fresh) or any(
                a.shape != b.shape for a, b in zip(jax.tree.leaves(state), jax.tree.leaves(fresh))):
            return _error(f"the checkpoint in {out} does not fit task {info.name} as configured")
        key = jnp.asarray(ck["key"])
        per = (lambda x: x) if batched else (lambda x: [x])
        start, n_failed, snapshots = ck["next_call"], per(ck["n_failed"]), per(ck["snapshots"])
        rows = [r[:start] for r in per(ck["rows"])]
        skipped = per(ck["skipped"])
    # One learner: its roll-outs split over the devices; S learners: the learners split over them.
    mesh = rollout_mesh(n_seeds if batched else spec.n_rollouts + 1) if settings["engine"] == "mjx" else None
    step = it.CompiledIteration(task, mesh, key, n_seeds=n_seeds if batched else None, export_dir=export_dir)
    compile_s = time.perf_counter() - t_start
    devices = f"{mesh.size} devices" if mesh is not None else "1 device" if settings["engine"] == "mjx" else "MuJoCo C engine"
    resumed = "" if ck is None else f", resumed at update {start}"
    learners = f", {n_seeds} seeds ({seeds[0]}-{seeds[-1]})" if batched else ""
    print(f"{info.name}: K = {spec.n_rollouts} new + {spec.n_elite} elite roll-outs, N = {spec.dmp.n_steps} steps, "
          f"{updates} updates{learners}, {settings['engine']} ({devices}){resumed}; compiled in {compile_s:.1f} s"
          f"{' (lowered iteration from the cache)' if step.from_export else ''}", file=sys.stderr)

    def save_checkpoint(next_call):
        pick = (lambda x: x) if batched else (lambda x: x[0])
        checkpoint.save(out, config=config, state=jax.device_get(state), key=key, next_call=next_call,
                        n_failed=pick(n_failed), skipped=pick(skipped), rows=pick(rows), snapshots=pick(snapshots))

    def split(key):
        if batched:
            pairs = jax.vmap(jax.random.split)(key)
            return pairs[:, 0], pairs[:, 1]
        return tuple(jax.random.split(key))

    stop = []
    previous = {s: signal.signal(s, lambda signum, frame: stop.append(signum)) for s in (signal.SIGINT, signal.SIGTERM)}
    # Call u reports the noiseless roll-out of the policy it starts from (theta after u updates) and
    # makes update u + 1; the last call's update is discarded. A checkpoint before call u holds theta_u.
    t0 = time.perf_counter()
    wanted = _snapshot_updates(info, updates)
    final = None
    try:
        for u in range(start, updates + 1):
            if (u % args.checkpoint_every == 0 or u == updates) and not (ck is not None and u == start):
                save_checkpoint(u)
            key, sub = split(key)
            new_state, metrics = step(state, sub)
            stopping = bool(stop)  # read once: a signal arriving below must not find a stale evaluation
            m = jax.device_get(metrics._replace(evaluation=None))
            wall = time.perf_counter() - t0
            for s in range(n_seeds):
                ms = learner(m, s)
                rows[s].append(_row(u, u * spec.n_rollouts, ms.cost, ms.components, n_failed[s], skipped[s], wall))
            if u in wanted or u == updates or stopping:
                evaluation = jax.device_get(metrics.evaluation)
                if u in wanted:
                    for s in range(n_seeds):
                        snapshots[s][u] = _snapshot(learner(evaluation, s))
                if u == updates:
                    final = evaluation
            if batched:
                _progress(u, updates, float(np.nanmedian(m.cost)), {}, label=f"median cost of {n_seeds} seeds")
            else:
                _progress(u, updates, m.cost, m.components)
            if u < updates:
                state, n_failed = new_state, [int(x) for x in np.atleast_1d(m.n_failed)]
                skipped = [int(x) for x in np.atleast_1d(m.skipped)]
                for s in np.flatnonzero(skipped):
                    who = f" (seed {seeds[s]})" if batched else ""
                    print(f"\nupdate {u + 1}{who}: every roll-out failed (NaN or inf cost); parameters left unchanged", file=sys.stderr)
                if stopping:
                    save_checkpoint(u + 1)
                    for s, d in enumerate(dirs):
                        _write_history(d / "history.csv", rows[s])
                    if not args.no_plots:
                        last = [snaps if u in snaps else {**snaps, u: _snapshot(learner(evaluation, s))} for s, snaps in enumerate(snapshots)]
                        _write_all_figures(out, dirs, task, rows, last, seeds)
                    name = signal.Signals(stop[0]).name
                    print(f"\n{name}: stopped after update {u + 1} of {updates}; wrote the checkpoint, history and figures "
                          f"to {out}; continue with --resume {out}", file=sys.stderr)
                    return 130
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
    train_s = time.perf_counter() - t0
    if sys.stderr.isatty():
        sys.stderr.write("\n")

    theta = jax.device_get(state.theta)
    summaries = []
    for s, d in enumerate(dirs):
        _write_history(d / "history.csv", rows[s])
        ev = learner(final, s)
        policy.save(d / "policy.npz", task, learner(theta, s), ev, task_ref=settings["task"])
        r = rows[s]
        summary = {"cost_initial": r[0]["cost"], "cost_final": r[-1]["cost"], "compile_s": round(compile_s, 2),
                   "updates_s": round(train_s, 2)}
        if len(r) > 20:
            summary["cost_20_over_initial"] = r[20]["cost"] / r[0]["cost"]
        if info.summary_fn is not None:
            summary |= info.summary_fn(ev, task.hyper, spec.dmp.dt)
        (d / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        summaries.append(summary)
    if not args.no_plots:
        _write_all_figures(out, dirs, task, rows, snapshots, seeds)
    if batched:
        summary = _seeds_summary(seeds, summaries)
        (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    shown = {k: v for k, v in summary.items() if not batched or k.endswith("_median")}
    print("  ".join(f"{k} {v:.4g}" for k, v in shown.items() if isinstance(v, float | int)), file=sys.stderr)
    total_s = time.perf_counter() - t_start
    first = np.median([r[0]["cost"] for r in rows])
    last = np.median([r[-1]["cost"] for r in rows])
    what = f"median over {n_seeds} seeds, " if batched else ""
    print(f"cost {first:.4g} -> {last:.4g} after {updates} updates ({what}compile {compile_s:.1f} s, updates {train_s:.1f} s, "
          f"total {total_s:.1f} s); wrote {out}", file=sys.stderr)
    return 0


def _seeds_summary(seeds, summaries) -> dict:
    """Median and quartiles over seeds of every number the runs' summaries share, and the seeds' own."""
    out = {"seeds": seeds, "compile_s": summaries[0]["compile_s"], "updates_s": summaries[0]["updates_s"]}
    for k in summaries[0]:
        if k in out:
            continue
        values = np.array([s[k] for s in summaries], float)
        q25, q50, q75 = np.nanpercentile(values, [25, 50, 75])
        out |= {f"{k}_median": float(q50), f"{k}_q25": float(q25), f"{k}_q75": float(q75)}
    return out


def _write_all_figures(out, dirs, task, rows, snapshots, seeds):
    """One learner: its figures in ``out``. S learners: the median and interquartile learning curve in
    ``out``, and each learner's figures in its own directory."""
    if len(dirs) == 1:
        _write_figures(out, task, rows[0], snapshots[0])
        return
    from pi2jax import plots

    n = min(len(r) for r in rows)
    costs = np.array([[row["cost"] for row in r[:n]] for r in rows])
    plots.learning_curve_seeds(np.arange(n), costs, out / "learning_curve.png", title=task.info.name, seeds=seeds)
    for d, r, snaps in zip(dirs, rows, snapshots):
        _write_figures(d, task, r, snaps)


def _write_figures(out, task, rows, snapshots):
    """One learner's figures in ``out``: the learning curve of its history rows and, per
    ``info.figures``, the figures of its snapshots {update: :func:`_snapshot`}."""
    from pi2jax import plots

    spec, info, c, dt = task.spec, task.info, task.hyper.cost, task.spec.dmp.dt
    history = {k: np.array([r[k] for r in rows]) for k in rows[0]}
    plots.learning_curve(history, out / "learning_curve.png", components=info.components,
                         title=info.name, success=_success_column(info, history))
    t = np.arange(spec.dmp.n_steps) * dt
    ups = sorted(snapshots)
    styles = _snapshot_styles(ups)
    snaps = [plots.Snapshot(f"update {u}", snapshots[u]["q"], snapshots[u]["q_d"],
                            snapshots[u]["kp"], styles[u]) for u in ups]
    obj = _object(c)
    angles = _object_angles(obj, snapshots) if obj else {}
    onsets = _onset_marks(obj, angles, styles, dt) if obj else []
    marks = _via_marks(c, dt) + onsets
    if "trajectories" in info.figures:
        plots.trajectories(t, snaps, out / "trajectories.png", joint_names=info.joint_names,
                           via_points=_via_points(c, dt), title=info.name, marks=marks,
                           limits=_joint_limits(task))
    if "gain_schedules" in info.figures:
        plots.gain_schedules(t, snaps, out / "gain_schedules.png", joint_names=info.joint_names,
                             title=info.name, marks=marks)
    if "end_effector_paths" in info.figures:
        paths = [(f"update {u}", snapshots[u]["sites"][:, 0], styles[u]) for u in ups]
        via_point = np.asarray(c["via_point"]) if "via_point" in c else None
        plots.end_effector_paths(paths, out / "end_effector_paths.png", via_point=via_point,
                                 title=info.name)
    if "object_angle" in info.figures and angles:
        curves = [(f"update {u}", angles[u], styles[u]) for u in sorted(angles)]
        plots.object_angle(t, curves, out / "object_angle.png", threshold=obj.threshold,
                           threshold_label=obj.threshold_label, ylabel=obj.ylabel, marks=onsets,
                           title=info.name)


def _snapshot_styles(ups) -> dict:
    """{update: line style} of the sorted snapshot updates: the first thin, the last thick, the
    ones between dashed and dotted in turn."""
    middle = {u: ("dashed", "dotted")[i % 2] for i, u in enumerate(ups[1:-1])}
    return {ups[0]: "thin", **middle, ups[-1]: "thick"}


def _success_column(info, history) -> str | None:
    """The history column of a task's terminal success term ("cost_switch", "cost_door": zero,
    or at most 1e-6, when the task is achieved), or None."""
    return next((f"cost_{n}" for n in info.components
                 if n in SUCCESS_TERMS and f"cost_{n}" in history), None)


def _via_points(cost, dt) -> list:
    """(joint, t [s], angle [rad]) of per-joint via-points (cost keys via_joint, via_step,
    via_target: (V,) each), drawn as circles."""
    if not {"via_joint", "via_step", "via_target"} <= set(cost):
        return []
    return [(int(j), float(s) * dt, float(v))
            for j, s, v in zip(cost["via_joint"], cost["via_step"], cost["via_target"])]


def _via_marks(cost, dt) -> list:
    """Time marks (label, t [s], None) at the via-point times (cost key via_step): one for a
    task-space via-point, one per time for per-joint via-points (drawn as circles too)."""
    if "via_step" not in cost:
        return []
    steps = np.atleast_1d(np.asarray(cost["via_step"]))
    label = "via-point" if steps.size == 1 else "via-point times"
    return [(label, float(k) * dt, None) for k in steps]


SUCCESS_TERMS = ("switch", "door")


class _Object(NamedTuple):
    """The object a task moves: its name, qpos address, success threshold [rad], the distance
    from rest that counts as moving [rad] (signed: opening only, else either way), and texts."""

    name: str
    qpos: int
    threshold: float
    moves: float
    signed: bool
    ylabel: str
    threshold_label: str


def _object(cost) -> _Object | None:
    """The switch's lever or the door, found from the task's cost parameters; None if neither.
    Motion onset uses the tasks' own thresholds (phantom_switch.LEVER_MOVES, cbi_door.DOOR_MOVES)."""
    from pi2jax.tasks.cbi_door import DOOR_MOVES as DOOR_MOVES_RAD
    from pi2jax.tasks.phantom_switch import LEVER_MOVES as LEVER_MOVES_RAD

    if "switch_qpos" in cost and "threshold" in cost:
        return _Object("lever", int(cost["switch_qpos"]), float(cost["threshold"]),
                       LEVER_MOVES_RAD, False, "lever angle [rad]", "switch threshold")
    if "door_qpos" in cost and "psi_max" in cost:
        return _Object("door", int(cost["door_qpos"]), float(cost["psi_max"]), DOOR_MOVES_RAD,
                       True, "door angle $\\psi$ [rad]", "$\\psi_{max}$ (success)")
    return None


def _object_angles(obj, snapshots) -> dict:
    """{update: (N,) the object's angle [rad]} of the snapshots that kept "qpos" (N, nq); a
    snapshot from an older checkpoint without it is left out."""
    return {u: np.asarray(s["qpos"])[:, obj.qpos] for u, s in snapshots.items() if "qpos" in s}


def _onset(obj, angle) -> int | None:
    """The first step at which the object's angle (N,) is further than obj.moves from rest."""
    moved = angle - angle[0]
    steps = np.flatnonzero((moved if obj.signed else np.abs(moved)) > obj.moves)
    return int(steps[0]) if steps.size else None


def _onset_marks(obj, angles, styles, dt) -> list:
    """Time marks (label, t [s], style) of when the object starts to move in each snapshot."""
    marks = []
    for u in sorted(angles):
        step = _onset(obj, angles[u])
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


if __name__ == "__main__":
    sys.exit(main())
