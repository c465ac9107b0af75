"""Randomised roll-outs: learning against many models at once.

    task = randomization.randomized(task, mass=0.2, torque=0.1, delay=2)
    task = randomization.randomized(task, **error_spec.parse("mass=0.2,torque=0.1,delay=2"))

Each noisy roll-out of a randomised task draws its own model and actuator errors from the update's
key (:func:`pi2jax.learner.iteration.rollout_errors`); the evaluation roll-out stays nominal. The
half-widths are tunable arrays (``task.hyper.randomize``): another value, through
``task.with_hyper(randomize=...)``, runs the same compiled iteration. Only the longest delay is
static (``task.spec.wiring.max_delay``, the size of the roll-out's torque buffer). What each kind
means: :mod:`pi2jax.physics.model_errors`.
"""

from __future__ import annotations

import numpy as np

from pi2jax.base import error_spec
from pi2jax.base.error_spec import KINDS, MAX_DELAY
from pi2jax.learner.task import Task, replaced_hyper
from pi2jax.physics.model_errors import Ranges


def randomized(task: Task, per: str = "rollout", models: int = 1, **half_widths) -> Task:
    """``task`` with each noisy roll-out drawing its model errors from ``half_widths`` ({kind:
    value}, kinds of :class:`pi2jax.physics.model_errors.Ranges`; the others 0): a relative
    kind r in [0, 1) gives factors from U(1 - r, 1 + r), ``delay`` a whole number of control steps
    from 0 to MAX_DELAY. per: "rollout", each noisy roll-out draws its own errors, or "update",
    the K noisy roll-outs of an update share one draw (they then differ by their exploration
    alone; a new draw each update). models: M, each noisy sample runs in M models (M draws, shared
    by the samples with per="update") and its per-step costs are their mean (K M roll-outs an
    update; static: ``task.spec.n_models``). With no half-widths, the nominal task (every roll-out
    the nominal model).
    ValueError (one line) for an unknown kind, a value outside its range, a feed-forward error on
    a task without a feed-forward, or an engine that cannot randomise."""
    values = {kind: error_spec.check(kind, value) for kind, value in half_widths.items()}
    error_spec.check("per", per)
    models = error_spec.check("models", models)
    wiring = task.spec.wiring
    gravcomp = np.any(np.asarray(task.model.body_gravcomp) != 0)
    if values.get("gravity", 0) and wiring.feedforward != "bias" and not gravcomp:
        raise ValueError(f"task {task.info.name} feeds nothing forward (no gravity compensation, no "
                         "bias feed-forward): randomize gravity does not apply")
    if not any(values.values()):
        hyper = task.hyper._replace(randomize=())
        spec = task.spec.replace(wiring=wiring.replace_delay(0), n_models=1)
        return task.replace(spec=spec, hyper=hyper)
    spec = task.spec.replace(wiring=wiring.replace_delay(int(values.get("delay", 0))), n_models=models)
    spec.engine.check_randomized(task.replace(spec=spec))
    ranges = Ranges.of(**values, shared=float(per == "update"))
    hyper = replaced_hyper(task.hyper._replace(randomize=Ranges.of()), {"randomize": ranges})
    return task.replace(spec=spec, hyper=hyper)


def half_widths(task: Task) -> dict:
    """{kind: float} of the task's randomisation, the kinds that are not 0, and "per" where it is
    "update" ({}: nominal): what :func:`randomized` takes."""
    ranges = task.hyper.randomize
    if not isinstance(ranges, Ranges):
        return {}
    out = {k: float(np.asarray(getattr(ranges, k))) for k in KINDS if float(np.asarray(getattr(ranges, k)))}
    out |= {"per": "update"} if float(np.asarray(ranges.shared)) else {}
    return out | ({"models": task.spec.n_models} if task.spec.n_models > 1 else {})


__all__ = ["KINDS", "MAX_DELAY", "half_widths", "randomized"]
