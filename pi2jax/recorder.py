"""What a training run records and writes, for S >= 1 learners (``python -m pi2jax.train``).

A :class:`Recorder` owns, per learner, the history rows (one per call of the iteration), the
failed-roll-out count and skip flag of the last kept update, and the snapshots of the noiseless
evaluation kept for the figures. It builds the checkpoint's content (:func:`pi2jax.checkpoint.save`)
and resumes from what :func:`pi2jax.checkpoint.load` read, and at the end writes each learner's
``history.csv``, ``policy.npz`` and ``summary.json`` (S learners: one directory ``seed_<seed>``
each, plus the seeds' ``summary.json`` in the run's directory).

It works on the host: it takes the metrics of each call as ``jax.device_get`` returns them (NumPy;
with a leading seed axis S when S > 1) and compiles nothing.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from pi2jax import checkpoint


def row(update, rollouts, cost, components, n_failed, skipped, wall) -> dict:
    """One history row: update, rollouts, cost, cost_<component>..., n_failed, skipped, wall_s."""
    out = {"update": update, "rollouts": rollouts, "cost": float(cost)}
    out.update({f"cost_{k}": float(v) for k, v in components.items()})
    out.update({"n_failed": int(n_failed), "skipped": int(skipped), "wall_s": round(wall, 4)})
    return out


def snapshot_updates(snapshots, total: int) -> list[int]:
    """The sorted updates whose evaluation is kept: those of ``snapshots`` (``TaskInfo.snapshots``)
    before ``total``, and always 0 and ``total``."""
    return sorted({u for u in snapshots if u < total} | {0, total})


def snapshot(evaluation) -> dict:
    """What the figures need of one evaluation roll-out (NumPy): "q", "q_d", "kp" (N, D), "sites"
    (N, n_sites, 3) and "qpos" (N, nq), the whole model's positions (the lever's or door's
    angle)."""
    return {"q": np.asarray(evaluation.record.q), "q_d": np.asarray(evaluation.plan.q_d),
            "kp": np.asarray(evaluation.plan.kp), "sites": np.asarray(evaluation.record.sites),
            "qpos": np.asarray(evaluation.record.qpos)}


def write_history(path, rows: list[dict]) -> None:
    """``path`` as CSV: a header of the first row's keys, then one line per row."""
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def run_summary(rows: list[dict], compile_s: float, updates_s: float) -> dict:
    """The numbers of one learner's summary.json that its history gives: cost_initial, cost_final,
    compile_s, updates_s and, after more than 20 updates, cost_20_over_initial."""
    out = {"cost_initial": rows[0]["cost"], "cost_final": rows[-1]["cost"],
           "compile_s": round(compile_s, 2), "updates_s": round(updates_s, 2)}
    if len(rows) > 20:
        out["cost_20_over_initial"] = rows[20]["cost"] / rows[0]["cost"]
    return out


def seeds_summary(seeds, summaries) -> dict:
    """Median and quartiles over seeds of every number the runs' summaries share, and the seeds'
    own (seeds: (S,); summaries: (S,) dicts of :meth:`Recorder.summaries`)."""
    first = summaries[0]
    out = {"seeds": seeds, "compile_s": first["compile_s"], "updates_s": first["updates_s"]}
    for k in summaries[0]:
        if k in out:
            continue
        values = np.array([s[k] for s in summaries], float)
        q25, q50, q75 = np.nanpercentile(values, [25, 50, 75])
        out |= {f"{k}_median": float(q50), f"{k}_q25": float(q25), f"{k}_q75": float(q75)}
    return out


def _write_json(path: Path, summary: dict) -> None:
    path.write_text(json.dumps(summary, indent=2) + "\n")


