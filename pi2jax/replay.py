"""``python -m pi2jax.replay --policy DIR/policy.npz``: run a learned policy in MuJoCo's C engine.

The time-indexed q_d, qd_d, K_P, K_D of ``policy.npz`` drive the PD law of Eq. 20 around ``mujoco.mj_step``
(float64), one step at a time in NumPy, with no JAX in the loop: what a robot's controller would do. The
task's own cost function then scores the recorded motion, and the result is set beside the MJX evaluation
cost in the run's ``summary.json``: a sim-to-sim check that what MJX learned is not an artefact of MJX.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

from pi2jax import cli

PROG = "python -m pi2jax.replay"



def parser() -> argparse.ArgumentParser:
    p = cli.Parser(prog=PROG, description=__doc__.splitlines()[0].strip("`"))
    p.add_argument("--policy", type=Path, required=True, help="a policy.npz written by python -m pi2jax.train")
    p.add_argument("--task", default=None,
                   help="the task to run it on: a built-in name or module:function (default: the "
                        "one recorded in the policy, if built in; a module:function a file names "
                        "is imported only when given here)")
    p.add_argument("--render", type=Path, default=None, metavar="FILE.gif",
                   help="also write an animated GIF of the replay (25 frames/s, MuJoCo's offscreen renderer; needs EGL or OSMesa)")
    return p


FPS, WIDTH, HEIGHT = 25, 320, 240


def _renderer(model):
    """MuJoCo's offscreen renderer, or a one-line reason why there is none."""
    import mujoco

    try:
        return mujoco.Renderer(model, HEIGHT, WIDTH), None
    except Exception as err:  # no GL context: mujoco raises FatalError or AttributeError
        reason = str(err).splitlines()[0] if str(err) else type(err).__name__
        return None, (f"--render needs an OpenGL backend and none worked (MUJOCO_GL={os.environ.get('MUJOCO_GL', '')!r}: "
                      f"{reason}); install Debian's libegl1 (EGL) or libosmesa6 (OSMesa) and set MUJOCO_GL=egl or osmesa")


def _noise_std(value, n_dofs: int, name: str) -> np.ndarray:
    """A sensor-noise standard deviation, a scalar or (D,), as a (D,) float64 array."""
    std = np.broadcast_to(np.asarray(value, float), (n_dofs,))
    if not np.all(np.isfinite(std)) or np.any(std < 0):
        raise ValueError(f"{name} must be finite and >= 0, not {value!r}")
    return std


