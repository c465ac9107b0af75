"""Checkpoints of a training run: what the next call of the iteration needs, written atomically.

A checkpoint (``DIR/checkpoint.npz``, an uncompressed ``np.savez`` archive) holds the learner
state (any pytree of arrays: theta, update count, elite roll-outs, best sample, the method's own
state), each leaf a member named by its tree path (``theta_traj``, ``elite_samples_gain``,
``method_state_covariance_traj``: the path's parts joined by ``_``, ``elites`` written ``elite``),
with the paths themselves in the meta; the PRNG key, the index of the next call, the
failed-roll-out count and skip flag of the last update, the snapshots kept for the figures, the
run's configuration (so that a resume with another task or setting is refused) and what the run
ran on (JAX device count, x64, versions), in member ``meta`` (JSON). The history is not in it: it
is the run's ``history.csv``, appended as the run goes (:mod:`pi2jax.files.recorder`). Checkpoints
written before that (their meta holds "rows") still load, with their rows.

:func:`load` trusts nothing in the file: it checks the members' names, the dtypes, shapes and sizes
their headers declare against their stored sizes (and against the shapes the caller expects) before
reading any data, reads with ``allow_pickle=False``, and refuses non-finite parameters.
"""

from __future__ import annotations

import json
import os
import re
import zipfile
from pathlib import Path

import jax
import numpy as np

from pi2jax.base.tree_paths import path_parts
from pi2jax.base import safe_paths
from pi2jax.files import npy_entries, rundir

FILE = "checkpoint.npz"
FORMAT = 3  # meta "format"; a checkpoint without one is of the first format (its meta holds "rows")
_SHORT = {"elites": "elite"}  # path parts written shorter in member names
_STATE_DTYPES = ("<f4", "<f8", "<i4", "<i8", "<u4", "|b1")  # what a state's leaves may be
SNAPSHOT_FIELDS = ("q", "q_d", "kp", "sites", "qpos")
REQUIRED_SNAPSHOT_FIELDS = ("q", "q_d", "kp", "sites")  # checkpoints before "qpos" lack it
MAX_META_BYTES = 64 << 20  # the JSON meta (a checkpoint of the first format holds every history row)
MAX_MEMBER_BYTES = 1 << 30  # any other member whose shape the caller did not give
MAX_BYTES = 8 * safe_paths.GiB  # a whole checkpoint file
_NAME = re.compile(r"^[A-Za-z0-9_]+\.npy$")


def save(directory: Path, *, config: dict, state, key, next_call: int, n_failed, snapshots,
         skipped=0, runtime: dict | None = None, rows=None, history_sha256=None) -> Path:
    """Write ``directory/checkpoint.npz`` atomically (a unique temporary file, fsync, rename).

    state: a LearnerState (NumPy or JAX arrays; with a leading seed axis S for S learners);
    key: (2,) or (S, 2); n_failed, skipped: ints, or lists of S ints (the last update's failed
    roll-outs and whether it was skipped); snapshots: {update: {"q", "q_d", "kp", "sites", "qpos"}}
    (arrays), or a list of S of those; runtime: what the run ran on (JSON-able), checked on
    resume; rows: not stored (the history is the run's history.csv), accepted for older callers;
    history_sha256: the SHA-256 (hex) of each learner's history.csv up to next_call (a str, or a
    list of S), which a resume compares with the file (None: not kept, as in older checkpoints)."""
    del rows
    paths = state_paths(state)
    arrays = {name: np.asarray(leaf) for name, leaf in zip(paths, jax.tree.leaves(state))}
    per_learner = isinstance(snapshots, list)
    for s, snaps in enumerate(snapshots if per_learner else [snapshots]):
        prefix = f"snap{s}_" if per_learner else "snap_"
        arrays |= {f"{prefix}{u}_{k}": np.asarray(v) for u, snap in snaps.items() for k, v in snap.items()}
    updates = [sorted(int(u) for u in snaps) for snaps in (snapshots if per_learner else [snapshots])]
    meta = {"format": FORMAT, "config": config, "next_call": int(next_call), "n_failed": n_failed,
            "skipped": skipped, "snapshots": updates if per_learner else updates[0],
            "per_learner": per_learner, "runtime": runtime, "history_sha256": history_sha256,
            "state": [[name, list(parts), arrays[name].dtype.str] for name, parts in paths.items()]}
    path = Path(directory) / FILE
    with rundir.atomic_file(path) as f:  # a reader sees the old checkpoint or the new one, never half
        np.savez(f, key=np.asarray(key), meta=np.array(json.dumps(meta)), **arrays)
    return path


