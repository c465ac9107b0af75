"""The contract between a task and the learner, checked once when a task is built.

A cost function is JAX code that runs inside the compiled iteration; a wrong shape there surfaces as a
raw JAX error far from its cause, or not at all. :func:`cost_terms` runs it once on abstract values
(``jax.eval_shape``: no physics, no compilation) and says in one line what is wrong.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from pi2jax.physics.rollout import Plan, Record


def _abstract_rollout(task) -> tuple[Record, Plan]:
    """ShapeDtypeStructs of one roll-out's :class:`Record` and :class:`Plan` for ``task``."""
    spec = task.spec
    n, d = spec.dmp.n_steps, spec.dmp.n_dofs
    dtype = task.theta0["traj"].dtype
    nq, nv = task.data.qpos.shape[-1], task.data.qvel.shape[-1]
    s = lambda *shape: jax.ShapeDtypeStruct(shape, dtype)  # noqa: E731
    record = Record(q=s(n, d), qdot=s(n, d), qpos=s(n, nq), qvel=s(n, nv),
                    sites=s(n, len(spec.wiring.site_ids), 3), torque=s(n, d))
    return record, Plan(q_d=s(n, d), qd_d=s(n, d), kp=s(n, d), kd=s(n, d))


def _where(err: Exception) -> str:
    """" at FILE:LINE" of the innermost frame of the traceback outside JAX, or ""."""
    import traceback

    frames = [f for f in traceback.extract_tb(err.__traceback__) if "/jax/" not in f.filename]
    return f" at {frames[-1].filename}:{frames[-1].lineno}" if frames else ""


def _first_line(err: Exception) -> str:
    text = str(err).strip().splitlines()
    return f"{type(err).__name__}: {text[0]}" if text else type(err).__name__


def cost_terms(task, name: str | None = None) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(step term names, terminal term names) of ``task.spec.cost_fn``, its shapes checked.

    The cost function must return (step_costs {name: (N,)}, terminal_costs {name: ()}), floating
    point, no name in both. Raises ValueError with one line naming the term and the expected shape.
    """
    name = name or task.info.name
    n = task.spec.dmp.n_steps
    record, plan = _abstract_rollout(task)
    dt = task.spec.dmp.dt  # a Python float, as in the iteration: static, not traced
    try:
        out = jax.eval_shape(lambda r, p, c: task.spec.cost_fn(r, p, c, dt), record, plan, task.hyper.cost)
    except Exception as err:  # the user's function failed while tracing: where, in one line
        raise ValueError(f"{name}: the cost function failed on a roll-out's record{_where(err)}: "
                         f"{_first_line(err)}") from None
    if not (isinstance(out, tuple) and len(out) == 2 and all(isinstance(x, dict) for x in out)):
        raise ValueError(f"{name}: the cost function must return (step_costs {{name: (N,)}}, "
                         f"terminal_costs {{name: ()}}), got {type(out).__name__}")
    step, terminal = out
    for kind, terms, shape in (("step", step, (n,)), ("terminal", terminal, ())):
        for key, value in terms.items():
            if not isinstance(key, str):
                raise ValueError(f"{name}: {kind} cost names must be strings, got {key!r}")
            got = getattr(value, "shape", None)
            if got != shape:
                raise ValueError(f"{name}: {kind} cost {key!r} has shape {got}, expected {shape}"
                                 + (f" (N = {n} control steps)" if kind == "step" else ""))
            if not jnp.issubdtype(value.dtype, jnp.floating):
                raise ValueError(f"{name}: {kind} cost {key!r} has dtype {value.dtype}, expected floating point")
    both = sorted(set(step) & set(terminal))
    if both:
        raise ValueError(f"{name}: cost {both[0]!r} is both a step and a terminal cost; give them two names")
    if not step and not terminal:
        raise ValueError(f"{name}: the cost function returns no cost terms")
    return tuple(step), tuple(terminal)


def components(task, given=None, name: str | None = None) -> tuple[str, ...]:
    """The cost components of ``task`` (step terms, then terminal terms), checked against ``given``
    (a sequence of names, or None to take them from the cost function). ValueError (one line)."""
    name = name or task.info.name
    step, terminal = cost_terms(task, name)
    derived = step + terminal
    if given is not None and set(given) != set(derived):
        missing = sorted(set(given) - set(derived))
        extra = sorted(set(derived) - set(given))
        what = "; ".join(p for p in (f"not returned by the cost function: {', '.join(missing)}" if missing else "",
                                     f"returned but not listed: {', '.join(extra)}" if extra else "") if p)
        raise ValueError(f"{name}: components do not match the cost function ({what}); "
                         "leave components out to take them from the cost function")
    return tuple(given) if given is not None else derived


def check(task):
    """``task`` with its components checked (or derived when empty): what the CLI calls on any task,
    including one a user built without :func:`pi2jax.tasks.build.make`."""
    given = task.info.components or None
    return task.replace_info(components=components(task, given))
