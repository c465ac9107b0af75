"""Command line: ``python -m pi2jax.train --task phantom_viapoint``.

The thin layer around the compiled core: arguments, progress, signals, the run directory. What a run
keeps and writes is :class:`pi2jax.files.recorder.Recorder`'s; its figures are
:func:`pi2jax.figures.run_figures.write_run_figures`'s; its directory's lock and atomic writes are
:mod:`pi2jax.files.rundir`'s. No maths here.

A run owns its directory from before it writes anything to its end (:class:`pi2jax.files.rundir.Lock`).
SIGINT and SIGTERM are caught from the first line of :func:`main` on
(:class:`pi2jax.base.start_up_signals.Signals`): during start-up and
compilation they stop the run at once (one line, exit 130); from the first update on they stop it
after the current update, and during the final writes those are finished first (docs/cli.md).
JAX and MuJoCo are imported inside :func:`main`, after the handlers are in place.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import time
import traceback
from pathlib import Path
from typing import NamedTuple

from pi2jax import cli, distributed
from pi2jax.base.start_up_signals import Interrupted, Signals
from pi2jax.files import rundir
from pi2jax.engines import ENGINES
from pi2jax.methods import METHODS
from pi2jax.learner.run_config import BOUNDS, ConfigError, RunConfig
from pi2jax.tasks import TASKS, factory

PROG = "python -m pi2jax.train"
OUTPUTS = ("history.csv", "policy.npz", "summary.json", "learning_curve.png")
FLAGS = {"task": "--task", "seed": "--seed", "seeds": "--seeds", "n_rollouts": "--rollouts",
         "n_elite": "--elites", "bound_gain_weights": "--bound-gain-weights", "engine": "--engine",
         "updates": "--updates", "method": "--method",
         "randomize": "--randomize"}  # RunConfig's field: the flag that sets it


def parser() -> argparse.ArgumentParser:
    p = cli.Parser(prog=PROG, description="Learn a trajectory and gain schedule with PI² (Buchli et al. 2011).")
    p.add_argument("--task", help=f"one of: {', '.join(sorted(TASKS))}, or module.path:function returning a Task "
                                  "(with --resume: taken from the run)")
    p.add_argument("--updates", type=cli.bounded_int(*BOUNDS["updates"]), default=None,
                   help="PI² updates (default 100; with --resume: the run's)")
    p.add_argument("--rollouts", type=cli.bounded_int(*BOUNDS["n_rollouts"]), default=None,
                   help="new noisy roll-outs per update (default: the task's)")
    p.add_argument("--elites", type=cli.bounded_int(*BOUNDS["n_elite"]), default=None,
                   help="best roll-outs of the previous update reused in each update (default: the task's)")
    p.add_argument("--seed", type=cli.bounded_int(*BOUNDS["seed"]), default=None,
                   help="PRNG seed (default 0)")
    p.add_argument("--seeds", type=cli.bounded_int(*BOUNDS["seeds"]), default=None,
                   help="train S independent learners, seeds SEED..SEED+S-1, in one compiled function (default 1)")
    p.add_argument("--out", type=Path, default=None, help="output directory (default runs/TASK)")
    p.add_argument("--overwrite", action="store_true", help="replace a run already in --out")
    p.add_argument("--bound-gain-weights", action="store_true", default=None,
                   help="also clip the gain weights to [K_min, K_max] (the gains always are)")
    p.add_argument("--checkpoint-every", type=cli.bounded_int(1), default=10,
                   help="write DIR/checkpoint.npz every this many updates (default 10), atomically")
    p.add_argument("--resume", type=Path, default=None, metavar="DIR",
                   help="continue the run in DIR from its checkpoint (same task and settings; --updates may extend it)")
    p.add_argument("--engine", type=cli.registered(ENGINES), default=None, metavar="ENGINE",
                   help="roll-outs in mjx (default; all CPU cores as JAX devices), in mujoco (MuJoCo's C "
                        "engine, mujoco.rollout), or in a registered or module.path:Class engine")
    p.add_argument("--method", type=cli.registered(METHODS), default=None, metavar="METHOD",
                   help="the update: pi2 (Table 1, default), pibb (PI^BB), pi2-cma (PI²-CMA), pi2-csa (PI² with an "
                        "adapted step size), or a "
                        "registered or module.path:Class method; docs/library.md")
    p.add_argument("--randomize", type=cli.randomization, default=None, metavar="KIND=R,...",
                   help="each noisy roll-out draws its own model and actuator errors: factors from "
                        "U(1-R, 1+R) for mass, joint_damping, joint_friction, object_damping, "
                        "object_friction, object_stiffness, torque, gravity (the feed-forward), and "
                        "a delay of 0..R control steps (mjx only); per=update: the K roll-outs of an "
                        "update share one draw; models=M: each sample runs in M models, weighed by "
                        "its mean cost; e.g. mass=0.2,torque=0.1,per=update,models=4; the evaluation "
                        "stays nominal (default none; docs/robustness.md)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    distributed.add_arguments(p)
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


def _holds_run(out: Path) -> bool:
    """Whether ``out`` holds a run's files (its own or a learner's ``seed_*`` directory's)."""
    from pi2jax.files import checkpoint

    names = (*OUTPUTS, checkpoint.FILE)
    if any((out / f).exists() for f in names):
        return True
    return any(d.is_dir() and any((d / f).exists() for f in names) for d in out.glob("seed_*"))


