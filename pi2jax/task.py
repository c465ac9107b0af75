"""A task: the static shapes, the physics model, the tunable numbers and the initial policy.

``Task`` is a pytree whose ``spec`` is static (hashable, part of the compiled function's identity)
and whose ``model``, ``data``, ``hyper`` and ``theta0`` are arrays: passing a task with other
numbers (noise, gains bounds, cost weights, even another model of the same shapes) to the same
jit-compiled function does not recompile.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import NamedTuple
from collections.abc import Callable

import jax

from pi2jax.dmp import DMPConfig
from pi2jax.rollout import Wiring

GROUPS = ("traj", "gain")


@dataclass(frozen=True)
class TaskSpec:
    """Shapes, counts and code of a task (static).

    dmp: DMP shapes (D DOFs, B basis functions, N steps, dt); n_basis_gain: B_K for the gains;
    n_rollouts: new noisy roll-outs per update; n_elite: best roll-outs of the previous update that
    are reused (K = n_rollouts + n_elite); noise_per_step: draw eps per time step instead of once
    per roll-out; cost_fn(record, plan, cost_params, dt) -> (step_costs {name: (N,)},
    terminal_costs {name: ()}); components: the names of all cost terms, step and terminal;
    model_file: the MJCF the model came from (recorded with exported policies);
    summary_fn(evaluation, hyper, dt) -> {name: float}: task success measures (NumPy, outside jit);
    bound_gain_weights: also clip the gain weights theta_K to [K_min, K_max] after each update (the gains
    themselves are always clipped, footnote 3); snapshots: updates whose evaluation the CLI keeps for
    the figures (the last update always); figures: which of "trajectories", "gain_schedules",
    "end_effector_paths", "object_angle" (the lever's or door's angle, found from the cost keys
    switch_qpos/threshold or door_qpos/psi_max) the CLI draws besides the learning curve;
    engine: what runs the roll-outs, "mjx" or a :class:`pi2jax.native_engine.NativeEngine` (set it
    with ``native_engine.use_engine``).
    """

    name: str
    dmp: DMPConfig
    n_basis_gain: int
    n_rollouts: int
    n_elite: int
    wiring: Wiring
    cost_fn: Callable
    components: tuple[str, ...]
    joint_names: tuple[str, ...]
    noise_per_step: bool = False
    model_file: str = ""
    summary_fn: Callable | None = None
    bound_gain_weights: bool = False
    snapshots: tuple[int, ...] = (0, 30)
    figures: tuple[str, ...] = ("trajectories",)
    engine: object = "mjx"

    @property
    def n_total(self) -> int:
        return self.n_rollouts + self.n_elite

    def replace(self, **changes) -> TaskSpec:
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


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Task:
    """spec: TaskSpec (static); model: mjx.Model; data: mjx.Data at the start state;
    hyper: Hyper; theta0: {"traj": (D, B), "gain": (D, B_K)} the initial policy."""

    spec: TaskSpec = dataclasses.field(metadata=dict(static=True))
    model: object
    data: object
    hyper: Hyper
    theta0: dict

    def replace(self, **changes) -> Task:
        return dataclasses.replace(self, **changes)


def start_angles(task: Task) -> jax.Array:
    """(D,) the controlled joints' angles in the start state: the DMP's q0 (Eq. 16)."""
    return task.data.qpos[jax.numpy.array(task.spec.wiring.qpos_idx)]
