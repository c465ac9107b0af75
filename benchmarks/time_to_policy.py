"""Time to a learned policy: the whole training command, from the shell, split into its parts.

    python -m benchmarks.time_to_policy [--tasks T ...] [--updates 100] [--reps 3] [--no-library]

For each task, ``python -m pi2jax.train --task T --no-plots`` (its defaults otherwise) runs twice in
a fresh process with one new, empty cache directory (``PI2JAX_CACHE_DIR``): first with the cache
empty ("cold"), then with what the first run left there ("warm"). Each run's wall time is taken
from outside the process (the shell's view) and split, inside it, into

- start-up: the interpreter and the imports up to the call of the command's ``main``, and the
  process's exit;
- task: building the task (model files, the MJX model, the demonstration's fit);
- tracing, lowering, XLA compilation (or, warm, reading the compiled program from the cache; the
  reads alone in their own column): JAX's own measures of its compile stages (``jax.monitoring``
  events) while the iteration is made ready, and the rest of that stage (exporting or loading the
  lowered iteration, placing arrays on devices) as "compile, other";
- updates: the training loop (the CLI's ``updates_s``);
- final: the last evaluation's files (history, policy, summary) and anything else ``main`` does.

Beside each task: the C floor for the same roll-outs (``benchmarks.throughput``'s ``c-floor``:
``mujoco.rollout`` on all cores with the PD law folded into actuators) for the updates' K + 1
roll-outs per call, times the calls, the median of ``--reps``.

The library case (``--no-library`` skips it): a user's program, one process, an empty cache: 3
exploration variances x 4 seeds x 2 updates of docs/library.md's task (``examples/planar_dwell.py``)
in one ``jit(vmap(...))``, plus the gradient of the noiseless cost (as in docs/library.md); run
twice, as pi2jax runs it and with the physics step traced inline in every roll-out (what the
step's own jit in :mod:`pi2jax.physics.rollout` saves); its compile time split the same way.

``--optimization-levels`` measures instead, per task, what LLVM's optimisation level
(``xla_backend_optimization_level``: 3, XLA's default, 2 and 1) does to the iteration's XLA
compile time and to its run time (the median of 20 calls at the task's K), each level in a new
process with an empty cache, and whether the first update's cost is bit for bit the default's.

Prints a Markdown table and writes ``benchmarks/results/time_to_policy/<host>-<date and time>.json``
and ``.md`` (``levels-...`` for ``--optimization-levels``), with the machine and the versions.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

T_PROCESS = time.perf_counter()  # a child process: its imports are timed from here

ROOT = Path(__file__).resolve().parent.parent
OUT = Path(__file__).resolve().parent / "results" / "time_to_policy"
TASK_NAMES = ("phantom_viapoint", "kuka_viapoint", "phantom_switch", "cbi_door")
EVENTS = {"/jax/core/compile/jaxpr_trace_duration": "tracing",
          "/jax/core/compile/jaxpr_to_mlir_module_duration": "lowering",
          "/jax/core/compile/backend_compile_duration": "xla_compile",
          "/jax/compilation_cache/cache_retrieval_time_sec": "cache_reads"}
STAGES = ("tracing", "lowering", "xla_compile", "cache_reads")  # the reads: inside xla_compile
LIBRARY_TASK = "examples.planar_dwell:make_task"  # docs/library.md's task: its roll-out has a gradient


class Clock:
    """Named windows of one process's time, and JAX's compile-stage durations inside each."""

    def __init__(self):
        self.windows: dict[str, tuple[float, float]] = {}
        self.events: list[tuple[str, float, float]] = []  # (stage, seconds, when it ended)

    def listen(self, event: str, seconds: float, **_) -> None:
        if event in EVENTS:
            self.events.append((EVENTS[event], float(seconds), time.perf_counter()))

    @contextlib.contextmanager
    def window(self, name: str):
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.windows[name] = (t0, time.perf_counter())

    def timed(self, name: str, fn):
        """``fn`` wrapped so that its (last) call's span is the window ``name``."""
        def call(*args, **kwargs):
            with self.window(name):
                return fn(*args, **kwargs)
        return call

    def stages(self, name: str) -> dict:
        """{stage: seconds} of JAX's compile stages that ended inside window ``name``: the time
        covered by each stage's events, an event inside another of its stage counted once (a
        nested jit's trace runs inside its caller's)."""
        lo, hi = self.windows.get(name, (0.0, 0.0))
        out = {}
        for stage in STAGES:
            spans = sorted((end - seconds, end) for s, seconds, end in self.events
                           if s == stage and lo <= end <= hi)
            total, reach = 0.0, float("-inf")
            for start, end in spans:  # the length of the union of the spans
                total += max(0.0, end - max(start, reach))
                reach = max(reach, end)
            out[stage] = total
        return out

    def span(self, name: str) -> float:
        lo, hi = self.windows.get(name, (0.0, 0.0))
        return hi - lo


