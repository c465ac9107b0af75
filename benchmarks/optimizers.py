"""PI² against the black-box optimizers a user would pick instead, on the same tasks and budgets.

    python -m benchmarks.optimizers                     # all five tasks, 10 seeds, the paper's budget
    python -m benchmarks.optimizers --budget-factor 5   # the same, run to 5x the budget (1x and 5x reported)
    python -m benchmarks.optimizers --quick             # CI: the example task, 3 seeds, 20 % budget
    python -m benchmarks.optimizers --report benchmarks/results/optimizers.json   # its tables and figures again

Every method starts from the task's theta0 and spends the same roll-out budget, the task's default
updates (100) x K new roll-outs, or F times that (--budget-factor F; 1x, 5x and 10x up to F are
reported):
  pi2          pi2jax.learner.optimizer.make with the task's K, elites, sigma2 per group, gamma and h; it is
               told the per-step costs (K, N); its E reused elites cost no roll-outs
  pibb, pi2-cma, pi2-csa, ...   the same with each registered method (pi2jax.methods.METHODS)
  pycma        CMA-ES from pycma (``cma``), one CMAEvolutionStrategy per seed in a Python loop
  evosax-cma   evosax's CMA_ES, vmapped over seeds
  evosax-snes  evosax's SNES (separable NES), vmapped over seeds
With --decay-over-run, PI²'s methods use gamma^(1/F) for --budget-factor F instead of the task's gamma.
The peers see theta - theta0 of every group with sigma2 > 0 in units of sqrt(sigma2_group), PI²'s
own exploration scale, as one flat vector (a group PI² does not explore, as the switch's
trajectory, stays at theta0), and minimise the total cost S = sum_t q_t + phi_N. Their population
lambda (K + 1, 2 (K + 1) and the default, the k (K + 1) - 1 nearest pycma's 4 + 3 ln n) and
initial step size sigma0 (SWEEP, extended at an end that wins) are swept on the seeds 100, 101,
... (never the evaluation seeds) and chosen for each reported budget by the median cost of the
mean at it. The noiseless roll-out of each method's mean (PI²'s evaluation roll-out; the CMA/ES
mean) after every generation is reporting, for every method, and not counted; it costs one
roll-out per generation and seed, which the output states as a share of the roll-outs simulated.

One batched roll-out function per task is compiled (pi2jax.learner.iteration.roll_out vmapped over rows,
the rows of all seeds and the whole population stacked, padded to whole chunks), and every method
is run as ask/tell around it. Needs the optional dependencies: pip install ".[compare]".
Writes OUT/optimizers[-quick].json, .md, .png and -exploration.png.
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
from pi2jax.methods import METHODS

TASK_NAMES = ("phantom_viapoint", "kuka_viapoint", "phantom_switch", "cbi_door", "examples.planar_dwell:make_task")
PI2_METHODS = METHODS.names()  # pi2jax.learner.optimizer.make(..., method=): the registered methods
PEERS = ("pycma", "evosax-cma", "evosax-snes")
SWEEP = (0.3, 1.0, 3.0, 10.0)  # sigma0 in units of sqrt(sigma2_group); extended at an end that wins
SWEEP_FIRST_SEED = 100  # the sweeps' seeds are 100, 101, ...: never the evaluation seeds 0-9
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

    def group_variances(self, variances: np.ndarray) -> dict:
        """{group: (L,)} the mean over a group's coordinates of the variances (L, n) of x: the
        peers' exploration in units of the task's sigma2_group."""
        out, i = {}, 0
        for g in self.groups:
            size = self.theta0[g].size
            out[g] = np.asarray(variances)[:, i:i + size].mean(-1)
            i += size
        return out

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

    def __init__(self, task, seeds, method: str = "pi2", gamma_power: float = 1.0, reference_sigma2=None):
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
        self._exploration = jax.jit(jax.vmap(opt.exploration, (0, None)))
        # exploration() reports over these (the unscaled task's, under --exploration-scale)
        self.reference_sigma2 = {g: float(v) for g, v in (reference_sigma2 or self.params.sigma2).items()}
        self._samples = None

    def mean(self) -> dict:
        return {g: np.asarray(v) for g, v in self.state.mean.items()}

    def ask(self) -> dict:
        self.keys, self._samples, self.state = self._ask(self.keys, self.state, self.params)
        return {g: np.asarray(v) for g, v in self._samples.items()}  # (L, K, D, B)

    def tell(self, q: np.ndarray, phi: np.ndarray) -> None:
        self.state = self._tell(self._samples, q, self.state, self.params, phi)

    def exploration(self) -> dict:
        """{group: (L,)} the variance the next ask explores with, over the task's sigma2_group."""
        v = self._exploration(self.state, self.params)
        return {g: np.asarray(v[g]) / self.reference_sigma2[g] for g in v if self.reference_sigma2[g] > 0}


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

    def exploration(self) -> dict:
        return self.coords.group_variances(np.stack([np.asarray(e.stds) ** 2 for e in self.es]))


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

    def exploration(self) -> dict:
        std = np.asarray(self.state.std, np.float64)
        if hasattr(self.state, "C"):  # CMA-ES: sigma^2 diag(C)
            var = std[:, None] ** 2 * np.diagonal(np.asarray(self.state.C, np.float64), axis1=1, axis2=2)
        else:  # SNES: one std per coordinate
            var = std ** 2
        return self.coords.group_variances(var)


