"""Model and actuator errors of one roll-out: how a real robot differs from its model.

A roll-out's errors (:class:`ModelErrors`) are factors on the nominal model (1: no error) and a
control delay. Each noisy roll-out of a randomised task draws its own (:func:`draw`) from
half-widths (:class:`Ranges`, tunable arrays: a new range does not recompile); the evaluation
roll-out stays nominal. The same errors act in every engine: :func:`apply` on an ``mjx.Model``
(MJX: a batch of K models is a batch of these fields), :func:`apply_to_mjmodel` on a
``mujoco.MjModel`` (the C engine and the C replay), and the roll-out itself applies the delay and
the feed-forward's error (:mod:`pi2jax.physics.rollout`).

What each factor multiplies:

    mass          every body's mass and inertia (the inertia with its mass), each body its own factor
    damping       each DOF's joint damping (dof_damping)
    frictionloss  each DOF's dry friction (dof_frictionloss)
    stiffness     each joint's spring (jnt_stiffness)
    torque        each controlled joint's actuator: the force it makes for a commanded torque, its
                  gear and its joint's actuatorfrcrange scaled alike (a motor constant error)
    gravity       the feed-forward T_ff of Eq. 20, the controller's model of gravity: the gravity
                  compensation MuJoCo applies (``gravcomp``, as the KUKA's), or the "bias"
                  feed-forward (gravity and Coriolis forces); nothing without a feed-forward

A factor on a value that is zero leaves it zero. Mass errors act on the simulated robot only: a
gravity compensation stays the nominal model's (each body's gravcomp divided by its mass factor,
so that it compensates the nominal mass), as a controller's model does not know the error. The
"bias" feed-forward, which the engines compute from the model they step, does know it; its own
model error is ``gravity``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

DELAY_DTYPE = jnp.int32


class ModelErrors(NamedTuple):
    """One roll-out's errors. mass: (nbody,); damping, frictionloss: (nv,); stiffness: (njnt,);
    torque: (D,) the controlled joints' actuators; gravity: () the feed-forward's factor (the
    gravity compensation's and the "bias" feed-forward's);
    delay: () int32, control steps between the PD law's torque and its application."""

    mass: jax.Array
    damping: jax.Array
    frictionloss: jax.Array
    stiffness: jax.Array
    torque: jax.Array
    gravity: jax.Array
    delay: jax.Array


class Ranges(NamedTuple):
    """Half-widths of the errors a randomised roll-out draws, () float32 each (tunable).

    A relative one, r in [0, 1), gives each element its own factor from U(1 - r, 1 + r):
    mass: each body; joint_damping, joint_friction: the controlled joints' DOFs; object_damping,
    object_friction, object_stiffness: the other joints (the lever's, the door's hinge);
    torque: each controlled joint's actuator; gravity: the feed-forward (one factor).
    delay: a delay of 0 to floor(delay) control steps, uniformly (at most ``Wiring.max_delay``,
    the roll-out's static buffer). shared: 1 where the K noisy roll-outs of an update share one
    draw (:func:`pi2jax.learner.iteration.rollout_errors`), 0 where each draws its own."""

    mass: jax.Array
    joint_damping: jax.Array
    joint_friction: jax.Array
    object_damping: jax.Array
    object_friction: jax.Array
    object_stiffness: jax.Array
    torque: jax.Array
    gravity: jax.Array
    delay: jax.Array
    shared: jax.Array

    @classmethod
    def of(cls, **half_widths) -> Ranges:
        """Ranges from {kind: value}, zero for every kind not given, and ``shared`` (no check: see
        :func:`pi2jax.learner.randomization.randomized`)."""
        unknown = sorted(set(half_widths) - set(cls._fields))
        if unknown:
            raise ValueError(f"no model error {unknown[0]!r}; the kinds: {', '.join(cls._fields)}")
        return cls(**{k: jnp.asarray(half_widths.get(k, 0.0), jnp.float32) for k in cls._fields})


