"""A task that is not in the paper, defined from scratch: a 2-link arm holds its fingertip still.

The arm moves in a vertical plane under gravity, with no gravity compensation, from a start pose to a
goal pose in 1 s. Between 0.45 s and 0.6 s its fingertip must hold still on a point beside the
minimum-jerk path, as a pen that must make a dot. PI² learns where to put the reference trajectory, and
when the arm must be stiff: while it holds the point, against gravity. Elsewhere the gains cost more than
they buy.

    python -m pi2jax.train --task examples.planar_dwell:make_task --out runs/planar_dwell
    python -m pi2jax.replay --policy runs/planar_dwell/policy.npz --task examples.planar_dwell:make_task
    python examples/planar_dwell.py          # the walk-through of docs/library.md

Everything a task needs is here: an MJCF model (as text), the joints, a cost function in JAX, and numbers.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from pi2jax.tasks import build
from pi2jax.tasks.costs import end_effector_acceleration

# Two hinges about y; links along x; 250 Hz Euler; torque motors (gear 1, +-12 Nm).
MJCF = """
<mujoco model="planar_dwell">
  <option timestep="0.004" gravity="0 0 -9.81"/>
  <default>
    <joint type="hinge" axis="0 -1 0" damping="0.02" armature="0.01"/>
    <geom type="capsule" size="0.025" rgba="0.3 0.5 0.8 1" contype="0" conaffinity="0"/>
  </default>
  <worldbody>
    <light pos="0 -1 1.5" dir="0 1 -1"/>
    <geom type="plane" size="1 1 0.01" pos="0 0 -0.6" rgba="0.9 0.9 0.9 1"/>
    <site name="target" pos="0.42 0 0.12" size="0.02" rgba="1 0.8 0 1"/>
    <body name="upper">
      <joint name="shoulder"/>
      <geom fromto="0 0 0 0.3 0 0" mass="1.0"/>
      <body name="fore" pos="0.3 0 0">
        <joint name="elbow"/>
        <geom fromto="0 0 0 0.25 0 0" mass="0.6"/>
        <site name="tip" pos="0.25 0 0" size="0.015"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="shoulder" joint="shoulder" ctrlrange="-12 12"/>
    <motor name="elbow" joint="elbow" ctrlrange="-12 12"/>
  </actuator>