def state_paths(state) -> dict[str, tuple[str, ...]]:
    """{member name: the leaf's tree path as text parts}, in ``jax.tree.leaves`` order, of a state
    pytree (NamedTuples, dicts, tuples of arrays; None leaves have no member). ValueError when a
    part is not a plain name or two paths give one member name."""
    out = {}
    for path, _ in jax.tree_util.tree_flatten_with_path(state)[0]:
        parts = path_parts(path)
        name = "_".join(_SHORT.get(p, p) for p in parts)
        plain = all(p and p.isascii() and p.replace("_", "").isalnum() for p in parts)
        if not plain or name in out:
            raise ValueError(f"the state's leaf {jax.tree_util.keystr(path)} has no member name "
                             "of its own in a checkpoint")
        out[name] = parts
    return out


def restore(template, arrays: dict):
    """The checkpoint's state (``load(...)["arrays"]``) as a pytree of ``template``'s type (e.g. a
    fresh LearnerState of the same task and method), leaf by leaf by member name."""
    names = list(state_paths(template))
    return jax.tree.unflatten(jax.tree.structure(template), [arrays[n] for n in names])


class _Archive:
    """The members of a checkpoint, checked from their headers alone: {name: npy_entries.Entry}."""

    def __init__(self, path: Path):
        self.path = path
        self.zip = zipfile.ZipFile(path)
        self.members: dict[str, npy_entries.Entry] = {}
        infos = self.zip.infolist()
        if len(infos) > 100_000:
            raise ValueError(f"{path} has {len(infos)} members")
        for info in infos:
            if not _NAME.match(info.filename) or info.filename[:-4] in self.members:
                raise ValueError(f"{path} has an unexpected member {info.filename!r}")
            name = info.filename[:-4]
            try:
                entry = npy_entries.read_header(self.zip, info)
            except npy_entries.EntryError as err:
                raise ValueError(f"{path}: member {name} {err}") from None
            if entry.dtype.kind not in "biufU":
                raise ValueError(f"{path}: member {name} has dtype {entry.dtype}, not a plain number array")
            self.members[name] = entry

    def read(self, name: str) -> np.ndarray:
        with self.zip.open(f"{name}.npy") as f:
            return np.lib.format.read_array(f, allow_pickle=False)

    def bytes_of(self, name: str) -> int:
        return self.members[name].nbytes

    def close(self):
        self.zip.close()


def _open(directory) -> _Archive:
    path = Path(directory) / FILE
    if not os.path.lexists(path):
        raise ValueError(f"{directory} holds no checkpoint ({FILE})")
    safe_paths.check_readable(path, MAX_BYTES)  # no device, FIFO or directory: nothing opened
    try:
        return _Archive(path)
    except ValueError:
        raise
    except Exception as err:  # not a zip file, a truncated one, a damaged header: one line
        raise ValueError(f"cannot read {path}: {type(err).__name__}") from None


def _meta(archive: _Archive) -> dict:
    path = archive.path
    if "meta" not in archive.members:
        raise ValueError(f"{path} lacks its meta member")
    shape, dtype = archive.members["meta"].shape, archive.members["meta"].dtype
    if shape != () or dtype.kind != "U" or archive.bytes_of("meta") > MAX_META_BYTES:
        raise ValueError(f"{path}: member meta is not a JSON string of at most "
                         f"{MAX_META_BYTES >> 20} MiB")
    try:
        meta = json.loads(str(archive.read("meta")))
    except Exception as err:
        raise ValueError(f"{path}: its meta is not readable JSON ({type(err).__name__})") from None
    if not isinstance(meta, dict):
        raise ValueError(f"{path}: its meta is not a JSON object")
    _check_meta(meta, path)
    return meta


def _is_int(x) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def _ints(v) -> bool:
    """An int, or a list of them (one per learner)."""
    return _is_int(v) or (isinstance(v, list) and all(_is_int(x) for x in v))


def _check_meta(meta: dict, path) -> None:
    """One-line ValueError for a meta with missing fields or fields of the wrong type."""
    per_learner = meta.get("per_learner", False)
    checks = {
        "config": lambda v: isinstance(v, dict),
        "next_call": lambda v: _is_int(v) and v >= 0,
        "per_learner": lambda v: isinstance(v, bool),
        "snapshots": lambda v: isinstance(v, list) and all(
            isinstance(x, list) and all(_is_int(u) and u >= 0 for u in x) if per_learner
            else _is_int(x) and x >= 0 for x in v),
        "n_failed": _ints,
    }
    for field, ok in checks.items():
        if field == "per_learner" and field not in meta:
            continue
        if field not in meta:
            raise ValueError(f"{path} lacks the field {field!r}")
        if not ok(meta[field]):
            raise ValueError(f"{path}: field {field!r} is not what a checkpoint holds: "
                             f"{str(meta[field])[:60]!r}")
    if not _ints(meta.get("skipped", 0)):
        raise ValueError(f"{path}: field 'skipped' is not what a checkpoint holds")
    if "rows" in meta and not (isinstance(meta["rows"], list)):
        raise ValueError(f"{path}: field 'rows' is not a list")
    if meta.get("runtime") is not None and not isinstance(meta["runtime"], dict):
        raise ValueError(f"{path}: field 'runtime' is not a JSON object")
    digest = meta.get("history_sha256")
    hexes = digest if isinstance(digest, list) else [digest]
    if digest is not None and not all(isinstance(h, str) and re.fullmatch(r"[0-9a-f]{64}", h)
                                      for h in hexes):
        raise ValueError(f"{path}: field 'history_sha256' is not what a checkpoint holds")


