"""``policy.npz``: a learned trajectory and gain schedule in a form a real controller can run.

Time-indexed arrays at the control rate, joint order ``joint_names``, SI units (rad, rad/s, Nm/rad,
Nm s/rad), plus where the policy came from. At control tick n a robot applies
tau = -kp[n] (q - q_d[n]) - kd[n] (qdot - qd_d[n]) (Eq. 20). The README lists every array.
"""

from __future__ import annotations

import math
import os
import zipfile
import zlib
from pathlib import Path

import numpy as np

from pi2jax.base import safe_paths
from pi2jax.files import npy_entries

REQUIRED = ("task", "joint_names", "dt", "q_d", "qd_d", "kp", "kd", "model_sha256")
# The loader's limits.
MAX_ELEMENTS = 2**24  # N * D at most, without a task to say what N and D are (128 MiB in float64)
MAX_BYTES = 2 * safe_paths.GiB  # a policy file: its arrays are at most about 1.2 GiB
MAX_BASIS = 4096  # basis functions of a group at most
MAX_CHARS = 1024  # characters of a text member at most
# The members the loader knows: {name: (kind, shape)}, kind "f" floating point or "U" text, shape in
# N (control steps), D (joints), B (basis functions, of each group its own).
MEMBERS = {
    "task": ("U", ()), "task_ref": ("U", ()), "model_sha256": ("U", ()), "pi2jax_version": ("U", ()),
    "joint_names": ("U", ("D",)),
    "dt": ("f", ()), "control_rate_hz": ("f", ()), "t": ("f", ("N",)),
    "q_d": ("f", ("N", "D")), "qd_d": ("f", ("N", "D")), "kp": ("f", ("N", "D")),
    "kd": ("f", ("N", "D")), "q_sim": ("f", ("N", "D")),
    "theta_traj": ("f", ("D", "B")), "theta_gain": ("f", ("D", "B")),
    "xi": ("f", ("D",)), "k_min": ("f", ("D",)), "k_max": ("f", ("D",)), "q0": ("f", ("D",)),
    "goal": ("f", ("D",)),
}
MAY_BE_NAN = ("q_sim",)  # what the simulation measured: NaN where it failed


def save(path, task, theta: dict, evaluation, task_ref: str = ""):
    """Write ``path`` (.npz; or a binary file object, e.g. a temporary file to rename) and return
    it. theta: {"traj": (D, B), "gain": (D, B_K)}; evaluation: the noiseless roll-out of
    theta (:class:`pi2jax.learner.iteration.Evaluation`, NumPy or JAX arrays); task_ref: how to rebuild the task,
    a name of ``pi2jax.tasks.TASKS`` or "module:function" (default: the task's name)."""
    import pi2jax
    from pi2jax.physics import model_source
    from pi2jax.learner.task import start_angles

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
    return Path(path) if isinstance(path, str | os.PathLike) else path


class PolicyError(ValueError):
    """A policy file that was read but refused (one line)."""


def _fail(path, detail: str) -> PolicyError:
    return PolicyError(f"{path}: {detail}")


def checked_headers(zf: zipfile.ZipFile, path, known=MEMBERS) -> dict:
    """{name: npy_entries.Entry} of the members of an open .npz ``zf`` named in ``known`` (others
    are never read), from their .npy headers alone (:func:`pi2jax.files.npy_entries.read_header`), each
    name at most once. Raises PolicyError (one line, naming ``path``); the zip's own errors
    (OSError, zipfile.BadZipFile, ValueError) pass through."""
    entries = [i for i in zf.infolist()
               if i.filename.endswith(".npy") and i.filename[:-4] in known]
    names = [i.filename[:-4] for i in entries]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise _fail(path, f"holds {twice[0]} more than once")
    out = {}
    for info in entries:
        name = info.filename[:-4]
        try:
            out[name] = npy_entries.read_header(zf, info)
        except npy_entries.EntryError as err:
            raise _fail(path, f"{name} {err}") from None
    return out