def _new_run(args):
    """Config and directory of a new run; ValueError (one line) for anything that keeps it from
    starting. Writes nothing (the task's module is imported: the user named it)."""
    if args.task is None:
        raise ValueError("the following arguments are required: --task (or --resume DIR)")
    factory(args.task)  # unknown task or unimportable module: a one-line error before anything is written
    out = args.out or Path("runs") / args.task.replace(":", "_").split(".")[-1]
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} exists and is not a directory")
    if out.is_dir() and _holds_run(out) and not args.overwrite and distributed.is_main():
        raise ValueError(f"{out} already holds a run; pass --resume {out}, --overwrite or another --out")
    try:
        config = RunConfig(**{k: v for k, v in _given(args).items() if v is not None})
    except ConfigError as err:  # the flags' own bounds are argparse's: a rule between two of them
        raise ValueError(f"{FLAGS[err.field]} {err.value}: {err.rule}") from None
    return config, out


def _given(args) -> dict:
    """{RunConfig field: what its flag was given, None where it was not}."""
    return {name: getattr(args, flag[2:].replace("-", "_")) for name, flag in FLAGS.items()}


def _resume(args, meta: dict, out: Path) -> RunConfig:
    """Config of the run in ``out`` (from its checkpoint's ``meta``) checked against what was
    given: the same settings, an ``--updates`` it can reach, a task that may be imported.
    ValueError (one line) otherwise; nothing read but the meta, nothing written."""
    from pi2jax.files import checkpoint

    path = out / checkpoint.FILE
    cfg = RunConfig.from_json(meta["config"], where=str(path), built=True)
    per = (lambda v: isinstance(v, list) and len(v) == cfg.seeds) if cfg.seeds > 1 \
        else (lambda v: isinstance(v, int))
    if meta.get("per_learner", False) != (cfg.seeds > 1) or not (
            per(meta["n_failed"]) and per(meta.get("skipped", [0] * cfg.seeds if cfg.seeds > 1 else 0))
            and (cfg.seeds == 1 or len(meta["snapshots"]) == cfg.seeds)):
        raise ValueError(f"{path}: its learners do not match its config's seeds = {cfg.seeds}")
    for name, value in _given(args).items():
        held = getattr(cfg, name)
        if name != "updates" and value is not None and value != held:
            raise ValueError(f"--resume {out} holds a run with {name} = {held!r}, not {value!r}")
    config = cfg.replace(updates=args.updates or cfg.updates)
    done = meta["next_call"]
    if config.updates < done:
        raise ValueError(f"--resume {out} has made {done} updates already; pass --updates {done} "
                         f"(its final files again) or more")
    if cfg.task not in TASKS and args.task is None:
        raise ValueError(f"the run in {out} is of task {cfg.task!r}, which is not built in; pass "
                         f"--task {cfg.task} to import its module")
    for name, registry in (("method", METHODS), ("engine", ENGINES)):  # a checkpoint names no code to run
        held = getattr(cfg, name)
        if held not in registry.names() and getattr(args, name) is None:
            raise ValueError(f"the run in {out} has {name} {held!r}, which is not registered; pass "
                             f"--{name} {held} to import its module")
    return config


