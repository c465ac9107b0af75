"""PI² against the black-box optimizers a user would pick instead, on the same tasks and budgets.

    python -m benchmarks.optimizers                     # all five tasks, 10 seeds, the paper's budget
    python -m benchmarks.optimizers --budget-factor 5   # the same, run to 5x the budget (both reported)
    python -m benchmarks.optimizers --quick             # CI: the example task, 3 seeds, 20 % budget
    python -m benchmarks.optimizers --report benchmarks/results/optimizers.json   # its tables and figure again

Every method starts from the task's theta0 and spends the same roll-out budget, the task's default
updates (100) x K new roll-outs:
  pi2          pi2jax.learner.optimizer.make with the task's K, elites, sigma2 per group, gamma and h; it is
               told the per-step costs (K, N); its E reused elites cost no roll-outs
  pibb         the same with method="pibb" (PI^BB: one probability per roll-out from its total cost)
  pi2-cma      the same with method="pi2-cma" (PI²'s mean update, an adapted covariance per DOF)
  pycma        CMA-ES from pycma (``cma``), one CMAEvolutionStrategy per seed in a Python loop
  evosax-cma   evosax's CMA_ES, vmapped over seeds
  evosax-snes  evosax's SNES (separable NES), vmapped over seeds
With --decay-over-run, PI²'s methods use gamma^(1/F) for --budget-factor F instead of the task's gamma.
The peers see theta - theta0 of every group with sigma2 > 0 in units of sqrt(sigma2_group), PI²'s
own exploration scale, as one flat vector (a group PI² does not explore, as the switch's
trajectory, stays at theta0), and minimise the total cost S = sum_t q_t + phi_N. Their population
is lambda = k (K + 1) - 1 for the k that brings lambda nearest pycma's default 4 + 3 ln n (so that
a generation fills whole batches) and their initial step size sigma0 is chosen per task by a sweep
(SWEEP) on other seeds, at the paper's budget, by the median final cost. The noiseless roll-out of
each method's mean (PI²'s evaluation roll-out; the CMA/ES mean) after every generation is
reporting, for every method, and not counted; it costs one roll-out per generation and seed, which
the output states as a share of the roll-outs simulated.

One batched roll-out function per task is compiled (pi2jax.learner.iteration.roll_out vmapped over rows,
the rows of all seeds and the whole population stacked, padded to whole chunks), and every method
is run as ask/tell around it. Needs the optional dependencies: pip install ".[compare]".
Writes benchmarks/results/optimizers[-quick].json and .png.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from pi2jax import cli

TASK_NAMES = ("phantom_viapoint", "kuka_viapoint", "phantom_switch", "cbi_door", "examples.planar_dwell:make_task")
PI2_METHODS = ("pi2", "pibb", "pi2-cma")  # pi2jax.learner.optimizer.make(..., method=)
PEERS = ("pycma", "evosax-cma", "evosax-snes")
SWEEP = (0.3, 1.0, 3.0, 10.0)  # sigma0 in units of sqrt(sigma2_group)
FRACTIONS = (0.2, 0.5, 1.0)
DEFAULT_UPDATES = 100  # the paper's, every task's default (python -m pi2jax.train)
# What each task's summary says about success (key, label, format); "success" is 1/0 where it exists.
SUCCESS = {
    "phantom_viapoint": [("success", "via-points within 0.01 rad", "rate"), ("gains_at_kmin_from_s", "gains at K_min from [s]", ".2f")],
    "kuka_viapoint": [("success", "via-point within 1 cm, no joint limit", "rate"), ("via_distance_m", "via-point distance [m]", ".3f")],
    "phantom_switch": [("success", "switch flipped", "rate")],
    "cbi_door": [("success", "door open", "rate"), ("door_angle_final", "door angle [rad]", ".3f")],
    "examples.planar_dwell:make_task": [("dwell_error_max_m", "dwell error [m]", ".3f"), ("goal_error_rad", "goal error [rad]", ".3f")],
}


def short(task_name: str) -> str:
    """A task's name in tables: "phantom_viapoint"; "planar_dwell" for "examples.planar_dwell:make_task";
    the function's name for any other "module:function"."""
    module, _, function = task_name.partition(":")
    return function if function and function != "make_task" else module.rsplit(".", 1)[-1]


