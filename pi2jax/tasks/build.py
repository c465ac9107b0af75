"""Assemble a :class:`~pi2jax.task.Task` from an MJCF file, joint names, a demonstration and numbers.

Every task module is a few constants, a cost function and one call of :func:`make`.
"""

from __future__ import annotations

from collections.abc import Callable

import jax.numpy as jnp
import numpy as np

from pi2jax import dmp, gains
from pi2jax.task import Hyper, Task, TaskInfo, TaskSpec
from pi2jax.tasks import contract, mjcf


def _f32(x):
    return jnp.asarray(x, jnp.float32)


def _check_numbers(name, *, sigma2_traj, sigma2_gain, gamma, dt, h, n_rollouts, n_elite, k_min, k_max, initial_gains, cost):
    """One-line ValueErrors for numbers that would make PI² meaningless or silently NaN."""
    def bad(msg):
        raise ValueError(f"{name}: {msg}")

    for label, v in (("sigma2_traj", sigma2_traj), ("sigma2_gain", sigma2_gain)):
        if not (np.isfinite(v) and v >= 0):
            bad(f"exploration variance {label} must be finite and >= 0, got {v}")
    if not sigma2_traj > 0 and not sigma2_gain > 0:
        bad("at least one exploration variance must be > 0")
    if not (np.isfinite(gamma) and 0 < gamma <= 1):
        bad(f"noise decay gamma must be in (0, 1], got {gamma}")
    if not (np.isfinite(dt) and dt > 0):
        bad(f"control period dt must be > 0, got {dt}")
    if not (np.isfinite(h) and h > 0):
        bad(f"temperature h must be > 0, got {h}")
    if n_rollouts < 2:
        bad(f"n_rollouts must be >= 2, got {n_rollouts}")
    if n_elite < 0:
        bad(f"n_elite must be >= 0, got {n_elite}")
    if n_elite > n_rollouts:
        bad(f"n_elite = {n_elite} exceeds n_rollouts = {n_rollouts}: an update reuses at most as many old roll-outs "
            "as it draws new ones (the paper: 4 + 4 and 5 + 5)")
    lo, hi, k0 = (np.asarray(x, float) for x in (k_min, k_max, initial_gains))
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(lo >= 0) and np.all(lo <= hi)):
        bad(f"gain range needs 0 <= K_min <= K_max (finite), got K_min {lo.tolist()}, K_max {hi.tolist()}")
    if not np.all(np.isfinite(k0)):
        bad("initial gains must be finite")
    for key, v in cost.items():
        if not np.all(np.isfinite(np.asarray(v, float))):
            bad(f"cost parameter {key!r} must be finite")
        if key.startswith("w_") and np.any(np.asarray(v, float) < 0):
            bad(f"cost weight {key!r} must be >= 0")


def n_steps(duration: float, dt: float, name: str = "task") -> int:
    """N = round(duration / dt) control steps; ValueError (one line) unless finite and N >= 2."""
    if not (np.isfinite(duration) and np.isfinite(dt) and dt > 0 and duration >= 2 * dt):
        raise ValueError(f"{name}: duration must be finite and at least two control periods, got {duration} s at dt = {dt} s")
    return round(duration / dt)