@dataclass(frozen=True)
class Layout:
    """Where the errors go in a model (static, hashable): its body, DOF and joint counts, which
    DOFs are the D controlled joints', which joints are not controlled (the objects'), and the
    controlled joints' ids, in the wiring's order."""

    n_body: int
    n_dof: int
    n_joint: int
    controlled_dofs: tuple[bool, ...]
    object_joints: tuple[bool, ...]
    joint_ids: tuple[int, ...]

    @classmethod
    def of(cls, model, wiring) -> Layout:
        """The layout of an ``mjx.Model`` or ``mujoco.MjModel`` with ``wiring``'s joints."""
        dof_jnt = np.asarray(model.dof_jntid)
        controlled = np.zeros(model.nv, bool)
        controlled[list(wiring.dof_idx)] = True
        joint_ids = tuple(int(dof_jnt[i]) for i in wiring.dof_idx)
        objects = np.ones(model.njnt, bool)
        objects[list(joint_ids)] = False
        return cls(int(model.nbody), int(model.nv), int(model.njnt), tuple(controlled.tolist()),
                   tuple(objects.tolist()), joint_ids)


def nominal(layout: Layout, dtype=jnp.float32) -> ModelErrors:
    """No error: every factor 1, no delay."""
    one = lambda n: jnp.ones((n,), dtype)  # noqa: E731
    return ModelErrors(one(layout.n_body), one(layout.n_dof), one(layout.n_dof),
                       one(layout.n_joint), one(len(layout.joint_ids)), jnp.ones((), dtype),
                       jnp.zeros((), DELAY_DTYPE))


def draw(key: jax.Array, ranges: Ranges, layout: Layout, max_delay: int) -> ModelErrors:
    """One roll-out's errors, drawn from ``key``: factors 1 + r u with u ~ U(-1, 1) per element
    (exactly 1 where r = 0), a delay floor(u' (floor(delay) + 1)) with u' ~ U[0, 1), at most
    ``max_delay``. Pure; vmap it over keys for a batch."""
    keys = jax.random.split(key, 8)
    controlled = np.asarray(layout.controlled_dofs)
    objects = np.asarray(layout.object_joints)

    def factors(k, n, r):
        return 1.0 + r * jax.random.uniform(k, (n,), jnp.float32, -1.0, 1.0)

    def per_dof(k, r_joint, r_object):
        return factors(k, layout.n_dof, jnp.where(controlled, r_joint, r_object))

    stiffness = factors(keys[4], layout.n_joint, jnp.where(objects, ranges.object_stiffness, 0.0))
    steps = jnp.floor(jax.random.uniform(keys[7], ()) * (jnp.floor(ranges.delay) + 1.0))
    return ModelErrors(
        mass=factors(keys[0], layout.n_body, ranges.mass),
        damping=per_dof(keys[1], ranges.joint_damping, ranges.object_damping),
        frictionloss=per_dof(keys[2], ranges.joint_friction, ranges.object_friction),
        stiffness=stiffness,
        torque=factors(keys[5], len(layout.joint_ids), ranges.torque),
        gravity=factors(keys[6], 1, ranges.gravity)[0],
        delay=jnp.minimum(steps, max_delay).astype(DELAY_DTYPE),
    )


def apply(model, errors: ModelErrors, wiring):
    """The ``mjx.Model`` with ``errors``' factors applied (pure; batched errors give a batch of
    models under vmap). The delay and the feed-forward's factor act in the roll-out."""
    joints = jnp.array(Layout.of(model, wiring).joint_ids)
    acts = jnp.array(wiring.act_idx)
    gear = model.actuator_gear.at[acts, 0].multiply(errors.torque)
    frc = model.jnt_actfrcrange.at[joints].multiply(errors.torque[:, None])
    return model.replace(
        body_mass=model.body_mass * errors.mass,
        body_gravcomp=model.body_gravcomp * (errors.gravity / errors.mass),
        body_inertia=model.body_inertia * errors.mass[:, None],
        dof_damping=model.dof_damping * errors.damping,
        dof_frictionloss=model.dof_frictionloss * errors.frictionloss,
        jnt_stiffness=model.jnt_stiffness * errors.stiffness,
        actuator_gear=gear,
        jnt_actfrcrange=frc,
    )


