"""Command line: ``python -m pi2jax.train --task phantom_viapoint``.

The thin layer around the compiled core: arguments, progress, signals. What a run keeps and writes
is :class:`pi2jax.recorder.Recorder`'s; its figures are :func:`pi2jax.plots.write_run_figures`'s.
No maths here.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import time
from pathlib import Path

import numpy as np

from pi2jax import _runtime, cli
from pi2jax.native_engine import ENGINES
from pi2jax.recorder import Recorder
from pi2jax.tasks import TASKS, factory

PROG = "python -m pi2jax.train"
OUTPUTS = ("history.csv", "policy.npz", "summary.json", "learning_curve.png")
CONFIG = ("task", "seed", "seeds", "n_rollouts", "n_elite", "bound_gain_weights", "engine",
          "updates")  # what a checkpoint's run is, checked on --resume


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


def _initial_state(task, settings, ck, out):
    """(state, key) of a new run, or of the run in checkpoint ``ck`` (from directory ``out``);
    ValueError (one line) when the checkpoint's state does not fit the task as configured."""
    import jax
    import jax.numpy as jnp

    from pi2jax import iteration as it
    from pi2jax.pi2 import Elites

    n_seeds = settings["seeds"]
    batched = n_seeds > 1  # S learners: every array of state, key and metrics has a leading S axis
    if ck is None:
        if batched:
            return it.init_seeds(task, n_seeds), it.seed_keys(settings["seed"], n_seeds)
        return it.init(task), jax.random.PRNGKey(settings["seed"])
    fresh = it.init_seeds(task, n_seeds) if batched else it.init(task)
    saved = jax.tree.map(jnp.asarray, ck["state"])
    state = it.LearnerState(saved["theta"], saved["update"], Elites(**saved["elites"]))
    if jax.tree.structure(state) != jax.tree.structure(fresh) or any(
            a.shape != b.shape for a, b in zip(jax.tree.leaves(state), jax.tree.leaves(fresh))):
        raise ValueError(f"the checkpoint in {out} does not fit task {task.info.name} "
                         "as configured")
    return state, jnp.asarray(ck["key"])


def _split(key, batched):
    """(key, subkey) of one learner, or of S learners (keys (S, 2))."""
    import jax

    if batched:
        pairs = jax.vmap(jax.random.split)(key)
        return pairs[:, 0], pairs[:, 1]
    return tuple(jax.random.split(key))


def _figures(rec, task, snapshots):
    """The run's figures (matplotlib is imported here only: --no-plots never loads it)."""
    from pi2jax import plots

    plots.write_run_figures(rec.out, rec.dirs, task, rec.rows, snapshots, rec.seeds)


def main(argv=None) -> int:
    args = parser().parse_args(argv)
    try:
        cli.setup_cpu()
        settings, ck, out = _resolve(args)
    except ValueError as err:
        return _error(str(err))

    export_dir = os.path.join(_runtime.enable_compilation_cache(), "exported")
    import jax

    from pi2jax import iteration as it
    from pi2jax.sharding import rollout_mesh

    try:
        task = _build_task(settings)
    except (ValueError, FileNotFoundError) as err:
        return _error(str(err))
    spec, info = task.spec, task.info
    settings |= {"n_rollouts": spec.n_rollouts, "n_elite": spec.n_elite}
    config = {k: settings[k] for k in CONFIG}
    updates, n_seeds = settings["updates"], settings["seeds"]
    batched = n_seeds > 1  # S learners: every array of state, key and metrics has a leading S axis
    seeds = [settings["seed"] + s for s in range(n_seeds)]
    rec = Recorder(out, seeds, n_rollouts=spec.n_rollouts, updates=updates,
                   snapshot_at=info.snapshots, resume=ck)
    try:
        rec.make_dirs()
    except OSError as err:
        return _error(f"cannot create --out {out}: {err.strerror}")

    t_start = time.perf_counter()
    try:
        state, key = _initial_state(task, settings, ck, out)
    except ValueError as err:
        return _error(str(err))
    start = rec.start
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
        rec.save_checkpoint(config=config, state=jax.device_get(state), key=key,
                            next_call=next_call)

    stop = []
    previous = {s: signal.signal(s, lambda signum, frame: stop.append(signum)) for s in (signal.SIGINT, signal.SIGTERM)}
    # Call u reports the noiseless roll-out of the policy it starts from (theta after u updates) and
    # makes update u + 1; the last call's update is discarded. A checkpoint before call u holds theta_u.
    t0 = time.perf_counter()
    try:
        for u in range(start, updates + 1):
            if (u % args.checkpoint_every == 0 or u == updates) and not (ck is not None and u == start):
                save_checkpoint(u)
            key, sub = _split(key, batched)
            new_state, metrics = step(state, sub)
            stopping = bool(stop)  # read once: a signal arriving below must not find a stale evaluation
            m = jax.device_get(metrics._replace(evaluation=None))
            skipped = rec.record(u, m, time.perf_counter() - t0)
            if rec.wants_evaluation(u) or stopping:
                rec.evaluated(u, jax.device_get(metrics.evaluation))
            if batched:
                _progress(u, updates, float(np.nanmedian(m.cost)), {}, label=f"median cost of {n_seeds} seeds")
            else:
                _progress(u, updates, m.cost, m.components)
            if u < updates:
                state = new_state
                for s in skipped:
                    who = f" (seed {seeds[s]})" if batched else ""
                    print(f"\nupdate {u + 1}{who}: every roll-out failed (NaN or inf cost); parameters left unchanged", file=sys.stderr)
                if stopping:
                    save_checkpoint(u + 1)
                    rec.write_histories()
                    if not args.no_plots:
                        _figures(rec, task, rec.snapshots_so_far())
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

    summary = rec.finish(task, jax.device_get(state.theta), compile_s=compile_s, updates_s=train_s,
                         task_ref=settings["task"])
    if not args.no_plots:
        _figures(rec, task, rec.snapshots)
    shown = {k: v for k, v in summary.items() if not batched or k.endswith("_median")}
    print("  ".join(f"{k} {v:.4g}" for k, v in shown.items() if isinstance(v, float | int)), file=sys.stderr)
    total_s = time.perf_counter() - t_start
    first = np.median([r[0]["cost"] for r in rec.rows])
    last = np.median([r[-1]["cost"] for r in rec.rows])
    what = f"median over {n_seeds} seeds, " if batched else ""
    print(f"cost {first:.4g} -> {last:.4g} after {updates} updates ({what}compile {compile_s:.1f} s, updates {train_s:.1f} s, "
          f"total {total_s:.1f} s); wrote {out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
