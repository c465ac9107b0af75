"""``python -m pi2jax.robustness --policy DIR/policy.npz [...]``: policies under small perturbations.

A real robot does not run the policy exactly as learned: its schedule starts a little early or late,
its gains are off by some percent, its joint sensors are noisy, its links weigh more or less than
the model says, its motors make more or less torque, its controller acts a step late, the door's
hinge sticks more. This re-runs the time-indexed q_d, qd_d, K_P, K_D of a ``policy.npz`` in MuJoCo's
C engine (:func:`pi2jax.replay.simulate_in_c`) under such perturbations and reports, per
perturbation, how often the task still succeeds (its summary's "success") and the median cost, the
first row being the unperturbed run.

Time shifts and gain errors act on the arrays before the run (:func:`shift`, :func:`scale_gains`;
a shift is a whole number of control steps: the default ones the nearest to SHIFTS_S, named by the
shift they make, e.g. "shift +12 ms" at a 4 ms control step); sensor noise acts inside it
(``simulate_in_c``'s ``q_noise``, ``qdot_noise``), and so do model errors (its ``errors``, one kind
at a time, the same factor on every element it reaches: :func:`pi2jax.physics.model_errors.fixed`;
MODEL_ERRORS lists the kinds and magnitudes, each of both signs; a kind that changes nothing in the
task's model, e.g. friction on joints that have none, is left out). A run is scored with the arrays
it ran (a gain error changes the gain cost too).
"""

from __future__ import annotations

import json
import platform
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

SHIFTS_S = (-0.020, -0.010, 0.010, 0.020)  # s; < 0: the schedule runs early, > 0: late
GAIN_ERRORS = (-0.10, 0.10)  # relative, all joints
JOINT_GAIN_ERROR = -0.10  # relative, one joint at a time
NOISE_LEVELS = ((0.001, 0.02), (0.003, 0.05))  # (q [rad], qdot [rad/s]) standard deviations
TRIALS = 10  # noise seeds per noise level
MAX_TRIALS = 100_000  # --trials at most: each is a roll-out in C, run one after another
MODEL_ERRORS = {  # kind: magnitudes (relative, each of both signs; the delay in control steps)
    "mass": (0.1, 0.2),
    "joint_damping": (0.5,),
    "joint_friction": (0.5,),
    "object_damping": (0.15, 0.3),
    "object_friction": (0.15, 0.3),
    "object_stiffness": (0.15, 0.3),
    "torque": (0.05, 0.1),
    "gravity": (0.05, 0.1),
    "delay": (1, 2, 4),
}


@dataclass(frozen=True)
class Perturbation:
    """One perturbation of a policy run.

    shift_s: time shift of the whole schedule [s] (> 0 delays, < 0 advances; a whole number of
    control steps); gain_factor: K_P' = gain_factor K_P, K_D' = sqrt(gain_factor) K_D, on joint
    ``gain_joint`` (a joint name) only or on all joints (None); q_noise, qdot_noise: sensor-noise
    standard deviations [rad, rad/s]; trials: runs, each with its own noise seed (1 where there is
    no noise); error_kind, error_value: one model error (:func:`pi2jax.physics.model_errors.fixed`:
    a kind of MODEL_ERRORS and its relative value, or the delay in control steps; None: none)."""

    name: str
    shift_s: float = 0.0
    gain_factor: float = 1.0
    gain_joint: str | None = None
    q_noise: float = 0.0
    qdot_noise: float = 0.0
    trials: int = 1
    error_kind: str | None = None
    error_value: float = 0.0

    @property
    def noisy(self) -> bool:
        return self.q_noise > 0 or self.qdot_noise > 0

    def params(self) -> dict:
        """The perturbation's parameters (JSON-ready), without its name and trials."""
        return {k: v for k, v in asdict(self).items() if k not in ("name", "trials")}


NOMINAL = Perturbation("nominal")


