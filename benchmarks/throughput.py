"""Roll-out throughput of a PI² iteration on this machine, four ways, side by side in one process.

    python -m benchmarks.throughput                  # all tasks, K in 4 8 16 64 256, 5 repetitions
    python -m benchmarks.throughput --tasks phantom_viapoint --rollouts 4 64

Methods (each simulates the K noisy roll-outs and the noiseless evaluation, K + 1 roll-outs of N steps):
  pi2jax-mjx     one whole jit-compiled PI² iteration (sampling, roll-outs, costs, probability
                 weighting, time-averaged update, evaluation), MJX physics, the roll-outs split over
                 the CPU's cores as JAX devices (pi2jax.base.sharding)
  pi2jax-mujoco  the same compiled iteration with the roll-outs in MuJoCo's C engine (--engine mujoco)
  numpy-loop     the roll-outs only: the PD law in NumPy around MuJoCo's C mj_step, one Python call
                 per step, one roll-out after the other (a typical hand-written implementation)
  c-floor        the roll-outs only, in mujoco.rollout on all cores, the PD law folded into actuators
                 (pi2jax.engines.mujoco) and the controls precomputed: this machine's physics floor
All four simulate the same roll-outs: those of one iteration from the same state (one update after the
initial one, so elites are filled) with the same key, at every repetition. numpy-loop and c-floor get
their plans (trajectories and gains) for free; pi2jax computes its own inside the iteration.

The repetitions alternate the methods, with 50 ms of idle time before each timed call (so that one
method's spinning worker threads do not slow the next); one warm-up call of each is excluded; times are
medians with min and max. Writes benchmarks/results/<host>-<date>.{json,md,png}; no persistent compilation
cache, so compile times are cold.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import socket
import sys
import time
from pathlib import Path

import numpy as np

from pi2jax import cli
from benchmarks.variants import VARIANTS

METHODS = ("pi2jax-mjx", "pi2jax-mujoco", "numpy-loop", "c-floor")
TASK_NAMES = ("phantom_viapoint", "kuka_viapoint", "phantom_switch", "cbi_door")
TASK_CHOICES = TASK_NAMES + tuple(VARIANTS)  # the product's tasks and the benchmark-only variants

def _at_least(low: int):
    def parse(text):
        value = int(text)
        if value < low:
            raise argparse.ArgumentTypeError(f"must be >= {low}, got {value}")
        return value

    return parse


_positive = _at_least(1)
_rollouts = _at_least(2)  # PI² weighs K >= 2 roll-outs


def parser():
    p = argparse.ArgumentParser(prog="python -m benchmarks.throughput", description=__doc__.splitlines()[0])
    p.add_argument("--tasks", nargs="+", choices=TASK_CHOICES, default=list(TASK_NAMES),
                   help="default: the four product tasks (benchmarks/variants.py has the others)")
    p.add_argument("--rollouts", nargs="+", type=_rollouts, default=[4, 8, 16, 64, 256], help="K values")
    p.add_argument("--reps", type=_positive, default=5, help="timed repetitions per method (default 5)")
    p.add_argument("--methods", nargs="+", choices=METHODS, default=list(METHODS))
    p.add_argument("--out", type=Path, default=Path(__file__).parent / "results")
    p.add_argument("--no-plot", action="store_true")
    p.add_argument("--peak-rss", action="store_true",
                   help="instead: peak RSS of one fresh process per task and engine running pi2jax iterations at the largest K")
    return p


_RSS_CHILD = """
import sys
from pi2jax import cli
cli.setup_cpu()
from benchmarks.throughput import pi2jax_method, _peak_rss_gb
from pi2jax.tasks import make_task
_, run, _ = pi2jax_method(make_task(sys.argv[1], n_rollouts=int(sys.argv[2])), sys.argv[3])
run(); run()
print(_peak_rss_gb())
"""


def peak_rss(tasks, k: int) -> int:
    """Each task and engine in a fresh process (imports, task, compile and two iterations): its peak RSS."""
    import subprocess

    print("| task | K | engine | peak RSS GB (fresh process) |\n| --- | ---: | --- | ---: |")
    for name in tasks:
        for engine in ("mjx", "mujoco"):
            r = subprocess.run([sys.executable, "-c", _RSS_CHILD, name, str(k), engine], capture_output=True, text=True,
                               cwd=Path(__file__).parent.parent)
            value = f"{float(r.stdout.strip().splitlines()[-1]):.2f}" if r.returncode == 0 else f"failed: {r.stderr.strip().splitlines()[-1]}"
            print(f"| {name} | {k} | {engine} | {value} |", flush=True)
    return 0


def cpu_model() -> str:
    """The CPU's model name (Linux's /proc/cpuinfo; else what ``platform`` knows)."""
    try:
        return next(line.split(":", 1)[1].strip() for line in open("/proc/cpuinfo") if line.startswith("model name"))
    except (OSError, StopIteration):
        return platform.processor()


def machine() -> dict:
    import jax
    import jaxlib
    import mujoco

    cpu = cpu_model()
    from importlib.metadata import version

    return {
        "host": socket.gethostname(), "date": datetime.datetime.now().isoformat(timespec="seconds"),
        "cpu": cpu, "cores": os.cpu_count(), "platform": platform.platform(), "python": platform.python_version(),
        "jax": jax.__version__, "jaxlib": jaxlib.__version__, "mujoco": mujoco.__version__,
        "mujoco-mjx": version("mujoco-mjx"), "numpy": np.__version__,
        "XLA_FLAGS": os.environ.get("XLA_FLAGS", ""), "jax_devices": len(jax.devices()),
    }


def result_stem(meta: dict) -> str:
    """A result file's name without its suffix: ``<host>-<date and time>``, one per run."""
    return f"{meta.get('host', 'host')}-{datetime.datetime.now().strftime('%Y-%m-%dT%H%M%S')}"


