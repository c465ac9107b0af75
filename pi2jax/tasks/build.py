"""Assemble a :class:`~pi2jax.learner.task.Task` from five groups of settings: the robot's model, the
motion its DMPs start from, its gain schedule, its cost and PI²'s exploration.

    task = build.make(
        name="my_task",
        model=build.Model(xml, joints=("shoulder", "elbow"), sites=("tip",)),
        motion=build.Motion(dt=0.004, start=(0.0, 0.0), goal=(1.0, 1.0), duration=1.0),
        gains=build.Gains(initial=10.0, k_min=1.0, k_max=80.0),
        cost=build.Cost(cost_fn, {"w_gain": 0.004}),
        exploration=build.Exploration(sigma2_traj=400.0, sigma2_gain=25.0, gamma=0.97, n_rollouts=6),
    )

Each group is a frozen dataclass that checks its own numbers when it is made: a ValueError of one
line that names the group, the field, the value and the rule. :func:`make` checks what joins them
(the motion's DOFs against the model's joints, its dt against the model's timestep), the model
and the cost function. Every task module is a few constants, a cost function and one call of
:func:`make`.
"""

from __future__ import annotations

import numbers
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import MappingProxyType

import jax.numpy as jnp
import numpy as np

from pi2jax.maths import dmp
from pi2jax.maths import gains as schedules
from pi2jax.learner.run_config import BOUNDS
from pi2jax.learner.task import Hyper, Task, TaskInfo, TaskSpec
from pi2jax.tasks import contract, joint_limits, mjcf

FEEDFORWARD = ("none", "bias")  # Model.feedforward: nothing, or the model's bias forces


def _f32(x):
    return jnp.asarray(x, jnp.float32)


def _refuse(group: str, message: str):
    raise ValueError(f"{group}: {message}")


def _real(group: str, field: str, value) -> float:
    """``value`` as a float (NaN and inf kept, for the rules to name); ValueError unless a number."""
    try:
        x = np.asarray(value, float)
    except (TypeError, ValueError):
        x = None
    if x is None or x.ndim != 0 or isinstance(value, bool):
        _refuse(group, f"{field} must be a number, got {value!r}")
    return float(x)