def child_train(task: str, out: str, updates: int) -> dict:
    """Run the training command in this process, timed (the child of :func:`run_training`)."""
    import jax

    clock = Clock()
    jax.monitoring.register_event_duration_secs_listener(clock.listen)
    from pi2jax import train
    from pi2jax.learner import iteration

    train._build_task = clock.timed("task", train._build_task)
    iteration.CompiledIteration.__init__ = clock.timed("compile", iteration.CompiledIteration.__init__)
    t_main = time.perf_counter()
    rc = train.main(["--task", task, "--no-plots", "--out", out, "--overwrite",
                     "--updates", str(updates)])
    t_end = time.perf_counter()
    summary = json.loads((Path(out) / "summary.json").read_text()) if rc == 0 else {}
    compile_stages = clock.stages("compile")
    compile_s = clock.span("compile")
    task_s = clock.span("task")
    updates_s = float(summary.get("updates_s", float("nan")))
    return {"rc": rc, "task_s": task_s, **compile_stages,
            "compile_other_s": compile_s - sum(compile_stages[k] for k in STAGES[:3]),
            "compile_s": compile_s, "updates_s": updates_s,
            "final_s": (t_end - t_main) - task_s - compile_s - updates_s,
            "main_s": t_end - t_main, "cost_final": summary.get("cost_final")}


def _child(args: list[str], what: str, **env) -> tuple[dict, float]:
    """Run ``python -m benchmarks.time_to_policy ARGS`` in a new process with ``env`` added to the
    environment: (the JSON of its last stdout line, its wall time seen from here [s])."""
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "benchmarks.time_to_policy", *args], cwd=ROOT,
                          env=dict(os.environ, **env), capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if proc.returncode != 0 or not proc.stdout.strip():
        tail = (proc.stderr.strip().splitlines() or ["(no output)"])[-1]
        raise SystemExit(f"{what} failed: {tail}")
    return json.loads(proc.stdout.strip().splitlines()[-1]), wall


def run_training(task: str, cache: Path, updates: int) -> dict:
    """One training run in a new process with ``cache`` as its cache directory: the child's parts
    and the wall time seen from outside."""
    with tempfile.TemporaryDirectory() as out:
        parts, wall = _child(["--child", task, str(Path(out) / "run"), str(updates)],
                             f"python -m pi2jax.train --task {task}", PI2JAX_CACHE_DIR=str(cache))
    parts["wall_s"] = wall
    parts["startup_s"] = wall - parts["main_s"]  # the interpreter, the imports and the exit
    return parts


def c_floor_s(task_name: str, calls: int, reps: int) -> float:
    """Seconds the C floor takes for ``calls`` iterations' K + 1 roll-outs of ``task_name``."""
    import numpy as np

    from benchmarks import throughput
    from pi2jax.tasks import make_task

    task = make_task(task_name)
    run = throughput.c_floor_method(task, throughput.sample_plans(task))[1]
    run()  # warm-up
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        run()
        times.append(time.perf_counter() - t0)
    return float(np.median(times)) * calls