def write_results(stem: Path, meta: dict, result: dict, text: str) -> None:
    """``stem``.json (``meta`` and ``result``) and ``stem``.md (``meta`` as a list, then ``text``)."""
    Path(f"{stem}.json").write_text(json.dumps({**meta, **result}, indent=1) + "\n")
    Path(f"{stem}.md").write_text(
        "\n".join(f"- {k}: {v}" for k, v in meta.items()) + "\n\n" + text + "\n")
    print(f"wrote {stem}.json and .md", file=sys.stderr)


def _peak_rss_reset() -> bool:
    try:
        Path("/proc/self/clear_refs").write_text("5")  # resets VmHWM to the current RSS (Linux)
        return True
    except OSError:
        return False


def _peak_rss_gb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 2**20
    return float("nan")


# --- the four methods: each returns (compile seconds or None, a function that runs one iteration) ---

def pi2jax_method(task, engine: str, state=None, key=None):
    """One compiled iteration of ``task`` on ``engine``, timed from ``state`` with ``key`` every time (the
    same roll-outs at each repetition; default: one update from the initial state, so elites are filled)."""
    import jax

    from pi2jax.learner import iteration as it
    from pi2jax.engines import use_engine
    from pi2jax.base.sharding import rollout_mesh

    task = use_engine(task, engine)
    mesh = rollout_mesh(task.spec.n_rollouts + 1) if task.spec.engine.shards else None
    key = jax.random.PRNGKey(1) if key is None else key
    step = it.CompiledIteration(task, mesh, key)
    if state is None:
        state, _ = jax.block_until_ready(step(it.init(task), jax.random.PRNGKey(0)))
    elif mesh is None:  # a state replicated over another method's mesh would be copied to one device at every call
        state = jax.device_put(state, jax.devices()[0])

    def run():
        jax.block_until_ready(step(state, key))

    return step.compile_s, run, state


def iteration_rollouts(task, state=None, key=None):
    """(rows, plans): the parameters and plans ((K + 1, N, D), the task's dtype) of the roll-outs one
    iteration simulates from ``state`` with ``key`` (:func:`pi2jax.learner.iteration.iteration_samples`;
    default: the initial state and key 1)."""
    import jax

    from pi2jax.learner import iteration as it

    state = it.init(task) if state is None else state
    key = jax.random.PRNGKey(1) if key is None else key
    rows = it.iteration_samples(task, state, key)
    return rows, jax.jit(jax.vmap(it.plan, in_axes=(None, 0)))(task, rows)


def sample_plans(task, state=None, key=None):
    """The plans of :func:`iteration_rollouts` in float64 NumPy, for the C methods."""
    import jax

    return jax.tree.map(lambda x: np.asarray(x, float), iteration_rollouts(task, state, key)[1])


