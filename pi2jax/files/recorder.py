"""What a training run records and writes, for S >= 1 learners (``python -m pi2jax.train``).

A :class:`Recorder` owns, per learner, the history rows (one per call of the iteration), the
failed-roll-out count and skip flag of the last kept update, and the snapshots of the noiseless
evaluation kept for the figures. Once :meth:`Recorder.open_histories` is called, each row is
appended to the learner's ``history.csv`` as it is recorded (and fsynced before each checkpoint);
the checkpoint (:func:`pi2jax.files.checkpoint.save`) holds no rows, and a resumed record reads them
back from ``history.csv``, checked, and cuts the file at the checkpoint's call. At the end it writes
each learner's ``policy.npz`` and ``summary.json`` atomically (S learners: one directory
``seed_<seed>`` each, plus the seeds' ``summary.json`` in the run's directory).

It works on the host: it takes the metrics of each call as ``jax.device_get`` returns them (NumPy;
with a leading seed axis S when S > 1) and compiles nothing.
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import io
import json
import os
from pathlib import Path

import numpy as np

from pi2jax.base import safe_paths
from pi2jax.files import checkpoint, rundir
from pi2jax.learner.task import snapshot_updates


def row(update, rollouts, cost, components, n_failed, skipped, wall) -> dict:
    """One history row: update, rollouts, cost, cost_<component>..., n_failed, skipped, wall_s."""
    out = {"update": update, "rollouts": rollouts, "cost": float(cost)}
    out.update({f"cost_{k}": float(v) for k, v in components.items()})
    out.update({"n_failed": int(n_failed), "skipped": int(skipped), "wall_s": round(wall, 4)})
    return out


def snapshot(evaluation) -> dict:
    """What the figures need of one evaluation roll-out (NumPy): "q", "q_d", "kp" (N, D), "sites"
    (N, n_sites, 3) and "qpos" (N, nq), the whole model's positions (the lever's or door's
    angle)."""
    return {"q": np.asarray(evaluation.record.q), "q_d": np.asarray(evaluation.plan.q_d),
            "kp": np.asarray(evaluation.plan.kp), "sites": np.asarray(evaluation.record.sites),
            "qpos": np.asarray(evaluation.record.qpos)}


INT_COLUMNS = ("update", "rollouts", "n_failed", "skipped")  # the other columns are floats


def _csv(rows: list[dict], header: list[str] | None) -> bytes:
    """CSV lines of ``rows`` (their values in ``header`` order, or their own), after a header line
    when one is given: the excel dialect of :mod:`csv`, lines ending in CR LF."""
    buf = io.StringIO()
    writer = csv.writer(buf)
    if header is not None:
        writer.writerow(header)
    order = header or (list(rows[0]) if rows else [])
    writer.writerows([r[k] for k in order] for r in rows)
    return buf.getvalue().encode()


def write_history(path, rows: list[dict]) -> None:
    """``path`` as CSV, atomically: a header of the first row's keys, then one line per row."""
    with rundir.atomic_file(path) as f:
        f.write(_csv(rows, list(rows[0])))


def _history_error(path, n_rows: int, what: str) -> ValueError:
    return ValueError(f"{path} {what}; its checkpoint needs its rows of updates 0-{n_rows - 1}, so "
                      "the run cannot be resumed")


def read_history(path, n_rows: int, n_rollouts: int) -> tuple[list[dict], int, list[str] | None]:
    """The first ``n_rows`` rows of a ``history.csv`` as :func:`row` made them, checked (columns,
    numbers, updates 0, 1, ..., roll-out counts of ``n_rollouts`` per update); the byte offset just
    after them; the header (None when ``n_rows`` is 0). Rows after them, and a last line cut short,
    are ignored. Raises ValueError (one line) for a missing, shorter or malformed history."""
    path = Path(path)
    if n_rows == 0:
        return [], 0, None
    if not os.path.lexists(path):
        raise _history_error(path, n_rows, "is missing")
    safe_paths.check_readable(path, MAX_HISTORY_BYTES)  # no device, FIFO or directory
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise _history_error(path, n_rows, "is missing") from None
    except OSError as err:
        raise ValueError(f"cannot read {path}: {err.strerror}") from None
    lines = data.split(b"\n")[:-1]  # the complete lines: each ended by a newline
    if len(lines) < n_rows + 1:
        raise _history_error(path, n_rows, f"has {max(0, len(lines) - 1)} complete rows")
    try:
        parsed = list(csv.reader(line.decode().rstrip("\r") for line in lines[:n_rows + 1]))
    except (UnicodeDecodeError, csv.Error):
        raise _history_error(path, n_rows, "is not a history") from None
    header = parsed[0]
    if (header[:3] != ["update", "rollouts", "cost"] or header[-3:] != ["n_failed", "skipped", "wall_s"]
            or not all(k.startswith("cost_") for k in header[3:-3]) or len(set(header)) != len(header)):
        raise _history_error(path, n_rows, "does not start with a history's header")
    rows = []
    for u, values in enumerate(parsed[1:]):
        try:
            if len(values) != len(header):
                raise ValueError
            r = {k: int(v) if k in INT_COLUMNS else float(v) for k, v in zip(header, values)}
            if r["update"] != u or r["rollouts"] != u * n_rollouts or r["skipped"] not in (0, 1):
                raise ValueError
        except ValueError:
            raise _history_error(path, n_rows, f"has a row {u + 1} that is not update {u}'s") from None
        rows.append(r)
    return rows, sum(len(line) + 1 for line in lines[:n_rows + 1]), header