def _build_task(config: RunConfig):
    """The configured task; ValueError (one line) for anything that keeps it from being built."""
    from pi2jax.base import error_spec
    from pi2jax.engines import use_engine
    from pi2jax.learner import memory, randomization
    from pi2jax.methods import with_method
    from pi2jax.tasks import accepts, contract, make_task

    name = config.task
    given = {k: getattr(config, k) for k in ("n_rollouts", "n_elite")}
    overrides = {k: v for k, v in given.items() if v is not None and accepts(name, k)}
    try:
        task = make_task(name, **overrides)
    except (ValueError, FileNotFoundError):
        raise
    except Exception as err:  # a user's task function failed: say where, in one line
        raise ValueError(f"task {name!r} failed to build: {type(err).__name__}: {str(err).splitlines()[0] if str(err) else ''}") from None
    task = contract.check(task)  # a user's task built without tasks.build.make: its costs' shapes
    for k, flag in (("n_rollouts", "--rollouts"), ("n_elite", "--elites")):
        # a task function without the option: only its own value can be asked for (a resume asks)
        if given[k] is not None and k not in overrides and getattr(task.spec, k) != given[k]:
            raise ValueError(f"task {name!r} takes no {k}, so {flag} cannot be set")
    if config.bound_gain_weights:
        task = task.replace(spec=task.spec.replace(bound_gain_weights=True))
    task = task if config.method is None else with_method(task, config.method)
    task = task if config.engine is None else use_engine(task, config.engine)  # None: the task's own
    # before compiling: no out-of-memory error after start-up
    memory.check_fits(task, config.seeds, updates=config.updates)
    return randomization.randomized(task, **error_spec.parse(config.randomize))


def _runtime_info(mesh, engine) -> dict:
    """What the run runs on that changes its results: the JAX devices its roll-outs (or learners)
    are split over (an engine that shards), of how many, the platform, x64; and the versions."""
    import jax
    import jaxlib
    import mujoco
    import numpy as np

    import pi2jax

    return {"devices": (mesh.size if mesh is not None else 1) if engine.shards else None,
            "local_devices": jax.local_device_count(), "processes": jax.process_count(),
            "platform": jax.default_backend(),
            "x64": bool(jax.config.jax_enable_x64),
            "versions": {"pi2jax": pi2jax.__version__, "jax": jax.__version__,
                         "jaxlib": jaxlib.__version__, "mujoco": mujoco.__version__,
                         "numpy": np.__version__}}


def _check_runtime(saved, now: dict, out: Path, what: str = "roll-outs") -> None:
    """ValueError (one line) when the run in ``out`` ran on something that gives other results
    than this process (device count, platform, x64); a note on stderr when it does not say, or
    when versions differ."""
    if not isinstance(saved, dict):
        print(f"{PROG}: note: the checkpoint in {out} does not record the JAX devices it ran on; "
              "resumed on another count its run differs from an uninterrupted one", file=sys.stderr)
        return
    if saved.get("platform") != now["platform"]:
        raise ValueError(f"--resume {out}: the run ran on JAX platform {saved.get('platform')!r}, this "
                         f"process on {now['platform']!r}; set JAX_PLATFORMS={saved.get('platform')} to resume it")
    if now["devices"] is not None and saved.get("devices") != now["devices"]:
        n = saved.get("local_devices", saved.get("devices"))
        raise ValueError(f"--resume {out}: the run split its {what} over {saved.get('devices')} JAX "
                         f"devices and this process would split them over {now['devices']} (of its "
                         f"{now['local_devices']}), which changes the results; resume it with "
                         f"JAX_NUM_CPU_DEVICES={n}")
    if saved.get("x64") != now["x64"]:
        flag = "1" if saved.get("x64") else "0"
        raise ValueError(f"--resume {out}: the run ran with jax_enable_x64 = {saved.get('x64')}, this "
                         f"process with {now['x64']}; resume it with JAX_ENABLE_X64={flag}")
    if saved.get("versions") != now["versions"]:
        was = saved.get("versions") or {}
        changed = [f"{k} {was.get(k)} -> {v}" for k, v in now["versions"].items() if was.get(k) != v]
        print(f"{PROG}: note: the run in {out} was made with other versions ({', '.join(changed)}); "
              "its resumed run may differ from an uninterrupted one", file=sys.stderr)


