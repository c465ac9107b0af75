"""Roll-outs in MuJoCo's C engine, called from jit-compiled JAX through ``jax.pure_callback``.

The PD law of Eq. 20 with time-varying gains is folded exactly into MuJoCo actuators, per
controlled joint (angle q, velocity qdot):

    affine gain -q    driven by kp(t)                    force -kp q
    affine gain -qdot driven by kd(t)                    force -kd qdot
    the joint's motor driven by kp q_d + kd qd_d         force  kp q_d + kd qd_d

Their sum is -kp (q - q_d) - kd (qdot - qd_d), and the joint's ``actuatorfrcrange`` (set to
``tau_limit``) clamps the sum as ``pd_torque`` does. The control sequences then no longer depend on
the state, so ``mujoco.rollout`` runs whole roll-outs in C, on all cores. Only the physics leaves
JAX: the DMPs, gain schedules, costs and the PI² update stay in the same compiled iteration.

Limits: feed-forward "none", one physics step per control step, no actuator activations, no control
delay (the PD law acts inside MuJoCo's actuators, on the current state), and the model is the MJCF
file ``model_file`` (changes made to a task's ``mjx.Model`` are not seen here). A randomised
roll-out's other model errors run in a copy of the model per roll-out
(:func:`pi2jax.physics.model_errors.apply_to_mjmodel`). Not differentiable (use the "mjx" engine
for gradients).
"""

from __future__ import annotations

import copy
import functools
import os
import threading
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import mujoco
import mujoco.rollout
import numpy as np

from pi2jax.maths.control import pd_torque
from pi2jax.engines.base import Engine
from pi2jax.physics.model_errors import ModelErrors, apply_to_mjmodel
from pi2jax.physics.model_source import describe, open_spec
from pi2jax.physics.rollout import Plan, Record, Wiring


@dataclass(frozen=True)
class MuJoCo(Engine):
    """MuJoCo's C engine: the MJCF file (or text), the wiring, the threads (0: all cores).
    Static and hashable; not differentiable, not exportable (a host callback), threaded by
    itself (no sharding)."""

    model_file: str
    wiring: Wiring
    n_threads: int = 0

    name = "mujoco"
    randomizes = True

    @classmethod
    def for_task(cls, task) -> MuJoCo:
        if not task.info.model_file:
            raise ValueError(f"task {task.info.name} has no model_file for the mujoco engine")
        engine = cls(task.info.model_file, task.spec.wiring)
        pd_actuator_model(engine)  # build it now, outside jit, so that a bad model fails here
        return engine

    def roll_out(self, task, plan: Plan, errors=None) -> Record:
        return simulate(self, task.data, plan, task.hyper.tau_limit, errors)