def read_meta(directory) -> dict:
    """The meta of ``directory/checkpoint.npz`` (config, next_call, n_failed, skipped, snapshots,
    per_learner, runtime, and rows in a checkpoint of the first format), every member's header
    checked, no array read. Raises ValueError (one line) when it is missing, unreadable or
    malformed."""
    archive = _open(directory)
    try:
        return _meta(archive)
    finally:
        archive.close()


def expected_members(state, key) -> dict:
    """{member name: (shape, dtype)} of a checkpoint of ``state`` (a state pytree of NumPy or JAX
    arrays, or of anything with their ``shape`` and ``dtype``) and ``key``: what :func:`load`
    checks a checkpoint against."""
    leaves = jax.tree.leaves(state)
    out = {name: (tuple(x.shape), np.dtype(x.dtype)) for name, x in zip(state_paths(state), leaves)}
    return out | {"key": (tuple(key.shape), np.dtype(key.dtype))}


def load(directory: Path, expect: dict | None = None, snapshot_shapes: dict | None = None) -> dict:
    """Read ``directory/checkpoint.npz``: {"config", "next_call", "n_failed", "skipped",
    "snapshots", "runtime", "key", "arrays": {member: array} the state's leaves (:func:`restore`
    makes the state of them), "state": the same as nested dicts by tree path ({"theta": {group:
    array}, "update": array, "elites": {...}, ...})}, and "rows" in a checkpoint of the first
    format.

    expect: {member: (shape, dtype)} (:func:`expected_members`) that the state's and key's members
    must match exactly; snapshot_shapes: {field: shape, None for any length} that each snapshot's
    arrays must match. Everything is checked before any array is read. Raises ValueError (one
    line) when the file is missing, unreadable, malformed, of another shape, or holds non-finite
    parameters or elite costs."""
    archive = _open(directory)
    try:
        return _load(archive, expect, snapshot_shapes)
    except ValueError:
        raise
    except Exception as err:  # a damaged member found while reading it: one line
        raise ValueError(f"cannot read {archive.path}: {type(err).__name__}") from None
    finally:
        archive.close()