def simulate_in_c(task, q_d, qd_d, kp, kd, renderer=None, *, q_noise=0.0, qdot_noise=0.0,
                  rng=None, errors=None) -> dict:
    """The PD law of Eq. 20 around mj_step from the task's start state. Arrays (N, D) float64.
    Returns the record {q, qdot, qpos, qvel, sites, torque} with the conventions of pi2jax.physics.rollout.Record,
    plus "frames": (F, H, W, 3) uint8 images at 25 frames/s when a ``mujoco.Renderer`` is given.

    q_noise, qdot_noise: standard deviations [rad, rad/s], scalars or (D,), of white Gaussian sensor
    noise added at each control step to the q and qdot that the PD law reads (drawn from ``rng``, a
    ``numpy.random.Generator``, q first then qdot; None: a fresh unseeded one). The record keeps the
    true state; its torque is the one commanded. The "bias" feed-forward reads the true state. With
    both at 0 (the default) nothing is drawn and the result is that of the noiseless law.
    errors: one roll-out's model and actuator errors (a :class:`pi2jax.physics.model_errors.ModelErrors`
    of numbers), the same as a randomised roll-out's in MJX: the model's factors
    (:func:`pi2jax.physics.model_errors.apply_to_mjmodel`), the feed-forward times ``gravity``, and
    each command applied ``delay`` control steps late (the first command until then); None: none."""
    import mujoco

    from pi2jax.maths.control import pd_torque
    from pi2jax.physics.model_errors import apply_to_mjmodel
    from pi2jax.physics.model_source import open_model

    spec, info = task.spec, task.info
    w = spec.wiring
    m = open_model(info.model_file)
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:] = np.asarray(task.data.qpos, float), np.asarray(task.data.qvel, float)
    mujoco.mj_forward(m, d)  # the nominal model's forward pass: the first feed-forward, as in MJX
    gravity, delay = 1.0, 0
    if errors is not None:
        m = apply_to_mjmodel(m, errors, w)
        gravity, delay = float(np.asarray(errors.gravity)), int(np.asarray(errors.delay))
    qi, di, ai, si = list(w.qpos_idx), list(w.dof_idx), list(w.act_idx), list(w.site_ids)
    lim = np.asarray(task.hyper.tau_limit, float)
    n = q_d.shape[0]
    rec = {"q": np.empty((n, len(qi))), "qdot": np.empty((n, len(qi))), "qpos": np.empty((n, m.nq)),
           "qvel": np.empty((n, m.nv)), "sites": np.empty((n, len(si), 3)), "torque": np.empty((n, len(qi)))}
    sq, sqd = _noise_std(q_noise, len(qi), "q_noise"), _noise_std(qdot_noise, len(qi), "qdot_noise")
    noisy_q, noisy_qd = bool(np.any(sq > 0)), bool(np.any(sqd > 0))
    if (noisy_q or noisy_qd) and rng is None:
        rng = np.random.default_rng()
    frames, every = [], max(1, round(1.0 / (FPS * spec.dmp.dt)))
    for i in range(n):
        if renderer is not None and i % every == 0:
            renderer.update_scene(d)
            frames.append(renderer.render().copy())
        q, qdot = d.qpos[qi], d.qvel[di]
        ff = gravity * (d.qfrc_bias - d.qfrc_gravcomp)[di] if w.feedforward == "bias" else 0.0
        q_read = q + sq * rng.standard_normal(len(qi)) if noisy_q else q
        qdot_read = qdot + sqd * rng.standard_normal(len(qi)) if noisy_qd else qdot
        tau = pd_torque(q_read, qdot_read, q_d[i], qd_d[i], kp[i], kd[i], ff, lim)  # Eq. 20, in NumPy
        rec["q"][i], rec["qdot"][i], rec["qpos"][i], rec["qvel"][i], rec["torque"][i] = q, qdot, d.qpos, d.qvel, tau
        d.ctrl[ai] = rec["torque"][max(i - delay, 0)]
        for _ in range(w.n_substeps):
            mujoco.mj_step(m, d)
        rec["sites"][i] = d.site_xpos[si]  # the step's forward pass: the kinematics of the state at t_i
    if renderer is not None:
        rec["frames"] = np.asarray(frames)
    return rec


def score(task, rec: dict, plan) -> tuple[float, dict, dict]:
    """The task's cost function and success summary on a NumPy record: (cost, components, summary)."""
    import jax.numpy as jnp

    from pi2jax.learner.iteration import Evaluation
    from pi2jax.physics.rollout import Plan, Record

    spec, info = task.spec, task.info
    rec = {k: v for k, v in rec.items() if k != "frames"}
    record = Record(**{k: jnp.asarray(v, jnp.float32) for k, v in rec.items()})
    step, terminal = spec.cost_fn(record, plan, task.hyper.cost, spec.dmp.dt)
    components = {k: float(np.sum(np.asarray(v))) for k, v in step.items()} | {k: float(v) for k, v in terminal.items()}
    cost = float(sum(components.values()))
    ev = Evaluation(cost, components, Plan(*(np.asarray(x) for x in plan)), Record(**rec))
    summary = info.summary_fn(ev, task.hyper, spec.dmp.dt) if info.summary_fn is not None else {}
    return cost, components, summary


def load_checked(path, task_name: str | None = None):
    """Load the policy file ``path`` and build and check its task (``task_name``, default: the one
    the policy records, if it is a built-in task: :func:`pi2jax.cli.task_to_build`). Returns
    (policy: the file's arrays as a dict, task, [q_d, qd_d, kp, kd]: (N, D) float64 each). Raises ValueError
    with one line (the messages of ``python -m pi2jax.replay``) when the file cannot be read, is
    not a policy (:func:`pi2jax.files.policy.load`'s checks), names a task that is not built in and
    ``task_name`` is not given, or does not fit the task (name, joints, control period, shape,
    model version). The file's arrays are read only once its task is built, with the task's
    (N, D) as their expected shape."""
    from pi2jax.physics import model_source
    from pi2jax.files import policy as policy_file
    from pi2jax.tasks import make_task

    def read(load, **kwargs):
        try:
            return load(path, **kwargs)
        except ValueError as err:
            raise ValueError(str(err).replace("cannot read ", "cannot read --policy ", 1)) from None

    learned_on, task_ref = read(policy_file.task_names)
    name = cli.task_to_build(path, task_ref, task_name)
    try:
        task = make_task(name)  # an unknown task or module: the same one-line ValueError
    except (ValueError, FileNotFoundError) as err:
        raise ValueError(str(err)) from None
    spec, info = task.spec, task.info
    n, d = spec.dmp.n_steps, spec.dmp.n_dofs
    if info.name != learned_on:
        raise ValueError(f"{path} was learned on task {learned_on!r}, not {info.name!r}")
    policy = read(policy_file.load, shape=(n, d), for_task=f"task {name}")
    if (list(policy["joint_names"]) != list(info.joint_names)
            or abs(float(policy["dt"]) - spec.dmp.dt) > 1e-12):
        raise ValueError(f"{path} does not match task {name}: joints or control period differ")
    model_file = info.model_file
    model_name = (model_source.describe(model_file) if model_source.is_xml_text(model_file)
                  else Path(model_file).name)
    if str(policy["model_sha256"]) not in ("", model_source.sha256(info.model_file)):
        raise ValueError(f"{path} was learned on another version of {model_name} (SHA-256 differs)")
    arrays = [np.asarray(policy[k], float) for k in ("q_d", "qd_d", "kp", "kd")]
    return policy, task, arrays