def _initial_state(task, config: RunConfig, out, resuming: bool):
    """(state, key, checkpoint) of a new run (checkpoint None), or of the run in ``out`` read from
    its checkpoint, checked against the task as configured before any array is read; ValueError
    (one line) when it does not fit."""
    import jax
    import jax.numpy as jnp

    from pi2jax.files import checkpoint
    from pi2jax.learner import iteration as it

    n_seeds = config.seeds
    batched = n_seeds > 1  # S learners: every array of state, key and metrics has a leading S axis
    if batched:
        fresh, key = it.init_seeds(task, n_seeds), it.seed_keys(config.seed, n_seeds)
    else:
        fresh, key = it.init(task), jax.random.PRNGKey(config.seed)
    if not resuming:
        return fresh, key, None
    n, d = task.spec.dmp.n_steps, task.spec.dmp.n_dofs
    nq = getattr(task.model, "nq", None)
    sites = len(task.spec.wiring.site_ids)  # every dimension a file declares: the task's own
    shapes = {"q": (n, d), "q_d": (n, d), "kp": (n, d), "sites": (n, sites, 3), "qpos": (n, nq)}
    ck = checkpoint.load(out, expect=checkpoint.expected_members(fresh, key), snapshot_shapes=shapes)
    state = jax.tree.map(jnp.asarray, checkpoint.restore(fresh, ck["arrays"]))
    return state, jnp.asarray(ck["key"]), ck


def _figures(rec, task, snapshots):
    """The run's figures (matplotlib is imported here only: --no-plots never loads it)."""
    if not distributed.is_main():
        return
    from pi2jax.figures import run_figures

    run_figures.write_run_figures(rec.out, rec.dirs, task, rec.rows, snapshots, rec.seeds)


def _write_failed(err: OSError, out: Path) -> int:
    """One line for a write that failed: exit 2 for a directory that cannot be written (found
    before compiling), 1 for a full disk or another failure while running."""
    from pi2jax.files import checkpoint

    what = err.filename or out
    reason = err.strerror or type(err).__name__
    if err.errno in rundir.READ_ONLY:
        _error(f"cannot write to {what}: {reason}")
        return 2
    then = f"; continue with --resume {out} when it can be" if (out / checkpoint.FILE).is_file() else ""
    print(f"{PROG}: error: cannot write {what}: {reason}; the run's files were left whole{then}",
          file=sys.stderr)
    return 1


def main(argv=None, *, exit_at_once: bool = False) -> int:
    """The CLI (``argv``: its arguments, default ``sys.argv[1:]``); returns the exit code.
    exit_at_once: a signal during start-up ends the process there (``os._exit(130)``), as the
    command does; by default :func:`main` returns 130, for callers in a process of their own."""
    with Signals(PROG, exit_at_once) as signals:
        try:
            code = _main(argv, signals)
        except Interrupted as stop:
            print(signals.start_up_message(stop.signum), file=sys.stderr)
            code = 130
        except Exception as err:  # several processes: a peer gone is one line, a bug a traceback
            code = distributed.lost_peer(err, PROG)
            if code is None:
                if not distributed.active():
                    raise
                traceback.print_exc()
                code = 1
    return distributed.finish(code)  # several processes: ends them together, or this one at once


def _main(argv, signals: Signals) -> int:
    args = parser().parse_args(argv)  # imports nothing heavy: --help and bad arguments answer at once
    cli.check_environment(PROG)  # before anything imports jax, which refuses a bad one with a traceback
    from pi2jax.files import checkpoint

    try:
        setup = distributed.from_args(args)
        cli.setup_cpu(start_backend=setup is None)  # several processes: after initialize, below
        if args.resume is None:
            config, out = _new_run(args)
        else:
            out = args.resume
            if args.out is not None and args.out != args.resume:
                raise ValueError("give --resume DIR or --out DIR, not two different directories")
            if not (out / checkpoint.FILE).is_file():
                raise ValueError(f"{out} holds no checkpoint ({checkpoint.FILE})")
        problem = cli.backend_problem(in_child=True) if setup is not None else None
        if problem is not None:  # several processes: tried in a child, before initialize
            raise ValueError(problem)
        distributed.initialize(setup, PROG)  # before JAX starts; nothing without --coordinator
    except ValueError as err:
        return _error(str(err))
    lock = [distributed.run_lock(out, create=args.resume is None)]  # process 0's alone
    signals.cleanup = lambda: lock[0].release(tidy=args.resume is None)
    code = 1
    try:
        with signals.held():
            lock[0].acquire()
        with distributed.quiet():  # processes other than 0 print no progress
            code = _locked(args, signals, out, lock, config if args.resume is None else None)
    except ValueError as err:  # rundir.Busy among them
        code = distributed.lost_peer(err, PROG) or _error(str(err))
    except OSError as err:
        code = _write_failed(err, out)
    finally:
        lock[0].release(tidy=args.resume is None and code != 0)  # a new run that failed: no trace
    return code


