"""Command line: ``python -m pi2jax.train --task phantom_viapoint``.

The thin layer around the compiled core: arguments, progress, files. No maths here.
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import json
import sys
import time
from pathlib import Path

import numpy as np

from pi2jax import _runtime
from pi2jax.native_engine import ENGINES
from pi2jax.tasks import TASKS

OUTPUTS = ("history.csv", "policy.npz", "summary.json", "learning_curve.png")


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2
        self.exit(2, f"{self.prog}: error: {message}\n")


def _positive_int(minimum, maximum=None):
    def parse(text):
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be >= {minimum}, got {value}")
        if maximum is not None and value > maximum:
            raise argparse.ArgumentTypeError(f"must be <= {maximum}, got {value}")
        return value

    return parse


def parser() -> argparse.ArgumentParser:
    p = _Parser(prog="python -m pi2jax.train", description="Learn a trajectory and gain schedule with PI² (Buchli et al. 2011).")
    p.add_argument("--task", required=True, help=f"one of: {', '.join(sorted(TASKS))}")
    p.add_argument("--updates", type=_positive_int(1), default=100, help="PI² updates (default 100)")
    p.add_argument("--rollouts", type=_positive_int(2), default=None, help="new noisy roll-outs per update (default: the task's)")
    p.add_argument("--elites", type=_positive_int(0), default=None,
                   help="best roll-outs of the previous update reused in each update (default: the task's)")
    p.add_argument("--seed", type=_positive_int(0, 2**32 - 1), default=0, help="PRNG seed (default 0)")
    p.add_argument("--out", type=Path, default=None, help="output directory (default runs/TASK)")
    p.add_argument("--overwrite", action="store_true", help="replace a run already in --out")
    p.add_argument("--bound-gain-weights", action="store_true", help="also clip the gain weights to [K_min, K_max] (the gains always are)")
    p.add_argument("--engine", choices=ENGINES, default="mjx",
                   help="roll-outs in MJX (default; all CPU cores as JAX devices) or in MuJoCo's C engine (mujoco.rollout)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    return p


def _progress(u, total, cost, components, stream=sys.stderr):
    """A bar redrawn in place on a terminal; a line every tenth of the run in a log file."""
    parts = " ".join(f"{k} {v:.3g}" for k, v in components.items())
    if stream.isatty():
        width = 24
        done = int(width * u / total)
        stream.write(f"\rupdate {u:4d}/{total} [{'#' * done}{'.' * (width - done)}] cost {cost:10.4g} ({parts})   ")
    elif u % max(1, total // 10) == 0 or u == total:
        stream.write(f"update {u:4d}/{total} cost {cost:10.4g} ({parts})\n")
    stream.flush()


def _row(update, rollouts, cost, components, n_failed, wall):
    row = {"update": update, "rollouts": rollouts, "cost": float(cost)}
    row.update({f"cost_{k}": float(v) for k, v in components.items()})
    row.update({"n_failed": int(n_failed), "wall_s": round(wall, 4)})
    return row


def _snapshot_updates(spec, total):
    return sorted({u for u in spec.snapshots if u < total} | {0, total})


def main(argv=None) -> int:
    args = parser().parse_args(argv)
    if args.task not in TASKS:
        print(f"python -m pi2jax.train: error: unknown task {args.task!r}; known tasks: {', '.join(sorted(TASKS))}", file=sys.stderr)
        return 2
    out = args.out or Path("runs") / args.task
    if out.exists() and not out.is_dir():
        print(f"python -m pi2jax.train: error: --out {out} exists and is not a directory", file=sys.stderr)
        return 2
    if out.exists() and any((out / f).exists() for f in OUTPUTS) and not args.overwrite:
        print(f"python -m pi2jax.train: error: {out} already holds a run; pass --overwrite or another --out", file=sys.stderr)
        return 2

    _runtime.enable_compilation_cache()
    import jax

    from pi2jax import iteration as it
    from pi2jax.native_engine import use_engine
    from pi2jax.sharding import rollout_mesh
    from pi2jax.tasks import make_task

    overrides = {} if args.rollouts is None else {"n_rollouts": args.rollouts}
    if args.elites is not None:
        overrides["n_elite"] = args.elites
    try:
        task = make_task(args.task, **overrides)
    except (ValueError, FileNotFoundError) as err:
        print(f"python -m pi2jax.train: error: {err}", file=sys.stderr)
        return 2
    if args.bound_gain_weights:
        task = task.replace(spec=task.spec.replace(bound_gain_weights=True))
    try:
        task = use_engine(task, args.engine)
    except ValueError as err:
        print(f"python -m pi2jax.train: error: {err}", file=sys.stderr)
        return 2
    spec = task.spec
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        print(f"python -m pi2jax.train: error: cannot create --out {out}: {err.strerror}", file=sys.stderr)
        return 2

    t_start = time.perf_counter()
    state = it.init(task)
    key = jax.random.PRNGKey(args.seed)
    mesh = rollout_mesh(spec.n_rollouts + 1) if args.engine == "mjx" else None
    step = it.CompiledIteration(task, mesh, key)
    compile_s = time.perf_counter() - t_start
    devices = f"{mesh.size} devices" if mesh is not None else "1 device" if args.engine == "mjx" else "MuJoCo C engine"
    print(f"{spec.name}: K = {spec.n_rollouts} new + {spec.n_elite} elite roll-outs, N = {spec.dmp.n_steps} steps, "
          f"{args.updates} updates, {args.engine} ({devices}); compiled in {compile_s:.1f} s", file=sys.stderr)

    # Update u's call reports the noiseless roll-out of the policy it starts from (theta after u - 1
    # updates), so one more call, whose update is discarded, evaluates the final policy.
    t0 = time.perf_counter()
    rows, snapshots = [], {}
    wanted = _snapshot_updates(spec, args.updates)
    n_failed = 0
    for u in range(args.updates + 1):
        key, sub = jax.random.split(key)
        new_state, metrics = step(state, sub)
        m = jax.device_get(metrics._replace(evaluation=None))
        rows.append(_row(u, u * spec.n_rollouts, m.cost, m.components, n_failed, time.perf_counter() - t0))
        if u in wanted:
            snapshots[u] = jax.device_get(metrics.evaluation)
        _progress(u, args.updates, m.cost, m.components)
        if u < args.updates:
            state, n_failed = new_state, m.n_failed
    train_s = time.perf_counter() - t0
    if sys.stderr.isatty():
        sys.stderr.write("\n")

    with open(out / "history.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    final = snapshots[args.updates]
    _write_policy(out / "policy.npz", task, jax.device_get(state.theta), final)

    if not args.no_plots:
        _write_figures(out, task, rows, snapshots)
    summary = {"cost_initial": rows[0]["cost"], "cost_final": rows[-1]["cost"], "compile_s": round(compile_s, 2),
               "updates_s": round(train_s, 2)}
    if len(rows) > 20:
        summary["cost_20_over_initial"] = rows[20]["cost"] / rows[0]["cost"]
    if spec.summary_fn is not None:
        summary |= spec.summary_fn(final, task.hyper, spec.dmp.dt)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print("  ".join(f"{k} {v:.4g}" for k, v in summary.items()), file=sys.stderr)
    total_s = time.perf_counter() - t_start
    first, last = rows[0], rows[-1]
    print(f"cost {first['cost']:.4g} -> {last['cost']:.4g} after {args.updates} updates; "
          f"compile {compile_s:.1f} s, updates {train_s:.1f} s, total {total_s:.1f} s; wrote {out}", file=sys.stderr)
    return 0


def _write_policy(path, task, theta, final):
    from pi2jax.task import start_angles

    spec, hp = task.spec, task.hyper
    xml = Path(spec.model_file) if spec.model_file else None
    np.savez(
        path,
        task=spec.name,
        joint_names=np.array(spec.joint_names),
        dt=spec.dmp.dt,
        control_rate_hz=1.0 / spec.dmp.dt,
        t=np.arange(spec.dmp.n_steps) * spec.dmp.dt,
        q_d=np.asarray(final.plan.q_d),
        qd_d=np.asarray(final.plan.qd_d),
        kp=np.asarray(final.plan.kp),
        kd=np.asarray(final.plan.kd),
        q_sim=np.asarray(final.record.q),
        theta_traj=np.asarray(theta["traj"]),
        theta_gain=np.asarray(theta["gain"]),
        xi=np.asarray(hp.xi), k_min=np.asarray(hp.k_min), k_max=np.asarray(hp.k_max),
        q0=np.asarray(start_angles(task)), goal=np.asarray(hp.goal),
        model_sha256=hashlib.sha256(xml.read_bytes()).hexdigest() if xml else "",
        pi2jax_version=__import__("pi2jax").__version__,
    )


def _write_figures(out, task, rows, snapshots):
    from pi2jax import plots

    spec = task.spec
    history = {k: np.array([r[k] for r in rows]) for k in rows[0]}
    plots.learning_curve(history, out / "learning_curve.png", components=spec.components, title=spec.name)
    t = np.arange(spec.dmp.n_steps) * spec.dmp.dt
    ups = sorted(snapshots)
    middle = ups[1:-1]
    styles = {ups[0]: "thin", ups[-1]: "thick"} | {u: ("dashed", "dotted")[i % 2] for i, u in enumerate(middle)}
    snaps = [plots.Snapshot(f"update {u}", np.asarray(snapshots[u].record.q), np.asarray(snapshots[u].plan.q_d),
                            np.asarray(snapshots[u].plan.kp), styles[u]) for u in ups]
    c = task.hyper.cost
    if "trajectories" in spec.figures:
        via = []
        if "via_step" in c and "via_joint" in c:
            via = [(int(j), float(s) * spec.dmp.dt, float(v)) for j, s, v in zip(c["via_joint"], c["via_step"], c["via_target"])]
        plots.trajectories(t, snaps, out / "trajectories.png", joint_names=spec.joint_names, via_points=via, title=spec.name)
    if "gain_schedules" in spec.figures:
        plots.gain_schedules(t, snaps, out / "gain_schedules.png", joint_names=spec.joint_names, title=spec.name)
    if "end_effector_paths" in spec.figures:
        paths = [(f"update {u}", np.asarray(snapshots[u].record.sites[:, 0]), styles[u]) for u in ups]
        via_point = np.asarray(c["via_point"]) if "via_point" in c else None
        plots.end_effector_paths(paths, out / "end_effector_paths.png", via_point=via_point, title=spec.name)


if __name__ == "__main__":
    sys.exit(main())