def _integer(group: str, field: str, value, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        _refuse(group, f"{field} must be an integer, got {value!r}")
    if value < minimum:
        _refuse(group, f"{field} must be >= {minimum}, got {value}")
    return int(value)


def _numbers(group: str, field: str, value, per_joint: bool = True):
    """() or (D,) numbers as a float or a tuple of floats; ValueError for anything else."""
    try:
        x = np.asarray(value, float)
    except (TypeError, ValueError):
        x = None
    if x is None or x.ndim > 1 or (x.ndim == 0 and not per_joint) or isinstance(value, bool):
        what = "a number or one number per joint" if per_joint else "one number per joint"
        _refuse(group, f"{field} must be {what}, got {value!r}")
    return float(x) if x.ndim == 0 else tuple(x.tolist())


def _names(group: str, field: str, value) -> tuple[str, ...]:
    if isinstance(value, str) or not all(isinstance(v, str) for v in value):
        _refuse(group, f"{field} must be a sequence of names, got {value!r}")
    return tuple(value)


@dataclass(frozen=True)
class Model:
    """The robot. xml: the MJCF file's path, or the MJCF text itself; joints: the D controlled
    joints, each driven by one torque actuator (gear 1); sites: the sites whose world positions a
    roll-out records (``record.sites``); start_qpos: (nq,) the start of the model's other joints
    (default its qpos0; the controlled ones start at the motion's first pose); feedforward:
    ``"none"``, or ``"bias"`` to feed the model's bias forces (gravity, Coriolis) forward (T_ff of
    Eq. 20). The model itself (joints, actuators, sites) is checked by :func:`make`."""

    xml: str
    joints: tuple[str, ...]
    sites: tuple[str, ...] = ()
    start_qpos: tuple[float, ...] | None = None
    feedforward: str = "none"

    def __post_init__(self):
        if not isinstance(self.xml, str | os.PathLike) or not str(self.xml):
            _refuse("Model", f"xml must be an MJCF file's path or MJCF text, got {self.xml!r}")
        object.__setattr__(self, "xml", str(self.xml))
        object.__setattr__(self, "joints", _names("Model", "joints", self.joints))
        object.__setattr__(self, "sites", _names("Model", "sites", self.sites))
        if self.start_qpos is not None:
            qpos = _numbers("Model", "start_qpos", self.start_qpos, per_joint=False)
            if not np.all(np.isfinite(qpos)):
                _refuse("Model", "start_qpos must be finite")
            object.__setattr__(self, "start_qpos", qpos)
        if self.feedforward not in FEEDFORWARD:
            _refuse("Model", f"feedforward must be one of {', '.join(FEEDFORWARD)}, "
                    f"got {self.feedforward!r}")


@dataclass(frozen=True, eq=False)  # an array inside: compared by identity
class Motion:
    """The motion the DMPs are fitted to, on the control grid of period ``dt`` [s] (the model's
    timestep): a demonstration ``demo`` (N, D) [rad], or a minimum-jerk movement from ``start``
    to ``goal`` (D,) [rad] in ``duration`` [s], N = round(duration / dt) steps. n_basis: the DMP's
    basis functions per DOF (B). The DMP starts at the motion's first pose and ends at its last;
    the physics starts at rest at the first."""

    dt: float
    demo: np.ndarray | None = None
    start: tuple[float, ...] | None = None
    goal: tuple[float, ...] | None = None
    duration: float | None = None
    n_basis: int = 10

    def __post_init__(self):
        dt = _real("Motion", "dt", self.dt)
        if not (np.isfinite(dt) and dt > 0):
            _refuse("Motion", f"control period dt must be > 0, got {dt}")
        object.__setattr__(self, "dt", dt)
        object.__setattr__(self, "n_basis", _integer("Motion", "n_basis", self.n_basis, 1))
        ends = (self.start, self.goal, self.duration)
        if self.demo is not None:
            if any(v is not None for v in ends):
                _refuse("Motion", "give demo, or start, goal and duration, not both")
            try:
                demo = np.array(self.demo, float)
            except (TypeError, ValueError):
                demo = None
            if demo is None or demo.ndim != 2 or demo.shape[0] < 2 or not np.all(np.isfinite(demo)):
                got = f"shape {demo.shape}" if demo is not None else type(self.demo).__name__
                _refuse("Motion", f"the demonstration must be a finite (N, D) array with N >= 2, "
                        f"got {got}")
            demo.setflags(write=False)
            object.__setattr__(self, "demo", demo)
            return
        if any(v is None for v in ends):
            _refuse("Motion", "give demo, or start, goal and duration")
        start, goal = (_numbers("Motion", k, getattr(self, k), per_joint=False)
                       for k in ("start", "goal"))
        if len(start) != len(goal) or not np.all(np.isfinite(start + goal)):
            _refuse("Motion", f"start and goal must be finite angles, one per joint each, "
                    f"got {start} and {goal}")
        duration = _real("Motion", "duration", self.duration)
        n_steps(duration, dt, "Motion")
        for k, v in (("start", start), ("goal", goal), ("duration", duration)):
            object.__setattr__(self, k, v)

    def demonstration(self) -> np.ndarray:
        """(N, D) float64: the motion's joint angles [rad] on the control grid."""
        if self.demo is not None:
            return self.demo
        n = n_steps(self.duration, self.dt, "Motion")
        start, goal = np.asarray(self.start, float), np.asarray(self.goal, float)
        return np.asarray(dmp.minimum_jerk(start, goal, n, self.dt).q, float)


@dataclass(frozen=True)
class Gains:
    """The gain schedule (Eqs. 21-22): K_P starts constant at ``initial`` and stays in
    [``k_min``, ``k_max``] (footnote 3), each () or (D,) [Nm/rad]; n_basis: its basis functions per
    DOF (B_K). K_D = xi sqrt(K_P), xi each joint's critical damping at the start pose."""

    initial: float | tuple[float, ...]
    k_min: float | tuple[float, ...]
    k_max: float | tuple[float, ...]
    n_basis: int = 10

    def __post_init__(self):
        for k in ("initial", "k_min", "k_max"):
            object.__setattr__(self, k, _numbers("Gains", k, getattr(self, k)))
        object.__setattr__(self, "n_basis", _integer("Gains", "n_basis", self.n_basis, 1))
        counts = {len(v) for v in (self.initial, self.k_min, self.k_max) if isinstance(v, tuple)}
        if len(counts) > 1:
            _refuse("Gains", f"initial, k_min and k_max must each be one number or one per joint, got "
                    f"{self.initial}, {self.k_min} and {self.k_max}")
        lo, hi, k0 = (np.asarray(x, float) for x in (self.k_min, self.k_max, self.initial))
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(lo >= 0)
                and np.all(lo <= hi)):
            _refuse("Gains", f"gain range needs 0 <= K_min <= K_max (finite), got K_min {lo.tolist()}, "
                    f"K_max {hi.tolist()}")
        if not np.all(np.isfinite(k0)):
            _refuse("Gains", "initial gains must be finite")