def _percent(x: float) -> str:
    return f"{100 * x:+.0f}%"


def nearest_steps(shift_s: float, dt: float) -> int:
    """The whole number of control steps of ``dt`` [s] nearest to a time shift [s], halves away
    from zero (10 ms at dt = 4 ms: 3 steps)."""
    x = shift_s / dt
    return int(np.sign(x) * np.floor(abs(x) + 0.5 + 1e-9))


def _shifts(dt: float | None) -> list[Perturbation]:
    """The time shifts of SHIFTS_S; with ``dt``, each the nearest whole number of control steps,
    named by the shift it makes ("shift +12 ms"), none that rounds to no step or to an earlier one's
    steps."""
    if dt is None:
        return [Perturbation(f"shift {1000 * s:+.0f} ms", shift_s=s) for s in SHIFTS_S]
    steps = [k for k in dict.fromkeys(nearest_steps(s, dt) for s in SHIFTS_S) if k != 0]
    return [Perturbation(f"shift {round(1000 * k * dt, 3):+g} ms", shift_s=k * dt) for k in steps]


def model_error_perturbations(task=None) -> list[Perturbation]:
    """One perturbation per kind of MODEL_ERRORS, magnitude and sign ("mass -20%", "delay 2
    steps"); with ``task``, only the kinds that change something in its model."""
    reaches = (lambda kind: True) if task is None else _reaches(task)
    out = []
    for kind, magnitudes in MODEL_ERRORS.items():
        if not reaches(kind):
            continue
        for m in magnitudes:
            if kind == "delay":
                out.append(Perturbation(f"delay {m} step{'s' * (m != 1)}", error_kind=kind,
                                        error_value=float(m)))
            else:
                out += [Perturbation(f"{kind} {_percent(v)}", error_kind=kind, error_value=v)
                        for v in (-m, m)]
    return out


def _reaches(task):
    """kind -> whether it changes something in the task's model (the model opened once)."""
    from pi2jax.physics import model_errors
    from pi2jax.physics.model_source import open_model

    m = open_model(task.info.model_file)
    layout = model_errors.Layout.of(m, task.spec.wiring)
    return lambda kind: model_errors.reaches(m, layout, kind, task.spec.wiring.feedforward)


def default_perturbations(joint_names, trials: int = TRIALS,
                          dt: float | None = None, task=None) -> list[Perturbation]:
    """The default set: time shifts of SHIFTS_S, all-joint gain errors of GAIN_ERRORS, the
    sensor-noise levels of NOISE_LEVELS (``trials`` seeds each), and each joint's gain off by
    JOINT_GAIN_ERROR alone. joint_names: (D,) the task's joints; dt: the control step [s]: given,
    each shift is the nearest whole number of steps (:func:`nearest_steps`), named by the shift it
    makes, and a shift that rounds to no step, or to the steps of one before it, is left out; task:
    given, the model errors that change something in its model follow
    (:func:`model_error_perturbations`). The nominal run is not part of the set (evaluate adds it)."""
    if trials < 1:
        raise ValueError(f"trials must be >= 1, not {trials}")
    out = _shifts(dt)
    out += [Perturbation(f"gains {_percent(e)}", gain_factor=1.0 + e) for e in GAIN_ERRORS]
    out += [Perturbation(f"noise q {1000 * sq:g} mrad, qdot {sqd:g} rad/s", q_noise=sq,
                         qdot_noise=sqd, trials=trials) for sq, sqd in NOISE_LEVELS]
    out += [Perturbation(f"gain {j} {_percent(JOINT_GAIN_ERROR)}",
                         gain_factor=1.0 + JOINT_GAIN_ERROR, gain_joint=str(j))
            for j in joint_names]
    if task is not None:
        out += model_error_perturbations(task)
    return out