def _locked(args, signals: Signals, out: Path, lock: list, config: RunConfig | None) -> int:
    """The run, its directory locked (``lock[0]``, replaced when --overwrite moves a run aside);
    ``config`` None: the run in ``out`` resumed."""
    from pi2jax.base import runtime as _runtime
    from pi2jax.files import checkpoint

    if config is None:  # --resume: the checkpoint read under the lock
        meta = checkpoint.read_meta(out)
        config = _resume(args, meta, out)
        signals.then = f"; continue with --resume {out}"
    elif distributed.is_main() and _holds_run(out):  # a run appeared after the first look, or --overwrite
        if not args.overwrite:
            raise ValueError(f"{out} already holds a run; pass --resume {out}, --overwrite or another --out")
        with signals.held():
            aside = rundir.move_aside(out)
            moved = lock[0]
            lock[0] = rundir.Lock(out, create=True).acquire()
            moved.release()
        print(f"{PROG}: moved the run in {out} aside to {aside}", file=sys.stderr)
    with signals.held():
        for d in (out, *sorted(p for p in out.glob("seed_*") if p.is_dir())) if distributed.is_main() else ():
            rundir.remove_temporaries(d)
            rundir.check_writable(d)

    # an unusable cache directory is a warning there, and a temporary cache
    export_dir = os.path.join(_runtime.enable_compilation_cache(), "exported")

    Recorder = distributed.recorder_class()  # elsewhere than process 0: one that writes nothing

    try:
        task = _build_task(config)
    except FileNotFoundError as err:
        return _error(str(err))
    spec, info = task.spec, task.info
    config = config.replace(n_rollouts=int(spec.n_rollouts), n_elite=int(spec.n_elite),  # the task's
                            engine=ENGINES.name_of(type(spec.engine)), method=METHODS.name_of(type(spec.method)))
    updates, n_seeds = config.updates, config.seeds
    batched = n_seeds > 1  # S learners: every array of state, key and metrics has a leading S axis
    seeds = [config.seed + s for s in range(n_seeds)]
    # One learner: its roll-outs split over the devices; S learners: the learners split over them.
    mesh = distributed.mesh(n_seeds if batched else spec.n_rollouts * spec.n_models + 1) \
        if spec.engine.shards else None
    runtime = _runtime_info(mesh, spec.engine)
    if args.resume is not None:
        _check_runtime(meta.get("runtime"), runtime, out, "learners" if batched else "roll-outs")

    t_start = time.perf_counter()
    state, key, ck = _initial_state(task, config, out, args.resume is not None)
    rec = Recorder(out, seeds, n_rollouts=spec.n_rollouts * spec.n_models, updates=updates,
                   snapshot_at=info.snapshots, resume=ck)
    try:
        with signals.held():
            rec.make_dirs()
            rec.open_histories()
        run = _Run(args, signals, out, task, config, runtime, mesh, rec, export_dir)
        return _train(run, state, key, t_start)
    finally:
        rec.close_histories()


class _Run(NamedTuple):
    """What a run is fixed to once its directory is locked and its task built."""
    args: argparse.Namespace
    signals: Signals
    out: Path           # the run's directory
    task: object        # pi2jax.learner.task.Task
    config: RunConfig   # the run's settings, its task's n_rollouts and n_elite in (a checkpoint's)
    runtime: dict       # what a resume must find again: devices, processes, engine
    mesh: object        # the devices the roll-outs or learners split over, or None
    rec: object         # the recorder: pi2jax.files.recorder.Recorder, or one writing nothing
    export_dir: str     # where lowered iterations are cached


