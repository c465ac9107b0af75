"""What each MJX setting buys on this machine: the K roll-outs of one iteration, one setting changed at a time.

    python -m benchmarks.ablations                 # K = 64, 5 repetitions, about 3 minutes
    python -m benchmarks.ablations --rollouts 16

First table, what each change of pi2jax.physics.mjx_step.step buys (K + 1 noisy roll-outs of one iteration,
vmapped and split over the devices as an iteration runs them), one change added per row:
  mjx.step, mjx.Data carried   the plain MJX step, the whole mjx.Data as the scan's carry
  mjx.step, State carried      only MuJoCo's state (time, qpos, qvel, act, warm start) carried
  + idle solver skipped        no constraint solve while every constraint row is idle (when the solver
                               runs, its Newton Hessian is already factorised unrolled)
  + unrolled Cholesky          pi2jax.physics.mjx_step.step as the roll-outs use it
Second table (MJX roll-outs of the task's initial policy, vmapped, timed alternately in one process):
  devices     1 JAX device against the roll-outs split over all of them (pi2jax.base.sharding)
  solver      the task model's solver settings against MuJoCo's defaults (iterations 100,
              ls_iterations 50), for the tasks with contact; trajectories compared as well
  limits      joint limits on (the model) against off, to show what the limit constraints cost
The XLA flag --xla_cpu_use_fusion_emitters=false is not ablated here: without it the door model did
not finish compiling in 17 minutes (docs/performance.md); set XLA_FLAGS yourself to try it on the arms.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from pi2jax import cli


def _variant(task, **options):

    from pi2jax.physics.model_source import open_model
    from pi2jax.learner.task import start_angles
    from pi2jax.tasks import mjcf

    m = open_model(task.info.model_file)
    for name, value in options.items():
        if name == "disable":
            m.opt.disableflags |= int(value)
        else:
            setattr(m.opt, name, value)
    model, data = mjcf.start_state(m, task.spec.wiring, np.asarray(start_angles(task)), np.asarray(task.data.qpos))
    return task.replace(model=model, data=data)


def _time(fns: dict, reps: int) -> dict:
    import jax

    for f in fns.values():
        jax.block_until_ready(f())
    times = {k: [] for k in fns}
    for _ in range(reps):
        for k, f in fns.items():
            t0 = time.perf_counter()
            jax.block_until_ready(f())
            times[k].append(time.perf_counter() - t0)
    return {k: float(np.median(v)) for k, v in times.items()}


def ablate(task_name: str, k: int, reps: int) -> list[str]:
    import jax
    import jax.numpy as jnp
    import mujoco

    from pi2jax.learner import iteration as it
    from pi2jax.base.sharding import rollout_mesh, shard_rollouts
    from benchmarks.throughput import task_with_rollouts

    task = task_with_rollouts(task_name, k)
    n = task.spec.dmp.n_steps
    params = jax.tree.map(lambda x: jnp.broadcast_to(x, (k, *x.shape)), task.theta0)
    batch = jax.vmap(it.roll_out, in_axes=(None, 0))
    one = jax.jit(batch)
    mesh = rollout_mesh(k)
    sharded = jax.jit(shard_rollouts(batch, mesh)) if mesh is not None else one
    variants = {"model, 1 device": (one, task), f"model, {mesh.size if mesh else 1} devices": (sharded, task)}
    if task.model.opt.iterations != 100:
        variants["MuJoCo default solver (100/50), same devices"] = (sharded, _variant(task, iterations=100, ls_iterations=50))
    variants["joint limits off, same devices"] = (sharded, _variant(task, disable=mujoco.mjtDisableBit.mjDSBL_LIMIT))
    compiled = {}
    for label, (f, t) in variants.items():
        compiled[label] = (f.lower(t, params).compile(), t)
    results = _time({label: (lambda c=c, t=t: c(t, params)) for label, (c, t) in compiled.items()}, reps)
    ref = np.asarray(compiled["model, 1 device"][0](task, params)[1].qpos)
    lines = []
    base = results["model, 1 device"]
    for label, sec in results.items():
        c, t = compiled[label]
        dq = np.max(np.abs(np.asarray(c(t, params)[1].qpos) - ref))
        lines.append(f"| {task_name} | {k} | {label} | {sec * 1e3:.0f} | {k * n / sec:,.0f} | {base / sec:.2f} | {dq:.1e} |")
    return lines


def step_changes(task_name: str, k: int, reps: int) -> list[str]:
    """Rows of the first table: the roll-outs of one iteration with each change of the physics step."""
    import jax
    import jax.numpy as jnp

    from pi2jax.physics import mjx_step as physics
    from pi2jax.maths.control import pd_torque
    from pi2jax.physics.rollout import Record
    from pi2jax.base.sharding import rollout_mesh, shard_rollouts
    from benchmarks.throughput import iteration_rollouts, task_with_rollouts

    task = task_with_rollouts(task_name, k)
    n = task.spec.dmp.n_steps
    plans = iteration_rollouts(task)[1]
    mesh = rollout_mesh(k + 1)

    def variant(step, slim):
        def one(task, plan):
            w = task.spec.wiring
            qi, di, ai = (jnp.array(x) for x in (w.qpos_idx, w.dof_idx, w.act_idx))

            def body(carry, p):
                d = physics.data_at(task.data, carry, task.data.ctrl) if slim else carry
                q, qdot = d.qpos[qi], d.qvel[di]
                tau = pd_torque(q, qdot, p.q_d, p.qd_d, p.kp, p.kd, jnp.zeros_like(q), task.hyper.tau_limit)
                d_next = step(task.model, d.replace(ctrl=d.ctrl.at[ai].set(tau)))
                record = Record(q, qdot, d.qpos, d.qvel, d_next.site_xpos[jnp.array(w.site_ids, dtype=jnp.int32)], tau)
                return (physics.state_of(d_next) if slim else d_next), record

            init = physics.state_of(task.data) if slim else task.data
            return jax.lax.scan(body, init, plan)[1].q

        batch = jax.vmap(one, in_axes=(None, 0))
        return jax.jit(shard_rollouts(batch, mesh) if mesh is not None else batch).lower(task, plans).compile()

    from functools import partial

    variants = {
        "mjx.step, mjx.Data carried": variant(physics.mjx.step, False),
        "mjx.step, State carried": variant(physics.mjx.step, True),
        "+ idle solver skipped": variant(partial(physics.step, unroll_cholesky=False), True),
        "+ unrolled Cholesky (pi2jax.physics.mjx_step.step)": variant(physics.step, True),
    }
    results = _time({label: (lambda c=c: c(task, plans)) for label, c in variants.items()}, reps)
    ref = np.asarray(variants["mjx.step, mjx.Data carried"](task, plans))
    base = results["mjx.step, mjx.Data carried"]
    lines = []
    for label, sec in results.items():
        dq = np.max(np.abs(np.asarray(variants[label](task, plans)) - ref))
        lines.append(f"| {task_name} | {k} | {label} | {sec * 1e3:.0f} | {(k + 1) * n / sec:,.0f} | {base / sec:.2f} | {dq:.1e} |")
    return lines


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.ablations", description=__doc__.splitlines()[0])
    from benchmarks.throughput import TASK_CHOICES, TASK_NAMES, _positive, _rollouts

    p.add_argument("--tasks", nargs="+", choices=TASK_CHOICES, default=list(TASK_NAMES))
    p.add_argument("--rollouts", type=_rollouts, default=64, help="K (default 64)")
    p.add_argument("--reps", type=_positive, default=5)
    p.add_argument("--no-settings", action="store_true", help="only the first table")
    args = p.parse_args(argv)
    cli.setup_cpu(p.prog)  # before JAX starts; a bad environment: one line
    print("| task | K | physics step | ms per batch | steps/s | speed-up | max abs q change [rad] |")
    print("| --- | ---: | --- | ---: | ---: | ---: | ---: |")
    for name in args.tasks:
        for line in step_changes(name, args.rollouts, args.reps):
            print(line, flush=True)
    if args.no_settings:
        return 0
    print()
    print("| task | K | MJX setting | ms per batch | steps/s | speed-up vs 1 device | max abs qpos change |")
    print("| --- | ---: | --- | ---: | ---: | ---: | ---: |")
    for name in args.tasks:
        for line in ablate(name, args.rollouts, args.reps):
            print(line, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
