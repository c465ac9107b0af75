"""``policy.npz``: a learned trajectory and gain schedule in a form a real controller can run.

Time-indexed arrays at the control rate, joint order ``joint_names``, SI units (rad, rad/s, Nm/rad,
Nm s/rad), plus where the policy came from. At control tick n a robot applies
tau = -kp[n] (q - q_d[n]) - kd[n] (qdot - qd_d[n]) (Eq. 20). The README lists every array.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

REQUIRED = ("task", "joint_names", "dt", "q_d", "qd_d", "kp", "kd", "model_sha256")


def save(path, task, theta: dict, evaluation, task_ref: str = "") -> Path:
    """Write ``path`` (.npz). theta: {"traj": (D, B), "gain": (D, B_K)}; evaluation: the noiseless roll-out of
    theta (:class:`pi2jax.iteration.Evaluation`, NumPy or JAX arrays); task_ref: how to rebuild the task,
    a name of ``pi2jax.tasks.TASKS`` or "module:function" (default: the task's name)."""
    import pi2jax
    from pi2jax import model_source
    from pi2jax.task import start_angles

    spec, info, hp = task.spec, task.info, task.hyper
    np.savez(
        path,
        task=info.name,
        task_ref=task_ref or info.name,
        joint_names=np.array(info.joint_names),
        dt=spec.dmp.dt,
        control_rate_hz=1.0 / spec.dmp.dt,
        t=np.arange(spec.dmp.n_steps) * spec.dmp.dt,
        q_d=np.asarray(evaluation.plan.q_d),
        qd_d=np.asarray(evaluation.plan.qd_d),
        kp=np.asarray(evaluation.plan.kp),
        kd=np.asarray(evaluation.plan.kd),
        q_sim=np.asarray(evaluation.record.q),
        theta_traj=np.asarray(theta["traj"]),
        theta_gain=np.asarray(theta["gain"]),
        xi=np.asarray(hp.xi), k_min=np.asarray(hp.k_min), k_max=np.asarray(hp.k_max),
        q0=np.asarray(start_angles(task)), goal=np.asarray(hp.goal),
        model_sha256=model_source.sha256(info.model_file),
        pi2jax_version=pi2jax.__version__,
    )
    return Path(path)


def load(path) -> dict:
    """The arrays of a policy file as a dict. Raises ValueError (one line) when it cannot be read or is
    not a pi2jax policy."""
    try:
        with np.load(path) as z:
            policy = {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError) as err:
        text = str(err).strip()
        raise ValueError(f"cannot read {path}: {text.splitlines()[0] if text else type(err).__name__}") from None
    missing = [k for k in REQUIRED if k not in policy]
    if missing:
        raise ValueError(f"{path} is not a pi2jax policy (it lacks {', '.join(missing)})")
    return policy