def _train(run: _Run, state, key, t_start: float) -> int:
    """Compile, make the updates from ``state`` and ``key``, write the final files; the exit code."""
    import jax
    import numpy as np

    from pi2jax.learner import iteration as it

    args, signals, out, task, config = run.args, run.signals, run.out, run.task, run.config
    runtime, mesh, rec = run.runtime, run.mesh, run.rec
    spec, info = task.spec, task.info
    updates, n_seeds = config.updates, config.seeds
    batched = n_seeds > 1
    seeds = rec.seeds
    start = rec.start
    with distributed.own_cache_entries():  # several processes: warm, none compiles the iteration
        step = it.CompiledIteration(task, mesh, key, n_seeds=n_seeds if batched else None,
                                    export_dir=run.export_dir)
    signals.defer()  # from here on a signal stops the run after the current update
    distributed.barrier("compiled")  # several processes: the first update starts together
    if distributed.agree(bool(signals.received)):  # one that arrived during compilation, swallowed there
        print(signals.start_up_message(signals.received[0] if signals.received else signal.SIGINT), file=sys.stderr)
        return 130
    compile_s = time.perf_counter() - t_start
    devices = f"{mesh.size} devices" if mesh is not None else "1 device" if spec.engine.shards else "its own threads"
    resumed = "" if args.resume is None else f", resumed at update {start}"
    learners = f", {n_seeds} seeds ({seeds[0]}-{seeds[-1]})" if batched else ""
    method = "" if config.method == "pi2" else f", {config.method}"
    if config.randomize != "none":
        method += f", randomised roll-outs ({config.randomize})"
    print(f"{info.name}{method}: K = {spec.n_rollouts} new + {spec.n_elite} elite roll-outs, N = {spec.dmp.n_steps} steps, "
          f"{updates} updates{learners}, {config.engine} ({devices}){resumed}; compiled in {compile_s:.1f} s"
          f"{' (lowered iteration from the cache)' if step.from_export else ''}", file=sys.stderr)

    def save_checkpoint(next_call, fetched):
        """``fetched``: :meth:`CompiledIteration.fetch_later` of the state and key before call
        ``next_call`` (every process: a collective with several)."""
        state, key = fetched()
        rec.save_checkpoint(config=config.to_json(), state=state, key=key, next_call=next_call,
                            runtime=runtime)

    def start_call(state, key):
        """Call u started (the CPU computes it while Python goes on): (key after it, its outputs)."""
        key, sub = step.split(key)
        return key, step(state, sub)

    # Call u reports the noiseless roll-out of the policy it starts from (theta after u updates) and
    # makes update u + 1; the last call's update is discarded. A checkpoint before call u holds theta_u.
    # Call u + 1 starts before call u's costs are read, so that the CPU never waits for the history,
    # the progress line or (over several processes) the other processes' Python: a stop discards it.
    exchange = distributed.host_exchange()
    t0 = time.perf_counter()
    ahead = start_call(state, key)
    for u in range(start, updates + 1):
        due = (u % args.checkpoint_every == 0 or u == updates) and not (args.resume is not None and u == start)
        fetched = step.fetch_later((state, key)) if due else None  # call u's inputs, theta_u
        key_after, (new_state, metrics) = ahead
        if u < updates:
            ahead = start_call(new_state, key_after)
        if fetched is not None:  # written while call u + 1 computes
            save_checkpoint(u, fetched)
        # every process: call u's costs and process 0's stop flag (read once: a signal arriving
        # below must not find a stale evaluation), through the runtime's store with several
        m, stopping = exchange(metrics._replace(evaluation=None), bool(signals.received))
        skipped = rec.record(u, m, time.perf_counter() - t0)
        if rec.wants_evaluation(u) or stopping:
            rec.evaluated(u, step.fetch(metrics.evaluation))
        if batched:
            _progress(u, updates, float(np.nanmedian(m.cost)), {}, label=f"median cost of {n_seeds} seeds")
        else:
            _progress(u, updates, m.cost, m.components)
        if u < updates:
            state, key = new_state, key_after
            for s in skipped:
                who = f" (seed {seeds[s]})" if batched else ""
                print(f"\nupdate {u + 1}{who}: every roll-out failed (NaN or inf cost); parameters left unchanged", file=sys.stderr)
            if stopping:
                jax.block_until_ready(ahead)  # the call started ahead ends here: none in flight at exit
                save_checkpoint(u + 1, step.fetch_later((state, key)))
                if not args.no_plots:
                    _figures(rec, task, rec.snapshots_so_far())
                print(f"\n{signals.name}: stopped after update {u + 1} of {updates}; wrote the checkpoint, history and figures "
                      f"to {out}; continue with --resume {out}", file=sys.stderr)
                return 130
    train_s = time.perf_counter() - t0
    if sys.stderr.isatty():
        sys.stderr.write("\n")

    # The final writes, under the same handling: a signal now waits for them to be finished.
    summary = rec.finish(task, step.fetch(state.theta), compile_s=compile_s, updates_s=train_s,
                         task_ref=config.task)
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
    if signals.received:
        print(f"{signals.name} during the last update or the final writes: finished them; the run in {out} "
              "is complete", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main(exit_at_once=True))