def _load(archive: _Archive, expect, snapshot_shapes) -> dict:
    path, members = archive.path, archive.members
    meta = _meta(archive)
    per_learner = meta.pop("per_learner", False)
    paths = _paths(meta, expect, path)
    dtypes = {e[0]: np.dtype(e[2]) for e in meta.get("state", [])}  # as saved
    names = set(paths) | {"key", "meta"}
    snaps = [(f"snap{s}_", ups) for s, ups in enumerate(meta["snapshots"])] if per_learner \
        else [("snap_", meta["snapshots"])]
    snap_members = {k for k in members if k.startswith("snap")}
    for prefix, ups in snaps:
        for u in ups:
            fields = [k for k in snap_members if k.startswith(f"{prefix}{u}_")
                      and k[len(f"{prefix}{u}_"):] in SNAPSHOT_FIELDS]
            names |= set(fields) | {f"{prefix}{u}_{f}" for f in REQUIRED_SNAPSHOT_FIELDS}
    missing = sorted(names - set(members))
    if not paths or missing:
        raise ValueError(f"{path} lacks member {(missing or ['theta_*'])[0]}")
    extra = sorted(set(members) - names)
    if extra:
        raise ValueError(f"{path} has an unexpected member {extra[0]!r}")
    for name in names - {"meta"}:
        shape, dtype = members[name].shape, members[name].dtype
        kinds = "u" if name == "key" else "fiub" if name in paths else "f"
        if expect is not None and name in expect:
            kinds = np.dtype(expect[name][1]).kind
        if dtype.kind not in kinds or (name in dtypes and dtype != dtypes[name]):
            raise ValueError(f"{path}: member {name} has dtype {dtype}, which a checkpoint does "
                             "not hold")
        if expect is not None and name in expect and (shape, dtype) != tuple(expect[name]):
            want = expect[name]
            raise ValueError(f"{path}: member {name} is {dtype}{list(shape)}, this task's run needs "
                             f"{np.dtype(want[1])}{list(want[0])}; the checkpoint does not fit the "
                             "task as configured")
        if name.startswith("snap") and snapshot_shapes is not None:
            by_length = sorted(SNAPSHOT_FIELDS, key=len, reverse=True)  # "q_d" before "q"
            field = next(f for f in by_length if name.endswith("_" + f))
            want = snapshot_shapes.get(field)
            if want is not None and (len(want) != len(shape) or any(
                    w is not None and w != n for w, n in zip(want, shape))):
                raise ValueError(f"{path}: snapshot member {name} has shape {list(shape)}, "
                                 f"not {list(want)}")
        limit = MAX_MEMBER_BYTES if expect is None or name not in expect else archive.bytes_of(name)
        if archive.bytes_of(name) > limit:
            raise ValueError(f"{path}: member {name} is larger ({archive.bytes_of(name)} bytes) "
                             "than a checkpoint's")
    if expect is not None:
        unknown = sorted(k for k in expect if k not in members)
        if unknown:
            raise ValueError(f"{path} lacks member {unknown[0]}; the checkpoint does not fit the "
                             "task as configured")
    data = {k: archive.read(k) for k in sorted(names - {"meta"})}
    _check_values(data, paths, path)
    state_arrays = {name: data[name] for name in paths}
    snapshots = [{u: _snapshot(data, f"{prefix}{u}_") for u in ups} for prefix, ups in snaps]
    meta.setdefault("skipped", [0] * len(meta["n_failed"]) if isinstance(meta["n_failed"], list) else 0)
    meta.setdefault("runtime", None)
    meta.setdefault("history_sha256", None)
    meta.pop("format", None)
    meta.pop("state", None)
    return {**meta, "snapshots": snapshots if per_learner else snapshots[0], "key": data["key"],
            "arrays": state_arrays, "state": _nested(state_arrays, paths)}


def _paths(meta: dict, expect, path) -> dict:
    """{member: path parts} of the checkpoint's state: from its meta, or (a checkpoint before
    the meta kept them) from the members ``expect`` names."""
    if "state" in meta:
        entries = meta["state"]
        ok = isinstance(entries, list) and all(
            isinstance(e, list) and len(e) == 3 and isinstance(e[0], str) and isinstance(e[1], list)
            and e[1] and all(isinstance(p, str) for p in e[1]) and e[2] in _STATE_DTYPES
            for e in entries)
        if not ok or len({e[0] for e in entries}) != len(entries):
            raise ValueError(f"{path}: field 'state' is not what a checkpoint holds")
        return {e[0]: tuple(e[1]) for e in entries}
    if expect is None:
        raise ValueError(f"{path} does not list the members of its state (an earlier format); "
                         "resume the run to read it")
    return {name: (name,) for name in expect if name != "key"}


def _check_values(data: dict, paths: dict, path) -> None:
    """Refuse state values a run cannot go on from: theta and the filled elite slots (``elite_valid``)
    must be finite; any other float member (the best cost, +inf before a roll-out is seen; a
    method's own state) must not be NaN."""
    valid = data.get("elite_valid")
    for name, parts in paths.items():
        x = data[name]
        if x.dtype.kind != "f":
            continue
        if parts[0] == "elites" and valid is not None:
            if x.shape[:valid.ndim] != valid.shape:
                raise ValueError(f"{path}: member {name} has shape {list(x.shape)}, which does not "
                                 f"fit elite_valid {list(valid.shape)}")
            if not np.all(np.isfinite(x[valid.astype(bool)])):
                raise ValueError(f"{path} holds non-finite values in {name} of a valid elite; it "
                                 "cannot be resumed")
            continue
        if parts[0] == "theta" and not np.all(np.isfinite(x)):
            raise ValueError(f"{path} holds non-finite parameters ({name}); it cannot be resumed")
        if np.any(np.isnan(x)):
            raise ValueError(f"{path} holds NaN values ({name}); it cannot be resumed")


def _nested(arrays: dict, paths: dict) -> dict:
    """The state's arrays as nested dicts by path part."""
    out: dict = {}
    for name, parts in paths.items():
        node = out
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node[parts[-1]] = arrays[name]
    return out


def _snapshot(data: dict, prefix: str) -> dict:
    """One snapshot's arrays {field: array}: every key of data that starts with prefix (e.g.
    "snap_30_"), whatever fields it was saved with (checkpoints before "qpos" lack it)."""
    return {k[len(prefix):]: v for k, v in data.items() if k.startswith(prefix)}
