"""The interface of a physics engine: a plan in, a :class:`pi2jax.physics.rollout.Record` out.

An engine is a frozen, hashable dataclass (static: the task's ``spec.engine``, part of a compiled
function's identity). It says what it supports as class attributes, and maps a per-sample
function over a batch in its own way (:meth:`Engine.batched`): MJX splits the batch over the
JAX devices, MuJoCo's C engine threads by itself. Nothing outside an engine's file tests an
engine's name: callers read these attributes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import jax

from pi2jax.base.sharding import shard_rollouts
from pi2jax.physics.rollout import Plan, Record


@dataclass(frozen=True)
class Engine:
    """What runs the roll-outs of a task.

    shards: a batch may be split over JAX devices with ``shard_map`` (a mesh is worth making);
    exports: a compiled iteration with this engine may be kept with ``jax.export``
    (:mod:`pi2jax.learner.exported`; a host callback cannot be); differentiable: ``jax.grad`` flows
    through :meth:`roll_out`; randomizes: :meth:`roll_out` takes a roll-out's model errors
    (:class:`pi2jax.physics.model_errors.ModelErrors`), so a randomised task can run in it;
    delays: it applies their control delay too.
    """

    name: ClassVar[str] = ""
    shards: ClassVar[bool] = False
    exports: ClassVar[bool] = False
    differentiable: ClassVar[bool] = False
    randomizes: ClassVar[bool] = False
    delays: ClassVar[bool] = False

    @classmethod
    def for_task(cls, task) -> Engine:
        """The engine for ``task``; ValueError (one line) if the task cannot use it. Called
        outside jit when a task is switched to this engine, so a bad model fails there."""
        return cls()

    def roll_out(self, task, plan: Plan, errors=None) -> Record:
        """The PD law of Eq. 20 along ``plan`` ((N, D) each) from the task's start state
        (``task.data``), with the task's model and torque limits. Pure and vmappable. errors: the
        roll-out's model errors (only where the engine ``randomizes``; None: the nominal model)."""
        raise NotImplementedError

    def check_randomized(self, task) -> None:
        """ValueError (one line) if this engine cannot run ``task``'s model errors."""
        name = self.name or type(self).__name__
        if not self.randomizes:
            raise ValueError(f"the {name} engine cannot run randomised roll-outs (model errors)")
        if task.spec.wiring.max_delay and not self.delays:
            raise ValueError(f"the {name} engine cannot delay the PD law: randomise the delay "
                             "with the mjx engine")

    def roll_outs(self, task, plans: Plan, mesh: jax.sharding.Mesh | None = None) -> Record:
        """A batch of plans ((M, N, D) each) in, their records (leading axis M) out: :meth:`roll_out`
        mapped by :meth:`batched`."""
        return self.batched(lambda task, plan: self.roll_out(task, plan), mesh)(task, plans)

    def batched(self, fn, mesh: jax.sharding.Mesh | None = None):
        """``fn(task, sample)`` mapped over the leading axis of ``sample``: ``jax.vmap``, split
        over ``mesh`` when the engine shards and a mesh is given."""
        batch = jax.vmap(fn, in_axes=(None, 0))
        return shard_rollouts(batch, mesh) if mesh is not None and self.shards else batch