@dataclass(frozen=True, eq=False)  # functions and arrays inside: compared by identity
class Cost:
    """The task's cost. fn(record, plan, params, dt) -> ({name: (N,)} per-step costs, {name: ()}
    terminal costs), in JAX: record (:class:`pi2jax.physics.rollout.Record`) and plan
    (:class:`pi2jax.physics.rollout.Plan`) of one roll-out, params these parameters as arrays; :func:`make`
    runs it once on abstract values to check those shapes. params: {name: number or array}
    (float32 arrays unless integer arrays; names starting with ``w_`` are weights, >= 0).
    components: every name fn returns, step and terminal (None: taken from fn).
    summary_fn(evaluation, hyper, dt) -> {name: float}: the task's success measures (NumPy,
    outside jit), or None. The task's summary adds the joint-limit measures of
    :mod:`pi2jax.tasks.joint_limits`, and its "success" also requires the joints inside their
    ranges."""

    fn: Callable
    params: Mapping
    components: tuple[str, ...] | None = None
    summary_fn: Callable | None = None

    def __post_init__(self):
        if not callable(self.fn):
            _refuse("Cost", f"fn must be a cost function, got {self.fn!r}")
        if not isinstance(self.params, Mapping):
            _refuse("Cost", "params must be a dict of the cost function's parameters, got "
                    f"{type(self.params).__name__}")
        for key, v in self.params.items():
            if not isinstance(key, str):
                _refuse("Cost", f"cost parameter names must be strings, got {key!r}")
            try:
                x = np.asarray(v, float)
            except (TypeError, ValueError):
                x = None
            if x is None:
                _refuse("Cost", f"cost parameter {key!r} must be numbers, got {v!r}")
            if not np.all(np.isfinite(x)):
                _refuse("Cost", f"cost parameter {key!r} must be finite")
            if key.startswith("w_") and np.any(x < 0):
                _refuse("Cost", f"cost weight {key!r} must be >= 0")
        object.__setattr__(self, "params", MappingProxyType(dict(self.params)))
        if self.components is not None:
            object.__setattr__(self, "components", _names("Cost", "components", self.components))
        if self.summary_fn is not None and not callable(self.summary_fn):
            _refuse("Cost", f"summary_fn must be a function or None, got {self.summary_fn!r}")


@dataclass(frozen=True)
class Exploration:
    """How PI² explores. sigma2_traj, sigma2_gain: the initial variances of the noise on the
    trajectory and gain weights (one may be 0, to learn only the other); gamma: their decay per
    update, in (0, 1]; n_rollouts: K new roll-outs per update; n_elite: best roll-outs of the
    previous update reused in the next (<= K); h: the temperature of the probabilities (10 in the
    paper); noise_per_step: noise drawn per time step instead of once per roll-out."""

    sigma2_traj: float
    sigma2_gain: float
    gamma: float
    n_rollouts: int
    n_elite: int = 0
    h: float = 10.0
    noise_per_step: bool = False

    def __post_init__(self):
        for k in ("sigma2_traj", "sigma2_gain", "gamma", "h"):
            object.__setattr__(self, k, _real("Exploration", k, getattr(self, k)))
        for label in ("sigma2_traj", "sigma2_gain"):
            v = getattr(self, label)
            if not (np.isfinite(v) and v >= 0):
                _refuse("Exploration", f"exploration variance {label} must be finite and >= 0, got {v}")
        if not self.sigma2_traj > 0 and not self.sigma2_gain > 0:
            _refuse("Exploration", "at least one exploration variance must be > 0")
        if not (np.isfinite(self.gamma) and 0 < self.gamma <= 1):
            _refuse("Exploration", f"noise decay gamma must be in (0, 1], got {self.gamma}")
        if not (np.isfinite(self.h) and self.h > 0):
            _refuse("Exploration", f"temperature h must be > 0, got {self.h}")
        k = _integer("Exploration", "n_rollouts", self.n_rollouts, BOUNDS["n_rollouts"][0])
        e = _integer("Exploration", "n_elite", self.n_elite, BOUNDS["n_elite"][0])
        if e > k:
            _refuse("Exploration", f"n_elite = {e} exceeds n_rollouts = {k}: an update reuses at most "
                    "as many old roll-outs as it draws new ones (the paper: 4 + 4 and 5 + 5)")
        if not isinstance(self.noise_per_step, bool | np.bool_):
            _refuse("Exploration", f"noise_per_step must be True or False, got {self.noise_per_step!r}")
        object.__setattr__(self, "n_rollouts", k)
        object.__setattr__(self, "n_elite", e)
        object.__setattr__(self, "noise_per_step", bool(self.noise_per_step))


