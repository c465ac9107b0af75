"""Checkpoints of a training run: the whole learner state, written atomically (temporary file, then rename).

A checkpoint holds what the next call of the iteration needs and what the run has produced so far:
the PI² state (theta, update count, elite roll-outs), the PRNG key, the index of the next call, the
failed-roll-out count of the last update, the history rows and the snapshots for the figures, and the
run's configuration (so that a resume with another task or setting is refused).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

FILE = "checkpoint.npz"
_ELITES = ("state_costs", "terminal_costs", "valid")  # stored as elite_<name>


def save(directory: Path, *, config: dict, state, key, next_call: int, n_failed, rows: list, snapshots, skipped=0) -> Path:
    """Write ``directory/checkpoint.npz`` atomically. state: a LearnerState (NumPy or JAX arrays; with a
    leading seed axis S for S learners); n_failed, rows: JSON-able (an int and a list of row dicts, or
    one per learner); skipped: like n_failed, whether the last update was skipped;
    snapshots: {update: {"q", "q_d", "kp", "sites", "qpos"}} (arrays), or a list of S of those."""
    arrays = {f"theta_{g}": np.asarray(v) for g, v in state.theta.items()}
    arrays |= {f"elite_samples_{g}": np.asarray(v) for g, v in state.elites.samples.items()}
    arrays |= {f"elite_{name}": np.asarray(getattr(state.elites, name)) for name in _ELITES}
    arrays["update"] = np.asarray(state.update)
    per_learner = isinstance(snapshots, list)
    for s, snaps in enumerate(snapshots if per_learner else [snapshots]):
        prefix = f"snap{s}_" if per_learner else "snap_"
        arrays |= {f"{prefix}{u}_{k}": np.asarray(v) for u, snap in snaps.items() for k, v in snap.items()}
    updates = [sorted(int(u) for u in snaps) for snaps in (snapshots if per_learner else [snapshots])]
    meta = {"config": config, "next_call": int(next_call), "n_failed": n_failed, "skipped": skipped, "rows": rows,
            "snapshots": updates if per_learner else updates[0], "per_learner": per_learner}
    path = Path(directory) / FILE
    tmp = path.with_suffix(".npz.tmp")
    with open(tmp, "wb") as f:
        np.savez(f, key=np.asarray(key), meta=np.array(json.dumps(meta)), **arrays)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)  # atomic on POSIX: a reader sees the old checkpoint or the new one, never half
    return path


def load(directory: Path) -> dict:
    """Read ``directory/checkpoint.npz``: {"config", "next_call", "n_failed", "rows", "snapshots", "key",
    "state": {"theta": {group: array}, "update": array, "elites": {"samples": {group: array},
    "state_costs", "terminal_costs", "valid": array}}}, as :func:`save` was given them. Raises ValueError (one line) when it is missing or unreadable."""
    path = Path(directory) / FILE
    if not path.is_file():
        raise ValueError(f"{directory} holds no checkpoint ({FILE})")
    try:
        with np.load(path) as z:
            data = {k: z[k] for k in z.files}
        meta = json.loads(str(data.pop("meta")))
    except Exception as err:  # a damaged file: say which, in one line
        raise ValueError(f"cannot read {path}: {type(err).__name__}") from None
    groups = sorted(k[len("theta_"):] for k in data if k.startswith("theta_"))
    elites = {"samples": {g: data[f"elite_samples_{g}"] for g in groups}}
    elites |= {name: data[f"elite_{name}"] for name in _ELITES}
    state = {"theta": {g: data[f"theta_{g}"] for g in groups}, "update": data["update"], "elites": elites}
    if meta.pop("per_learner", False):
        snapshots = [{u: _snapshot(data, f"snap{s}_{u}_") for u in ups}
                     for s, ups in enumerate(meta["snapshots"])]
    else:
        snapshots = {u: _snapshot(data, f"snap_{u}_") for u in meta["snapshots"]}
    meta.setdefault("skipped", 0)
    return {**meta, "snapshots": snapshots, "key": data["key"], "state": state}


def _snapshot(data: dict, prefix: str) -> dict:
    """One snapshot's arrays {field: array}: every key of data that starts with prefix (e.g.
    "snap_30_"), whatever fields it was saved with (checkpoints before "qpos" lack it)."""
    return {k[len(prefix):]: v for k, v in data.items() if k.startswith(prefix)}