def shift(arrays, steps: int) -> tuple[np.ndarray, ...]:
    """Delay (steps > 0) or advance (steps < 0) the whole schedule by ``steps`` control steps.

    arrays: (q_d, qd_d, kp, kd), (N, D) each. A delay starts at rest: its first ``steps`` rows
    repeat row 0 with qd_d = 0; an advance repeats the last row at the end. |steps| >= N gives N
    such rows. Returns four new (N, D) float64 arrays."""
    q_d, qd_d, kp, kd = (np.asarray(a, float) for a in arrays)
    n, k = q_d.shape[0], int(steps)
    m = min(abs(k), n)
    out = []
    for name, a in (("q_d", q_d), ("qd_d", qd_d), ("kp", kp), ("kd", kd)):
        if k > 0:
            head = np.zeros_like(a[:1]) if name == "qd_d" else a[:1]
            out.append(np.concatenate([np.repeat(head, m, axis=0), a[:n - m]]))
        else:
            out.append(np.concatenate([a[m:], np.repeat(a[-1:], m, axis=0)]))
    return tuple(out)


def scale_gains(kp, kd, factor, joint: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """A gain error: K_P' = factor K_P and K_D' = sqrt(factor) K_D, which keeps the damping ratio
    (K_D = xi sqrt(K_P)). kp, kd: (N, D); factor > 0: a scalar or (D,); joint: scale this column
    only (None: all). Returns two new (N, D) float64 arrays."""
    kp, kd = np.array(kp, float), np.array(kd, float)
    factor = np.asarray(factor, float)
    if not np.all(np.isfinite(factor)) or np.any(factor <= 0):
        raise ValueError(f"gain factor must be finite and > 0, not {factor}")
    cols = slice(None) if joint is None else [int(joint)]
    kp[:, cols] *= factor
    kd[:, cols] *= np.sqrt(factor)
    return kp, kd


def shift_steps(shift_s: float, dt: float) -> int:
    """A time shift [s] as a whole number of control steps of ``dt`` [s]; ValueError if it is not
    one."""
    steps = round(shift_s / dt)
    if abs(steps * dt - shift_s) > 1e-9:
        raise ValueError(f"a shift of {shift_s} s is not a whole number of {dt} s control steps")
    return steps


def perturbed(task, arrays, p: Perturbation) -> tuple[np.ndarray, ...]:
    """The (q_d, qd_d, kp, kd) arrays, (N, D) each, that perturbation ``p`` runs (its shift and gain
    error; its noise acts in the run)."""
    out = shift(arrays, shift_steps(p.shift_s, task.spec.dmp.dt))
    if p.gain_factor != 1.0:
        joint = None
        if p.gain_joint is not None:
            names = list(task.info.joint_names)
            if p.gain_joint not in names:
                raise ValueError(f"{p.name}: no joint {p.gain_joint!r}; the task has {names}")
            joint = names.index(p.gain_joint)
        out = (out[0], out[1], *scale_gains(out[2], out[3], p.gain_factor, joint))
    return out


def trial_rng(seed: int, trial: int) -> np.random.Generator:
    """The noise generator of trial ``trial``: the same for every noise perturbation (common random
    numbers, so that the levels differ only by their scale)."""
    return np.random.default_rng([int(seed), int(trial)])


def run_one(task, arrays, p: Perturbation, seed: int = 0) -> dict:
    """Run perturbation ``p`` of the policy ``arrays`` ((q_d, qd_d, kp, kd), (N, D) each)
    ``p.trials`` times. Returns its result row: name, params, trials, successes (None when the
    task's summary has no "success"), success_rate, median_cost, costs (trials,), success
    (trials,)."""
    import jax.numpy as jnp

    from pi2jax.replay import score, simulate_in_c
    from pi2jax.physics.rollout import Plan

    if p.trials < 1:
        raise ValueError(f"{p.name}: trials must be >= 1, not {p.trials}")
    run_arrays = perturbed(task, arrays, p)
    plan = Plan(*(jnp.asarray(a, jnp.float32) for a in run_arrays))
    costs, success = [], []
    errors = None
    if p.error_kind is not None:
        from pi2jax.physics import model_errors
        from pi2jax.physics.model_source import open_model

        layout = model_errors.Layout.of(open_model(task.info.model_file), task.spec.wiring)
        errors = model_errors.fixed(layout, p.error_kind, p.error_value)
    for t in range(p.trials if p.noisy else 1):
        noise = {"q_noise": p.q_noise, "qdot_noise": p.qdot_noise, "rng": trial_rng(seed, t)}
        rec = simulate_in_c(task, *run_arrays, **(noise if p.noisy else {}), errors=errors)
        cost, _, summary = score(task, rec, plan)
        costs.append(cost)
        success.append(float(summary["success"]) if "success" in summary else None)
    known = None not in success
    k = int(sum(s > 0.5 for s in success)) if known else None
    return {"name": p.name, "params": p.params(), "trials": len(costs), "successes": k,
            "success_rate": k / len(costs) if known else None,
            "median_cost": float(np.median(costs)), "costs": costs, "success": success}


def evaluate(task, arrays, perturbations=None, seed: int = 0, trials: int = TRIALS) -> list[dict]:
    """Re-run the policy ``arrays`` ((q_d, qd_d, kp, kd), (N, D) each) of ``task`` in MuJoCo C under
    each perturbation (default: :func:`default_perturbations` with ``trials`` noise seeds, its time
    shifts whole control steps of the task's dt, and the model errors that reach the task's model).
    Returns
    one row per perturbation (see :func:`run_one`), the nominal (unperturbed) run first. ``seed``
    picks the sensor noise. Prints nothing."""
    if perturbations is None:
        perturbations = default_perturbations(task.info.joint_names, trials, dt=task.spec.dmp.dt,
                                              task=task)
    arrays = tuple(np.asarray(a, float) for a in arrays)
    shape = (task.spec.dmp.n_steps, task.spec.dmp.n_dofs)
    if len(arrays) != 4 or any(a.shape != shape for a in arrays):
        raise ValueError(f"arrays must be (q_d, qd_d, kp, kd) of shape {shape} each")
    return [run_one(task, arrays, p, seed) for p in [NOMINAL, *perturbations]]


def versions() -> dict:
    """The versions that produced a result: python, numpy, mujoco, pi2jax."""
    import mujoco

    import pi2jax

    return {"python": platform.python_version(), "numpy": np.__version__,
            "mujoco": mujoco.__version__, "pi2jax": pi2jax.__version__}


def pooled(per_policy: list[list[dict]]) -> list[dict]:
    """The rows of several policies' :func:`evaluate` (the same perturbations, in the same order)
    pooled per perturbation: name, params, trials (all policies' runs), successes, success_rate,
    median_cost, policies_succeeding (policies whose every run succeeds; None without a success
    measure)."""
    out = []
    for rows in zip(*per_policy):
        costs = [c for r in rows for c in r["costs"]]
        known = all(r["successes"] is not None for r in rows)
        k = sum(r["successes"] for r in rows) if known else None
        every = sum(r["successes"] == r["trials"] for r in rows) if known else None
        out.append({"name": rows[0]["name"], "params": rows[0]["params"], "trials": len(costs),
                    "successes": k, "success_rate": k / len(costs) if known else None,
                    "median_cost": float(np.median(costs)), "policies": len(rows),
                    "policies_succeeding": every})
    return out


def table(rows: list[dict]) -> list[str]:
    """The rows as text lines: name, successes "k/n" (or "n/a"), median cost."""
    width = max(len(r["name"]) for r in rows)
    lines = [f"{'perturbation':<{width}}  {'success':>7}  median cost"]
    for r in rows:
        ok = "n/a" if r["successes"] is None else f"{r['successes']}/{r['trials']}"
        lines.append(f"{r['name']:<{width}}  {ok:>7}  {r['median_cost']:.6g}")
    return lines


def jsonable(x, infinity: str | None = None):
    """``x`` with non-finite floats replaced (strict JSON has no NaN or Infinity): NaN by None,
    +-inf by ``infinity`` ("inf" gives "inf" and "-inf") or None."""
    if isinstance(x, dict):
        return {k: jsonable(v, infinity) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v, infinity) for v in x]
    if isinstance(x, float) and not np.isfinite(x):
        if np.isnan(x) or infinity is None:
            return None
        return infinity if x > 0 else "-" + infinity
    return x