def numpy_loop_method(task, plans):
    import mujoco

    from pi2jax.physics.model_source import open_model

    m = open_model(task.info.model_file)
    d = mujoco.MjData(m)
    w = task.spec.wiring
    qi, di, ai = list(w.qpos_idx), list(w.dof_idx), list(w.act_idx)
    lim = np.asarray(task.hyper.tau_limit, float)
    qpos0, qvel0 = np.asarray(task.data.qpos, float), np.asarray(task.data.qvel, float)
    k1, n, dof = plans.q_d.shape

    def run():
        q_rec = np.empty((k1, n, dof))
        for k in range(k1):
            mujoco.mj_resetData(m, d)
            d.qpos[:], d.qvel[:] = qpos0, qvel0
            q_d, qd_d, kp, kd = plans.q_d[k], plans.qd_d[k], plans.kp[k], plans.kd[k]
            for i in range(n):
                q, qdot = d.qpos[qi], d.qvel[di]
                q_rec[k, i] = q
                d.ctrl[ai] = np.clip(-kp[i] * (q - q_d[i]) - kd[i] * (qdot - qd_d[i]), -lim, lim)
                mujoco.mj_step(m, d)
        return q_rec

    return None, run


def c_floor_method(task, plans):
    from pi2jax.engines.mujoco import MuJoCo, pd_actuator_model

    native = pd_actuator_model(MuJoCo(task.info.model_file, task.spec.wiring))
    k1, n, _ = plans.q_d.shape
    model = native.limit(np.asarray(task.hyper.tau_limit, float))
    controls = native.controls(plans)
    qpos = np.broadcast_to(np.asarray(task.data.qpos, float), (k1, model.nq))
    qvel = np.broadcast_to(np.asarray(task.data.qvel, float), (k1, model.nv))
    states = native.initial_states(qpos, qvel, np.zeros(k1))
    warm = np.zeros((k1, model.nv))

    def run():
        return native.pool.rollout(model, native.datas, states, controls, nstep=n, initial_warmstart=warm)

    return None, run


# --- the measurement ---

def task_with_rollouts(task_name: str, k: int):
    """The task (a product task or a benchmark variant) with K new roll-outs per update; a task that
    reuses more elites than K reuses K."""
    from pi2jax.tasks import make_task

    make = VARIANTS.get(task_name) or (lambda **options: make_task(task_name, **options))
    try:
        return make(n_rollouts=k)
    except ValueError:
        return make(n_rollouts=k, n_elite=k)


def measure(task_name: str, k: int, methods, reps: int, log) -> list[dict]:
    import jax

    task = task_with_rollouts(task_name, k)
    n = task.spec.dmp.n_steps
    key = jax.random.PRNGKey(1)
    state = None  # every method simulates the same roll-outs: those of one iteration from this state and key
    runs, compiled = {}, {}
    for method in sorted(methods, key=METHODS.index):  # pi2jax first: it makes the steady state
        if method.startswith("pi2jax"):
            compiled[method], runs[method], state = pi2jax_method(task, method.split("-")[1], state, key)
        else:
            plans = sample_plans(task, state, key)
            compiled[method], runs[method] = (numpy_loop_method if method == "numpy-loop" else c_floor_method)(task, plans)
        runs[method]()  # warm-up, excluded
    times = {m: [] for m in methods}
    for _ in range(reps):
        for method in methods:  # alternating
            time.sleep(0.05)  # let the previous method's worker threads go idle (XLA's spin before sleeping)
            t0 = time.perf_counter()
            runs[method]()
            times[method].append(time.perf_counter() - t0)
    rss = {}
    if k == 256 and _peak_rss_reset():
        for method in methods:
            _peak_rss_reset()
            runs[method]()
            rss[method] = _peak_rss_gb()
    rows = []
    for method in methods:
        t = np.array(times[method])
        med = float(np.median(t))
        rows.append({"task": task_name, "method": method, "K": k, "N": n, "rollouts_per_iteration": k + 1,
                     "compile_s": None if compiled[method] is None else round(compiled[method], 2),
                     "ms_median": med * 1e3, "ms_min": float(t.min()) * 1e3, "ms_max": float(t.max()) * 1e3,
                     "steps_per_s": (k + 1) * n / med, "peak_rss_gb": rss.get(method)})
        log(f"  {task_name:16s} K={k:<4d} {method:14s} {med * 1e3:9.1f} ms  {(k + 1) * n / med / 1e3:8.0f} k steps/s"
            + (f"  compile {compiled[method]:.1f} s" if compiled[method] is not None else ""))
    return rows


def add_ratios(rows: list[dict]) -> None:
    by = {(r["task"], r["K"], r["method"]): r for r in rows}
    for r in rows:
        for ref in ("c-floor", "numpy-loop"):
            other = by.get((r["task"], r["K"], ref))
            r[f"ratio_to_{ref}"] = r["steps_per_s"] / other["steps_per_s"] if other else None