def child_library(inline: bool = False) -> dict:
    """The library case, timed in this process (the child of :func:`library_case`). inline: the
    physics step traced inline in every roll-out, without the jit of its own that
    :func:`pi2jax.physics.rollout.control_step` gives it (what that jit saves)."""
    import jax

    if inline:
        from pi2jax.physics import rollout

        rollout._traced_once = lambda step_fn: step_fn

    clock = Clock()
    jax.monitoring.register_event_duration_secs_listener(clock.listen)
    import jax.numpy as jnp

    import pi2jax
    from pi2jax.learner import iteration as it
    from pi2jax.learner import learning
    from pi2jax.tasks import make_task

    pi2jax.configure_cpu()
    t_import = time.perf_counter()
    task = make_task(LIBRARY_TASK)
    t_task = time.perf_counter()

    def final_cost(sigma2_traj, key):
        t = task.with_hyper(sigma2={"traj": sigma2_traj})
        s, _, _ = learning.learn(t, it.init(t), key, 2)
        return it.evaluate(t, s.theta).cost

    sweep = jax.jit(jax.vmap(jax.vmap(final_cost, in_axes=(None, 0)), in_axes=(0, None)))
    grad = jax.jit(jax.grad(lambda theta: it.evaluate(task, theta).cost))
    with clock.window("sweep"):
        costs = jax.block_until_ready(sweep(jnp.array([100.0, 400.0, 1600.0]), it.seed_keys(0, 4)))
    with clock.window("grad"):
        grads = jax.block_until_ready(grad(task.theta0))
    finite = bool(jnp.all(jnp.isfinite(costs))) and all(
        bool(jnp.all(jnp.isfinite(g))) for g in jax.tree.leaves(grads))
    return {"imports_s": t_import - T_PROCESS, "task_s": t_task - t_import,
            "sweep": {"s": clock.span("sweep"), **clock.stages("sweep")},
            "grad": {"s": clock.span("grad"), **clock.stages("grad")}, "finite": finite}


def library_case(cache: Path, inline: bool = False) -> dict:
    out, wall = _child(["--child-library"] + (["inline"] if inline else []), "the library case",
                       PI2JAX_CACHE_DIR=str(cache))
    return {**out, "wall_s": wall}


COLUMNS = (("wall_s", "wall"), ("startup_s", "start-up"), ("task_s", "task"),
           ("tracing", "tracing"), ("lowering", "lowering"),
           ("xla_compile", "XLA compile or cache read"), ("cache_reads", "of which cache reads"),
           ("compile_other_s", "compile, other"),
           ("updates_s", "updates"), ("final_s", "final"))


def table(rows: list[dict]) -> str:
    head = "| task | cache | " + " | ".join(c[1] + " [s]" for c in COLUMNS) + \
        " | outside the updates [s] | C floor, same roll-outs [s] | updates over C floor |"
    lines = [head, "| --- | --- |" + " ---: |" * (len(COLUMNS) + 3)]
    for r in rows:
        outside = r["wall_s"] - r["updates_s"]
        cells = " | ".join(f"{r[k]:.2f}" for k, _ in COLUMNS)
        lines.append(f"| {r['task']} | {r['cache']} | {cells} | {outside:.2f} | {r['c_floor_s']:.2f} "
                     f"| {r['updates_s'] / r['c_floor_s']:.2f} |")
    return "\n".join(lines)


def library_table(libs: dict) -> str:
    """libs: {"jit": the library case as pi2jax runs it, "inline": the physics step traced inline}."""
    lines = ["| library case | physics step | seconds | tracing | lowering | XLA compile |",
             "| --- | --- | ---: | ---: | ---: | ---: |"]
    how = {"jit": "its own jit (pi2jax)", "inline": "traced inline"}
    for key, lib in libs.items():
        for name, label in (("sweep", "3 variances x 4 seeds x 2 updates, jit(vmap(vmap(...)))"),
                            ("grad", "jit(grad(noiseless cost))")):
            p = lib[name]
            lines.append(f"| {label} | {how[key]} | {p['s']:.2f} | {p['tracing']:.2f} | "
                         f"{p['lowering']:.2f} | {p['xla_compile']:.2f} |")
        lines.append(f"| whole program from the shell (imports {lib['imports_s']:.2f} s, task "
                     f"{lib['task_s']:.2f} s) | {how[key]} | {lib['wall_s']:.2f} | | | |")
    return "\n".join(lines)


LEVELS = (3, 2, 1)


def child_level(task_name: str, level: int) -> dict:
    """The iteration of ``task_name``, compiled at the LLVM optimisation level that ``XLA_FLAGS``
    gives (``level``, as the parent set it), timed (the child of :func:`optimization_levels`; JAX's
    persistent cache is not on in it)."""
    import jax

    clock = Clock()
    jax.monitoring.register_event_duration_secs_listener(clock.listen)
    import numpy as np

    import pi2jax
    from pi2jax.base.sharding import rollout_mesh
    from pi2jax.learner import iteration as it
    from pi2jax.tasks import make_task

    pi2jax.configure_cpu()
    task = make_task(task_name)
    with clock.window("compile"):
        step = it.CompiledIteration(task, rollout_mesh(task.spec.n_rollouts + 1))
    state, key = it.init(task), jax.random.PRNGKey(0)
    state, metrics = jax.block_until_ready(step(state, key))
    times = []
    for _ in range(20):
        t0 = time.perf_counter()
        jax.block_until_ready(step(state, key))
        times.append(time.perf_counter() - t0)
    return {"level": level, "xla_compile": clock.stages("compile")["xla_compile"],
            "compile_s": clock.span("compile"), "ms": 1e3 * float(np.median(times)),
            "cost_hex": float(np.asarray(metrics.cost, np.float64)).hex()}