class PDActuatorModel:
    """The compiled PD-actuator model, its thread pool and where things are in its state vector."""

    def __init__(self, engine: MuJoCo):
        w = engine.wiring
        if w.feedforward != "none" or w.n_substeps != 1:
            raise ValueError("the mujoco engine needs feedforward 'none' and one physics step per control step")
        if w.max_delay:
            raise ValueError("the mujoco engine cannot delay the PD law (it acts inside MuJoCo's "
                             "actuators, on the current state): randomise the delay with the mjx engine")
        spec = open_spec(engine.model_file)
        base = spec.compile()
        if base.na:
            raise ValueError(f"the mujoco engine does not support actuator activations ({describe(engine.model_file)} has na = {base.na})")
        self.nu0 = base.nu
        self.joint_ids = [int(base.actuator_trnid[a, 0]) for a in w.act_idx]
        for a, j in zip(w.act_idx, self.joint_ids):
            motor = spec.actuators[a]
            motor.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE  # carries kp q_d + kd qd_d, clamped as a sum below
            motor.forcelimited = mujoco.mjtLimited.mjLIMITED_FALSE
            joint = spec.joint(base.joint(j).name)
            joint.actfrclimited = mujoco.mjtLimited.mjLIMITED_TRUE
            joint.actfrcrange = [-1.0, 1.0]  # replaced by tau_limit at each call
        for gain in ([0.0, -1.0, 0.0], [0.0, 0.0, -1.0]):  # force = (gainprm . [1, q, qdot]) ctrl
            for j in self.joint_ids:
                act = spec.add_actuator()
                act.trntype = mujoco.mjtTrn.mjTRN_JOINT
                act.target = base.joint(j).name
                act.gaintype = mujoco.mjtGain.mjGAIN_AFFINE
                act.gainprm[:3] = gain
                act.biastype = mujoco.mjtBias.mjBIAS_NONE
                act.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
        d = len(w.act_idx)
        self.pd_actuators = (tuple(range(self.nu0, self.nu0 + d)),  # the -q and -qdot gains
                             tuple(range(self.nu0 + d, self.nu0 + 2 * d)))
        self.sensor_adr = base.nsensordata
        for s in w.site_ids:
            spec.add_sensor(type=mujoco.mjtSensor.mjSENS_FRAMEPOS, objtype=mujoco.mjtObj.mjOBJ_SITE, objname=base.site(s).name)
        self.model = spec.compile()
        self.wiring = w
        self.n_threads = engine.n_threads or os.cpu_count() or 1
        self.datas = [mujoco.MjData(self.model) for _ in range(self.n_threads)]
        self.pool = mujoco.rollout.Rollout(nthread=self.n_threads)
        self.qpos_adr = mujoco.mj_stateSize(self.model, mujoco.mjtState.mjSTATE_TIME)
        self.lock = threading.Lock()
        self._controls = {}  # (B, N, D) -> a reused (B, N, nu) control buffer (written under the lock)

    def limit(self, tau_limit) -> mujoco.MjModel:
        """The model with the joints' actuatorfrcrange at +-tau_limit (D,); it clamps the PD sum."""
        lim = np.asarray(tau_limit, float)
        self.model.jnt_actfrcrange[self.joint_ids] = np.stack([-lim, lim], axis=1)
        return self.model

    def controls(self, plan: Plan, out: np.ndarray | None = None) -> np.ndarray:
        """(B, N, nu) controls of the PD actuators for plans of shape (B, N, D), written into ``out``
        (zeros, of that shape) when given."""
        b, n, d = plan.q_d.shape
        u = np.zeros((b, n, self.model.nu)) if out is None else out
        u[..., list(self.wiring.act_idx)] = plan.kp * plan.q_d + plan.kd * plan.qd_d
        u[..., self.nu0:self.nu0 + d] = plan.kp
        u[..., self.nu0 + d:self.nu0 + 2 * d] = plan.kd
        return u

    def _limited_copy(self, lim) -> mujoco.MjModel:
        m = copy.copy(self.model)
        m.jnt_actfrcrange[self.joint_ids] = np.stack([-lim, lim], axis=1)
        return m

    def initial_states(self, qpos: np.ndarray, qvel: np.ndarray, time: np.ndarray) -> np.ndarray:
        m, d = self.model, self.datas[0]
        spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        out = np.empty((qpos.shape[0], mujoco.mj_stateSize(m, spec)))
        for i in range(qpos.shape[0]):
            d.qpos[:], d.qvel[:], d.time = qpos[i], qvel[i], time[i]
            mujoco.mj_getState(m, d, out[i], spec)
        return out

    def run(self, plan: Plan, qpos, qvel, time, warmstart, tau_limit, errors: ModelErrors | None = None):
        """All inputs with one leading batch axis B. Returns qpos (B, N, nq), qvel (B, N, nv), sites (B, N, S, 3),
        each the state before the n-th step. Roll-outs that all start from one state (the usual case) get
        that state once: ``mujoco.rollout`` tiles a batch of one. errors: (B, ...) each, a model per
        roll-out (their delays must be 0)."""
        m = self.model
        nq, nv, n = m.nq, m.nv, plan.q_d.shape[1]
        same_start = all(np.all(x == x[:1]) for x in (qpos, qvel, time, warmstart))
        starts = (qpos[:1], qvel[:1], time[:1]) if same_start else (qpos, qvel, time)
        with self.lock:
            limits = np.unique(tau_limit, axis=0)
            if len(limits) == 1:
                model = self.limit(limits[0])
            else:  # vmapped over torque limits: one model per distinct limit
                copies = {tuple(lim): self._limited_copy(lim) for lim in limits}
                model = [copies[tuple(row)] for row in tau_limit]
            if errors is not None:
                base = model if isinstance(model, list) else [model] * len(tau_limit)
                model = [apply_to_mjmodel(base[i], [x[i] for x in errors], self.wiring, self.pd_actuators)
                         for i in range(len(tau_limit))]
            controls = self._controls.get(plan.q_d.shape)
            if controls is None:
                controls = self._controls[plan.q_d.shape] = np.zeros((*plan.q_d.shape[:2], m.nu))
            state, sensordata = self.pool.rollout(
                model, self.datas, self.initial_states(*starts), self.controls(plan, controls), nstep=n,
                initial_warmstart=warmstart[:1] if same_start else warmstart,
            )
        q_all = np.concatenate([qpos[:, None], state[:, :-1, self.qpos_adr:self.qpos_adr + nq]], axis=1)
        v_all = np.concatenate([qvel[:, None], state[:, :-1, self.qpos_adr + nq:self.qpos_adr + nq + nv]], axis=1)
        s = len(self.wiring.site_ids)
        sites = sensordata[..., self.sensor_adr:self.sensor_adr + 3 * s].reshape(*sensordata.shape[:2], s, 3)
        return q_all, v_all, sites


