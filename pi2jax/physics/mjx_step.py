"""``mjx.step`` with the work a roll-out does not need left out, and nothing else changed.

Three changes, each exact in arithmetic (tests compare trajectories with MuJoCo's C ``mj_step`` on
every task):

1. **A small loop carry.** MuJoCo's state is time, qpos, qvel, act and the solver's warm start
   (``mjSTATE_FULLPHYSICS``); everything else in ``mjx.Data`` is recomputed by each step. A roll-out
   carries only :class:`State` through its ``lax.scan`` and rebuilds the data from a fixed template
   (``data_at``), so XLA's loop moves a few vectors per step instead of ~150 arrays.
2. **No solver while no constraint acts.** MJX assembles every limit and contact row at every step
   (C adds a row only when it is active) and then runs the solver. A row whose Jacobian and reference
   acceleration are zero exerts no force whatever qacc is, so when that holds for every row the
   solver's answer is qacc_smooth, which is what C computes with no rows. :func:`constraint_solve`
   then skips the solver. Under ``vmap`` the test is made once for the whole batch (a
   ``jax.custom_batching.custom_vmap`` rule), so a ``lax.cond`` really skips instead of computing both
   branches; the solver runs as soon as one roll-out of the batch touches a limit or a contact.
   Derivatives come from the plain solver (a ``custom_jvp``), which has the same value.
3. **Small Cholesky factorisations in XLA.** MJX factorises the inertia matrix (twice per Euler step
   with joint damping) and the Newton solver's Hessian with ``jax.scipy.linalg``, which on a CPU calls
   LAPACK through a custom call per factorisation and per solve; for a 3-8 DOF arm that call costs more
   than the arithmetic. While :func:`step` traces, :func:`pi2jax.maths.small_linalg.unrolled_cholesky`
   puts an unrolled Cholesky factorisation and solve (plain XLA arithmetic, fused) in their place for
   matrices up to :data:`pi2jax.maths.small_linalg.MAX_UNROLLED` rows; larger ones keep LAPACK.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax.custom_batching import custom_vmap

from pi2jax.base.runtime import import_mjx
from pi2jax.maths.small_linalg import unrolled_cholesky

mjx = import_mjx()
from mujoco.mjx._src import forward as _forward  # noqa: E402  (after the quiet import of mjx)
from mujoco.mjx._src import solver as _solver  # noqa: E402
from mujoco.mjx._src.types import IntegratorType  # noqa: E402


class State(NamedTuple):
    """MuJoCo's physics state (``mjSTATE_FULLPHYSICS``): time (), qpos (nq,), qvel (nv,), act (na,),
    qacc_warmstart (nv,)."""

    time: jax.Array
    qpos: jax.Array
    qvel: jax.Array
    act: jax.Array
    qacc_warmstart: jax.Array


def state_of(data) -> State:
    """The :class:`State` of an ``mjx.Data``."""
    return State(data.time, data.qpos, data.qvel, data.act, data.qacc_warmstart)


def data_at(template, state: State, ctrl: jax.Array):
    """``template`` (an ``mjx.Data``: applied forces, mocap poses, equality flags) at ``state`` and ``ctrl``."""
    return template.replace(time=state.time, qpos=state.qpos, qvel=state.qvel, act=state.act,
                            qacc_warmstart=state.qacc_warmstart, ctrl=ctrl)


def _without_solver(d):
    impl = d._impl
    return d.replace(qacc=d.qacc_smooth, qfrc_constraint=jnp.zeros_like(d.qfrc_constraint)).tree_replace(
        {"_impl.efc_force": jnp.zeros_like(impl.efc_force)})


def _rows_idle(d) -> jax.Array:
    """() bool: every constraint row has zero Jacobian and zero reference acceleration, so none can push."""
    return jnp.all(d._impl.efc_J == 0) & jnp.all(d._impl.efc_aref == 0)


@custom_vmap
def _skipping_solve(m, d):
    return jax.lax.cond(_rows_idle(d), lambda m, d: _without_solver(d), _solver.solve, m, d)


@_skipping_solve.def_vmap
def _skipping_solve_batched(axis_size, in_batched, m, d):
    m_batched, d_batched = in_batched
    if not jax.tree.reduce(lambda a, b: a or b, d_batched, False):  # a batch of models, one data
        d = jax.tree.map(lambda x: jnp.broadcast_to(x, (axis_size, *jnp.shape(x))), d)
        d_batched = jax.tree.map(lambda _: True, d_batched)
    m_axes, d_axes = (jax.tree.map(lambda b: 0 if b else None, x) for x in (m_batched, d_batched))
    with unrolled_cholesky():  # also when the batching happens after the step was traced
        # The decision reads the data only: a batch of models (randomised roll-outs) shares it too.
        idle = jax.vmap(_rows_idle, in_axes=(d_axes,), axis_size=axis_size)(d)
        solve = jax.vmap(_solver.solve, in_axes=(m_axes, d_axes), axis_size=axis_size)
        skip = jax.vmap(_without_solver, in_axes=(d_axes,), axis_size=axis_size)
        out = jax.lax.cond(jnp.all(idle), lambda m, d: skip(d), solve, m, d)
    return out, jax.tree.map(lambda _: True, out)


@jax.custom_jvp
def constraint_solve(m, d):
    """``mjx``'s constraint solver, skipped (exactly) while every constraint row is idle. (m, d) -> d."""
    return _skipping_solve(m, d)


@constraint_solve.defjvp
def _constraint_solve_jvp(primals, tangents):
    with unrolled_cholesky():
        return jax.jvp(_solver.solve, primals, tangents)


def step(model, data, *, skip_idle_solver: bool = True, unroll_cholesky: bool = True):
    """``mjx.step(model, data) -> data`` for the Euler integrator, with :func:`constraint_solve` in place
    of the solver and small factorisations unrolled; each change can be turned off (static flags, for
    ``benchmarks.ablations``). Other integrators take ``mjx.step`` itself."""
    if model.opt.integrator != IntegratorType.EULER:
        return mjx.step(model, data)
    if not unroll_cholesky:
        return _euler_step(model, data, skip_idle_solver)
    with unrolled_cholesky():
        return _euler_step(model, data, skip_idle_solver)


def _euler_step(model, data, skip_idle_solver: bool):
    d = _forward.fwd_position(model, data)
    d = _forward.sensor.sensor_pos(model, d)
    d = _forward.fwd_velocity(model, d)
    d = _forward.sensor.sensor_vel(model, d)
    d = _forward.fwd_actuation(model, d)
    d = _forward.fwd_acceleration(model, d)
    if d._impl.efc_J.size == 0:
        d = d.replace(qacc=d.qacc_smooth)
    else:
        d = (constraint_solve if skip_idle_solver else _solver.solve)(model, d)
        d = _forward.sensor.sensor_acc(model, d)
    return _forward.euler(model, d)