def success_measures(task_name: str) -> list:
    """SUCCESS of a task, or of the task a variant is named after ("cbi_door_..." is the door's)."""
    if task_name in SUCCESS:
        return SUCCESS[task_name]
    return next((v for k, v in SUCCESS.items() if short(task_name).startswith(k)), [])


def require_extra(prog: str, methods=PEERS) -> None:
    """The optional peers that ``methods`` need (pycma for "pycma", evosax for "evosax-*"), or one
    line and exit 2."""
    needed = (["cma"] if "pycma" in methods else []) + (
        ["evosax.algorithms"] if any(m.startswith("evosax") for m in methods) else [])
    missing = []
    for module in needed:
        try:
            __import__(module)
        except ImportError as err:
            missing.append(f"{module.split('.')[0]} ({err})")
    if missing:
        print(f"{prog}: needs the optional dependencies of the comparison, pip install \".[compare]\"; "
              f"cannot import {', '.join(missing)}", file=sys.stderr)
        raise SystemExit(2)


# --------------------------------------------------------------------------- the roll-outs


class Rollouts:
    """One compiled batched roll-out of a task: rows {group: (M, D, B)} -> per-step costs (M, N),
    terminal costs (M,); any M, padded to whole chunks of ``chunk`` rows. ``evaluations(rows)``
    gives :class:`pi2jax.learner.iteration.Evaluation` of each row as well, for the task's summary."""

    def __init__(self, task, chunk: int):
        import jax

        import pi2jax
        from pi2jax.learner import iteration as it
        from pi2jax.base.sharding import rollout_mesh

        self.task, self.chunk, n = task, chunk, task.spec.dmp.n_steps
        mesh = rollout_mesh(chunk)
        batch = task.spec.engine.batched(it.roll_out, mesh)  # split over the devices where it shards

        def run(task, rows):
            plans, records, step, terminal = batch(task, rows)
            q, phi = it._totals(step, terminal, n)
            components = {k: v.sum(-1) for k, v in step.items()} | dict(terminal)
            return q, phi, components, plans, records

        example = {g: np.zeros((chunk, *task.theta0[g].shape), np.float32) for g in task.theta0}
        t0 = time.perf_counter()
        self._run = jax.jit(run, compiler_options=pi2jax.compiler_options()).lower(task, example).compile()
        self.compile_s = time.perf_counter() - t0
        self.seconds = 0.0  # in the physics calls
        self.rows = 0  # simulated, padding included

    def _chunks(self, rows: dict):
        m = len(next(iter(rows.values())))
        pad = -m % self.chunk
        rows = {g: np.concatenate([v, np.repeat(v[:1], pad, 0)]) if pad else v for g, v in rows.items()}
        t0 = time.perf_counter()
        outs = [self._run(self.task, {g: v[i:i + self.chunk] for g, v in rows.items()}) for i in range(0, m + pad, self.chunk)]
        return m, outs, t0

    def __call__(self, rows: dict) -> tuple[np.ndarray, np.ndarray]:
        m, outs, t0 = self._chunks(rows)
        q = np.concatenate([np.asarray(o[0]) for o in outs])[:m]
        phi = np.concatenate([np.asarray(o[1]) for o in outs])[:m]
        self.seconds += time.perf_counter() - t0
        self.rows += len(outs) * self.chunk
        return q, phi

    def summaries(self, rows: dict) -> list[dict]:
        import jax

        from pi2jax.learner.iteration import Evaluation

        m, outs, _ = self._chunks(rows)
        out = []
        for i in range(m):
            j = i % self.chunk
            q, phi, comps, plans, records = jax.tree.map(lambda x, j=j: np.asarray(x[j]), outs[i // self.chunk])
            ev = Evaluation(q.sum() + phi, comps, plans, records)
            fn = self.task.info.summary_fn
            out.append({"cost": float(ev.cost)} | (fn(ev, self.task.hyper, self.task.spec.dmp.dt) if fn else {}))
        return out


# --------------------------------------------------------------------------- the methods


class Coordinates:
    """The peers' search space: x (n,) = (theta - theta0) / sqrt(sigma2_group), of the groups with
    sigma2 > 0, flattened; theta(x) = theta0 + sqrt(sigma2_group) x."""

    def __init__(self, task):
        self.theta0 = {g: np.asarray(v, np.float64) for g, v in task.theta0.items()}
        self.scale = {g: math.sqrt(float(task.hyper.sigma2[g])) for g in self.theta0}
        self.groups = [g for g in sorted(self.theta0) if self.scale[g] > 0]
        self.n = sum(self.theta0[g].size for g in self.groups)

    def theta(self, x: np.ndarray) -> dict:
        """x (..., n) -> {group: (..., D, B)} float32."""
        x = np.asarray(x, np.float64)
        out, i = {}, 0
        for g in sorted(self.theta0):
            shape = self.theta0[g].shape
            if g in self.groups:
                size = self.theta0[g].size
                out[g] = self.theta0[g] + self.scale[g] * x[..., i:i + size].reshape(*x.shape[:-1], *shape)
                i += size
            else:
                out[g] = np.broadcast_to(self.theta0[g], (*x.shape[:-1], *shape))
        return {g: v.astype(np.float32) for g, v in out.items()}


def peer_population(n: int, k: int) -> int:
    """lambda = j (K + 1) - 1 nearest pycma's default 4 + floor(3 ln n), at least K, even (for ES)."""
    default = 4 + int(3 * math.log(n))
    lam = min((j * (k + 1) - 1 for j in range(1, 64)), key=lambda v: (abs(v - default), v))
    return max(lam, k)


class PI2Method:
    """pi2jax.learner.optimizer.make on the task's numbers, vmapped over L learners (seeds)."""

    def __init__(self, task, seeds, method: str = "pi2", gamma_power: float = 1.0):
        import jax
        import jax.numpy as jnp

        from pi2jax.learner import optimizer
        from pi2jax.learner.plans import policy_basis

        # the task's optimizer (optimizer.for_task), but drawing the noise of theta's leaves in tree
        # order, as a user's own problem does (for_task draws "traj" first, as the CLI's iteration)
        _, self.params = optimizer.for_task(task, method)
        spec = task.spec
        opt = optimizer.make(*policy_basis(task), n_rollouts=spec.n_rollouts, n_elite=spec.n_elite,
                             noise_per_step=spec.noise_per_step, method=method)
        # --decay-over-run: gamma ** (1 / F), so that F x the updates end at the exploration (sigma2
        # gamma^n) the task's gamma reaches at the end of the paper's budget
        self.params = self.params._replace(gamma=self.params.gamma ** gamma_power)
        self.population, n_seeds = task.spec.n_rollouts, len(seeds)
        theta0 = {g: jnp.broadcast_to(v, (n_seeds, *v.shape)) for g, v in task.theta0.items()}
        self.state = jax.vmap(lambda th: opt.init(None, th, self.params))(theta0)  # pi2-cma: Sigma_0 = sigma2 I
        self.keys = jnp.stack([jax.random.PRNGKey(s) for s in seeds])
        split = jax.vmap(jax.random.split)
        self._ask = jax.jit(lambda keys, st, p: (split(keys)[:, 0], *jax.vmap(opt.ask, (0, 0, None))(split(keys)[:, 1], st, p)))
        self._tell = jax.jit(jax.vmap(lambda s, q, st, p, phi: opt.tell(None, s, q, st, p, phi)[0], (0, 0, 0, None, 0)))
        self._samples = None

    def mean(self) -> dict:
        return {g: np.asarray(v) for g, v in self.state.mean.items()}

    def ask(self) -> dict:
        self.keys, self._samples, self.state = self._ask(self.keys, self.state, self.params)
        return {g: np.asarray(v) for g, v in self._samples.items()}  # (L, K, D, B)

    def tell(self, q: np.ndarray, phi: np.ndarray) -> None:
        self.state = self._tell(self._samples, q, self.state, self.params, phi)


def _fitness(q: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """Total cost S per roll-out, non-finite ones as 1e30 (ranked last)."""
    s = q.astype(np.float64).sum(-1) + phi
    return np.where(np.isfinite(s), s, 1e30)


class PycmaMethod:
    """pycma's CMA-ES, one CMAEvolutionStrategy per learner, in a Python loop."""

    def __init__(self, coords: Coordinates, population: int, seeds, sigma0s):
        import cma

        self.coords, self.population = coords, population
        self.es = [cma.CMAEvolutionStrategy(np.zeros(coords.n), s0, {"popsize": population, "seed": seed + 1, "verbose": -9})
                   for seed, s0 in zip(seeds, sigma0s)]
        self._x = None
        self.stopped = 0

    def mean(self) -> dict:
        return self.coords.theta(np.stack([e.mean for e in self.es]))

    def ask(self) -> dict:
        self._x = np.stack([np.asarray(e.ask()) for e in self.es])
        return self.coords.theta(self._x)

    def tell(self, q, phi) -> None:
        f = _fitness(q, phi)
        for e, x, fi in zip(self.es, self._x, f):
            if not e.stop():
                e.tell(list(x), list(fi))
        self.stopped = sum(bool(e.stop()) for e in self.es)


class EvosaxMethod:
    """An evosax algorithm (CMA_ES, SNES), vmapped over learners; sigma0 as its std_init."""

    def __init__(self, algorithm: str, coords: Coordinates, population: int, seeds, sigma0s):
        import jax
        import jax.numpy as jnp
        from evosax import algorithms

        self.coords, self.population = coords, population
        es = getattr(algorithms, algorithm)(population_size=population, solution=jnp.zeros(coords.n))
        base = es.default_params
        params = jax.vmap(lambda s: base.replace(std_init=s))(jnp.asarray(sigma0s, jnp.float32))
        keys = jnp.stack([jax.random.PRNGKey(1000 + s) for s in seeds])
        split = jax.vmap(jax.random.split)
        k = split(keys)
        self.keys, self.params = k[:, 0], params
        self.state = jax.vmap(es.init, (0, None, 0))(k[:, 1], jnp.zeros(coords.n), params)

        def ask(keys, state, params):
            k = split(keys)
            x, state = jax.vmap(es.ask)(k[:, 1], state, params)
            return k[:, 0], x, state

        def tell(keys, x, f, state, params):
            k = split(keys)
            return k[:, 0], jax.vmap(es.tell)(k[:, 1], x, f, state, params)[0]

        self._ask, self._tell = jax.jit(ask), jax.jit(tell)
        self._x = None

    def mean(self) -> dict:
        return self.coords.theta(np.asarray(self.state.mean))

    def ask(self) -> dict:
        self.keys, self._x, self.state = self._ask(self.keys, self.state, self.params)
        return self.coords.theta(np.asarray(self._x))

    def tell(self, q, phi) -> None:
        import jax.numpy as jnp

        self.keys, self.state = self._tell(self.keys, self._x, jnp.asarray(_fitness(q, phi), jnp.float32), self.state, self.params)


def make_method(name: str, task, coords, seeds, sigma0s=None, gamma_power: float = 1.0):
    if name in PEERS:
        population = peer_population(coords.n, task.spec.n_rollouts)
        if name == "pycma":
            return PycmaMethod(coords, population, seeds, sigma0s)
        return EvosaxMethod({"evosax-cma": "CMA_ES", "evosax-snes": "SNES"}[name], coords, population, seeds, sigma0s)
    return PI2Method(task, seeds, name, gamma_power)


def run_method(method, rollouts: Rollouts, budget: int, keep_at=()) -> dict:
    """Ask/tell until ``budget`` roll-outs per learner are spent; the mean's noiseless roll-out after
    each generation (not counted). Returns counts (G + 1,), costs (L, G + 1), the means at the counts
    ``keep_at`` (largest count <= each), wall and physics seconds."""
    pop = method.population
    n_gen = budget // pop
    keep_gen = {min(b // pop, n_gen) for b in keep_at}
    costs, kept, first_s = [], {}, None
    t0, phys0 = time.perf_counter(), rollouts.seconds
    for gen in range(n_gen + 1):
        if gen == 1:
            first_s = time.perf_counter() - t0
        mean = method.mean()
        if gen in keep_gen:
            kept[gen * pop] = mean
        n_learners = len(next(iter(mean.values())))
        if gen == n_gen:  # the final mean only
            q, phi = rollouts(mean)
            costs.append(q.astype(np.float64).sum(-1) + phi)
            break
        samples = method.ask()
        rows = {g: np.concatenate([samples[g].reshape(-1, *samples[g].shape[2:]), mean[g]]) for g in samples}
        q, phi = rollouts(rows)
        n_new = n_learners * pop
        costs.append(q[n_new:].astype(np.float64).sum(-1) + phi[n_new:])
        method.tell(q[:n_new].reshape(n_learners, pop, -1), phi[:n_new].reshape(n_learners, pop))
    wall = time.perf_counter() - t0
    return {"counts": np.arange(n_gen + 1) * pop, "costs": np.stack(costs, 1), "kept": kept,
            "wall_s": wall, "physics_s": rollouts.seconds - phys0, "first_generation_s": first_s}


def at_budget(counts: np.ndarray, costs: np.ndarray, b: float) -> np.ndarray:
    """(L,) the mean's cost after the last generation that spent <= b roll-outs."""
    return costs[:, np.flatnonzero(counts <= b + 1e-9)[-1]]


# --------------------------------------------------------------------------- one task


def bench_task(task_name: str, args, log) -> dict:
    from pi2jax.engines import use_engine
    from pi2jax.tasks import make_task

    task = make_task(task_name)
    task = use_engine(task, args.engine)
    k = task.spec.n_rollouts
    budget = round(args.updates * k)
    max_budget = round(args.updates * args.budget_factor * k)
    seeds = list(range(args.seeds))
    coords = Coordinates(task)
    pop = peer_population(coords.n, k)
    chunk = args.chunk or 2 * (k + 1)  # an even number of learners fills whole chunks
    rollouts = Rollouts(task, chunk)
    log(f"{task_name}: K={k}, E={task.spec.n_elite}, N={task.spec.dmp.n_steps}, peers' n={coords.n} "
        f"(groups {', '.join(coords.groups)}), lambda={pop}; budget {budget} roll-outs"
        f"{f' (run to {max_budget})' if max_budget != budget else ''}; compiled in {rollouts.compile_s:.1f} s (chunk {chunk})")
    out = {"task": task_name, "K": k, "E": task.spec.n_elite, "N": task.spec.dmp.n_steps, "n_peer": coords.n,
           "peer_groups": coords.groups, "lambda": pop, "budget": budget, "max_budget": max_budget,
           "compile_s": rollouts.compile_s, "chunk": chunk, "sweep": {}, "methods": {}}
    # The peers' sigma0, from a sweep on other seeds at the paper's budget.
    sweep_seeds = list(range(100, 100 + args.sweep_seeds))
    chosen = {}
    for name in (m for m in args.methods if m in PEERS):
        grid = [s for s in args.sweep for _ in sweep_seeds]
        r = run_method(make_method(name, task, coords, sweep_seeds * len(args.sweep), grid), rollouts, budget)
        final = at_budget(r["counts"], r["costs"], budget).reshape(len(args.sweep), len(sweep_seeds))
        med = np.median(final, axis=1)
        chosen[name] = float(args.sweep[int(np.nanargmin(med))])
        out["sweep"][name] = {"sigma0": list(args.sweep), "median_final_cost": med.tolist(), "chosen": chosen[name],
                              "seeds": sweep_seeds, "wall_s": r["wall_s"]}
        log(f"  sweep {name:12s} sigma0 " + "  ".join(f"{s:g}: {m:.4g}" for s, m in zip(args.sweep, med))
            + f"  -> {chosen[name]:g} ({r['wall_s']:.0f} s)")
    gamma_power = 1.0 / args.budget_factor if args.decay_over_run else 1.0
    out["pi2_gamma_power"] = gamma_power
    for name in args.methods:
        method = make_method(name, task, coords, seeds, [chosen.get(name, 1.0)] * len(seeds), gamma_power)
        keep = sorted({budget, max_budget})
        r = run_method(method, rollouts, max_budget, keep_at=keep)
        entry = {"population": method.population, "sigma0": chosen.get(name), "counts": r["counts"].tolist(),
                 "costs": r["costs"].tolist(), "wall_s": r["wall_s"], "physics_s": r["physics_s"], "first_generation_s": r["first_generation_s"],
                 "mean_share": 1.0 / (method.population + 1), "success": {}}
        if isinstance(method, PycmaMethod):
            entry["stopped"] = method.stopped
        for b in keep:
            gen_count = max(c for c in r["kept"] if c <= b)
            sums = rollouts.summaries(r["kept"][gen_count])
            entry["success"][str(b)] = sums
        out["methods"][name] = entry
        fin = at_budget(r["counts"], r["costs"], budget)
        log(f"  {name:12s} cost at budget {budget}: median {np.median(fin):.4g}"
            + (f", at {max_budget}: {np.median(at_budget(r['counts'], r['costs'], max_budget)):.4g}" if max_budget != budget else "")
            + f" ({r['wall_s']:.0f} s, physics {r['physics_s']:.0f} s)")
    out["initial_cost"] = float(np.median(np.asarray(out["methods"][args.methods[0]]["costs"])[:, 0]))
    out["rows_simulated"] = rollouts.rows
    out["physics_s"] = rollouts.seconds
    return out


# --------------------------------------------------------------------------- report


def _q(values) -> str:
    v = np.asarray(values, np.float64)
    lo, med, hi = np.nanpercentile(v, [25, 50, 75])
    return f"{med:.4g} ({lo:.4g}-{hi:.4g})"


def table(results: list[dict], budget_key: str = "budget") -> str:
    """Markdown: cost of the mean after 20/50/100 % of the budget, success, wall time."""
    lines = ["| task | method | λ | σ0 | " + " | ".join(f"cost at {int(f * 100)} %" for f in FRACTIONS)
             + " | success at 100 % | wall s (physics s) |",
             "| --- | --- | ---: | ---: | " + " | ".join("---:" for _ in FRACTIONS) + " | --- | ---: |"]
    for res in results:
        b = res[budget_key]
        for name, m in res["methods"].items():
            counts, costs = np.asarray(m["counts"]), np.asarray(m["costs"])
            cells = [_q(at_budget(counts, costs, f * b)) for f in FRACTIONS]
            sums = m["success"][str(b)]
            succ = []
            for key, label, fmt in success_measures(res["task"]):
                vals = [s.get(key) for s in sums if s.get(key) is not None]
                if not vals:
                    continue
                succ.append(f"{label} {sum(v >= 0.5 for v in vals)}/{len(vals)}" if fmt == "rate"
                            else f"{label} {format(float(np.median(vals)), fmt)}")
            share = m["wall_s"] * (b / res["max_budget"])
            lines.append(f"| {short(res['task'])} | {name} | {m['population']} | {'' if m['sigma0'] is None else format(m['sigma0'], 'g')} | "
                         + " | ".join(cells) + f" | {'; '.join(succ)} | {share:.0f} ({m['physics_s'] * b / res['max_budget']:.0f}) |")
    return "\n".join(lines) + "\n"


def sweep_table(results: list[dict], grid) -> str:
    lines = ["| task | method | " + " | ".join(f"σ0 = {s:g}" for s in grid) + " | chosen |",
             "| --- | --- | " + " | ".join("---:" for _ in grid) + " | ---: |"]
    for res in results:
        for name, s in res["sweep"].items():
            lines.append(f"| {short(res['task'])} | {name} | " + " | ".join(f"{c:.4g}" for c in s["median_final_cost"]) + f" | {s['chosen']:g} |")
    return "\n".join(lines) + "\n"


def parser():
    p = argparse.ArgumentParser(prog="python -m benchmarks.optimizers", description=__doc__.splitlines()[0])
    p.add_argument("--tasks", nargs="+", default=None, help="default: the four paper tasks and the example")
    p.add_argument("--methods", nargs="+", default=None,
                   help=f"default: all of {' '.join(PI2_METHODS + PEERS)}")
    p.add_argument("--seeds", type=cli.bounded_int(1), default=10)
    p.add_argument("--budget-factor", type=cli.bounded_int(1), default=1,
                   help="run to this many times the paper's budget; the paper's is reported too (default 1)")
    p.add_argument("--updates", type=float, default=DEFAULT_UPDATES,
                   help="the paper's budget in updates of K roll-outs (default 100)")
    p.add_argument("--sweep", nargs="+", type=float, default=list(SWEEP), help="the peers' sigma0 values")
    p.add_argument("--sweep-seeds", type=cli.bounded_int(1), default=2)
    p.add_argument("--engine", choices=("mujoco", "mjx"), default="mujoco",
                   help="what runs the roll-outs (default mujoco: MuJoCo's C engine, faster on a CPU)")
    p.add_argument("--decay-over-run", action="store_true",
                   help="PI²'s methods decay their exploration with gamma^(1/F) for --budget-factor F, so "
                        "that the run ends at the exploration the task's gamma reaches after the paper's budget")
    p.add_argument("--chunk", type=cli.bounded_int(2), default=None, help="rows per compiled call (default 2 (K + 1))")
    p.add_argument("--quick", action="store_true", help="CI: the example task, 3 seeds, 20 updates, sweep of 2 values on 1 seed")
    p.add_argument("--out", type=Path, default=Path(__file__).parent / "results")
    p.add_argument("--no-plot", action="store_true")
    p.add_argument("--report", type=Path, metavar="JSON",
                   help="run nothing: write the tables (.md) and the figure (.png) of a stored run's JSON again, "
                        "beside it")
    return p


def _shown(path: Path) -> str:
    """A path as a report records it: relative to the repository when inside it (the default --out)."""
    try:
        return str(path.resolve().relative_to(Path(__file__).resolve().parents[1]))
    except ValueError:
        return str(path)


def main(argv=None) -> int:
    p = parser()
    args = p.parse_args(argv)
    if args.report is not None:
        try:
            report = json.loads(args.report.read_text())
            print(write_report(report, args.report.with_suffix(""), plot=not args.no_plot))
        except (OSError, ValueError, KeyError, TypeError) as err:
            print(f"{p.prog}: --report {args.report}: not a report this benchmark wrote "
                  f"({type(err).__name__}: {err})", file=sys.stderr)
            return 2
        return 0
    if args.quick:
        args.tasks = args.tasks or ["examples.planar_dwell:make_task"]
        args.seeds, args.updates, args.sweep, args.sweep_seeds = min(args.seeds, 3), min(args.updates, 20), args.sweep[:2], 1
    args.tasks = args.tasks or list(TASK_NAMES)
    if args.updates <= 0 or any(s <= 0 for s in args.sweep):
        p.error("--updates and --sweep values must be > 0")
    cli.setup_cpu(p.prog)  # before JAX starts: evosax creates arrays when imported
    known = PI2_METHODS + PEERS
    args.methods = args.methods or list(known)
    bad = [m for m in args.methods if m not in known]
    if bad:
        p.error(f"unknown or unavailable method {bad[0]!r}; available: {', '.join(known)}")
    require_extra(p.prog, args.methods)
    import pi2jax
    from benchmarks.throughput import machine

    pi2jax.enable_compilation_cache()
    log = lambda text: print(text, file=sys.stderr, flush=True)  # noqa: E731
    meta = machine()
    from importlib.metadata import PackageNotFoundError, version

    for peer in ("cma", "evosax"):  # the versions of the peers installed (a run may need only one)
        try:
            meta[peer] = version(peer)
        except PackageNotFoundError:
            meta[peer] = None
    log(f"{meta['cpu']}, {meta['cores']} cores, {meta['jax_devices']} JAX devices; jax {meta['jax']}, mujoco {meta['mujoco']}, "
        f"mujoco-mjx {meta['mujoco-mjx']}, cma {meta['cma']}, evosax {meta['evosax']}")
    t0 = time.perf_counter()
    results = []
    for name in args.tasks:
        try:
            results.append(bench_task(name, args, log))
        except ValueError as err:  # a task that does not build: one line
            print(f"{p.prog}: {err}", file=sys.stderr)
            return 2
    meta["wall_s"] = round(time.perf_counter() - t0, 1)
    command = "python -m benchmarks.optimizers" + (" " + " ".join(argv if argv is not None else sys.argv[1:])).rstrip()
    report = {"command": command, "machine": meta, "settings": {k: (_shown(v) if isinstance(v, Path) else v) for k, v in vars(args).items()},
              "results": results}
    args.out.mkdir(parents=True, exist_ok=True)
    stem = args.out / ("optimizers-quick" if args.quick else "optimizers")
    Path(f"{stem}.json").write_text(json.dumps(report, indent=1, default=float) + "\n")
    print(write_report(report, stem, plot=not args.no_plot))
    log(f"wrote {stem}.json, .md{'' if args.no_plot else ', .png'} in {meta['wall_s']:.0f} s")
    return 0


def write_report(report: dict, stem: Path, plot: bool = True) -> str:
    """``stem``.md (the tables) and ``stem``.png (the learning curves) of a run's report (its
    JSON, as main writes it); the tables' text."""
    command, meta, settings, results = (report[k] for k in ("command", "machine", "settings", "results"))
    factor = settings["budget_factor"]
    budget = ("the paper's budget" if settings["updates"] == DEFAULT_UPDATES
              else f"a budget of {settings['updates']:g} updates")
    text = [f"{command}: {meta['cpu']}, {meta['cores']} cores; {meta['wall_s']:.0f} s", "",
            f"Cost of the noiseless mean after 20 / 50 / 100 % of {budget} (median, interquartile range, "
            f"{settings['seeds']} seeds):", "", table(results)]
    if factor > 1:
        text += [f"The same at {factor}x the budget:", "", table(results, "max_budget")]
    if settings.get("decay_over_run"):
        text += [f"PI²'s methods ran with gamma^(1/{factor}) (--decay-over-run).", ""]
    text += [f"The peers' sigma0 sweep (median final cost at {budget}, seeds "
             f"100-{99 + settings['sweep_seeds']}):", "", sweep_table(results, settings["sweep"])]
    text += ["Roll-outs of the mean, per generation (not counted): " + "; ".join(
        f"{short(r['task'])} " + ", ".join(f"{n} 1/{m['population'] + 1}" for n, m in r["methods"].items()) for r in results)
        + " of each method's simulated roll-outs."]
    Path(f"{stem}.md").write_text("\n".join(text) + "\n")
    if plot:
        from pi2jax.figures import plots

        curves = [{"task": short(r["task"]), "method": n, "counts": m["counts"], "costs": m["costs"], "budget": r["budget"]}
                  for r in results for n, m in r["methods"].items()]
        plots.optimizer_curves(curves, f"{stem}.png", title=f"{settings['seeds']} seeds, median and interquartile range")
    return "\n".join(text)


if __name__ == "__main__":
    sys.exit(main())