@functools.lru_cache(maxsize=16)
def pd_actuator_model(engine: MuJoCo) -> PDActuatorModel:
    """The engine's model and thread pool, built once per process."""
    return PDActuatorModel(engine)


def simulate(engine: MuJoCo, data, plan: Plan, tau_limit: jax.Array, errors: ModelErrors | None = None) -> Record:
    """The same roll-out as :func:`pi2jax.physics.rollout.simulate`, run by MuJoCo's C engine (vmappable, jittable).

    data: ``mjx.Data`` at the start state (qpos, qvel, time, qacc_warmstart are used); plan: (N, D) each;
    tau_limit: (D,); errors: the roll-out's model errors (a delay is refused: see the module), or None.
    Returns a :class:`Record` in the plan's dtype; the torque is Eq. 20 on the recorded state, which is
    what the actuators were commanded.
    """
    native = pd_actuator_model(engine)
    m, w = native.model, engine.wiring
    n = plan.q_d.shape[0]
    dtype = plan.q_d.dtype
    shapes = (jax.ShapeDtypeStruct((n, m.nq), dtype), jax.ShapeDtypeStruct((n, m.nv), dtype),
              jax.ShapeDtypeStruct((n, len(w.site_ids), 3), dtype))
    ranks = (2, 2, 2, 2, 1, 1, 0, 1, 1)  # unbatched ranks of the callback's arguments, in order
    extra = ()
    if errors is not None:
        ranks += (1, 1, 1, 1, 1, 0, 0)  # ModelErrors' fields
        extra = tuple(errors)

    def host(*args):
        # vmap_method="expand_dims": every vmap adds a leading axis (size 1 where not batched)
        batch = np.broadcast_shapes(*(np.shape(a)[: np.ndim(a) - r] for a, r in zip(args, ranks)))
        flat = [np.broadcast_to(np.asarray(a, float), batch + np.shape(a)[np.ndim(a) - r:]).reshape(-1, *np.shape(a)[np.ndim(a) - r:])
                for a, r in zip(args, ranks)]
        q_d, qd_d, kp, kd, qpos, qvel, time, warm, lim = flat[:9]
        errs = ModelErrors(*flat[9:]) if len(flat) > 9 else None
        outs = native.run(Plan(q_d, qd_d, kp, kd), qpos, qvel, time, warm, lim, errs)
        return tuple(o.reshape(batch + o.shape[1:]).astype(dtype) for o in outs)

    qpos, qvel, sites = jax.pure_callback(
        host, shapes, plan.q_d, plan.qd_d, plan.kp, plan.kd, data.qpos, data.qvel, data.time, data.qacc_warmstart,
        tau_limit, *extra, vmap_method="expand_dims",
    )
    q, qdot = qpos[:, jnp.array(w.qpos_idx)], qvel[:, jnp.array(w.dof_idx)]
    torque = pd_torque(q, qdot, plan.q_d, plan.qd_d, plan.kp, plan.kd, jnp.zeros_like(q), tau_limit)
    return Record(q, qdot, qpos, qvel, sites, torque)
