"""``python -m pi2jax.robustness --policy DIR/policy.npz``: a policy under small perturbations.

A real robot does not run the policy exactly as learned: its schedule starts a little early or late,
its gains are off by some percent, its joint sensors are noisy. This re-runs the time-indexed q_d,
qd_d, K_P, K_D of a ``policy.npz`` in MuJoCo's C engine (:func:`pi2jax.replay.simulate_in_c`) under such
perturbations and reports, per perturbation, how often the task still succeeds (its summary's
"success") and the median cost, the first row being the unperturbed run.

Time shifts and gain errors act on the arrays before the run (:func:`shift`, :func:`scale_gains`;
a shift is a whole number of control steps: the default ones the nearest to SHIFTS_S, named by the
shift they make, e.g. "shift +12 ms" at a 4 ms control step); sensor noise acts inside it
(``simulate_in_c``'s ``q_noise``, ``qdot_noise``). A run is scored with the arrays it ran (a gain
error changes the gain cost too).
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


@dataclass(frozen=True)
class Perturbation:
    """One perturbation of a policy run.

    shift_s: time shift of the whole schedule [s] (> 0 delays, < 0 advances; a whole number of
    control steps); gain_factor: K_P' = gain_factor K_P, K_D' = sqrt(gain_factor) K_D, on joint
    ``gain_joint`` (a joint name) only or on all joints (None); q_noise, qdot_noise: sensor-noise
    standard deviations [rad, rad/s]; trials: runs, each with its own noise seed (1 where there is
    no noise)."""

    name: str
    shift_s: float = 0.0
    gain_factor: float = 1.0
    gain_joint: str | None = None
    q_noise: float = 0.0
    qdot_noise: float = 0.0
    trials: int = 1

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


def default_perturbations(joint_names, trials: int = TRIALS,
                          dt: float | None = None) -> list[Perturbation]:
    """The default set: time shifts of SHIFTS_S, all-joint gain errors of GAIN_ERRORS, the
    sensor-noise levels of NOISE_LEVELS (``trials`` seeds each), and each joint's gain off by
    JOINT_GAIN_ERROR alone. joint_names: (D,) the task's joints; dt: the control step [s]: given,
    each shift is the nearest whole number of steps (:func:`nearest_steps`), named by the shift it
    makes, and a shift that rounds to no step, or to the steps of one before it, is left out. The
    nominal run is not part of the set (evaluate adds it)."""
    if trials < 1:
        raise ValueError(f"trials must be >= 1, not {trials}")
    out = _shifts(dt)
    out += [Perturbation(f"gains {_percent(e)}", gain_factor=1.0 + e) for e in GAIN_ERRORS]
    out += [Perturbation(f"noise q {1000 * sq:g} mrad, qdot {sqd:g} rad/s", q_noise=sq,
                         qdot_noise=sqd, trials=trials) for sq, sqd in NOISE_LEVELS]
    out += [Perturbation(f"gain {j} {_percent(JOINT_GAIN_ERROR)}",
                         gain_factor=1.0 + JOINT_GAIN_ERROR, gain_joint=str(j))
            for j in joint_names]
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
    for t in range(p.trials if p.noisy else 1):
        noise = {"q_noise": p.q_noise, "qdot_noise": p.qdot_noise, "rng": trial_rng(seed, t)}
        rec = simulate_in_c(task, *run_arrays, **(noise if p.noisy else {}))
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
    shifts whole control steps of the task's dt). Returns
    one row per perturbation (see :func:`run_one`), the nominal (unperturbed) run first. ``seed``
    picks the sensor noise. Prints nothing."""
    if perturbations is None:
        perturbations = default_perturbations(task.info.joint_names, trials, dt=task.spec.dmp.dt)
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
    p.add_argument("--policy", type=Path, required=True,
                   help="a policy.npz written by python -m pi2jax.train")
    p.add_argument("--task", default=None,
                   help="the task to run it on (default: the one recorded in the policy, if built in; "
                        "as for python -m pi2jax.replay)")
    p.add_argument("--trials", type=cli.bounded_int(1), default=TRIALS,
                   help=f"noise seeds per sensor-noise level (default {TRIALS})")
    p.add_argument("--seed", type=cli.bounded_int(0, 2**32 - 1), default=0,
                   help="seed of the sensor noise (default 0)")
    p.add_argument("--out", type=Path, default=None, metavar="FILE.json",
                   help="where to write the results (default: robustness.json beside the policy)")
    return p


def main(argv=None) -> int:
    args = parser().parse_args(argv)

    from pi2jax import cli
    from pi2jax.replay import load_checked

    def error(message):
        return cli.error(PROG, message)

    cli.check_environment(PROG)  # before anything imports jax
    out = args.out if args.out is not None else args.policy.parent / "robustness.json"
    if not out.parent.is_dir():
        return error(f"--out {out}: no directory {out.parent}")
    try:
        cli.setup_cpu()
        _, task, arrays = load_checked(args.policy, args.task)
    except ValueError as err:
        return error(str(err))
    start = time.perf_counter()
    rows = evaluate(task, arrays, seed=args.seed, trials=args.trials)
    elapsed = time.perf_counter() - start
    runs = sum(r["trials"] for r in rows)
    print(f"{task.info.name}: {args.policy} in MuJoCo C under {len(rows) - 1} perturbations "
          f"({runs} runs, {elapsed:.1f} s)")
    print("\n".join(table(rows)))
    result = {"task": task.info.name, "policy": str(args.policy), "seed": args.seed,
              "trials": args.trials, "dt": task.spec.dmp.dt, "elapsed_s": elapsed,
              "versions": versions(), "rows": rows}
    try:
        out.write_text(json.dumps(jsonable(result), indent=1, allow_nan=False) + "\n")
    except OSError as err:
        return error(f"cannot write --out {out}: {err.strerror or type(err).__name__}")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