def n_steps(duration: float, dt: float, name: str = "task") -> int:
    """N = round(duration / dt) control steps; ValueError (one line) unless finite and N >= 2."""
    if not (np.isfinite(duration) and np.isfinite(dt) and dt > 0 and duration >= 2 * dt):
        raise ValueError(f"{name}: duration must be finite and at least two control periods, got {duration} s at dt = {dt} s")
    return round(duration / dt)


def make(*, name: str, model: Model, motion: Motion, gains: Gains, cost: Cost,
         exploration: Exploration) -> Task:
    """The task ``name``: ``model``'s joints driven by PD control (Eq. 20) along DMPs fitted to
    ``motion``, with gain schedules that start constant at ``gains.initial``, costed by ``cost``,
    learned with ``exploration``. Each group has checked its own numbers; this raises ValueError
    (one line) for a group of another type, a motion whose DOFs are not the joints named, per-joint
    gains of another count, a dt that is not the model's timestep, a model that does not load or
    lacks a joint, actuator or site, and a cost function whose terms have other names or shapes."""
    if not (isinstance(name, str) and name):
        raise ValueError(f"build.make: name must be a non-empty string, got {name!r}")
    groups = {"model": (model, Model), "motion": (motion, Motion), "gains": (gains, Gains),
              "cost": (cost, Cost), "exploration": (exploration, Exploration)}
    for label, (group, cls) in groups.items():
        if not isinstance(group, cls):
            raise ValueError(f"{name}: {label} must be a pi2jax.tasks.build.{cls.__name__}, "
                             f"got {type(group).__name__}")
    demo, dt, joints = motion.demonstration(), motion.dt, model.joints
    n, d = demo.shape
    if d != len(joints):
        raise ValueError(f"{name}: demonstration has {d} DOFs, {len(joints)} joints named")
    for label in ("initial", "k_min", "k_max"):
        v = getattr(gains, label)
        if isinstance(v, tuple) and len(v) != d:
            raise ValueError(f"{name}: gains.{label} has {len(v)} values for {d} joints")
    m, wiring, tau_limit = mjcf.load(model.xml, joints, model.sites, feedforward=model.feedforward)
    if abs(m.opt.timestep - dt) > 1e-12:
        raise ValueError(f"{name} expects a {dt} s physics step, {mjcf.describe(model.xml)} has "
                         f"{m.opt.timestep}")
    cfg = dmp.DMPConfig(n_dofs=d, n_basis=motion.n_basis, n_steps=n, dt=dt)
    spec = TaskSpec(dmp=cfg, n_basis_gain=gains.n_basis, n_rollouts=exploration.n_rollouts,
                    n_elite=exploration.n_elite, wiring=wiring, cost_fn=cost.fn,
                    noise_per_step=exploration.noise_per_step)
    limits = joint_limits.ranges(m, wiring.qpos_idx)
    summary_fn = joint_limits.WithJointLimits(cost.summary_fn, *limits)
    info = TaskInfo(name=name, joint_names=joints, model_file=model.xml, summary_fn=summary_fn)
    mjx_model, data = mjcf.start_state(m, wiring, demo[0], model.start_qpos)
    per_joint = lambda x: _f32(np.broadcast_to(np.asarray(x, float), (d,)))  # noqa: E731
    hyper = Hyper(
        h=_f32(exploration.h),
        sigma2={"traj": _f32(exploration.sigma2_traj), "gain": _f32(exploration.sigma2_gain)},
        gamma=_f32(exploration.gamma),
        control_weight={"traj": _f32(0.0), "gain": _f32(0.0)},
        k_min=per_joint(gains.k_min), k_max=per_joint(gains.k_max),
        xi=_f32(mjcf.critical_xi(m, wiring, demo[0], model.start_qpos)),
        tau_limit=_f32(tau_limit), goal=_f32(demo[-1]),
        cost={k: jnp.asarray(v) if np.issubdtype(np.asarray(v).dtype, np.integer) else _f32(v)
              for k, v in cost.params.items()},
    )
    k0 = schedules.constant_gains(per_joint(gains.initial), d, gains.n_basis)
    theta0 = {"traj": dmp.fit(cfg, _f32(demo)).astype(jnp.float32), "gain": k0.astype(jnp.float32)}
    task = Task(spec=spec, model=mjx_model, data=data, hyper=hyper, theta0=theta0, info=info)
    return task.replace_info(components=contract.components(task, cost.components))
