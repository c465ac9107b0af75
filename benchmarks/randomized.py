"""Nominal against randomised training: what learning under model and actuator errors buys and costs.

    python -m benchmarks.randomized [--tasks T ...] [--seeds 10] [--out runs/randomized]
                                    [--results benchmarks/results/randomized]
    python -m benchmarks.randomized --report benchmarks/results/randomized/randomized.json

Per task, three training runs of the task's defaults, each one ``python -m pi2jax.train --seeds S``
run (the learners vmapped in one compiled function, seeds 0..S-1): nominal, and randomised with
the task's RANGES (``--randomize``; fixed before the runs, the same for every seed), each noisy
roll-out drawing its own errors ("per roll-out"), the K of an update sharing one draw ("per
update", ``per=update``), or each sample run in 4 models that all K share and weighed by its mean
cost over them ("4 models", ``per=update,models=4``: 4 K roll-outs an update). Every
policy is then replayed in MuJoCo's C engine under the robustness command's perturbations, noise
left out (``pi2jax.robustness.default_perturbations``: time shifts, gain errors, and each model
error that reaches the task's model alone, of both signs, at two or three magnitudes), and scored
by the task's success measure. The time per update of both is measured side by side in one
process: each task's compiled iteration (one learner, the task's K), nominal and each
randomisation, called in turn, ROUNDS rounds of CALLS calls, the median per call. ``--trainings``
runs some of them; ``--into JSON`` adds them to an earlier result (its other trainings kept).

Writes RESULTS/randomized.json (per policy and perturbation), randomized.md (the tables) and
randomized-<task>.png (success against each error's magnitude, nominal against randomised).
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from pathlib import Path

import numpy as np

RANGES = {  # what each task's randomised run draws (pi2jax.train --randomize)
    "phantom_viapoint": "mass=0.2,joint_damping=0.5,torque=0.1,delay=1",
    "kuka_viapoint": "mass=0.25,joint_damping=0.5,torque=0.1,gravity=0.1",
    "phantom_switch": "mass=0.2,object_damping=0.3,object_friction=0.3,object_stiffness=0.3,torque=0.15",
    "cbi_door": "mass=0.2,joint_damping=0.5,object_damping=0.3,object_friction=0.35,torque=0.1",
}
TRAININGS = ("nominal", "per roll-out", "per update", "4 models")
DRAW = {"per roll-out": "", "per update": ",per=update",  # what --randomize adds to RANGES
        "4 models": ",per=update,models=4"}
ROUNDS, CALLS = 5, 10
RESULTS = Path(__file__).resolve().parent / "results" / "randomized"


def train(task: str, training: str, seeds: int, out: Path) -> Path:
    """One ``python -m pi2jax.train`` run of ``seeds`` learners; its directory."""
    from pi2jax import train as train_cli

    run = out / task / training.replace(" ", "-")
    args = ["--task", task, "--seed", "0", "--seeds", str(seeds), "--no-plots", "--out", str(run),
            "--overwrite"]
    if training in DRAW:
        args += ["--randomize", RANGES[task] + DRAW[training]]
    if train_cli.main(args) != 0:
        raise SystemExit(f"run failed: python -m pi2jax.train {' '.join(args)}")
    return run


def seed_dirs(run: Path, seeds: int) -> list[Path]:
    return [run] if seeds == 1 else [run / f"seed_{s}" for s in range(seeds)]


def last_row(history: Path) -> dict:
    with open(history) as f:
        rows = list(csv.DictReader(f))
    return {k: float(v) for k, v in rows[-1].items()}


def perturbations(task) -> list:
    """The robustness command's perturbations without its sensor noise."""
    from pi2jax import robustness

    every = robustness.default_perturbations(task.info.joint_names, trials=1, dt=task.spec.dmp.dt,
                                             task=task)
    return [p for p in every if not p.noisy]


def evaluate_policies(task, run: Path, seeds: int) -> list[dict]:
    """Each seed's final cost, gain cost, summary and robustness rows."""
    from benchmarks.reproduction import policy_arrays
    from pi2jax import robustness

    chosen = perturbations(task)
    out = []
    for d in seed_dirs(run, seeds):
        summary = json.loads((d / "summary.json").read_text())
        row = last_row(d / "history.csv")
        rows = robustness.evaluate(task, policy_arrays(d / "policy.npz"), chosen, trials=1)
        out.append({"dir": str(d), "cost_final": summary["cost_final"],
                    "cost_gain": row.get("cost_gain"), "success": summary.get("success"),
                    "updates_s": summary.get("updates_s"),
                    "robustness": [{"name": r["name"], "params": r["params"],
                                    "success": r["success"][0], "cost": r["costs"][0]} for r in rows]})
    return out


