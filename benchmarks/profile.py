"""Where one MJX roll-out step spends its time on this machine, stage by stage.

    python -m benchmarks.profile                                 # all tasks, K = 4 and 64
    python -m benchmarks.profile --tasks phantom_viapoint --rollouts 4 64

Method: stage-by-stage ablation. Each row times the same layout as a PI² iteration (K + 1 roll-outs of
N steps, vmapped, split over the CPU's JAX devices, one ``lax.scan`` over time) running a growing
prefix of the physics step's pipeline, from an empty scan body to the whole iteration; a stage's cost is
the difference between its row and the row before. Every prefix advances the positions (q += dt qdot),
so that nothing is loop-invariant, and adds 0 x the sum of its stages' last outputs to the time, so that
nothing is dead code. The differences are estimates: XLA fuses across stage boundaries, and the prefixes move
the state by q += dt qdot instead of the dynamics. Rows:

  scan          the loop alone: carry MuJoCo's state (pi2jax.physics.mjx_step.State), advance q
  kinematics    + forward kinematics (body, joint, site frames)
  inertia       + centre of mass, composite rigid body inertia M
  factor        + factorisation of M
  constraints   + collision, constraint assembly (limits, contacts, friction rows), transmission
  velocity      + velocity stage (com velocity, passive forces, RNE bias), actuation, qacc_smooth
  solver        + the constraint solver (skipped while no constraint row acts: pi2jax.physics.mjx_step)
  integration   + Euler integration: the whole ``pi2jax.physics.mjx_step.step``
  pi2jax step   + the PD law of Eq. 20: ``pi2jax.physics.rollout.control_step``, what a roll-out scans
  roll-out      + the plans (DMP, gain schedule) and the task's cost
  iteration     + sampling, PI² weighting and update, elites, evaluation: ``CompiledIteration``

Times are the fastest of the repetitions (the least disturbed by other work on the machine). Also
times the iteration's trace, lowering and XLA compilation (without the persistent cache), and counts the
kernels XLA compiled for the scan of the whole step (the "integration" row's program). Prints
Markdown tables and writes nothing else.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from benchmarks.throughput import TASK_CHOICES, TASK_NAMES, _positive, _rollouts


def parser():
    p = argparse.ArgumentParser(prog="python -m benchmarks.profile", description=__doc__.splitlines()[0])
    p.add_argument("--tasks", nargs="+", choices=TASK_CHOICES, default=list(TASK_NAMES))
    p.add_argument("--rollouts", nargs="+", type=_rollouts, default=[4, 64], help="K values (default 4 64)")
    p.add_argument("--reps", type=_positive, default=5, help="timed repetitions per row (default 5)")
    return p


def _stages():
    """[(name, prefix(m, d) -> d, witness(d) -> array)] cumulative prefixes of ``pi2jax.physics.mjx_step.step``
    (mujoco-mjx's own stage functions); the witness is the stage's last output, kept live."""
    from mujoco.mjx._src import collision_driver, constraint, forward, smooth

    import jax.numpy as jnp

    from pi2jax.physics import mjx_step as physics
    from pi2jax.maths.small_linalg import unrolled_cholesky

    def kinematics(m, d):
        return smooth.kinematics(m, d)

    def inertia(m, d):
        return smooth.crb(m, smooth.com_pos(m, kinematics(m, d)))

    def factor(m, d):
        with unrolled_cholesky():
            return smooth.factor_m(m, inertia(m, d))

    def constraints(m, d):
        d = constraint.make_constraint(m, collision_driver.collision(m, factor(m, d)))
        return smooth.transmission(m, d)

    def velocity(m, d):
        d = forward.fwd_velocity(m, constraints(m, d))
        with unrolled_cholesky():
            return forward.fwd_acceleration(m, forward.fwd_actuation(m, d))

    def solve(m, d):
        d = velocity(m, d)
        return physics.constraint_solve(m, d) if d._impl.efc_J.size else d.replace(qacc=d.qacc_smooth)

    stages = [("scan", lambda m, d: d, lambda d: d.qpos), ("kinematics", kinematics, lambda d: d.xpos),
              ("inertia", inertia, lambda d: d._impl.crb), ("factor", factor, lambda d: d._impl.qLD),
              ("constraints", constraints, lambda d: d._impl.efc_J), ("velocity", velocity, lambda d: d.qacc_smooth),
              ("solver", solve, lambda d: d.qacc)]
    # a stage's witness sums its own last output and every earlier stage's, so that no earlier stage is
    # dead code even where a later output does not depend on it (limit rows do not read the inertia)
    out = []
    for i, (name, prefix, _) in enumerate(stages):
        witnesses = [w for _, _, w in stages[:i + 1]]
        out.append((name, prefix, lambda d, ws=witnesses: sum(jnp.sum(w(d)) for w in ws)))
    return out


def profile_task(task_name: str, k: int, reps: int) -> list[dict]:
    import jax
    import jax.numpy as jnp

    from pi2jax.learner import iteration as it
    from pi2jax.physics import mjx_step as physics
    from pi2jax.physics.rollout import control_step, initial_carry
    from pi2jax.base.sharding import rollout_mesh, shard_rollouts
    from benchmarks.throughput import iteration_rollouts, task_with_rollouts

    task = task_with_rollouts(task_name, k)
    n, dt = task.spec.dmp.n_steps, task.spec.dmp.dt
    mesh = rollout_mesh(k + 1)
    rows, plans = iteration_rollouts(task)
    ctrl = jnp.zeros((k + 1, task.model.nu))

    def scanned(prefix, witness):
        def one(task, ctrl):
            def body(state, _):
                d = prefix(task.model, physics.data_at(task.data, state, ctrl))
                keep = jnp.sum(witness(d)) * 0.0  # keeps the stage's output alive, adds nothing
                return state._replace(qpos=state.qpos + dt * state.qvel, time=state.time + dt + keep), None

            return jax.lax.scan(body, physics.state_of(task.data), None, length=n)[0]

        return one

    def whole_step(task, ctrl):
        def body(state, _):
            return physics.state_of(physics.step(task.model, physics.data_at(task.data, state, ctrl))), None

        return jax.lax.scan(body, physics.state_of(task.data), None, length=n)[0]

    def with_pd(task, plan):
        def body(carry, plan_t):
            return control_step(task.model, task.data, carry, plan_t, task.spec.wiring, task.hyper.tau_limit)[0], None

        return jax.lax.scan(body, initial_carry(task.data, task.spec.wiring), plan)[0]

    def rollout_and_cost(task, params):
        return it.roll_out(task, params)[2:]

    fns = {}
    for name, prefix, witness in _stages():
        fns[name] = (scanned(prefix, witness), ctrl)
    fns["integration"] = (whole_step, ctrl)
    fns["pi2jax step"] = (with_pd, plans)
    fns["roll-out"] = (rollout_and_cost, rows)
    timed, kernels = {}, {}
    for name, (fn, args) in fns.items():
        batch = jax.vmap(fn, in_axes=(None, 0))
        if mesh is not None:
            batch = shard_rollouts(batch, mesh)
        compiled = jax.jit(batch).lower(task, args).compile()
        timed[name] = lambda c=compiled, a=args: c(task, a)
        if name == "integration":  # the program is the scan of the whole step: count its kernels
            text = compiled.as_text()
            kernels = {op: text.count(f" {op}(") for op in ("fusion", "dot", "custom-call", "while")}
    compile_times = _compile_times(task, mesh)
    step = it.CompiledIteration(task, mesh, jax.random.PRNGKey(1))
    state, _ = step(it.init(task), jax.random.PRNGKey(0))
    timed["iteration"] = lambda: step(state, jax.random.PRNGKey(1))
    for f in timed.values():
        jax.block_until_ready(f())
    times = {name: [] for name in timed}
    for _ in range(reps):
        for name, f in timed.items():  # alternating
            time.sleep(0.05)
            t0 = time.perf_counter()
            jax.block_until_ready(f())
            times[name].append(time.perf_counter() - t0)
    med = {name: float(np.min(t)) * 1e3 for name, t in times.items()}
    total = med["iteration"]
    out, previous = [], 0.0
    for name, ms in med.items():
        out.append({"task": task_name, "K": k, "stage": name, "ms": ms, "stage_ms": ms - previous,
                    "share": (ms - previous) / total})
        previous = ms
    return out, compile_times | {"kernels": kernels}


def _compile_times(task, mesh) -> dict:
    """Seconds to trace, lower and compile one iteration (XLA's compile without the persistent cache)."""
    import functools

    import jax

    from pi2jax.learner import iteration as it

    fn = jax.jit(functools.partial(it.iteration, mesh=mesh))
    t0 = time.perf_counter()
    traced = fn.trace(task, it.init(task), jax.random.PRNGKey(0))
    t1 = time.perf_counter()
    lowered = traced.lower()
    t2 = time.perf_counter()
    lowered.compile()  # this script turns on no persistent cache: a cold compile
    t3 = time.perf_counter()
    return {"trace_s": t1 - t0, "lower_s": t2 - t1, "compile_s": t3 - t2}



def markdown(rows: list[dict]) -> str:
    lines = ["| task | K | stage | cumulative ms | stage ms | share of the iteration |",
             "| --- | ---: | --- | ---: | ---: | ---: |"]
    for r in rows:
        lines.append(f"| {r['task']} | {r['K']} | {r['stage']} | {r['ms']:.1f} | {r['stage_ms']:+.1f} | "
                     f"{100 * r['share']:+.0f} % |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    args = parser().parse_args(argv)
    from pi2jax import cli

    cli.setup_cpu("python -m benchmarks.profile")  # before JAX starts
    from benchmarks.throughput import machine

    meta = machine()
    print(f"{meta['cpu']}, {meta['cores']} cores, {meta['jax_devices']} JAX devices; jax {meta['jax']}, "
          f"mujoco-mjx {meta['mujoco-mjx']}; XLA_FLAGS {meta['XLA_FLAGS']}", file=sys.stderr, flush=True)
    rows, compiles = [], []
    for task_name in args.tasks:
        for k in args.rollouts:
            stage_rows, seconds = profile_task(task_name, k, args.reps)
            rows += stage_rows
            compiles.append({"task": task_name, "K": k, **seconds})
            print(markdown(stage_rows), file=sys.stderr, flush=True)
    print(markdown(rows))
    print("| task | K | trace s | lower s | XLA compile s | kernels of the step's scan: fusions, dots, LAPACK calls, loops |")
    print("| --- | ---: | ---: | ---: | ---: | --- |")
    for c in compiles:
        n = c["kernels"]
        print(f"| {c['task']} | {c['K']} | {c['trace_s']:.1f} | {c['lower_s']:.1f} | {c['compile_s']:.1f} | "
              f"{n['fusion']}, {n['dot']}, {n['custom-call']}, {n['while']} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