def optimization_levels(tasks) -> list[dict]:
    rows = []
    for task in tasks:
        for level in LEVELS:
            flags = f"{os.environ.get('XLA_FLAGS', '')} --xla_backend_optimization_level={level}"
            row, _ = _child(["--child-level", task, str(level)], f"{task} at level {level}",
                            XLA_FLAGS=flags.strip())
            rows.append({"task": task, **row})
            print(f"{task} level {level}: XLA compile {rows[-1]['xla_compile']:.1f} s, "
                  f"{rows[-1]['ms']:.1f} ms per iteration", file=sys.stderr, flush=True)
    return rows


def levels_table(rows: list[dict]) -> str:
    base = {r["task"]: r for r in rows if r["level"] == LEVELS[0]}
    lines = ["| task | LLVM level | XLA compile [s] | over level 3 | iteration [ms] | over level 3 "
             "| first cost bit for bit |", "| --- | ---: | ---: | ---: | ---: | ---: | --- |"]
    for r in rows:
        b = base[r["task"]]
        lines.append(f"| {r['task']} | {r['level']} | {r['xla_compile']:.2f} | "
                     f"{r['xla_compile'] / b['xla_compile']:.2f} | {r['ms']:.1f} | "
                     f"{r['ms'] / b['ms']:.2f} | {'yes' if r['cost_hex'] == b['cost_hex'] else 'no'} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--child"]:  # the timed process: its JSON on stdout, the CLI's text on stderr
        print(json.dumps(child_train(argv[1], argv[2], int(argv[3]))))
        return 0
    if argv[:1] == ["--child-level"]:
        print(json.dumps(child_level(argv[1], int(argv[2]))))
        return 0
    if argv[:1] == ["--child-library"]:
        print(json.dumps(child_library(inline=argv[1:] == ["inline"])))
        return 0
    from pi2jax import cli

    p = argparse.ArgumentParser(prog="python -m benchmarks.time_to_policy",
                                description=__doc__.split("\n")[0])
    p.add_argument("--tasks", nargs="+", default=list(TASK_NAMES), choices=TASK_NAMES)
    p.add_argument("--updates", type=cli.bounded_int(1, 10_000), default=100)
    p.add_argument("--reps", type=cli.bounded_int(1, 100), default=3)
    p.add_argument("--no-library", action="store_true")
    p.add_argument("--optimization-levels", action="store_true",
                   help="measure LLVM's optimisation levels instead (compile and run time)")
    p.add_argument("--out", type=Path, default=OUT)
    args = p.parse_args(argv)
    cli.setup_cpu(p.prog)
    from benchmarks import throughput

    meta = {"updates": args.updates, "reps": args.reps, **throughput.machine()}
    stem = throughput.result_stem(meta)
    args.out.mkdir(parents=True, exist_ok=True)
    if args.optimization_levels:
        rows = optimization_levels(args.tasks)
        text = levels_table(rows)
        print(text)
        throughput.write_results(args.out / f"levels-{stem}", meta, {"rows": rows}, text)
        return 0
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for task in args.tasks:
            cache = Path(tmp) / task
            floor = c_floor_s(task, args.updates + 1, args.reps)
            for state in ("cold", "warm"):
                parts = run_training(task, cache, args.updates)
                rows.append({"task": task, "cache": state, "c_floor_s": floor, **parts})
                print(f"{task} {state}: wall {parts['wall_s']:.1f} s, updates "
                      f"{parts['updates_s']:.1f} s, C floor {floor:.1f} s", file=sys.stderr, flush=True)
        lib = None if args.no_library else {  # one after the other, each with an empty cache
            key: library_case(Path(tmp) / f"library-{key}", inline=key == "inline")
            for key in ("jit", "inline")}
    text = table(rows) + ("" if lib is None else "\n\n" + library_table(lib))
    print(text)
    throughput.write_results(args.out / stem, meta, {"rows": rows, "library": lib}, text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