def make_method(name: str, task, coords, seeds, sigma0s=None, gamma_power: float = 1.0, population=None,
                reference_sigma2=None):
    if name in PEERS:
        population = population or peer_population(coords.n, task.spec.n_rollouts)
        if name == "pycma":
            return PycmaMethod(coords, population, seeds, sigma0s)
        return EvosaxMethod({"evosax-cma": "CMA_ES", "evosax-snes": "SNES"}[name], coords, population, seeds, sigma0s)
    return PI2Method(task, seeds, name, gamma_power, reference_sigma2)


def run_method(method, rollouts: Rollouts, budget: int, keep_at=()) -> dict:
    """Ask/tell until ``budget`` roll-outs per learner are spent; the mean's noiseless roll-out after
    each generation (not counted). Returns counts (G + 1,), costs (L, G + 1), the means at the counts
    ``keep_at`` (largest count <= each), wall and physics seconds."""
    pop = method.population
    n_gen = budget // pop
    keep_gen = {min(b // pop, n_gen) for b in keep_at}
    costs, kept, first_s, explored = [], {}, None, []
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
        explored.append(method.exploration())
        samples = method.ask()
        rows = {g: np.concatenate([samples[g].reshape(-1, *samples[g].shape[2:]), mean[g]]) for g in samples}
        q, phi = rollouts(rows)
        n_new = n_learners * pop
        costs.append(q[n_new:].astype(np.float64).sum(-1) + phi[n_new:])
        method.tell(q[:n_new].reshape(n_learners, pop, -1), phi[:n_new].reshape(n_learners, pop))
    wall = time.perf_counter() - t0
    exploration = {g: np.median(np.stack([e[g] for e in explored], 1), axis=0) for g in explored[0]} if explored else {}
    return {"counts": np.arange(n_gen + 1) * pop, "costs": np.stack(costs, 1), "kept": kept, "exploration": exploration,
            "wall_s": wall, "physics_s": rollouts.seconds - phys0, "first_generation_s": first_s}


def at_budget(counts: np.ndarray, costs: np.ndarray, b: float) -> np.ndarray:
    """(L,) the mean's cost after the last generation that spent <= b roll-outs."""
    return costs[:, np.flatnonzero(counts <= b + 1e-9)[-1]]


# --------------------------------------------------------------------------- one task


def reported_factors(factor: int) -> list[int]:
    """The budgets a run to ``factor`` x the paper's reports: 1x, 5x and 10x up to it, and itself."""
    return sorted({f for f in (1, 5, 10) if f <= factor} | {factor})


def peer_populations(n: int, k: int) -> list[int]:
    """The peers' populations swept: K + 1, 2 (K + 1) and the default (:func:`peer_population`),
    each at least 4 (CMA-ES recombines the best half, mu >= 2)."""
    return sorted({max(4, k + 1), max(4, 2 * (k + 1)), peer_population(n, k)})


def run_key(name: str, config) -> str:
    """A run's name in the report: "pi2", or "evosax-snes lambda=6 sigma0=3"."""
    return name if config is None else f"{name} lambda={config[0]} sigma0={config[1]:g}"


def sweep_peer(name, task, coords, rollouts, seeds, populations, grid, budgets, log, extend=2) -> dict:
    """A peer's sweep on ``seeds``: every population x sigma0 of the grid, run to the largest
    budget; for each budget the pair with the lowest median cost of the mean at it. When a chosen
    sigma0 is at an end of the grid, the grid is extended by a factor sqrt(10) there (at most
    ``extend`` times), as a careful user would. Returns the medians {"lambda sigma0": {factor: median}},
    the chosen [lambda, sigma0] per factor, the grid and the seeds."""
    last = max(budgets.values())
    medians, wall = {}, 0.0

    def run(values):
        nonlocal wall
        for pop in populations:
            method = make_method(name, task, coords, seeds * len(values), [v for v in values for _ in seeds],
                                 population=pop)
            r = run_method(method, rollouts, last)
            wall += r["wall_s"]
            for i, v in enumerate(values):
                rows = slice(i * len(seeds), (i + 1) * len(seeds))
                medians[f"{pop} {v:g}"] = {str(f): float(np.median(at_budget(r["counts"], r["costs"][rows], b)))
                                           for f, b in budgets.items()}

    def choose():
        return {str(f): min(((int(key.split()[0]), float(key.split()[1])) for key in medians),
                            key=lambda c: medians[f"{c[0]} {c[1]:g}"][str(f)]) for f in budgets}

    grid = sorted(grid)
    run(grid)
    for _ in range(extend):
        chosen = choose()
        wider = set()
        for _, sigma0 in chosen.values():
            if sigma0 == grid[-1]:
                wider.add(float(f"{grid[-1] * math.sqrt(10):.2g}"))
            if sigma0 == grid[0]:
                wider.add(float(f"{grid[0] / math.sqrt(10):.2g}"))
        if not wider:
            break
        run(sorted(wider))
        grid = sorted(set(grid) | wider)
    chosen = choose()
    log(f"  sweep {name:12s} ({len(populations)} populations x {len(grid)} sigma0, {wall:.0f} s): " + "; ".join(
        f"{f}x lambda={c[0]} sigma0={c[1]:g}" for f, c in chosen.items()))
    return {"sigma0": grid, "populations": populations, "median_cost": medians,
            "chosen": {f: list(c) for f, c in chosen.items()}, "seeds": seeds, "wall_s": wall}


def bench_task(task_name: str, args, log) -> dict:
    from pi2jax.engines import use_engine
    from pi2jax.tasks import make_task

    task = make_task(task_name)
    task = use_engine(task, args.engine)
    k = task.spec.n_rollouts
    budget = round(args.updates * k)
    max_budget = round(args.updates * args.budget_factor * k)
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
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
    # The peers' population and sigma0, from a sweep on other seeds, chosen for each budget.
    factors = reported_factors(args.budget_factor)
    budgets = {f: round(args.updates * f * k) for f in factors}
    out["budgets"] = {str(f): {"budget": b, "chosen": {}} for f, b in budgets.items()}
    sweep_seeds = list(range(SWEEP_FIRST_SEED, SWEEP_FIRST_SEED + args.sweep_seeds))
    populations = peer_populations(coords.n, k) if args.populations is None else sorted(set(args.populations))
    if args.quick and args.populations is None:
        populations = sorted({populations[0], peer_population(coords.n, k)})  # the smallest, the default
    for name in (m for m in args.methods if m in PEERS):
        sweep = sweep_peer(name, task, coords, rollouts, sweep_seeds, populations, list(args.sweep),
                           budgets, log, extend=0 if args.quick else 2)
        out["sweep"][name] = sweep
        for f in factors:
            out["budgets"][str(f)]["chosen"][name] = sweep["chosen"][str(f)]
    gamma_power = 1.0 / args.budget_factor if args.decay_over_run else 1.0
    out["pi2_gamma_power"] = gamma_power
    # --exploration-scale X: every method starts with its initial exploration off by X (variance),
    # PI²'s methods with the task's sigma2 x X, the peers with their tuned sigma0 x sqrt(X)
    scale = args.exploration_scale
    out["exploration_scale"] = scale
    pi2_task = task if scale == 1 else task.with_hyper(
        sigma2={g: np.float32(float(v) * scale) for g, v in task.hyper.sigma2.items()})
    out["runs"] = {}
    for name in args.methods:
        configs = ([None] if name not in PEERS else
                   sorted({tuple(out["budgets"][str(f)]["chosen"][name]) for f in factors}))
        for config in configs:
            pop, sigma0 = (None, None) if config is None else config
            # a peer's configuration runs as far as the largest budget that chose it
            last = max_budget if config is None else max(
                budgets[f] for f in factors if tuple(out["budgets"][str(f)]["chosen"][name]) == config)
            started = (sigma0 or 1.0) * math.sqrt(scale)
            method = make_method(name, task if name in PEERS else pi2_task, coords, seeds, [started] * len(seeds),
                                 gamma_power, pop, reference_sigma2=task.hyper.sigma2)
            keep = sorted(b for b in budgets.values() if b <= last)
            r = run_method(method, rollouts, last, keep_at=keep)
            entry = {"population": method.population, "sigma0": sigma0, "counts": r["counts"].tolist(),
                     "costs": r["costs"].tolist(), "exploration": {g: v.tolist() for g, v in r["exploration"].items()},
                     "wall_s": r["wall_s"], "physics_s": r["physics_s"], "first_generation_s": r["first_generation_s"],
                     "mean_share": 1.0 / (method.population + 1), "success": {}, "budget": last}
            if isinstance(method, PycmaMethod):
                entry["stopped"] = method.stopped
            for b in keep:
                gen_count = max(c for c in r["kept"] if c <= b)
                entry["success"][str(b)] = rollouts.summaries(r["kept"][gen_count])
            key = run_key(name, config)
            out["runs"][key] = entry
            if config is None or config == tuple(out["budgets"]["1"]["chosen"][name]):
                out["methods"][name] = entry  # the run at the paper's budget's choice
            log(f"  {key:28s} " + ", ".join(
                f"at {b}: median {np.median(at_budget(r['counts'], r['costs'], b)):.4g}" for b in keep)
                + f" ({r['wall_s']:.0f} s, physics {r['physics_s']:.0f} s)")
        for f in factors:
            chosen = out["budgets"][str(f)]["chosen"]
            chosen.setdefault(name, None)
            out["budgets"][str(f)].setdefault("runs", {})[name] = run_key(name, chosen[name] and tuple(chosen[name]))
    out["initial_cost"] = float(np.median(np.asarray(out["methods"][args.methods[0]]["costs"])[:, 0]))
    out["rows_simulated"] = rollouts.rows
    out["physics_s"] = rollouts.seconds
    return out


# --------------------------------------------------------------------------- report


def _q(values) -> str:
    v = np.asarray(values, np.float64)
    lo, med, hi = np.nanpercentile(v, [25, 50, 75])
    return f"{med:.4g} ({lo:.4g}-{hi:.4g})"


def entries(res: dict, factor: int) -> tuple[int, list]:
    """The budget of ``factor`` x the paper's and [(method, run)] that report it: each peer's run
    of the configuration its sweep chose for that budget (a report from before the population
    sweep: "budget" and "max_budget", one run per method)."""
    if "budgets" in res:
        chosen = res["budgets"][str(factor)]
        return chosen["budget"], [(n, res["runs"][key]) for n, key in chosen["runs"].items()]
    return (res["budget"] if factor == 1 else res["max_budget"]), list(res["methods"].items())


def table(results: list[dict], factor: int = 1) -> str:
    """Markdown: cost of the mean after 20/50/100 % of the budget, success, wall time."""
    lines = ["| task | method | λ | σ0 | " + " | ".join(f"cost at {int(f * 100)} %" for f in FRACTIONS)
             + " | success at 100 % | wall s (physics s) |",
             "| --- | --- | ---: | ---: | " + " | ".join("---:" for _ in FRACTIONS) + " | --- | ---: |"]
    for res in results:
        b, runs = entries(res, factor)
        for name, m in runs:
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
            share = b / m.get("budget", res["max_budget"])
            lines.append(f"| {short(res['task'])} | {name} | {m['population']} | {'' if m['sigma0'] is None else format(m['sigma0'], 'g')} | "
                         + " | ".join(cells) + f" | {'; '.join(succ)} | {m['wall_s'] * share:.0f} ({m['physics_s'] * share:.0f}) |")
    return "\n".join(lines) + "\n"


ADAPTIVE = "pi2-csa"  # the method the aim table holds against the best tuned peer


def _successes(res: dict, run: dict, budget: int):
    """How many seeds of ``run`` succeed at ``budget`` by the task's rate measure, or None."""
    rates = [key for key, _, fmt in success_measures(res["task"]) if fmt == "rate"]
    if not rates:
        return None
    return sum(s.get(rates[0], 0) >= 0.5 for s in run["success"][str(budget)])


def aim_table(results: list[dict], factor: int = 1, method: str = ADAPTIVE) -> str:
    """Markdown: ``method`` against the best tuned peer (the lowest median cost of the mean at
    ``factor`` x the budget on seeds 0-9) and against PI², task by task: met when its median is
    at or below the best peer's and it succeeds on at least as many seeds."""
    lines = [f"| task | best peer (λ, σ0) | its median | its successes | {method} median | successes | "
             f"pi2 median | met |", "| --- | --- | ---: | ---: | ---: | ---: | ---: | --- |"]
    for res in results:
        b, runs = entries(res, factor)
        runs = dict(runs)
        if method not in runs:
            continue
        median = {n: float(np.median(at_budget(np.asarray(m["counts"]), np.asarray(m["costs"]), b)))
                  for n, m in runs.items()}
        peers = [n for n in runs if n in PEERS]
        if not peers:
            continue
        best = min(peers, key=median.get)
        ours, theirs = _successes(res, runs[method], b), _successes(res, runs[best], b)
        met = median[method] <= median[best] and (ours is None or ours >= theirs)
        n_seeds = len(runs[method]["success"][str(b)])
        show = lambda v, n=n_seeds: "" if v is None else f"{v}/{n}"  # noqa: E731
        pi2 = f"{median['pi2']:.4g}" if "pi2" in median else ""
        lines.append(f"| {short(res['task'])} | {best} ({runs[best]['population']}, {runs[best]['sigma0']:g}) | "
                     f"{median[best]:.4g} | {show(theirs)} | {median[method]:.4g} | {show(ours)} | {pi2} | "
                     f"{'yes' if met else 'no'} |")
    return "\n".join(lines) + "\n"


def sweep_table(results: list[dict], grid, factor: int = 1) -> str:
    """Markdown: the peers' sweep, the median final cost of the mean at ``factor`` x the budget
    on the sweep seeds for each population and sigma0; the chosen one in bold."""
    if not any("budgets" in r for r in results):  # a report from before the population sweep
        lines = ["| task | method | " + " | ".join(f"σ0 = {s:g}" for s in grid) + " | chosen |",
                 "| --- | --- | " + " | ".join("---:" for _ in grid) + " | ---: |"]
        for res in results:
            for name, s in res["sweep"].items():
                lines.append(f"| {short(res['task'])} | {name} | " + " | ".join(f"{c:.4g}" for c in s["median_final_cost"])
                             + f" | {s['chosen']:g} |")
        return "\n".join(lines) + "\n"
    grid = sorted({g for r in results for s in r["sweep"].values() for g in s["sigma0"]})
    lines = ["| task | method | λ | " + " | ".join(f"σ0 = {s:g}" for s in grid) + " |",
             "| --- | --- | ---: | " + " | ".join("---:" for _ in grid) + " |"]
    for res in results:
        for name, s in res["sweep"].items():
            chosen = s["chosen"][str(factor)]
            for pop in s["populations"]:
                cells = []
                for g in grid:
                    m = s["median_cost"].get(f"{pop} {g:g}")
                    text = "" if m is None else f"{m[str(factor)]:.4g}"
                    cells.append(f"**{text}**" if [pop, g] == chosen else text)
                lines.append(f"| {short(res['task'])} | {name} | {pop} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def parser():
    p = argparse.ArgumentParser(prog="python -m benchmarks.optimizers", description=__doc__.splitlines()[0])
    p.add_argument("--tasks", nargs="+", default=None, help="default: the four paper tasks and the example")
    p.add_argument("--methods", nargs="+", default=None,
                   help=f"default: all of {' '.join(PI2_METHODS + PEERS)}")
    p.add_argument("--seeds", type=cli.bounded_int(1), default=10)
    p.add_argument("--first-seed", type=cli.bounded_int(0), default=0,
                   help="the evaluation seeds are first-seed .. first-seed + seeds - 1 (default 0)")
    p.add_argument("--budget-factor", type=cli.bounded_int(1), default=1,
                   help="run to this many times the paper's budget; the paper's is reported too (default 1)")
    p.add_argument("--updates", type=float, default=DEFAULT_UPDATES,
                   help="the paper's budget in updates of K roll-outs (default 100)")
    p.add_argument("--sweep", nargs="+", type=float, default=list(SWEEP), help="the peers' sigma0 values")
    p.add_argument("--sweep-seeds", type=cli.bounded_int(1), default=2)
    p.add_argument("--populations", nargs="+", type=cli.bounded_int(2), default=None,
                   help="the peers' populations swept (default: about K + 1, 2 (K + 1) and the default)")
    p.add_argument("--engine", choices=("mujoco", "mjx"), default="mujoco",
                   help="what runs the roll-outs (default mujoco: MuJoCo's C engine, faster on a CPU)")
    p.add_argument("--decay-over-run", action="store_true",
                   help="PI²'s methods decay their exploration with gamma^(1/F) for --budget-factor F, so "
                        "that the run ends at the exploration the task's gamma reaches after the paper's budget")
    p.add_argument("--exploration-scale", type=float, default=1.0, metavar="X",
                   help="start every method's exploration off by X in variance: PI²'s methods with the task's "
                        "sigma2 x X, the peers with their tuned sigma0 x sqrt(X) (default 1)")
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
    if args.updates <= 0 or any(s <= 0 for s in args.sweep) or not 0 < args.exploration_scale < math.inf:
        p.error("--updates, --sweep and --exploration-scale values must be > 0 and finite")
    overlap = args.first_seed < SWEEP_FIRST_SEED + args.sweep_seeds and args.first_seed + args.seeds > SWEEP_FIRST_SEED
    if overlap and any(m in PEERS for m in (args.methods or PEERS)):
        p.error(f"the evaluation seeds {args.first_seed}-{args.first_seed + args.seeds - 1} overlap the sweep's "
                f"{SWEEP_FIRST_SEED}-{SWEEP_FIRST_SEED + args.sweep_seeds - 1}")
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
    """``stem``.md (the tables), ``stem``.png (the learning curves) and, for a report with the
    population sweep, ``stem``-exploration.png (the exploration against roll-outs) of a run's
    report (its JSON, as main writes it); the tables' text."""
    command, meta, settings, results = (report[k] for k in ("command", "machine", "settings", "results"))
    factor = settings["budget_factor"]
    budget = ("the paper's budget" if settings["updates"] == DEFAULT_UPDATES
              else f"a budget of {settings['updates']:g} updates")
    swept = all("budgets" in r for r in results)
    factors = reported_factors(factor) if swept else sorted({1, factor})
    text = [f"{command}: {meta['cpu']}, {meta['cores']} cores; {meta['wall_s']:.0f} s", "",
            f"Cost of the noiseless mean after 20 / 50 / 100 % of {budget} (median, interquartile range, "
            f"{settings['seeds']} seeds{_seed_range(settings)}):", "", table(results)]
    for f in factors[1:]:
        text += [f"The same at {f}x the budget:", "", table(results, f)]
    if settings.get("decay_over_run"):
        text += [f"PI²'s methods ran with gamma^(1/{factor}) (--decay-over-run).", ""]
    scale = settings.get("exploration_scale", 1.0)
    if scale != 1.0:
        text += [f"Every method started with its exploration off by {scale:g} in variance (--exploration-scale): "
                 f"PI²'s methods with the task's σ² x {scale:g}, the peers with their tuned σ0 x {math.sqrt(scale):.3g} "
                 "(the σ0 column gives the tuned value).", ""]
    if swept and any(ADAPTIVE in r["methods"] for r in results):
        for f in factors:
            text += [f"{ADAPTIVE} against the best tuned peer at {f}x the budget (met: a median at or below "
                     "the peer's with at least its successes):", "", aim_table(results, f)]
    seeds = f"seeds 100-{99 + settings['sweep_seeds']}"
    if swept:
        for f in factors:
            text += [f"The peers' sweep: median cost of the mean at {f}x {budget} on {seeds}, for each "
                     f"population λ and σ0; in bold the pair chosen for {f}x:", "",
                     sweep_table(results, settings["sweep"], f)]
    else:
        text += [f"The peers' sigma0 sweep (median final cost at {budget}, {seeds}):", "",
                 sweep_table(results, settings["sweep"])]
    text += ["Roll-outs of the mean, per generation (not counted): " + "; ".join(
        f"{short(r['task'])} " + ", ".join(f"{n} 1/{m['population'] + 1}" for n, m in r["methods"].items()) for r in results)
        + " of each method's simulated roll-outs."]
    Path(f"{stem}.md").write_text("\n".join(text) + "\n")
    if plot:
        from pi2jax.figures import benchmark_plots

        curves = []
        for r in results:
            marks = [entries(r, f)[0] for f in factors]
            for n, m in entries(r, factors[-1])[1]:  # each method's longest run
                curves.append({"task": short(r["task"]), "method": n, "counts": m["counts"], "costs": m["costs"],
                               "budget": marks, "exploration": m.get("exploration")})
        benchmark_plots.optimizer_curves(curves, f"{stem}.png", title=f"{settings['seeds']} seeds, median and interquartile range")
        if swept:
            benchmark_plots.optimizer_exploration(curves, f"{stem}-exploration.png",
                                        title=f"exploration over the task's σ², median of {settings['seeds']} seeds")
    return "\n".join(text)


def _seed_range(settings: dict) -> str:
    first = settings.get("first_seed", 0)
    return f" {first}-{first + settings['seeds'] - 1}" if "first_seed" in settings else ""


if __name__ == "__main__":
    sys.exit(main())