def apply_to_mjmodel(model, errors, wiring, extra_actuators=()):
    """``errors`` (NumPy or JAX arrays, one roll-out's) applied to a copy of a ``mujoco.MjModel``,
    which is returned. extra_actuators: (D,) tuples of further actuators per controlled joint
    whose force the torque factor scales too (the C engine's affine PD actuators: their gain, as
    their gear would scale the joint angle they read as well)."""
    import copy

    m = copy.copy(model)
    e = ModelErrors(*(np.asarray(x, float) for x in errors))
    m.body_mass[:] = model.body_mass * e.mass
    m.body_gravcomp[:] = model.body_gravcomp * (e.gravity / e.mass)
    m.body_inertia[:] = model.body_inertia * e.mass[:, None]
    m.dof_damping[:] = model.dof_damping * e.damping
    m.dof_frictionloss[:] = model.dof_frictionloss * e.frictionloss
    m.jnt_stiffness[:] = model.jnt_stiffness * e.stiffness
    joints = list(Layout.of(model, wiring).joint_ids)
    for i, a in enumerate(wiring.act_idx):
        m.actuator_gear[a, 0] = model.actuator_gear[a, 0] * e.torque[i]
        for extra in extra_actuators:  # affine gains: the gear would scale their length too
            m.actuator_gainprm[extra[i], :3] = model.actuator_gainprm[extra[i], :3] * e.torque[i]
    m.jnt_actfrcrange[joints] = model.jnt_actfrcrange[joints] * e.torque[:, None]
    return m


def fixed(layout: Layout, kind: str, value: float) -> ModelErrors:
    """One error alone, the same on every element it reaches (NumPy): a relative kind's factor
    1 + value (e.g. "mass", -0.2: every body 20 % lighter; "object_friction", 0.3: the other
    joints' dry friction 30 % higher), or "delay", value control steps."""
    one = lambda n: np.ones(n)  # noqa: E731
    e = ModelErrors(one(layout.n_body), one(layout.n_dof), one(layout.n_dof), one(layout.n_joint),
                    one(len(layout.joint_ids)), np.float64(1.0), np.int32(0))
    controlled = np.asarray(layout.controlled_dofs)
    objects = np.asarray(layout.object_joints)
    f = 1.0 + float(value)
    where = {"mass": ("mass", slice(None)), "joint_damping": ("damping", controlled),
             "joint_friction": ("frictionloss", controlled), "object_damping": ("damping", ~controlled),
             "object_friction": ("frictionloss", ~controlled),
             "object_stiffness": ("stiffness", objects), "torque": ("torque", slice(None))}
    if kind == "delay":
        return e._replace(delay=np.int32(value))
    if kind == "gravity":
        return e._replace(gravity=np.float64(f))
    if kind not in where:
        raise ValueError(f"no model error {kind!r}")
    field, mask = where[kind]
    x = getattr(e, field).copy()
    x[mask] = f
    return e._replace(**{field: x})


def reaches(model, layout: Layout, kind: str, feedforward: str) -> bool:
    """Whether an error of ``kind`` changes anything in ``model`` (an ``MjModel`` or ``mjx.Model``):
    not where every value it would scale is zero (e.g. friction on joints that have none), nor the
    feed-forward's factor without a feed-forward."""
    if kind in ("mass", "torque", "delay"):
        return True
    if kind == "gravity":
        return feedforward == "bias" or bool(np.any(np.asarray(model.body_gravcomp) != 0))
    controlled = np.asarray(layout.controlled_dofs)
    objects = np.asarray(layout.object_joints)
    values = {"joint_damping": np.asarray(model.dof_damping)[controlled],
              "joint_friction": np.asarray(model.dof_frictionloss)[controlled],
              "object_damping": np.asarray(model.dof_damping)[~controlled],
              "object_friction": np.asarray(model.dof_frictionloss)[~controlled],
              "object_stiffness": np.asarray(model.jnt_stiffness)[objects]}[kind]
    return bool(np.any(values != 0))
