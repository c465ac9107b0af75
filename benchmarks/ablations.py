"""What each MJX setting buys on this machine: the K roll-outs of one iteration, one setting changed at a time.

    python -m benchmarks.ablations                 # K = 64, 5 repetitions, about 3 minutes
    python -m benchmarks.ablations --rollouts 16

Rows (MJX roll-outs of the task's initial policy, vmapped, timed alternately in one process):
  devices     1 JAX device against the roll-outs split over all of them (pi2jax.sharding)
  solver      the task model's solver settings against MuJoCo's defaults (iterations 100,
              ls_iterations 50), for the tasks with contact; trajectories compared as well
  limits      joint limits on (the model) against off, to show what the limit constraints cost
The XLA flag --xla_cpu_use_fusion_emitters=false is not ablated here: without it the door model did
not finish compiling in 17 minutes (DESIGN.md); set XLA_FLAGS yourself to try it on the arms.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

import pi2jax  # noqa: F401  (XLA flags and CPU devices before JAX starts)


def _variant(task, **options):

    from pi2jax.model_source import open_model
    from pi2jax.task import start_angles
    from pi2jax.tasks import mjcf

    m = open_model(task.spec.model_file)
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

    from pi2jax import iteration as it
    from pi2jax.sharding import rollout_mesh, shard_rollouts
    from pi2jax.tasks import make_task

    task = make_task(task_name, n_rollouts=k)
    n = task.spec.dmp.n_steps
    params = jax.tree.map(lambda x: jnp.broadcast_to(x, (k, *x.shape)), task.theta0)
    batch = jax.vmap(it.simulate, in_axes=(None, 0))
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


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.ablations", description=__doc__.splitlines()[0])
    p.add_argument("--tasks", nargs="+", default=["phantom_viapoint", "kuka_viapoint", "phantom_switch", "cbi_door"])
    p.add_argument("--rollouts", type=int, default=64)
    p.add_argument("--reps", type=int, default=5)
    args = p.parse_args(argv)
    print("| task | K | MJX setting | ms per batch | steps/s | speed-up vs 1 device | max abs qpos change |")
    print("| --- | ---: | --- | ---: | ---: | ---: | ---: |")
    for name in args.tasks:
        for line in ablate(name, args.rollouts, args.reps):
            print(line, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