</mujoco>
"""

JOINTS = ("shoulder", "elbow")
START, GOAL = (-0.9, 1.6), (0.6, 0.3)  # rad; angles up from horizontal (the joint axis is -y)
DWELL = (0.45, 0.6)  # s
TARGET = (0.42, 0.0, 0.12)  # m, world frame (the yellow site)


def cost(record, plan, c, dt):
    """Per-step and terminal costs of one roll-out.

    record.sites: (N, 1, 3) fingertip positions; plan.kp: (N, 2). Per step: W_dwell |x - target| inside the
    dwell window, W_gain sum K_P and W_acc |xdd|. Terminal: W_goal |q_N - goal| + W_rest |qdot_N|^2, end at
    the goal, at rest.
    """
    n = record.q.shape[0]
    x = record.sites[:, 0]
    t = jnp.arange(n) * dt
    inside = (t >= c["dwell_start"]) & (t < c["dwell_end"])
    dwell = c["w_dwell"] * inside * jnp.linalg.norm(x - c["target"], axis=1)
    gain = c["w_gain"] * jnp.sum(plan.kp, axis=1)
    acc = c["w_acc"] * jnp.linalg.norm(end_effector_acceleration(x, dt), axis=1)
    rest = c["w_goal"] * jnp.linalg.norm(record.q[-1] - c["goal"]) + c["w_rest"] * jnp.sum(record.qdot[-1] ** 2)
    return {"dwell": dwell, "gain": gain, "acc": acc}, {"rest": rest}


def summary(evaluation, hyper, dt) -> dict:
    """Success measures (NumPy, outside jit): the largest fingertip distance from the target while it
    must dwell [m], the distance from the goal at the end [rad], and the mean shoulder gain inside the
    dwell window over its mean outside."""
    c = hyper.cost
    x = np.asarray(evaluation.record.sites[:, 0])
    kp = np.asarray(evaluation.plan.kp)
    t = np.arange(x.shape[0]) * dt
    inside = (t >= float(c["dwell_start"])) & (t < float(c["dwell_end"]))
    q_end = np.asarray(evaluation.record.q[-1])
    return {"dwell_error_max_m": float(np.max(np.linalg.norm(x[inside] - np.asarray(c["target"]), axis=1))),
            "goal_error_rad": float(np.linalg.norm(q_end - np.asarray(c["goal"]))),
            "kp_shoulder_inside_over_outside": float(kp[inside, 0].mean() / kp[~inside, 0].mean())}


def make_task(n_rollouts: int = 6, n_elite: int = 2, duration: float = 1.0, sigma2_traj: float = 400.0,
              sigma2_gain: float = 25.0, gamma: float = 0.97):
    """The task, built by :func:`pi2jax.tasks.build.make`; the keywords are what ``--rollouts`` and
    ``--elites`` set, plus numbers to sweep. A shorter ``duration`` keeps the dwell window in place."""
    dt = 0.004
    n = build.n_steps(duration, dt, "planar_dwell")  # a one-line error for a bad duration
    task = build.make(
        name="planar_dwell",
        model=build.Model(MJCF, JOINTS, sites=("tip",)),
        motion=build.Motion(dt, start=START, goal=GOAL, duration=duration, n_basis=8),
        gains=build.Gains(initial=10.0, k_min=1.0, k_max=80.0, n_basis=8),
        cost=build.Cost(cost, {"dwell_start": DWELL[0], "dwell_end": DWELL[1], "target": TARGET,
                               "goal": GOAL, "w_dwell": 100.0, "w_gain": 1.0 / n, "w_acc": 0.2 / n,
                               "w_goal": 20.0, "w_rest": 1.0},
                        components=("dwell", "gain", "acc", "rest"), summary_fn=summary),
        exploration=build.Exploration(sigma2_traj, sigma2_gain, gamma, n_rollouts, n_elite=n_elite),
    )
    return task.replace_info(snapshots=(0, 10), figures=("trajectories", "end_effector_paths"))


def main(argv=None) -> int:
    """The library guide's walk-through: train with lax.scan, 8 seeds at once, a sweep of 8 noise
    levels in one call, then export the policy and replay it in MuJoCo's C engine."""
    import argparse
    import time
    from pathlib import Path

    import pi2jax

    p = argparse.ArgumentParser(prog="python examples/planar_dwell.py", description="pi2jax as a library, on a task of its own")
    p.add_argument("--updates", type=int, default=40, help="PI² updates per run (default 40)")
    p.add_argument("--out", type=Path, default=Path("runs/planar_dwell_example"), help="where policy.npz goes")
    args = p.parse_args(argv)
    if args.updates < 1:
        p.exit(2, "python examples/planar_dwell.py: error: --updates must be >= 1\n")
    pi2jax.configure_cpu()  # one JAX CPU device per core, XLA's safe compile: before JAX starts
    pi2jax.enable_compilation_cache()
    import jax

    from pi2jax.learner import iteration as it
    from pi2jax.learner import learning
    from pi2jax.files import policy
    from pi2jax import replay

    task = make_task()
    t0 = time.perf_counter()

    # 1. A whole run as one compiled function: lax.scan over the updates.
    state, _, history = learning.jit_learn(task, it.init(task), jax.random.PRNGKey(0), args.updates)
    final = it.jit_evaluate(task, state.theta)
    print(f"1 run:   cost {float(history.cost[0]):.1f} -> {float(final.cost):.1f} after {args.updates} updates "
          f"({time.perf_counter() - t0:.1f} s with compilation)")

    # 2. Eight independent learners in one compiled function: vmap over seeds.
    t0 = time.perf_counter()
    states, _, histories = learning.learn_seeds(task, it.init_seeds(task, 8), it.seed_keys(0, 8), args.updates)
    finals = jax.vmap(it.evaluate, in_axes=(None, 0))(task, states.theta).cost
    q25, q50, q75 = np.percentile(np.asarray(finals), [25, 50, 75])
    print(f"8 seeds: final cost median {q50:.1f} (interquartile {q25:.1f}-{q75:.1f}) ({time.perf_counter() - t0:.1f} s)")

    # 3. A sweep of 8 exploration noise levels in one call: vmap over the task's Hyper (no recompilation
    #    for other values: they are arrays, not part of the compiled function's identity).
    t0 = time.perf_counter()
    levels = jnp.geomspace(25.0, 3200.0, 8).astype(jnp.float32)
    hyper = task.hyper

    def final_cost(sigma2_traj, key):
        t = task.replace(hyper=hyper._replace(sigma2={**hyper.sigma2, "traj": sigma2_traj}))
        s, _, _ = learning.learn(t, it.init(t), key, args.updates)
        return it.evaluate(t, s.theta).cost

    costs = jax.jit(jax.vmap(final_cost, in_axes=(0, None)))(levels, jax.random.PRNGKey(0))
    print("sweep:   " + "  ".join(f"sigma2 {float(v):.0f}: {float(c):.1f}" for v, c in zip(levels, costs))
          + f" ({time.perf_counter() - t0:.1f} s)")

    # 4. Export the policy of step 1 and replay it in MuJoCo's C engine, with no JAX in the loop.
    args.out.mkdir(parents=True, exist_ok=True)
    path = policy.save(args.out / "policy.npz", task, jax.device_get(state.theta), jax.device_get(final),
                       task_ref="examples.planar_dwell:make_task")
    saved = policy.load(path)
    record = replay.simulate_in_c(task, *(np.asarray(saved[k], float) for k in ("q_d", "qd_d", "kp", "kd")))
    cost_c, _, success = replay.score(task, record, final.plan)
    print(f"replay:  {path} in mj_step: cost {cost_c:.2f}, MJX {float(final.cost):.2f} "
          f"({100 * (cost_c - float(final.cost)) / float(final.cost):+.2f} %); "
          f"largest distance from the target while dwelling {1000 * success['dwell_error_max_m']:.1f} mm")
    return 0


if __name__ == "__main__":
    import sys

    sys.exit(main())