def _check_headers(members: dict, path, shape, for_task: str) -> None:
    """Names, shapes and dtypes against MEMBERS, with N and D those of q_d (or ``shape``), before
    anything is read: a member can hold no more than its shape's worth of data."""
    missing = [k for k in REQUIRED if k not in members]
    if missing:
        raise PolicyError(f"{path} is not a pi2jax policy (it lacks {', '.join(missing)})")
    q = members["q_d"].shape
    if shape is not None and q != tuple(shape):
        needs = f"{for_task or 'the task'} needs {tuple(shape)}"
        raise PolicyError(f"{path} has q_d of shape {q}, {needs}")
    if len(q) != 2 or min(q) < 1 or math.prod(q) > MAX_ELEMENTS:
        raise _fail(path, f"q_d has shape {q}, not (N, D) with N, D >= 1 and "
                          f"N * D <= {MAX_ELEMENTS}")
    dims = {"N": q[0], "D": q[1]}
    for name, m in members.items():
        kind, want = MEMBERS[name]
        fits = len(m.shape) == len(want) and all(
            1 <= s <= MAX_BASIS if w == "B" else s == dims[w] for w, s in zip(want, m.shape))
        if not fits:
            sizes = ", ".join(f"{w} = {dims[w]}" for w in dict.fromkeys(want) if w in dims)
            form = (f"({', '.join(want)})" + (f" with {sizes}" if sizes else "")
                    if want else "a scalar")
            said = " (N, D of q_d)" if sizes else ""
            raise _fail(path, f"{name} has shape {m.shape} and q_d {q}; a policy's {name} is "
                              f"{form}{said}")
        if kind == "f" and m.dtype.kind != "f":
            raise _fail(path, f"{name} is of type {m.dtype}, not floating point")
        if kind == "U" and (m.dtype.kind != "U" or m.dtype.itemsize > 4 * MAX_CHARS):
            raise _fail(path, f"{name} is of type {m.dtype}, not text of at most {MAX_CHARS} "
                              "characters")


def _check_values(policy: dict, path) -> None:
    """Finite numbers (q_sim aside), dt > 0 and 1 / control_rate_hz, gains >= 0, printable text."""
    for name, a in policy.items():
        kind = MEMBERS[name][0]
        if kind == "f" and name not in MAY_BE_NAN and not np.all(np.isfinite(a)):
            raise PolicyError(f"{path} holds non-finite values (in {name})")
        if kind == "U" and not all(s.isprintable() for s in np.atleast_1d(a).tolist()):
            raise _fail(path, f"{name} holds characters that are not printable")
    if "dt" in policy and not policy["dt"] > 0:
        raise _fail(path, f"dt must be > 0 s, not {float(policy['dt'])}")
    if "dt" in policy and "control_rate_hz" in policy:
        rate, dt = float(policy["control_rate_hz"]), float(policy["dt"])
        if abs(rate * dt - 1.0) > 1e-6:
            raise _fail(path, f"control_rate_hz {rate:g} is not 1 / dt = {1.0 / dt:g}")
    for name in ("kp", "kd"):
        if name in policy and np.any(policy[name] < 0):
            raise _fail(path, f"{name} holds negative gains")


def load(path, shape: tuple[int, int] | None = None, *, for_task: str = "", names=None) -> dict:
    """The arrays of a policy file as a dict {name: array} (shapes in the module's table, MEMBERS).

    Nothing is read before the file's zip entries and .npy headers are checked: the members named
    in MEMBERS (others are never read), once each, of their shapes (N, D: q_d's, or ``shape``, e.g.
    the task's (n_steps, n_dofs); N * D <= MAX_ELEMENTS) and types (floating point or text), each
    entry holding exactly the data its header describes. The arrays are then read without pickles
    and checked: finite (q_sim may hold NaN), dt > 0, gains >= 0. for_task: the task ``shape`` is
    from, for the message; names: read only these members (default: all). Raises ValueError (one
    line) when the file cannot be read or is not a pi2jax policy."""
    safe_paths.check_readable(path, MAX_BYTES)  # no device, FIFO or directory: nothing opened
    try:
        with zipfile.ZipFile(path) as zf:
            members = checked_headers(zf, path)
            _check_headers(members, path, shape, for_task)
            wanted = members if names is None else [k for k in names if k in members]
            policy = {}
            for name in wanted:
                with zf.open(members[name].info) as f:
                    policy[name] = np.lib.format.read_array(f, allow_pickle=False)
    except PolicyError:
        raise
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error, NotImplementedError,
            RuntimeError) as err:  # not a zip, truncated, a bad header, a CRC error, encrypted
        text = str(err).strip()
        reason = text.splitlines()[0] if text else type(err).__name__
        raise ValueError(f"cannot read {path}: {reason}") from None
    _check_values(policy, path)
    return policy


def task_names(path) -> tuple[str, str]:
    """(task, task_ref) of a policy file: the name of the task it was learned on and what rebuilds
    that task (a name of ``pi2jax.tasks.TASKS`` or "module:function"; a file without task_ref: the
    name). Reads these two text members only, after the checks of :func:`load`. Raises ValueError
    (one line)."""
    policy = load(path, names=("task", "task_ref"))
    task = str(policy["task"])
    return task, str(policy["task_ref"]) if "task_ref" in policy else task