def time_per_update(task_name: str, trainings=TRAININGS) -> dict:
    """ms per update of the compiled iteration, nominal and each randomisation, measured in turn."""
    import jax

    from pi2jax.base import error_spec
    from pi2jax.learner import iteration as it
    from pi2jax.learner import randomization
    from pi2jax.tasks import make_task

    nominal = make_task(task_name)
    tasks = {"nominal": nominal}
    for k in trainings:
        if k in DRAW:
            spec = error_spec.parse(RANGES[task_name] + DRAW[k])
            tasks[k] = randomization.randomized(nominal, **spec)
    steps = {k: it.CompiledIteration(t) for k, t in tasks.items()}
    states = {k: it.init(t) for k, t in tasks.items()}
    times = {k: [] for k in tasks}
    key = jax.random.PRNGKey(0)
    for _ in range(ROUNDS):
        for k, step in steps.items():
            state = states[k]
            jax.block_until_ready(step(state, key))
            t0 = time.perf_counter()
            for i in range(CALLS):
                state, _ = step(state, jax.random.fold_in(key, i))
            jax.block_until_ready(state)
            times[k].append(1000 * (time.perf_counter() - t0) / CALLS)
    ms = {k: float(np.median(v)) for k, v in times.items()}
    return {"ms_per_update": ms, "rounds_ms": times,
            "ratio": {k: ms[k] / ms["nominal"] for k in ms if k != "nominal"},
            "compile_s": {k: s.compile_s for k, s in steps.items()}}


def run_task(task_name: str, seeds: int, out: Path, trainings=TRAININGS, into=None) -> dict:
    from pi2jax.tasks import make_task

    task = make_task(task_name)
    result = dict(into or {}) | {"ranges": RANGES[task_name], "seeds": seeds}
    for training in trainings:
        t0 = time.perf_counter()
        run = train(task_name, training, seeds, out)
        train_s = time.perf_counter() - t0
        policies = evaluate_policies(task, run, seeds)
        result[training] = {"train_wall_s": train_s, "policies": policies}
        print(f"{task_name} {training}: trained and replayed in {time.perf_counter() - t0:.0f} s",
              file=sys.stderr, flush=True)
    timing = time_per_update(task_name, trainings)
    old = (into or {}).get("timing")
    if old is not None:  # the earlier trainings' timing, kept beside the new one's
        timing = {"earlier": old, **timing}
    result["timing"] = timing
    return result


def _median(xs) -> float:
    xs = [x for x in xs if x is not None]
    return float(np.median(xs)) if xs else float("nan")


def succeeding(result: dict, training: str) -> dict:
    """{perturbation name: policies that succeed} of one training."""
    policies = result[training]["policies"]
    names = [r["name"] for r in policies[0]["robustness"]]
    return {n: sum(p["robustness"][i]["success"] > 0.5 for p in policies) for i, n in enumerate(names)}


OLD_NAMES = {"randomised": "per roll-out"}  # a training's name in earlier results


def timed(timing: dict, training: str) -> tuple[float, float] | None:
    """(ms per update, its ratio to the nominal iteration timed beside it) of a training, from the
    measurement that timed it (an earlier one under "earlier"); None where none did."""
    for t in (timing, timing.get("earlier") or {}):
        ms = {OLD_NAMES.get(k, k): v for k, v in t.get("ms_per_update", {}).items()}
        if training in ms:
            return ms[training], ms[training] / ms["nominal"]
    return None


def tables(results: dict) -> str:
    lines = []
    for task, r in results["tasks"].items():
        n = r["seeds"]
        names = [k for k in TRAININGS if k in r]
        counts = [succeeding(r, k) for k in names]
        lines += [f"### {task}", "", f"`--randomize {r['ranges']}`, and with `per=update` and "
                  "`per=update,models=4`.", "",
                  f"| | {' | '.join(names)} |", "| --- |" + " ---: |" * len(names)]
        for key, label in (("cost_final", "nominal cost, median"), ("cost_gain", "gain cost, median")):
            cells = [f"{_median(p[key] for p in r[k]['policies']):.4g}" for k in names]
            lines.append(f"| {label} | {' | '.join(cells)} |")
        cells = []
        for k in names:
            t = timed(r["timing"], k)
            if k == "nominal":  # every measurement's own nominal, the earliest first
                runs = [r["timing"].get("earlier") or {}, r["timing"]]
                cells.append(" / ".join(f"{m['ms_per_update']['nominal']:.1f}" for m in runs
                                        if "ms_per_update" in m))
            else:
                cells.append("" if t is None else f"{t[0]:.1f} ({t[1]:.2f}x)")
        lines.append(f"| time per update [ms], one learner; each ratio to the nominal timed beside it "
                     f"| {' | '.join(cells)} |")
        for name in counts[0]:
            cells = [f"{c[name]}/{n}" for c in counts]
            lines.append(f"| {name}: policies that succeed | {' | '.join(cells)} |")
        lines.append("")
    return "\n".join(lines)