def main(argv=None) -> int:
    args = parser().parse_args(argv)
    if args.render is not None:
        os.environ.setdefault("MUJOCO_GL", "egl")  # headless; read when mujoco first renders

    def error(message):
        return cli.error(PROG, message)

    cli.check_environment(PROG)  # before anything imports jax
    from pi2jax.physics import model_source

    try:
        cli.setup_cpu()
        policy, task, arrays = load_checked(args.policy, args.task)
    except ValueError as err:
        return error(str(err))
    spec, info = task.spec, task.info

    import jax.numpy as jnp

    from pi2jax.physics.rollout import Plan

    renderer = None
    if args.render is not None:
        if args.render.suffix.lower() != ".gif":
            return error(f"--render writes a GIF; give a file name ending in .gif, not {args.render.name}")
        if not args.render.parent.is_dir():
            return error(f"--render {args.render}: no directory {args.render.parent}")

        renderer, why = _renderer(model_source.open_model(info.model_file))
        if renderer is None:
            return error(why)
    rec = simulate_in_c(task, *arrays, renderer=renderer)
    if renderer is not None:
        from PIL import Image

        images = [Image.fromarray(f) for f in rec["frames"]]
        try:
            images[0].save(args.render, save_all=True, append_images=images[1:],
                           duration=int(1000 / FPS), loop=0)
        except OSError as err:
            return error(f"cannot write --render {args.render}: {err.strerror or err}")
    cost, components, summary = score(task, rec, Plan(*(jnp.asarray(a, jnp.float32) for a in arrays)))
    print(f"{info.name}: replayed {args.policy} in MuJoCo C (mj_step, float64), {spec.dmp.n_steps} steps")
    print("cost " + f"{cost:.6g}  (" + "  ".join(f"{k} {v:.4g}" for k, v in components.items()) + ")")
    if summary:
        print("  ".join(f"{k} {v:.4g}" for k, v in summary.items()))
    if renderer is not None:
        print(f"wrote {args.render} ({len(rec['frames'])} frames, {FPS} frames/s)")
    mjx_cost, why = _summary_cost(args.policy.parent / "summary.json")
    if mjx_cost:
        print(f"MJX evaluation cost (summary.json) {mjx_cost:.6g}; replay differs by {100 * (cost - mjx_cost) / mjx_cost:+.2f} %")
    elif why:
        print(f"{PROG}: warning: {why}; no comparison with MJX", file=sys.stderr)
    return 0


def _summary_cost(path) -> tuple[float | None, str]:
    """The final MJX cost of the run's ``summary.json`` beside the policy, or (None, why not: "" when
    there is no such file). An optional side file: a malformed one is a warning, never an error."""
    from pi2jax.base import safe_paths

    if not os.path.lexists(path):
        return None, ""
    try:
        safe_paths.check_readable(path, 16 * safe_paths.MiB, "summary")
        data = json.loads(Path(path).read_text())
    except json.JSONDecodeError:
        return None, f"{path} is not JSON"
    except ValueError as err:  # not a regular file, or too large
        return None, str(err)
    except (OSError, UnicodeDecodeError) as err:
        return None, f"cannot read {path}: {getattr(err, 'strerror', None) or type(err).__name__}"
    cost = data.get("cost_final") if isinstance(data, dict) else None
    if isinstance(cost, bool) or not isinstance(cost, (int, float)) or not np.isfinite(cost):
        return None, f"{path} has no finite cost_final"
    return float(cost), ""


if __name__ == "__main__":
    sys.exit(main())