MAX_HISTORY_BYTES = 256 * safe_paths.MiB  # a history.csv: about 1 kB a row


def history_sha256(path, n_rows: int) -> str | None:
    """The SHA-256 (hex) of the header and first ``n_rows`` rows of a history.csv, the lines
    :func:`read_history` reads, whatever their line ends (CRLF as written, or LF); None for no
    rows."""
    if n_rows == 0:
        return None
    safe_paths.check_readable(path, MAX_HISTORY_BYTES)
    lines = Path(path).read_bytes().split(b"\n")[:n_rows + 1]
    return hashlib.sha256(b"".join(line.rstrip(b"\r") + b"\n" for line in lines)).hexdigest()


class _History:
    """A learner's history.csv, appended a row at a time from byte ``end`` on. An existing file is
    opened at once (so that one that cannot be written is found before compiling) and cut at
    ``end`` when the first row comes (so that a run stopped before it leaves the file as it was);
    a missing one is created with the first row."""

    def __init__(self, path: Path, header: list[str] | None, end: int):
        self.path, self.header, self.end, self.fd = path, header, end, None
        self._cut = os.path.lexists(path) or end > 0  # a dangling link too: refused at once
        if self._cut:
            self._open()

    def _open(self) -> None:
        try:
            self.fd = safe_paths.open_for_writing(self.path, os.O_WRONLY | os.O_CREAT)
        except OSError as err:
            raise OSError(err.errno, err.strerror, str(self.path)) from None

    def append(self, r: dict) -> None:
        """Write row ``r`` (and the header first, into an empty file); on an error the file is
        cut back to its rows before, and the OSError names it."""
        keys = list(r)
        if self.header is not None and keys != self.header:
            raise ValueError(f"{self.path} has the columns {','.join(self.header)}; this run's rows "
                             f"have {','.join(keys)}")
        data = _csv([r], None if self.header is not None else keys)
        if self.fd is None:
            self._open()
        done = 0
        try:
            if self._cut:  # rows after ``end`` (a run killed after its checkpoint) and a cut line
                os.ftruncate(self.fd, self.end)
                self._cut = False
            while done < len(data):
                done += os.pwrite(self.fd, data[done:], self.end + done)
        except OSError as err:
            with contextlib.suppress(OSError):
                os.ftruncate(self.fd, self.end)
            raise OSError(err.errno, err.strerror, str(self.path)) from None
        self.end += len(data)
        self.header = keys

    def sync(self) -> None:
        if self.fd is not None:
            try:
                os.fsync(self.fd)
            except OSError as err:
                raise OSError(err.errno, err.strerror, str(self.path)) from None

    def close(self) -> None:
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None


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