def kind_of(params: dict) -> tuple[str, float] | None:
    """(panel, x) of a robustness row for the figure: the model error's kind and value, or the
    all-joint gain error; None for the others (shifts, one joint's gain)."""
    if params.get("error_kind"):
        return params["error_kind"], float(params["error_value"])
    if params.get("gain_factor", 1.0) != 1.0 and params.get("gain_joint") is None:
        return "gains (all joints)", params["gain_factor"] - 1.0
    return None


def figures(results: dict, directory: Path) -> list[Path]:
    from pi2jax.figures import benchmark_plots

    written = []
    for task, r in results["tasks"].items():
        rows0 = r["nominal"]["policies"][0]["robustness"]
        names = [k for k in TRAININGS if k in r]
        share = {k: np.array(list(succeeding(r, k).values())) / r["seeds"] for k in names}
        panels = {}
        for i, row in enumerate(rows0):
            where = kind_of(row["params"])
            if where is None:
                continue
            kind, x = where
            panel = panels.setdefault(kind, {"x": [0.0], "series": {k: [share[k][0]] for k in names}})
            panel["x"].append(x)
            for k in names:
                panel["series"][k].append(share[k][i])
        entries = [{"name": kind, "xlabel": "delay [control steps]" if kind == "delay" else
                    "relative error", **p} for kind, p in panels.items()]
        path = directory / f"randomized-{task}.png"
        benchmark_plots.success_against_error(entries, path, title=f"{task}: nominal against randomised training")
        written.append(path)
    return written


def write(results: dict, directory: Path) -> None:
    from pi2jax.robustness import jsonable

    directory.mkdir(parents=True, exist_ok=True)
    (directory / "randomized.json").write_text(json.dumps(jsonable(results), indent=1) + "\n")
    commands = results.get("commands", [results["command"]])
    machines = results.get("machines", [results["machine"]])
    head = "".join(f"`{c}`: {m['cpu']}, {m['cores']} cores; jax {m['jax']}, mujoco {m['mujoco']}; "
                   f"{m.get('wall_s', float('nan')):.0f} s\n\n" for c, m in zip(commands, machines))
    (directory / "randomized.md").write_text(head + tables(results))
    figures(results, directory)


def main(argv=None) -> int:
    from pi2jax import cli

    p = argparse.ArgumentParser(prog="python -m benchmarks.randomized", description=__doc__.splitlines()[0])
    p.add_argument("--tasks", nargs="+", default=list(RANGES), choices=list(RANGES))
    p.add_argument("--trainings", nargs="+", default=list(TRAININGS), choices=list(TRAININGS))
    p.add_argument("--seeds", type=cli.bounded_int(2, 64), default=10)
    p.add_argument("--out", type=Path, default=Path("runs/randomized"), help="the training runs")
    p.add_argument("--results", type=Path, default=RESULTS, help="where the JSON, tables and figures go")
    p.add_argument("--into", type=Path, default=None, metavar="JSON",
                   help="add the trainings to this earlier result (written back to --results)")
    p.add_argument("--report", type=Path, default=None, metavar="JSON",
                   help="write the tables and figures again from a result file")
    args = p.parse_args(argv)
    if args.report is not None:
        results = json.loads(args.report.read_text())
        write(results, args.report.parent)
        print(tables(results))
        return 0
    cli.setup_cpu()
    from benchmarks.throughput import machine

    start = time.perf_counter()
    command = "python -m benchmarks.randomized" + (f" {' '.join(argv)}" if argv else "")
    earlier = json.loads(args.into.read_text()) if args.into is not None else None
    results = {"command": command, "machine": machine(), "tasks": {}}
    if earlier is not None:
        results = {**earlier, "tasks": dict(earlier["tasks"]),
                   "commands": [*earlier.get("commands", [earlier["command"]]), command],
                   "machines": [*earlier.get("machines", [earlier["machine"]]), results["machine"]]}
    for task in args.tasks:
        before = results["tasks"].get(task)
        results["tasks"][task] = run_task(task, args.seeds, args.out, args.trainings, before)
    wall = round(time.perf_counter() - start, 1)
    if earlier is not None:
        results["machines"][-1]["wall_s"] = wall
    else:
        results["machine"]["wall_s"] = wall
    write(results, args.results)
    print(tables(results))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