def summary_ratios(rows: list[dict]) -> list[dict]:
    """Per task and K measured with all four methods: mjx/c-floor, mujoco/c-floor and the faster pi2jax
    engine against numpy-loop (ratios of steps/s in this one run)."""
    by = {(r["task"], r["K"], r["method"]): r["steps_per_s"] for r in rows}
    out = []
    for task, k in dict.fromkeys((r["task"], r["K"]) for r in rows):
        sps = {m: by.get((task, k, m)) for m in METHODS}
        if None in sps.values():
            continue
        best = max(sps["pi2jax-mjx"], sps["pi2jax-mujoco"])
        out.append({"task": task, "K": k, "mjx/c-floor": sps["pi2jax-mjx"] / sps["c-floor"],
                    "mujoco/c-floor": sps["pi2jax-mujoco"] / sps["c-floor"], "best/numpy-loop": best / sps["numpy-loop"]})
    return out


def markdown(meta: dict, rows: list[dict], ratios: list[dict]) -> str:
    lines = [f"Throughput on {meta['cpu']} ({meta['cores']} cores), {meta['date']}; jax {meta['jax']}, jaxlib {meta['jaxlib']}, "
             f"mujoco {meta['mujoco']}, mujoco-mjx {meta['mujoco-mjx']}; XLA_FLAGS `{meta['XLA_FLAGS']}`; "
             f"{meta['jax_devices']} JAX CPU devices. Steps/s = (K + 1) N / median time per iteration.", "",
             "| task | K | method | compile s | ms / iteration (min-max) | steps/s | vs c-floor | vs numpy-loop | peak RSS GB |",
             "| --- | ---: | --- | ---: | --- | ---: | ---: | ---: | ---: |"]

    def f(x, fmt):
        return "" if x is None else format(x, fmt)

    for r in rows:
        lines.append(f"| {r['task']} | {r['K']} | {r['method']} | {f(r['compile_s'], '.1f')} | "
                     f"{r['ms_median']:.1f} ({r['ms_min']:.1f}-{r['ms_max']:.1f}) | {r['steps_per_s']:,.0f} | "
                     f"{f(r['ratio_to_c-floor'], '.2f')} | {f(r['ratio_to_numpy-loop'], '.1f')} | {f(r['peak_rss_gb'], '.2f')} |")
    if ratios:
        lines += ["", "| task | K | pi2jax-mjx / c-floor | pi2jax-mujoco / c-floor | faster pi2jax engine / numpy-loop |",
                  "| --- | ---: | ---: | ---: | ---: |"]
        lines += [f"| {r['task']} | {r['K']} | {r['mjx/c-floor']:.2f} | {r['mujoco/c-floor']:.2f} | {r['best/numpy-loop']:.1f} |"
                  for r in ratios]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    args = parser().parse_args(argv)
    cli.setup_cpu("python -m benchmarks.throughput")  # before JAX starts
    if args.peak_rss:
        return peak_rss(args.tasks, max(args.rollouts))
    t_start = time.perf_counter()
    meta = machine()
    log = lambda text: print(text, file=sys.stderr, flush=True)  # noqa: E731
    log(f"{meta['cpu']}, {meta['cores']} cores, {meta['jax_devices']} JAX devices; jax {meta['jax']}, "
        f"mujoco {meta['mujoco']}, mujoco-mjx {meta['mujoco-mjx']}; XLA_FLAGS {meta['XLA_FLAGS']}")
    rows = []
    for task_name in args.tasks:
        for k in args.rollouts:
            rows += measure(task_name, k, args.methods, args.reps, log)
    add_ratios(rows)
    ratios = summary_ratios(rows)
    meta["wall_s"] = round(time.perf_counter() - t_start, 1)
    args.out.mkdir(parents=True, exist_ok=True)
    stem = args.out / f"{meta['host']}-{meta['date'][:10]}"
    Path(f"{stem}.json").write_text(json.dumps({"machine": meta, "reps": args.reps, "results": rows, "ratios": ratios}, indent=2) + "\n")
    table = markdown(meta, rows, ratios)
    Path(f"{stem}.md").write_text(table)
    if not args.no_plot:
        from pi2jax.figures import benchmark_plots

        benchmark_plots.throughput(rows, f"{stem}.png", title=f"{meta['cpu']}, {meta['cores']} cores")
    print(table)
    log(f"wrote {stem}.json, .md{'' if args.no_plot else ', .png'} in {meta['wall_s']:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
