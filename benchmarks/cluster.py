"""What a run over several processes costs per update and at start-up, against one process.

    python -m benchmarks.cluster [--updates 20] [--reps 3] [--workloads ...] [--layouts ...]

Runs ``python -m pi2jax.train --task phantom_viapoint --no-plots --updates U`` (with a workload's
flags: one learner, ``--seeds 8``, ``--seeds 32``, one learner at ``--rollouts 64``) in each layout
of processes x devices: one process of 1 or 2 devices (``JAX_NUM_CPU_DEVICES``), and 2 or 4
processes of 1 device through ``python -m pi2jax.launch`` on loopback (its default: each process
bound to its share of the cores; "2 x 1, unbound" without, ``--no-bind-cores``). 4 processes on a
2-core machine are oversubscribed: two share each core.

Every (workload, layout) runs once with its program not yet in the cache directory (cold), then
``--reps`` times warm, the layouts taking turns, so that a change in the machine's speed meets
them all alike. Per run: the time per update (the median step of the history's ``wall_s``,
first update left out), the start-up line's "compiled in" seconds, the wall time from outside, the
part of it outside the run's own clock (the wall time less the last line's "total": starting the
processes, importing, connecting them, building the task, and the end's shutdown), and
whether the policy (seed 0's) equals, bit for bit, the first layout's of 2 devices.

Then the parts of a distributed update, measured alone in processes started here (the same task
and state; each layout compiles first and times its calls after 3 untimed ones; 2 processes x 1
device bound to a core each, against 1 process x 2 devices): the iteration's compiled call (with
the learners split, no collective inside); an update whose costs and stop flag go to every
process through collectives (``CompiledIteration.fetch``, ``pi2jax.distributed.agree``) before the
next call starts; the training loop's update, the next call started before the costs go through
the runtime's key-value store (``pi2jax.distributed.host_exchange``); that exchange alone, its
arrays ready; and a collective of one number per device (gloo's latency).

Prints Markdown tables and writes ``benchmarks/results/cluster/<host>-<date and time>.json`` (with
each warm run's time per update) and ``.md`` with the machine and the versions; the progress lines
on stderr give every run's.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import itertools
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from pi2jax.launch import _free_port as free_port

ROOT = Path(__file__).resolve().parent.parent
OUT = Path(__file__).resolve().parent / "results" / "cluster"
TASK = "phantom_viapoint"
# name: (processes, devices per process, cores bound)
LAYOUTS = {"1 x 1": (1, 1, False), "1 x 2": (1, 2, False), "2 x 1": (2, 1, True),
           "2 x 1, unbound": (2, 1, False), "4 x 1": (4, 1, True)}
WORKLOADS = {"1 learner": [], "8 seeds": ["--seeds", "8"], "32 seeds": ["--seeds", "32"],
             "1 learner, K = 64": ["--rollouts", "64"]}
REFERENCE = "1 x 2"  # the one-process layout of as many devices as the 2-process runs


def _env(devices: int, cache: Path) -> dict:
    env = dict(os.environ, JAX_NUM_CPU_DEVICES=str(devices), PI2JAX_CACHE_DIR=str(cache))
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), *filter(None, [env.get("PYTHONPATH")])])
    return env


def run_layout(layout: str, flags: list[str], updates: int, cache: Path, out: Path) -> dict:
    """One training run in ``layout``: its time per update, compile seconds, wall time."""
    processes, devices, bind = LAYOUTS[layout]
    train = ["--task", TASK, "--no-plots", "--updates", str(updates), *flags, "--out", str(out),
             "--overwrite"]
    if processes == 1:
        cmd = [sys.executable, "-m", "pi2jax.train", *train]
    else:
        cmd = [sys.executable, "-m", "pi2jax.launch", "--processes", str(processes),
               *([] if bind else ["--no-bind-cores"]), "--", *train]
    t0 = time.perf_counter()
    done = subprocess.run(cmd, cwd=ROOT, env=_env(devices, cache), capture_output=True, text=True,
                          timeout=1800)
    wall = time.perf_counter() - t0
    if done.returncode != 0:
        raise SystemExit(f"{layout}, {' '.join(flags) or 'one learner'}: exit {done.returncode}: "
                         f"{done.stderr.strip().splitlines()[-1:]}")
    compiled = re.search(r"compiled in ([0-9.]+) s", done.stderr)
    total = re.search(r"total ([0-9.]+) s\)", done.stderr)  # the run's own clock: built task to end
    learner = out / "seed_0" if "--seeds" in flags else out  # seed 0's files, or the one learner's
    with open(learner / "history.csv") as f:
        walls = [float(r["wall_s"]) for r in csv.DictReader(f)]
    steps = sorted(b - a for a, b in itertools.pairwise(walls[1:]))
    return {"layout": layout, "update_ms": 1e3 * steps[len(steps) // 2],
            "compile_s": float(compiled.group(1)) if compiled else float("nan"), "wall_s": wall,
            "outside_s": wall - float(total.group(1)) if total else float("nan"),
            "policy": dict(np.load(learner / "policy.npz"))}


def _median(runs: list[dict], key: str) -> float:
    return sorted(r[key] for r in runs)[len(runs) // 2]


def _same(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)


def measure_runs(workloads, layouts, updates: int, reps: int, log) -> list[dict]:
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for name in workloads:
            flags, cache = WORKLOADS[name], tmp / f"cache-{len(rows)}"
            runs = {layout: {"cold": None, "warm": []} for layout in layouts}
            for rep in range(reps + 1):  # the first pass: each layout's program compiled (cold)
                for layout in layouts:
                    r = run_layout(layout, flags, updates, cache, tmp / "run")
                    if rep == 0:
                        runs[layout]["cold"] = r
                    else:
                        runs[layout]["warm"].append(r)
                    log(f"{name}, {layout}, {'cold' if rep == 0 else 'warm'}: "
                        f"{r['update_ms']:.1f} ms per update, compiled in {r['compile_s']:.1f} s")
            reference = runs.get(REFERENCE, runs[layouts[0]])["cold"]["policy"]
            for layout in layouts:
                warm = runs[layout]["warm"]
                rows.append({"workload": name, "layout": layout, "update_ms": _median(warm, "update_ms"),
                             "compile_cold_s": runs[layout]["cold"]["compile_s"],
                             "compile_warm_s": _median(warm, "compile_s"),
                             "wall_warm_s": _median(warm, "wall_s"),
                             "outside_warm_s": _median(warm, "outside_s"),
                             "warm_update_ms_each": [r["update_ms"] for r in warm],
                             "same_policy": all(_same(r["policy"], reference)
                                                for r in [runs[layout]["cold"], *warm])})
    refs = {r["workload"]: r for r in rows if r["layout"] == REFERENCE}
    for row in rows:
        ref = refs.get(row["workload"])
        row["over_reference"] = row["update_ms"] / ref["update_ms"] if ref else float("nan")
        row["warm_start_over_reference_s"] = (row["compile_warm_s"] - ref["compile_warm_s"]) \
            if ref else float("nan")
    return rows


def child_parts(seeds: int, processes: int, process_id: int, port: int, reps: int) -> dict:
    """In one of ``processes`` processes (or one of 2 devices): the parts of an update, ms."""
    from pi2jax import cli, distributed

    if processes > 1:
        setup = distributed.Setup(f"127.0.0.1:{port}", processes, process_id, 120,
                                  cores=(process_id % os.cpu_count(),))
        cli.setup_cpu(start_backend=False)
        distributed.initialize(setup, "benchmarks.cluster")
    else:
        cli.setup_cpu()
    from pi2jax.base import runtime

    runtime.enable_compilation_cache()
    import jax
    import jax.numpy as jnp

    from pi2jax.learner import iteration as it
    from pi2jax.tasks import make_task

    task = make_task(TASK)
    mesh = distributed.mesh(seeds)
    step = it.CompiledIteration(task, mesh, it.seed_keys(0, seeds), n_seeds=seeds)
    state, key = it.init_seeds(task, seeds), it.seed_keys(0, seeds)
    sharding = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec(mesh.axis_names[0]))
    zeros = np.zeros(mesh.size, np.float32)
    one = jax.make_array_from_callback((mesh.size,), sharding, lambda index: zeros[index])

    def timed(fn):
        times = []
        for _ in range(reps + 3):
            t0 = time.perf_counter()
            fn()
            times.append(time.perf_counter() - t0)
        return 1e3 * float(np.median(times[3:]))

    held = {}

    def update():
        held["state"], held["metrics"] = step(held.get("state", state), key)
        jax.block_until_ready(held["metrics"])

    parts = {"iteration_ms": timed(update)}
    small = held["metrics"]._replace(evaluation=None)

    def collective_update():  # the next call once the costs and the flag reached every process
        held["state"], metrics = step(held["state"], key)
        step.fetch(metrics._replace(evaluation=None))
        distributed.agree(False)

    parts["collective_update_ms"] = timed(collective_update)
    exchange = distributed.host_exchange()

    def overlapped_update():  # the training loop's: the next call started before the exchange
        state_, metrics = held["ahead"]
        held["ahead"] = step(state_, key)
        exchange(metrics._replace(evaluation=None), False)

    held["ahead"] = step(held["state"], key)
    parts["overlapped_update_ms"] = timed(overlapped_update)
    jax.block_until_ready(held["ahead"])
    parts["exchange_ms"] = timed(lambda: exchange(small, False))
    tiny = jax.jit(lambda x: jnp.sum(x), out_shardings=jax.sharding.NamedSharding(
        mesh, jax.sharding.PartitionSpec()))
    parts["tiny_collective_ms"] = timed(lambda: np.asarray(tiny(one).addressable_data(0)))
    parts["metrics_bytes"] = sum(x.nbytes for x in jax.tree.leaves(step.fetch(small)))
    everything = step.fetch((held["state"], held["metrics"]))
    parts["outputs_bytes"] = sum(x.nbytes for x in jax.tree.leaves(everything))
    distributed.finish(0)
    return parts


def measure_parts(seeds_list, reps: int, cache: Path) -> list[dict]:
    rows = []
    for seeds in seeds_list:
        for processes, devices in ((1, 2), (2, 1)):
            port = free_port()
            cmds = [[sys.executable, "-m", "benchmarks.cluster", "--child-parts", str(seeds),
                     str(processes), str(i), str(port), str(reps)] for i in range(processes)]
            procs = [subprocess.Popen(c, cwd=ROOT, env=_env(devices, cache), text=True,
                                      stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)
                     for c in cmds]
            outs = [p.communicate(timeout=900)[0] for p in procs]
            if any(p.returncode for p in procs):
                raise SystemExit(f"parts at {seeds} seeds, {processes} x {devices}: a process failed")
            rows.append({"seeds": seeds, "layout": f"{processes} x {devices}",
                         **json.loads(outs[0].strip().splitlines()[-1])})
    return rows


def _markdown(columns, rows: list[dict]) -> str:
    """A Markdown table: ``columns`` (header, alignment "---" or "---:", cell function of a row)."""
    lines = ["| " + " | ".join(h for h, _, _ in columns) + " |",
             "| " + " | ".join(a for _, a, _ in columns) + " |"]
    lines += ["| " + " | ".join(cell(r) for _, _, cell in columns) + " |" for r in rows]
    return "\n".join(lines)


RUN_COLUMNS = (
    ("workload", "---", lambda r: r["workload"]),
    ("processes x devices", "---", lambda r: r["layout"]),
    ("ms per update", "---:", lambda r: f"{r['update_ms']:.1f}"),
    ("over 1 x 2", "---:", lambda r: f"{r['over_reference']:.2f}"),
    ("compiled in, cold [s]", "---:", lambda r: f"{r['compile_cold_s']:.1f}"),
    ("compiled in, warm [s]", "---:", lambda r: f"{r['compile_warm_s']:.1f}"),
    ("warm over 1 x 2 [s]", "---:", lambda r: f"{r['warm_start_over_reference_s']:+.1f}"),
    ("wall, warm [s]", "---:", lambda r: f"{r['wall_warm_s']:.1f}"),
    ("outside the run's clock, warm [s]", "---:", lambda r: f"{r['outside_warm_s']:.1f}"),
    ("policy as 1 x 2", "---", lambda r: "yes" if r["same_policy"] else "no"),
)
PART_COLUMNS = (
    ("seeds", "---:", lambda r: f"{r['seeds']}"),
    ("processes x devices", "---", lambda r: r["layout"]),
    ("iteration [ms]", "---:", lambda r: f"{r['iteration_ms']:.1f}"),
    ("update, collective exchange [ms]", "---:", lambda r: f"{r['collective_update_ms']:.1f}"),
    ("update, overlapped store exchange [ms]", "---:", lambda r: f"{r['overlapped_update_ms']:.1f}"),
    ("store exchange alone [ms]", "---:", lambda r: f"{r['exchange_ms']:.2f}"),
    ("one number per device [ms]", "---:", lambda r: f"{r['tiny_collective_ms']:.2f}"),
    ("metrics [kB]", "---:", lambda r: f"{r['metrics_bytes'] / 1e3:.1f}"),
    ("state and metrics [kB]", "---:", lambda r: f"{r['outputs_bytes'] / 1e3:.0f}"),
)


def runs_table(rows: list[dict]) -> str:
    return _markdown(RUN_COLUMNS, rows)


def parts_table(rows: list[dict]) -> str:
    return _markdown(PART_COLUMNS, rows)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--child-parts"]:
        seeds, processes, pid, port, reps = map(int, argv[1:6])
        result = child_parts(seeds, processes, pid, port, reps)
        if pid == 0:
            print(json.dumps(result))
        return 0
    from pi2jax import cli

    p = argparse.ArgumentParser(prog="python -m benchmarks.cluster", description=__doc__.split("\n")[0])
    p.add_argument("--updates", type=cli.bounded_int(4, 10_000), default=20)
    p.add_argument("--reps", type=cli.bounded_int(1, 100), default=3)
    p.add_argument("--workloads", nargs="+", default=list(WORKLOADS), choices=list(WORKLOADS))
    p.add_argument("--layouts", nargs="+", default=list(LAYOUTS), choices=list(LAYOUTS))
    p.add_argument("--part-reps", type=cli.bounded_int(1, 1000), default=20)
    p.add_argument("--no-parts", action="store_true")
    p.add_argument("--out", type=Path, default=OUT)
    args = p.parse_args(argv)
    if (os.cpu_count() or 1) < 2:
        raise SystemExit(cli.error(p.prog, "needs at least 2 cores"))
    cli.setup_cpu(p.prog)
    from benchmarks import throughput

    meta = {"task": TASK, "updates": args.updates, "reps": args.reps, **throughput.machine()}
    stem = throughput.result_stem(meta)

    def log(text):
        print(text, file=sys.stderr, flush=True)

    rows = measure_runs(args.workloads, args.layouts, args.updates, args.reps, log)
    text = runs_table(rows)
    parts = []
    if not args.no_parts:
        with tempfile.TemporaryDirectory() as tmp:
            parts = measure_parts([8, 32], args.part_reps, Path(tmp))
        text += "\n\n" + parts_table(parts)
    print(text)
    args.out.mkdir(parents=True, exist_ok=True)
    throughput.write_results(args.out / stem, meta, {"runs": rows, "parts": parts}, text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
