"""Command line: ``python -m pi2jax.train --task phantom_viapoint``.

The thin layer around the compiled core: arguments, progress, files. No maths here.
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import json
import signal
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
    p.add_argument("--task", help=f"one of: {', '.join(sorted(TASKS))} (with --resume: taken from the run)")
    p.add_argument("--updates", type=_positive_int(1), default=None, help="PI² updates (default 100; with --resume: the run's)")
    p.add_argument("--rollouts", type=_positive_int(2), default=None, help="new noisy roll-outs per update (default: the task's)")
    p.add_argument("--elites", type=_positive_int(0), default=None,
                   help="best roll-outs of the previous update reused in each update (default: the task's)")
    p.add_argument("--seed", type=_positive_int(0, 2**32 - 1), default=None, help="PRNG seed (default 0)")
    p.add_argument("--out", type=Path, default=None, help="output directory (default runs/TASK)")
    p.add_argument("--overwrite", action="store_true", help="replace a run already in --out")
    p.add_argument("--bound-gain-weights", action="store_true", default=None,
                   help="also clip the gain weights to [K_min, K_max] (the gains always are)")
    p.add_argument("--checkpoint-every", type=_positive_int(1), default=10,
                   help="write DIR/checkpoint.npz every this many updates (default 10), atomically")
    p.add_argument("--resume", type=Path, default=None, metavar="DIR",
                   help="continue the run in DIR from its checkpoint (same task and settings; --updates may extend it)")
    p.add_argument("--engine", choices=ENGINES, default=None,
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


def _error(message: str) -> int:
    print(f"python -m pi2jax.train: error: {message}", file=sys.stderr)
    return 2


def _resolve(args):
    """Settings of a new run, or of the run in --resume checked against what was given. Returns
    (settings dict, checkpoint or None, output directory); raises ValueError with a one-line message."""
    from pi2jax import checkpoint

    given = {"task": args.task, "seed": args.seed, "n_rollouts": args.rollouts, "n_elite": args.elites,
             "bound_gain_weights": args.bound_gain_weights, "engine": args.engine}
    if args.resume is None:
        if args.task is None:
            raise ValueError("the following arguments are required: --task (or --resume DIR)")
        out = args.out or Path("runs") / args.task
        if out.exists() and not out.is_dir():
            raise ValueError(f"--out {out} exists and is not a directory")
        if out.exists() and any((out / f).exists() for f in (*OUTPUTS, checkpoint.FILE)) and not args.overwrite:
            raise ValueError(f"{out} already holds a run; pass --resume {out}, --overwrite or another --out")
        settings = {**given, "seed": args.seed or 0, "bound_gain_weights": bool(args.bound_gain_weights),
                    "engine": args.engine or "mjx", "updates": args.updates or 100}
        return settings, None, out
    if args.out is not None and args.out != args.resume:
        raise ValueError("give --resume DIR or --out DIR, not two different directories")
    ck = checkpoint.load(args.resume)
    cfg = ck["config"]
    for name, value in given.items():
        if value is not None and value != cfg[name]:
            raise ValueError(f"--resume {args.resume} holds a run with {name} = {cfg[name]!r}, not {value!r}")
    settings = {**cfg, "updates": args.updates or cfg["updates"]}
    if ck["next_call"] > settings["updates"] + 1:
        raise ValueError(f"--resume {args.resume} is past update {settings['updates']} already; pass a larger --updates")
    return settings, ck, args.resume


def _snapshot(evaluation) -> dict:
    """What the figures need of one evaluation roll-out (NumPy)."""
    return {"q": np.asarray(evaluation.record.q), "q_d": np.asarray(evaluation.plan.q_d),
            "kp": np.asarray(evaluation.plan.kp), "sites": np.asarray(evaluation.record.sites)}


def _write_history(path, rows):
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def main(argv=None) -> int:
    args = parser().parse_args(argv)
    if args.task is not None and args.task not in TASKS:
        return _error(f"unknown task {args.task!r}; known tasks: {', '.join(sorted(TASKS))}")
    try:
        settings, ck, out = _resolve(args)
    except ValueError as err:
        return _error(str(err))

    _runtime.enable_compilation_cache()
    import jax
    import jax.numpy as jnp

    from pi2jax import checkpoint
    from pi2jax import iteration as it
    from pi2jax.native_engine import use_engine
    from pi2jax.sharding import rollout_mesh
    from pi2jax.tasks import make_task

    overrides = {k: settings[k] for k in ("n_rollouts", "n_elite") if settings[k] is not None}
    try:
        task = make_task(settings["task"], **overrides)
        if settings["bound_gain_weights"]:
            task = task.replace(spec=task.spec.replace(bound_gain_weights=True))
        task = use_engine(task, settings["engine"])
    except (ValueError, FileNotFoundError) as err:
        return _error(str(err))
    spec = task.spec
    settings |= {"n_rollouts": spec.n_rollouts, "n_elite": spec.n_elite}
    config = {k: settings[k] for k in ("task", "seed", "n_rollouts", "n_elite", "bound_gain_weights", "engine", "updates")}
    updates = settings["updates"]
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        return _error(f"cannot create --out {out}: {err.strerror}")

    t_start = time.perf_counter()
    if ck is None:
        state, key = it.init(task), jax.random.PRNGKey(settings["seed"])
        start, n_failed, rows, snapshots = 0, 0, [], {}
    else:
        fresh = it.init(task)
        loaded = ck["state"]
        state = it.PI2State(theta={g: jnp.asarray(v) for g, v in loaded["theta"].items()},
                            update=jnp.asarray(loaded["update"]),
                            elite_samples={g: jnp.asarray(v) for g, v in loaded["elite_samples"].items()},
                            elite_state_costs=jnp.asarray(loaded["elite_state_costs"]),
                            elite_terminal_costs=jnp.asarray(loaded["elite_terminal_costs"]),
                            elite_valid=jnp.asarray(loaded["elite_valid"]))
        if jax.tree.structure(state) != jax.tree.structure(fresh) or any(
                a.shape != b.shape for a, b in zip(jax.tree.leaves(state), jax.tree.leaves(fresh))):
            return _error(f"the checkpoint in {out} does not fit task {spec.name} as configured")
        key = jnp.asarray(ck["key"])
        start, n_failed, rows, snapshots = ck["next_call"], ck["n_failed"], ck["rows"][:ck["next_call"]], ck["snapshots"]
    mesh = rollout_mesh(spec.n_rollouts + 1) if settings["engine"] == "mjx" else None
    step = it.CompiledIteration(task, mesh, key)
    compile_s = time.perf_counter() - t_start
    devices = f"{mesh.size} devices" if mesh is not None else "1 device" if settings["engine"] == "mjx" else "MuJoCo C engine"
    resumed = "" if ck is None else f", resumed at update {start}"
    print(f"{spec.name}: K = {spec.n_rollouts} new + {spec.n_elite} elite roll-outs, N = {spec.dmp.n_steps} steps, "
          f"{updates} updates, {settings['engine']} ({devices}){resumed}; compiled in {compile_s:.1f} s", file=sys.stderr)

    stop = []
    previous = {s: signal.signal(s, lambda signum, frame: stop.append(signum)) for s in (signal.SIGINT, signal.SIGTERM)}
    # Call u reports the noiseless roll-out of the policy it starts from (theta after u updates) and
    # makes update u + 1; the last call's update is discarded. A checkpoint before call u holds theta_u.
    t0 = time.perf_counter()
    wanted = _snapshot_updates(spec, updates)
    final = None
    try:
        for u in range(start, updates + 1):
            if (u % args.checkpoint_every == 0 or u == updates) and not (ck is not None and u == start):
                checkpoint.save(out, config=config, state=jax.device_get(state), key=key, next_call=u,
                                n_failed=n_failed, rows=rows, snapshots=snapshots)
            key, sub = jax.random.split(key)
            new_state, metrics = step(state, sub)
            m = jax.device_get(metrics._replace(evaluation=None))
            rows.append(_row(u, u * spec.n_rollouts, m.cost, m.components, n_failed, time.perf_counter() - t0))
            if u in wanted:
                snapshots[u] = _snapshot(jax.device_get(metrics.evaluation))
            if u == updates:
                final = jax.device_get(metrics.evaluation)
            _progress(u, updates, m.cost, m.components)
            if u < updates:
                state, n_failed = new_state, m.n_failed
                if stop:
                    checkpoint.save(out, config=config, state=jax.device_get(state), key=key, next_call=u + 1,
                                    n_failed=n_failed, rows=rows, snapshots=snapshots)
                    _write_history(out / "history.csv", rows)
                    if not args.no_plots:
                        last = snapshots if u in snapshots else {**snapshots, u: _snapshot(jax.device_get(metrics.evaluation))}
                        _write_figures(out, task, rows, last)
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

    _write_history(out / "history.csv", rows)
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
    print(f"cost {first['cost']:.4g} -> {last['cost']:.4g} after {updates} updates; "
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
    snaps = [plots.Snapshot(f"update {u}", snapshots[u]["q"], snapshots[u]["q_d"], snapshots[u]["kp"], styles[u]) for u in ups]
    c = task.hyper.cost
    if "trajectories" in spec.figures:
        via = []
        if "via_step" in c and "via_joint" in c:
            via = [(int(j), float(s) * spec.dmp.dt, float(v)) for j, s, v in zip(c["via_joint"], c["via_step"], c["via_target"])]
        plots.trajectories(t, snaps, out / "trajectories.png", joint_names=spec.joint_names, via_points=via, title=spec.name)
    if "gain_schedules" in spec.figures:
        plots.gain_schedules(t, snaps, out / "gain_schedules.png", joint_names=spec.joint_names, title=spec.name)
    if "end_effector_paths" in spec.figures:
        paths = [(f"update {u}", snapshots[u]["sites"][:, 0], styles[u]) for u in ups]
        via_point = np.asarray(c["via_point"]) if "via_point" in c else None
        plots.end_effector_paths(paths, out / "end_effector_paths.png", via_point=via_point, title=spec.name)


if __name__ == "__main__":
    sys.exit(main())