PROG = "python -m pi2jax.robustness"


def parser():
    """The command line of ``python -m pi2jax.robustness``."""
    from pi2jax import cli

    p = cli.Parser(prog=PROG, description=__doc__.splitlines()[0].strip("`"))
    p.add_argument("--policy", type=Path, required=True, nargs="+", metavar="POLICY",
                   help="one or more policy.npz written by python -m pi2jax.train for one task (e.g. "
                        "the seeds of a --seeds run: runs/x/seed_*/policy.npz); with several, each "
                        "perturbation's successes are pooled over them")
    p.add_argument("--task", default=None,
                   help="the task to run it on (default: the one recorded in the policy, if built in; "
                        "as for python -m pi2jax.replay)")
    p.add_argument("--trials", type=cli.bounded_int(1, MAX_TRIALS), default=TRIALS,
                   help=f"noise seeds per sensor-noise level (default {TRIALS})")
    p.add_argument("--seed", type=cli.bounded_int(0, 2**32 - 1), default=0,
                   help="seed of the sensor noise (default 0)")
    p.add_argument("--out", type=Path, default=None, metavar="FILE.json",
                   help="where to write the results (default: robustness.json beside the first policy)")
    return p


def main(argv=None) -> int:
    args = parser().parse_args(argv)

    from pi2jax import cli
    from pi2jax.replay import load_checked

    def error(message):
        return cli.error(PROG, message)

    cli.check_environment(PROG)  # before anything imports jax
    policies = list(args.policy)
    out = args.out if args.out is not None else policies[0].parent / "robustness.json"
    if not out.parent.is_dir():
        return error(f"--out {out}: no directory {out.parent}")
    try:
        cli.setup_cpu()
        loaded = [load_checked(path, args.task)[1:] for path in policies]
    except ValueError as err:
        return error(str(err))
    task = loaded[0][0]
    for path, (other, _) in zip(policies, loaded):
        if other.info.name != task.info.name:
            return error(f"--policy {path} is of task {other.info.name!r}, the first of "
                         f"{task.info.name!r}: one task at a time")
    start = time.perf_counter()
    per_policy = [evaluate(task, arrays, seed=args.seed, trials=args.trials) for _, arrays in loaded]
    rows = per_policy[0] if len(policies) == 1 else pooled(per_policy)
    elapsed = time.perf_counter() - start
    runs = sum(r["trials"] for r in rows)
    what = policies[0] if len(policies) == 1 else f"{len(policies)} policies"
    print(f"{task.info.name}: {what} in MuJoCo C under {len(rows) - 1} perturbations "
          f"({runs} runs, {elapsed:.1f} s)")
    print("\n".join(table(rows)))
    result = {"task": task.info.name,
              "policy": str(policies[0]) if len(policies) == 1 else [str(p) for p in policies],
              "seed": args.seed, "trials": args.trials, "dt": task.spec.dmp.dt, "elapsed_s": elapsed,
              "versions": versions(), "rows": rows,
              "per_policy": [{"policy": str(p), "rows": r} for p, r in zip(policies, per_policy)]}
    try:
        from pi2jax.files import rundir

        rundir.write_text(out, json.dumps(jsonable(result), indent=1, allow_nan=False) + "\n")
    except OSError as err:
        return error(f"cannot write --out {out}: {err.strerror or type(err).__name__}")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