def make(
    *,
    name: str,
    xml: str,
    joints: tuple[str, ...],
    sites: tuple[str, ...] = (),
    demo: np.ndarray | None = None,
    start=None,
    goal=None,
    duration: float | None = None,
    dt: float,
    cost_fn: Callable,
    components: tuple[str, ...] | None = None,
    cost: dict,
    initial_gains,
    k_min,
    k_max,
    sigma2_traj: float,
    sigma2_gain: float,
    gamma: float,
    n_rollouts: int,
    n_elite: int = 0,
    n_basis: int = 10,
    n_basis_gain: int = 10,
    noise_per_step: bool = False,
    h: float = 10.0,
    summary_fn: Callable | None = None,
    feedforward: str = "none",
    start_qpos: np.ndarray | None = None,
) -> Task:
    """Build a task whose DMPs are fitted to ``demo`` (N, D) and whose gains start constant.

    xml: the MJCF file's path, or the MJCF text itself. joints: the D controlled joints, each driven by
    a torque actuator (gear 1); sites: sites whose world positions the roll-out records (``record.sites``).
    demo: (N, D) joint angles [rad] on the control grid, or give ``start``, ``goal`` (D,) and ``duration``
    [s] for a minimum-jerk movement of N = round(duration / dt) steps. dt: the control period [s], equal to
    the model's timestep. The DMP starts at demo[0] and ends at demo[-1]; the physics starts at rest at
    demo[0] (other joints of the model at ``start_qpos``, default the model's qpos0).
    cost_fn(record, plan, cost, dt) -> ({name: (N,)} per-step costs, {name: ()} terminal costs), in JAX:
    record (:class:`pi2jax.rollout.Record`) and plan (:class:`pi2jax.rollout.Plan`) of one roll-out, cost
    the dict of parameters below; it runs once here on abstract values to check those shapes.
    components: every name it returns, step and terminal (None: taken from the cost function).
    cost: the cost function's parameters (values become float32 arrays unless they are integer arrays;
    keys starting with ``w_`` are weights and must be >= 0). initial_gains, k_min, k_max: () or (D,)
    [Nm/rad]. xi is the per-joint critical damping of the model at demo[0] (K_D = xi sqrt(K_P)).
    sigma2_traj, sigma2_gain: initial exploration variances; gamma: their decay per update; h: the
    temperature constant (10 in the paper). n_rollouts: K new roll-outs per update; n_elite: reused
    best roll-outs of the previous update (<= K). Raises ValueError (one line) on bad numbers or models.
    """
    if demo is None:
        if start is None or goal is None or duration is None:
            raise ValueError(f"{name}: give demo, or start, goal and duration")
        demo = np.asarray(dmp.minimum_jerk(np.asarray(start, float), np.asarray(goal, float), n_steps(duration, dt, name), dt).q)
    demo = np.asarray(demo, float)
    if demo.ndim != 2 or demo.shape[0] < 2 or not np.all(np.isfinite(demo)):
        raise ValueError(f"{name}: the demonstration must be a finite (N, D) array with N >= 2, got shape {demo.shape}")
    _check_numbers(name, sigma2_traj=sigma2_traj, sigma2_gain=sigma2_gain, gamma=gamma, dt=dt, h=h,
                   n_rollouts=n_rollouts, n_elite=n_elite, k_min=k_min, k_max=k_max, initial_gains=initial_gains, cost=cost)
    n, d = demo.shape
    if d != len(joints):
        raise ValueError(f"{name}: demonstration has {d} DOFs, {len(joints)} joints named")
    m, wiring, tau_limit = mjcf.load(xml, joints, sites, feedforward=feedforward)
    if abs(m.opt.timestep - dt) > 1e-12:
        raise ValueError(f"{name} expects a {dt} s physics step, {mjcf.describe(xml)} has {m.opt.timestep}")
    cfg = dmp.DMPConfig(n_dofs=d, n_basis=n_basis, n_steps=n, dt=dt)
    spec = TaskSpec(dmp=cfg, n_basis_gain=n_basis_gain, n_rollouts=n_rollouts, n_elite=n_elite,
                    wiring=wiring, cost_fn=cost_fn, noise_per_step=noise_per_step)
    info = TaskInfo(name=name, joint_names=tuple(joints), model_file=str(xml), summary_fn=summary_fn)
    model, data = mjcf.start_state(m, wiring, demo[0], start_qpos)
    per_joint = lambda x: _f32(np.broadcast_to(np.asarray(x, float), (d,)))  # noqa: E731
    hyper = Hyper(
        h=_f32(h),
        sigma2={"traj": _f32(sigma2_traj), "gain": _f32(sigma2_gain)},
        gamma=_f32(gamma),
        control_weight={"traj": _f32(0.0), "gain": _f32(0.0)},
        k_min=per_joint(k_min), k_max=per_joint(k_max),
        xi=_f32(mjcf.critical_xi(m, wiring, demo[0], start_qpos)),
        tau_limit=_f32(tau_limit), goal=_f32(demo[-1]),
        cost={k: jnp.asarray(v) if np.issubdtype(np.asarray(v).dtype, np.integer) else _f32(v) for k, v in cost.items()},
    )
    theta0 = {"traj": dmp.fit(cfg, _f32(demo)).astype(jnp.float32),
              "gain": gains.constant_gains(per_joint(initial_gains), d, n_basis_gain).astype(jnp.float32)}
    task = Task(spec=spec, model=model, data=data, hyper=hyper, theta0=theta0, info=info)
    return task.replace_info(components=contract.components(task, components))
