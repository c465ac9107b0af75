"""What the ``mujoco`` engine's iteration adds to MuJoCo's C physics, part by part, on this machine.

    python -m benchmarks.native_overhead                         # all tasks, K = 4, 64 and 256
    python -m benchmarks.native_overhead --tasks cbi_door --rollouts 4

The ``mujoco`` engine (``pi2jax.engines.mujoco``) runs a whole compiled PI² iteration in which the K + 1
roll-outs leave XLA through one ``jax.pure_callback`` into ``mujoco.rollout``. Each repetition times one
iteration and, inside it, the parts of the callback's host work (the engine's own methods, wrapped with
timers for this measurement):

  C roll-outs        ``mujoco.rollout`` itself: the physics, on all cores (what ``c-floor`` times)
  controls           the (K + 1, N, nu) control sequences of the PD actuators, from the plans
  start states       MuJoCo's state vector of the start state(s)
  rest of run        torque limits, output slicing and concatenation (the recorded states)
  round trip         a ``pure_callback`` with the same argument and result shapes whose host function
                     only returns preallocated arrays: dispatch, and the copies into and out of NumPy,
                     timed as a separate compiled function
  XLA and the rest   the iteration's time less all of the above: sampling, DMPs, gain schedules, costs,
                     PI² weighting and update, the callback's argument broadcasting and dtype casts

Times are medians over the repetitions. Prints one Markdown table and writes nothing.
"""

from __future__ import annotations

import argparse
import sys
import time
import types
from collections import defaultdict

import numpy as np

from benchmarks.throughput import TASK_CHOICES, TASK_NAMES, _positive, _rollouts

PARTS = ("C roll-outs", "controls", "start states", "rest of run", "round trip", "XLA and the rest")


def parser():
    p = argparse.ArgumentParser(prog="python -m benchmarks.native_overhead",
                                description=__doc__.splitlines()[0])
    p.add_argument("--tasks", nargs="+", choices=TASK_CHOICES, default=list(TASK_NAMES))
    p.add_argument("--rollouts", nargs="+", type=_rollouts, default=[4, 64, 256],
                   help="K values (default 4 64 256)")
    p.add_argument("--reps", type=_positive, default=5, help="timed repetitions (default 5)")
    return p


def _timed(fn, name, seconds):
    """``fn`` adding the seconds of each call to ``seconds[name]``."""

    def wrapper(*args, **kwargs):
        t0 = time.perf_counter()
        out = fn(*args, **kwargs)
        seconds[name] += time.perf_counter() - t0
        return out

    return wrapper


def _round_trip(task, k: int):
    """A compiled function with the engine's callback shapes ((K + 1) batched plans and start data in,
    recorded qpos, qvel and sites out) whose host function does no work."""
    import jax
    import jax.numpy as jnp

    m, w, n = task.model, task.spec.wiring, task.spec.dmp.n_steps
    d, s = len(w.qpos_idx), len(w.site_ids)
    dtype = jnp.asarray(task.data.qpos).dtype
    outs = (np.zeros((k + 1, n, m.nq), dtype), np.zeros((k + 1, n, m.nv), dtype),
            np.zeros((k + 1, n, s, 3), dtype))
    shapes = tuple(jax.ShapeDtypeStruct(o.shape, dtype) for o in outs)
    plan = jnp.zeros((k + 1, n, d), dtype)
    start = (jnp.zeros((k + 1, m.nq), dtype), jnp.zeros((k + 1, m.nv), dtype),
             jnp.zeros((k + 1,), dtype), jnp.zeros((k + 1, m.nv), dtype), jnp.zeros((k + 1, d), dtype))

    def host(*args):
        for a in args:
            np.asarray(a)  # the arguments arrive as NumPy arrays, as the engine's host function reads them
        return outs

    fn = jax.jit(lambda *args: jax.pure_callback(host, shapes, *args))
    compiled = fn.lower(plan, plan, plan, plan, *start).compile()
    return lambda: compiled(plan, plan, plan, plan, *start)


def measure(task_name: str, k: int, reps: int) -> dict:
    import jax

    from pi2jax.learner import iteration as it
    from pi2jax.engines import use_engine
    from pi2jax.engines.mujoco import pd_actuator_model
    from benchmarks.throughput import task_with_rollouts

    task = use_engine(task_with_rollouts(task_name, k), "mujoco")
    native = pd_actuator_model(task.spec.engine)
    seconds = defaultdict(float)
    pool = native.pool  # the engine's methods shadowed by timed ones on this instance, until the end
    native.pool = types.SimpleNamespace(rollout=_timed(pool.rollout, "C roll-outs", seconds))
    native.controls = _timed(native.controls, "controls", seconds)
    native.initial_states = _timed(native.initial_states, "start states", seconds)
    native.run = _timed(native.run, "run", seconds)
    try:
        step = it.CompiledIteration(task, None, jax.random.PRNGKey(1))
        state, _ = jax.block_until_ready(step(it.init(task), jax.random.PRNGKey(0)))
        round_trip = _round_trip(task, k)
        jax.block_until_ready(step(state, jax.random.PRNGKey(1)))  # warm-up, excluded
        jax.block_until_ready(round_trip())
        samples = defaultdict(list)
        for _ in range(reps):
            seconds.clear()
            time.sleep(0.05)
            t0 = time.perf_counter()
            jax.block_until_ready(step(state, jax.random.PRNGKey(1)))
            total = time.perf_counter() - t0
            time.sleep(0.05)
            t0 = time.perf_counter()
            jax.block_until_ready(round_trip())
            trip = time.perf_counter() - t0
            parts = {name: seconds[name] for name in ("C roll-outs", "controls", "start states")}
            parts["rest of run"] = seconds["run"] - sum(parts.values())
            parts["round trip"] = trip
            parts["XLA and the rest"] = total - seconds["run"] - trip
            samples["iteration"].append(total)
            for name, sec in parts.items():
                samples[name].append(sec)
    finally:
        native.pool = pool
        del native.controls, native.initial_states, native.run
    return {"task": task_name, "K": k} | {name: float(np.median(v)) * 1e3 for name, v in samples.items()}


def markdown(rows: list[dict]) -> str:
    head = " | ".join(f"{p} ms" for p in PARTS)
    lines = [f"| task | K | iteration ms | {head} | C roll-outs / iteration |",
             "| --- | ---: | ---: | " + " | ".join("---:" for _ in PARTS) + " | ---: |"]
    for r in rows:
        cells = " | ".join(f"{r[p]:.1f}" for p in PARTS)
        share = r["C roll-outs"] / r["iteration"]
        lines.append(f"| {r['task']} | {r['K']} | {r['iteration']:.1f} | {cells} | {share:.2f} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    args = parser().parse_args(argv)
    from benchmarks.throughput import machine
    from pi2jax import cli

    cli.setup_cpu("python -m benchmarks.native_overhead")  # before JAX starts

    meta = machine()
    print(f"{meta['cpu']}, {meta['cores']} cores; jax {meta['jax']}, mujoco {meta['mujoco']}",
          file=sys.stderr, flush=True)
    rows = []
    for task_name in args.tasks:
        for k in args.rollouts:
            rows.append(measure(task_name, k, args.reps))
            print(f"  {task_name} K={k}: {rows[-1]['iteration']:.1f} ms", file=sys.stderr, flush=True)
    print(markdown(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
