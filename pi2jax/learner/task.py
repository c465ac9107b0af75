"""A task: static shapes and code, the physics model, tunable numbers, initial policy, display.

``Task`` is a pytree whose ``spec`` is static (hashable, part of the compiled function's identity)
and whose ``model``, ``data``, ``hyper`` and ``theta0`` are arrays: passing a task with other
numbers (noise, gains bounds, cost weights, even another model of the same shapes) to the same
jit-compiled function does not recompile. ``info`` (name, cost component names, joint names, model
file, summary function, figures) is for people and files and never recompiles anything either.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import NamedTuple
from collections.abc import Callable

import jax
import numpy as np

from pi2jax.maths.dmp import DMPConfig
from pi2jax.engines.base import Engine
from pi2jax.engines.mjx import MJX
from pi2jax.methods.base import Method
from pi2jax.methods.pi2 import PI2
from pi2jax.physics.rollout import Wiring

GROUPS = ("traj", "gain")


@dataclass(frozen=True)
class TaskSpec:
    """What shapes the compiled function (static: part of its identity; a change recompiles).

    dmp: DMP shapes (D DOFs, B basis functions, N steps, dt); n_basis_gain: B_K for the gains;
    n_rollouts: new noisy roll-outs per update; n_elite: best roll-outs of the previous update that
    are reused (K = n_rollouts + n_elite); wiring: which qpos/qvel/actuators the D joints use;
    cost_fn(record, plan, cost_params, dt) -> (step_costs {name: (N,)}, terminal_costs {name: ()});
    noise_per_step: draw eps per time step instead of once per roll-out; bound_gain_weights: also
    clip the gain weights theta_K to [K_min, K_max] after each update (the gains themselves are
    always clipped, footnote 3); engine: what runs the roll-outs, a
    :class:`pi2jax.engines.base.Engine` (MJX by default; set it with
    :func:`pi2jax.engines.use_engine`); method: the update, a
    :class:`pi2jax.methods.base.Method` (PI², Table 1, by default; set it with
    :func:`pi2jax.methods.with_method`); n_models: the models each noisy sample runs in, a randomised
    task's (:func:`pi2jax.learner.randomization.randomized`): its per-step costs are their mean, so
    that the update weighs the samples by how they do over M models (K M roll-outs an update).
    """

    dmp: DMPConfig
    n_basis_gain: int
    n_rollouts: int
    n_elite: int
    wiring: Wiring
    cost_fn: Callable
    noise_per_step: bool = False
    bound_gain_weights: bool = False
    engine: Engine = MJX()  # noqa: RUF009  frozen and hashable: one shared default is safe
    method: Method = PI2()  # noqa: RUF009
    n_models: int = 1

    @property
    def n_total(self) -> int:
        return self.n_rollouts + self.n_elite

    def replace(self, **changes) -> TaskSpec:
        return dataclasses.replace(self, **changes)


@dataclass(frozen=True)
class TaskInfo:
    """What describes a task to people and files (display: never part of a compiled function).

    name: the task's name (runs, policies, figure titles); components: the names of all cost terms,
    step and terminal, in the cost function's order (:func:`pi2jax.tasks.build.make` derives them);
    joint_names: (D,) the controlled joints; model_file: the MJCF the model came from (the C replay
    and the mujoco engine open it; recorded with exported policies);
    summary_fn(evaluation, hyper, dt) -> {name: float}: task success measures (NumPy, outside jit);
    snapshots: updates whose evaluation the CLI keeps for the figures (the last update always);
    figures: which of "trajectories", "gain_schedules", "end_effector_paths", "object_angle" (the
    angle of the object that ``display`` declares) the CLI draws besides the learning curve;
    display: what those figures show of the task, declarations of :mod:`pi2jax.learner.display`
    (``ViaPoints``, ``ObjectAngle``, ``SuccessTerm``; default none), checked when the info is made.
    """

    name: str = "task"
    components: tuple[str, ...] = ()
    joint_names: tuple[str, ...] = ()
    model_file: str = ""
    summary_fn: Callable | None = None
    snapshots: tuple[int, ...] = (0, 30)
    figures: tuple[str, ...] = ("trajectories",)
    display: tuple = ()

    def __post_init__(self):
        from pi2jax.learner import display

        object.__setattr__(self, "display", display.check(self.display))

    def replace(self, **changes) -> TaskInfo:
        return dataclasses.replace(self, **changes)


class Hyper(NamedTuple):
    """Tunable numbers (arrays; vmappable, no recompilation).

    h: () temperature constant of the probabilities (paper: 10).
    sigma2: {group: ()} initial exploration variance; gamma: () its decay per update.
    control_weight: {group: ()} r of the control cost R = r I in S (Table 1).
    k_min, k_max, xi, tau_limit: (D,) gain bounds [Nm/rad], damping multiplier, torque limit [Nm].
    goal: (D,) DMP goal [rad] (the DMP starts where ``Task.data`` starts: see :func:`start_angles`).
    cost: task-specific cost parameters (a dict of arrays). tau_limit never exceeds the model's ctrlrange,
    which the engine applies as well.
    method: the update method's own numbers (its ``default_params()``, e.g. PI²-CMA's
    variance floor; ``()`` for PI²), set with the method by :func:`pi2jax.methods.with_method`.
    randomize: the half-widths of the model and actuator errors each noisy roll-out draws
    (:class:`pi2jax.physics.model_errors.Ranges`), set by
    :func:`pi2jax.learner.randomization.randomized`; ``()`` (default): every roll-out nominal.
    """

    h: jax.Array
    sigma2: dict
    gamma: jax.Array
    control_weight: dict
    k_min: jax.Array
    k_max: jax.Array
    xi: jax.Array
    tau_limit: jax.Array
    goal: jax.Array
    cost: dict
    method: object = ()
    randomize: object = ()


@dataclass(frozen=True, eq=False)  # arrays inside: compared by identity, as pytrees of arrays are
class Task:
    """spec: TaskSpec (static); model: mjx.Model; data: mjx.Data at the start state;
    hyper: Hyper; theta0: {"traj": (D, B), "gain": (D, B_K)} the initial policy; info: TaskInfo.

    A pytree: model, data, hyper and theta0 are its leaves, spec is static. info travels with the
    task through every tree operation but is not part of a compiled function's identity: two tasks
    that differ only in info run the same compiled function. The price: a task that your own jitted
    function returns carries the info of the call that compiled it, and ``jax.tree.map(f, a, b)``
    keeps ``a``'s; pi2jax's jitted functions return states and metrics, never tasks.
    """

    spec: TaskSpec
    model: object
    data: object
    hyper: Hyper
    theta0: dict
    info: TaskInfo = TaskInfo()

    def replace(self, **changes) -> Task:
        return dataclasses.replace(self, **changes)

    def with_hyper(self, **changes) -> Task:
        """The task with tunable numbers changed, in one call: ``task.with_hyper(h=5.0,
        sigma2={"traj": 0.1})``. A dict field (sigma2, control_weight, cost) is updated key by
        key; each value takes the dtype and must have the shape of the one it replaces. No
        recompilation. ValueError (one line) for an unknown field or key, another shape, or a
        negative or non-finite exploration variance."""
        return self.replace(hyper=replaced_hyper(self.hyper, changes))

    def replace_info(self, **changes) -> Task:
        """The task with ``info`` fields changed (name, figures, snapshots, ...): no recompilation."""
        return dataclasses.replace(self, info=self.info.replace(**changes))


class _Display:
    """Holds a :class:`TaskInfo` in a pytree's static part with an identity that ignores it: every
    ``_Display`` equals every other, so a changed name or figure list never keys a new compile."""

    __slots__ = ("info",)

    def __init__(self, info):
        self.info = info

    def __eq__(self, other):
        return isinstance(other, _Display)

    def __hash__(self):
        return hash(_Display)

    def __repr__(self):  # constant: the exported iteration's fingerprint reads the tree structure
        return "TaskInfo(...)"


_LEAVES = ("model", "data", "hyper", "theta0")


def _flatten_with_keys(task):
    children = tuple((jax.tree_util.GetAttrKey(k), getattr(task, k)) for k in _LEAVES)
    return children, (task.spec, _Display(task.info))


def _unflatten(aux, children):
    spec, display = aux
    return Task(spec, *children, info=display.info)


jax.tree_util.register_pytree_with_keys(
    Task, _flatten_with_keys, _unflatten, lambda t: (tuple(getattr(t, k) for k in _LEAVES), (t.spec, _Display(t.info))))


def snapshot_updates(snapshots, total: int) -> list[int]:
    """The sorted updates whose evaluation a run keeps: those of ``snapshots``
    (``TaskInfo.snapshots``) before ``total``, and always 0 and ``total``."""
    return sorted({u for u in snapshots if u < total} | {0, total})


def start_angles(task: Task) -> jax.Array:
    """(D,) the controlled joints' angles in the start state: the DMP's q0 (Eq. 16)."""
    return task.data.qpos[jax.numpy.array(task.spec.wiring.qpos_idx)]


def replaced_hyper(hyper: Hyper, changes: dict) -> Hyper:
    """``hyper`` with ``changes`` ({field: value}; a dict field merged key by key, or one value for
    all its keys), each value cast to the dtype of the value it replaces and checked to have its
    shape, then the numbers checked (:meth:`Task.with_hyper`, :func:`hyper_problem`)."""
    fields = dict(hyper._asdict())
    for name, value in changes.items():
        if name not in fields:
            raise ValueError(f"Hyper has no field {name!r}; its fields: {', '.join(fields)}")
        old = fields[name]
        if isinstance(old, dict) and not isinstance(value, dict) and jax.tree.structure(value).num_nodes == 1:
            value = dict.fromkeys(old, value)  # one value for every key
        if isinstance(old, dict) and isinstance(value, dict):
            unknown = sorted(set(value) - set(old))
            if unknown:
                raise ValueError(f"hyper.{name} has no key {unknown[0]!r}; its keys: {', '.join(old)}")
            fields[name] = {**old, **{k: _like(v, old[k], f"{name}[{k!r}]") for k, v in value.items()}}
        elif jax.tree.structure(old) == jax.tree.structure(value):
            fields[name] = jax.tree.map(lambda o, v, n=name: _like(v, o, n), old, value)
        else:
            raise ValueError(f"hyper.{name} is {jax.tree.structure(old)}, got {jax.tree.structure(value)}")
    new = Hyper(**fields)
    problem = hyper_problem(new)
    if problem:
        raise ValueError(problem)
    return new


def hyper_problem(hyper: Hyper) -> str:
    """What makes ``hyper``'s concrete numbers meaningless for PI² (one line), or "": a negative or
    non-finite exploration variance, control weight or cost weight (``w_*``), gamma outside
    (0, 1], h <= 0, gains with K_min < 0 or K_min > K_max. Values inside jit are not looked at."""
    def values(x):
        return None if isinstance(x, jax.core.Tracer) else np.asarray(x, float)

    for field in ("sigma2", "control_weight"):
        for key, v in getattr(hyper, field).items():
            v = values(v)
            if v is not None and not np.all(np.isfinite(v) & (v >= 0)):
                return f"hyper.{field}[{key!r}] must be finite and >= 0, got {v}"
    for key, v in hyper.cost.items():
        v = values(v) if key.startswith("w_") else None
        if v is not None and not np.all(np.isfinite(v) & (v >= 0)):
            return f"hyper.cost[{key!r}] is a weight: it must be finite and >= 0, got {v}"
    for kind, v in getattr(hyper.randomize, "_asdict", dict)().items():
        v = values(v)
        if v is None:
            continue
        if kind == "shared":
            if not (v.shape == () and v in (0.0, 1.0)):
                return f"hyper.randomize.shared must be 0 or 1, got {v}"
            continue
        top = np.inf if kind == "delay" else 1.0
        if not (v.shape == () and np.isfinite(v) and 0 <= v < top):
            rule = "finite and >= 0 (control steps)" if kind == "delay" else "in [0, 1)"
            return f"hyper.randomize.{kind} must be {rule}, got {v}"
    gamma, h, lo, hi = (values(x) for x in (hyper.gamma, hyper.h, hyper.k_min, hyper.k_max))
    if gamma is not None and not (np.isfinite(gamma) and 0 < gamma <= 1):
        return f"hyper.gamma must be in (0, 1], got {gamma}"
    if h is not None and not (np.isfinite(h) and h > 0):
        return f"hyper.h must be finite and > 0, got {h}"
    if lo is not None and hi is not None and not (np.all(np.isfinite(lo) & np.isfinite(hi)) and np.all(lo >= 0)
                                                  and np.all(lo <= hi)):
        return f"hyper.k_min and k_max need 0 <= K_min <= K_max, got {lo.tolist()} and {hi.tolist()}"
    return ""


def _like(value, old, name: str):
    try:
        new = jax.numpy.asarray(value, jax.numpy.result_type(old))
    except (TypeError, ValueError) as err:
        raise ValueError(f"hyper.{name} takes numbers, got {value!r} ({type(err).__name__})") from None
    if new.shape != np.shape(old):
        raise ValueError(f"hyper.{name} has shape {np.shape(old)}, got a value of shape {new.shape}")
    return new
