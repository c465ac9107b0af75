"""The default engine: MuJoCo MJX in JAX (:func:`pi2jax.physics.rollout.simulate`), jit-compiled with the
rest of the iteration; its batch splits over the JAX devices, and it is differentiable."""

from __future__ import annotations

from dataclasses import dataclass

from pi2jax.engines.base import Engine
from pi2jax.physics.rollout import Plan, Record, simulate


@dataclass(frozen=True)
class MJX(Engine):
    """``lax.scan`` of the PD law and :func:`pi2jax.physics.mjx_step.step` over the task's ``mjx.Model``."""

    name = "mjx"
    shards = True
    exports = True
    differentiable = True
    randomizes = True
    delays = True

    def roll_out(self, task, plan: Plan, errors=None) -> Record:
        return simulate(task.model, task.data, plan, task.spec.wiring, task.hyper.tau_limit, errors)