def strict(x):
    """``x`` with every non-finite float as None: strict JSON, which has no NaN or Infinity."""
    if isinstance(x, dict):
        return {k: strict(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [strict(v) for v in x]
    if isinstance(x, float) and not np.isfinite(x):
        return None
    return x


def _write_json(path: Path, summary: dict) -> None:
    rundir.write_text(path, json.dumps(strict(summary), indent=2, allow_nan=False) + "\n")


class Recorder:
    """The record of a run of S = len(seeds) learners.

    out: the run's directory; seeds: (S,) the learners' seeds; n_rollouts: new roll-outs per update
    (the history's "rollouts" column); updates: the run's last update; snapshot_at: updates whose
    evaluation to keep (``TaskInfo.snapshots``; 0 and ``updates`` always); resume: a dict of
    :func:`pi2jax.files.checkpoint.load` to continue from, or None. A resumed record reads its rows
    before the checkpoint's next call from each learner's history.csv (:func:`read_history`;
    ValueError, one line, when one is missing, shorter or malformed), or takes them from a
    checkpoint of the first format, which held them.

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
        self._files = None  # (S,) _History once open_histories() is called
        self._ends = None  # (S,) (byte offset, header) of the rows read back from history.csv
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
            if "rows" in resume:  # a checkpoint of the first format holds its rows
                self.rows = [list(r[:self.start]) for r in per(resume["rows"])]
                if any(len(r) < self.start for r in self.rows):
                    raise ValueError(f"the checkpoint in {self.out} holds fewer rows than its "
                                     f"{self.start} updates")
            else:
                read = [read_history(d / "history.csv", self.start, n_rollouts) for d in self.dirs]
                self.rows = [rows for rows, _, _ in read]
                self._ends = [(end, header) for _, end, header in read]
                digests = resume.get("history_sha256")
                for d, want in zip(self.dirs, per(digests) if digests is not None else ()):
                    if want is not None and history_sha256(d / "history.csv", self.start) != want:
                        raise ValueError(f"{d / 'history.csv'} is not the history its checkpoint "
                                         f"wrote: its first {self.start} rows were edited")

    def make_dirs(self) -> None:
        """Create the directories of :attr:`dirs` (OSError when one cannot be)."""
        for d in self.dirs:
            d.mkdir(parents=True, exist_ok=True)

    def open_histories(self) -> None:
        """From now on append each row :meth:`record` makes to its learner's history.csv. A
        resumed record first cuts each file back to the rows it read (or, resumed from a checkpoint
        of the first format, writes the file from the checkpoint's rows). OSError naming the file
        when one cannot be written."""
        files = []
        for s, d in enumerate(self.dirs):
            path = d / "history.csv"
            if self._ends is not None:
                end, header = self._ends[s]
            elif self.rows[s]:
                write_history(path, self.rows[s])
                end, header = path.stat().st_size, list(self.rows[s][0])
            else:
                end, header = 0, None
            files.append(_History(path, header, end))
        self._files = files

    def close_histories(self) -> None:
        """Close the files :meth:`open_histories` opened (what was appended stays)."""
        for f in self._files or ():
            f.close()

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
            if self._files is not None:
                self._files[s].append(self.rows[s][-1])
        if u >= self.updates:
            return []
        self.n_failed = [int(x) for x in np.atleast_1d(metrics.n_failed)]
        self.skipped = [int(x) for x in np.atleast_1d(metrics.skipped)]
        return [int(s) for s in np.flatnonzero(self.skipped)]

    def wants_evaluation(self, u: int) -> bool:
        """Whether call u's evaluation is kept (a snapshot, or the last call's)."""
        return u in self.wanted or u == self.updates

    def evaluated(self, u: int, evaluation) -> None:
        """Keep what is wanted of call u's host evaluation (:class:`pi2jax.learner.iteration.Evaluation`,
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
        """The keywords of :func:`pi2jax.files.checkpoint.save` that the record gives: next_call,
        n_failed, skipped, snapshots (one learner's own, or lists of S when S > 1). No rows: they
        are in history.csv."""
        pick = (lambda x: x) if self.batched else (lambda x: x[0])
        return {"next_call": next_call, "n_failed": pick(self.n_failed),
                "skipped": pick(self.skipped), "snapshots": pick(self.snapshots)}

    def save_checkpoint(self, *, config: dict, state, key, next_call: int,
                        runtime: dict | None = None) -> Path:
        """Write ``out/checkpoint.npz`` (:func:`pi2jax.files.checkpoint.save`) of a host ``state`` and
        ``key`` before call ``next_call``, after making sure that every learner's history.csv
        holds the rows so far on disk (:meth:`write_histories`), so that a checkpoint never
        needs rows its history lacks."""
        self.write_histories()
        digests = [history_sha256(d / "history.csv", next_call) for d in self.dirs]
        return checkpoint.save(self.out, config=config, state=state, key=key, runtime=runtime,
                               history_sha256=digests if self.batched else digests[0],
                               **self.checkpoint_fields(next_call))

    def write_histories(self) -> None:
        """Each learner's ``history.csv`` on disk: the appended rows fsynced once
        :meth:`open_histories` was called, else every row written at once, atomically."""
        if self._files is not None:
            for f in self._files:
                f.sync()
            return
        for d, rows in zip(self.dirs, self.rows):
            if rows:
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
        """Write each learner's history.csv (:meth:`write_histories`), policy.npz (host theta
        {"traj": (D, B), "gain": (D, B_K)}, (S, ...) when S > 1, with the final evaluation) and
        summary.json, and with S > 1 the seeds' summary.json (:func:`seeds_summary`) in ``out``,
        each atomically. Returns the run's summary: the learner's, or the seeds' when S > 1."""
        from pi2jax.files import policy

        summaries = self.summaries(task, compile_s, updates_s)
        self.write_histories()
        for s, (d, summary) in enumerate(zip(self.dirs, summaries)):
            with rundir.atomic_path(d / "policy.npz", keep_suffix=True) as tmp:
                policy.save(tmp, task, self.learner(theta, s), self.learner(self.final, s),
                            task_ref=task_ref)
            _write_json(d / "summary.json", summary)
        if not self.batched:
            return summaries[0]
        summary = seeds_summary(self.seeds, summaries)
        _write_json(self.out / "summary.json", summary)
        return summary