class Recorder:
    """The record of a run of S = len(seeds) learners.

    out: the run's directory; seeds: (S,) the learners' seeds; n_rollouts: new roll-outs per update
    (the history's "rollouts" column); updates: the run's last update; snapshot_at: updates whose
    evaluation to keep (``TaskInfo.snapshots``; 0 and ``updates`` always); resume: a dict of
    :func:`pi2jax.checkpoint.load` to continue from (its rows cut at its next call), or None.

    Attributes: dirs (S,) where each learner's files go (``out`` itself when S = 1); start: the
    first call still to make; rows, n_failed, skipped, snapshots: (S,) lists, one entry per learner.
    """

    def __init__(self, out, seeds, *, n_rollouts: int, updates: int, snapshot_at=(), resume=None):
        self.out = Path(out)
        self.seeds = list(seeds)
        self.batched = len(self.seeds) > 1  # the metrics carry a leading seed axis S
        self.dirs = [self.out / f"seed_{s}" for s in self.seeds] if self.batched else [self.out]
        self.n_rollouts, self.updates = n_rollouts, updates
        self.wanted = snapshot_updates(snapshot_at, updates)
        self.final = None  # the evaluation of the last call, (S, ...) when batched
        self._latest = None  # (call, evaluation) of the last evaluation fetched
        n = len(self.seeds)
        if resume is None:
            self.start = 0
            self.rows, self.snapshots = [[] for _ in range(n)], [{} for _ in range(n)]
            self.n_failed, self.skipped = [0] * n, [0] * n
        else:
            per = (lambda x: x) if self.batched else (lambda x: [x])
            self.start = resume["next_call"]
            self.n_failed, self.skipped = per(resume["n_failed"]), per(resume["skipped"])
            self.snapshots = per(resume["snapshots"])
            self.rows = [r[:self.start] for r in per(resume["rows"])]

    def make_dirs(self) -> None:
        """Create the directories of :attr:`dirs` (OSError when one cannot be)."""
        for d in self.dirs:
            d.mkdir(parents=True, exist_ok=True)

    def learner(self, tree, s: int):
        """Learner s's part of a host pytree (every array indexed by s along its seed axis)."""
        if not self.batched:
            return tree
        import jax

        return jax.tree.map(lambda x: x[s], tree)

    def record(self, u: int, metrics, wall: float) -> list[int]:
        """Row u of every learner from the host metrics of call u (cost, components, n_failed,
        skipped: (), or (S,) when S > 1); wall: seconds since the loop started. Call u's own update
        is kept when u < updates: its n_failed and skipped go into row u + 1. Returns the learners
        (indices) whose update u + 1 was skipped (every roll-out failed)."""
        for s in range(len(self.seeds)):
            cost, comps = metrics.cost, metrics.components
            if self.batched:
                cost, comps = np.asarray(cost)[s], {k: np.asarray(v)[s] for k, v in comps.items()}
            self.rows[s].append(row(u, u * self.n_rollouts, cost, comps, self.n_failed[s],
                                    self.skipped[s], wall))
        if u >= self.updates:
            return []
        self.n_failed = [int(x) for x in np.atleast_1d(metrics.n_failed)]
        self.skipped = [int(x) for x in np.atleast_1d(metrics.skipped)]
        return [int(s) for s in np.flatnonzero(self.skipped)]

    def wants_evaluation(self, u: int) -> bool:
        """Whether call u's evaluation is kept (a snapshot, or the last call's)."""
        return u in self.wanted or u == self.updates

    def evaluated(self, u: int, evaluation) -> None:
        """Keep what is wanted of call u's host evaluation (:class:`pi2jax.iteration.Evaluation`,
        NumPy; (S, ...) when S > 1): the learners' snapshots at a wanted update, the final one."""
        self._latest = (u, evaluation)
        if u in self.wanted:
            for s in range(len(self.seeds)):
                self.snapshots[s][u] = snapshot(self.learner(evaluation, s))
        if u == self.updates:
            self.final = evaluation

    def snapshots_so_far(self) -> list[dict]:
        """(S,) each learner's snapshots plus one of the last evaluation given to :meth:`evaluated`
        where that update is not kept (a run stopped early draws the policy it stopped with)."""
        if self._latest is None:
            return self.snapshots
        u, evaluation = self._latest
        return [snaps if u in snaps else {**snaps, u: snapshot(self.learner(evaluation, s))}
                for s, snaps in enumerate(self.snapshots)]

    def checkpoint_fields(self, next_call: int) -> dict:
        """The keywords of :func:`pi2jax.checkpoint.save` that the record gives: next_call,
        n_failed, skipped, rows, snapshots (one learner's own, or lists of S when S > 1)."""
        pick = (lambda x: x) if self.batched else (lambda x: x[0])
        return {"next_call": next_call, "n_failed": pick(self.n_failed),
                "skipped": pick(self.skipped), "rows": pick(self.rows),
                "snapshots": pick(self.snapshots)}

    def save_checkpoint(self, *, config: dict, state, key, next_call: int) -> Path:
        """Write ``out/checkpoint.npz`` (:func:`pi2jax.checkpoint.save`) of a host ``state`` and
        ``key`` before call ``next_call``."""
        return checkpoint.save(self.out, config=config, state=state, key=key,
                               **self.checkpoint_fields(next_call))

    def write_histories(self) -> None:
        """Each learner's ``history.csv``."""
        for d, rows in zip(self.dirs, self.rows):
            write_history(d / "history.csv", rows)

    def summaries(self, task, compile_s: float, updates_s: float) -> list[dict]:
        """(S,) each learner's summary.json content: :func:`run_summary` and, with the final
        evaluation, the task's ``info.summary_fn``."""
        out = []
        for s, rows in enumerate(self.rows):
            summary = run_summary(rows, compile_s, updates_s)
            if task.info.summary_fn is not None:
                ev = self.learner(self.final, s)
                summary |= task.info.summary_fn(ev, task.hyper, task.spec.dmp.dt)
            out.append(summary)
        return out

    def finish(self, task, theta, *, compile_s: float, updates_s: float,
               task_ref: str = "") -> dict:
        """Write each learner's history.csv, policy.npz (host theta {"traj": (D, B), "gain":
        (D, B_K)}, (S, ...) when S > 1, with the final evaluation) and summary.json, and with S > 1
        the seeds' summary.json (:func:`seeds_summary`) in ``out``. Returns the run's summary: the
        learner's, or the seeds' when S > 1."""
        from pi2jax import policy

        summaries = self.summaries(task, compile_s, updates_s)
        for s, (d, summary) in enumerate(zip(self.dirs, summaries)):
            write_history(d / "history.csv", self.rows[s])
            policy.save(d / "policy.npz", task, self.learner(theta, s), self.learner(self.final, s),
                        task_ref=task_ref)
            _write_json(d / "summary.json", summary)
        if not self.batched:
            return summaries[0]
        summary = seeds_summary(self.seeds, summaries)
        _write_json(self.out / "summary.json", summary)
        return summary
