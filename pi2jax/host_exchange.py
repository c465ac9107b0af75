"""The training loop's per-update exchange between processes, outside the devices' stream.

With S learners split over several processes, each update's costs live on the processes that
computed them, and every process needs all of them (the history; process 0 writes it) and process
0's stop flag (all stop after the same update). A collective for that would be queued on each
device between two updates: the next update could not start before it, and every process would wait
there for the slowest at every update (docs/cluster.md, the parts of an update: 54.9 ms against
27.2 ms for the iteration alone, 2 processes at 8 seeds). Here the values go through the
distributed runtime's key-value store instead: each process but 0 puts the parts of the arrays that
process 0 lacks under the update's key, process 0 reads them, puts back the whole and its flag, and
each process reads that. No device takes part, so a process may start its next update before the
exchange, and the processes need only be within one update of each other.

A process that stops answering during the wait is the watchdog's (:mod:`pi2jax.distributed`):
the wait itself has no deadline, since an update may take longer than any fixed one.
"""

from __future__ import annotations

import numpy as np

_PREFIX = "pi2jax/update/"
_WAIT_MS = 1000  # one blocking read of the store; a timed-out read is retried
# what the store's client says when its server (process 0) cannot be reached
_GONE = ("UNAVAILABLE", "CANCELLED", "ABORTED", "Connection reset", "Socket closed")
_made = [0]  # exchanges made in this process: every process makes them in the same order


class LostCoordinator(RuntimeError):
    """The key-value store failed during the exchange (process 0, which serves it, is gone)."""


class HostExchange:
    """``exchange(tree, flag) -> (NumPy tree, process 0's flag)``, once per update on every process,
    in the same order: ``tree`` is arrays a call returned (split over the processes or not), the
    result the whole of each on every process. In one process, ``(jax.device_get(tree), flag)``.

    process_id, num_processes: this run's (None: one process); client: the distributed runtime's
    (``jax._src.distributed.global_state.client``). Each exchange object has keys of its own (the
    processes make them in the same order); a call's keys are deleted at the next call, the last
    call's stay until the runtime ends.
    """

    def __init__(self, process_id: int | None = None, num_processes: int | None = None, client=None):
        self.process_id, self.num_processes, self.client = process_id, num_processes, client
        self.calls = 0
        self._layouts: dict = {}
        self._prefix = f"{_PREFIX}{_made[0]}/"
        _made[0] += client is not None

    def __call__(self, tree, flag: bool):
        import jax

        if self.client is None or self.num_processes == 1:
            return jax.device_get(tree), bool(flag)
        leaves, treedef = jax.tree.flatten(tree)
        layouts = self._layout(leaves)
        n, self.calls = self.calls, self.calls + 1
        here = f"{self._prefix}{n}/"
        if self.process_id != 0:
            self._put(f"{here}part/{self.process_id}", _local_parts(leaves, layouts, self.process_id))
            whole = self._get(f"{here}all")
            flag, host = bool(whole[0]), _unpack(leaves, whole[1:])
        else:
            host = [_own(a) for a in leaves]
            for p in range(1, self.num_processes):
                _fill(host, layouts, p, self._get(f"{here}part/{p}"))
            self._put(f"{here}all", bytes([bool(flag)]) + b"".join(h.tobytes() for h in host))
            if n > 0:  # every process has put its part of n, so has read all of n - 1
                self._delete(f"{self._prefix}{n - 1}/")
        return treedef.unflatten(host), bool(flag)

    def _layout(self, leaves) -> list[dict]:
        key = tuple((getattr(a, "sharding", None), np.shape(a)) for a in leaves)
        if key not in self._layouts:
            self._layouts[key] = [_missing_on_0(a) for a in leaves]
        return self._layouts[key]

    def _put(self, key: str, value: bytes) -> None:
        try:
            self.client.key_value_set_bytes(key, value)
        except Exception as err:
            raise _lost(err) from None

    def _get(self, key: str) -> bytes:
        while True:
            try:
                return self.client.blocking_key_value_get_bytes(key, _WAIT_MS)
            except Exception as err:
                if "DEADLINE_EXCEEDED" not in str(err):
                    raise _lost(err) from None

    def _delete(self, key: str) -> None:
        try:
            self.client.key_value_delete(key)
        except Exception as err:
            raise _lost(err) from None


def _lost(err: BaseException) -> BaseException:
    """:class:`LostCoordinator` for an error that says the store cannot be reached; any other
    error (a bug here) as it is."""
    return LostCoordinator(_first_line(err)) if any(w in str(err) for w in _GONE) else err


def _first_line(err: BaseException) -> str:
    text = str(err).strip().splitlines()
    return text[0] if text else type(err).__name__


def _span(index, shape) -> tuple:
    return tuple(s.indices(d)[:2] for s, d in zip(index, shape))


def _missing_on_0(a) -> dict:
    """{process: [index, ...]}: the parts of ``a`` no device of process 0 holds, each from the
    first device (by id) that holds it; {} for an array every process holds whole."""
    import jax

    if not isinstance(a, jax.Array) or a.is_fully_addressable or a.is_fully_replicated:
        return {}
    held, owner = set(), {}
    for d, index in sorted(a.sharding.devices_indices_map(a.shape).items(), key=lambda kv: kv[0].id):
        span = _span(index, a.shape)
        if d.process_index == 0:
            held.add(span)
        elif span not in owner:
            owner[span] = (d.process_index, index)
    missing: dict = {}
    for span, (p, index) in owner.items():
        if span not in held:
            missing.setdefault(p, []).append(index)
    return missing


def _own(a) -> np.ndarray:
    """``a`` on process 0's host: its own parts filled in, the rest to come."""
    import jax

    if not isinstance(a, jax.Array) or a.is_fully_addressable:
        return np.asarray(a)
    if a.is_fully_replicated:
        return np.asarray(a.addressable_data(0))
    host = np.empty(a.shape, a.dtype)
    for shard in a.addressable_shards:
        host[shard.index] = np.asarray(shard.data)
    return host


def _local_parts(leaves, layouts, process: int) -> bytes:
    """The bytes of this process's parts that process 0 lacks, leaf by leaf, in the layouts' order."""
    out = []
    for a, layout in zip(leaves, layouts):
        if process not in layout:
            continue
        mine = {_span(s.index, a.shape): s for s in a.addressable_shards}
        out.extend(np.ascontiguousarray(mine[_span(index, a.shape)].data).tobytes()
                   for index in layout[process])
    return b"".join(out)


def _fill(host, layouts, process: int, data: bytes) -> None:
    """Process 0: copy ``process``'s parts (:func:`_local_parts`) into the host arrays."""
    at = 0
    for h, layout in zip(host, layouts):
        for index in layout.get(process, ()):
            part = h[index]
            part[...] = np.frombuffer(data, h.dtype, part.size, at).reshape(part.shape)
            at += part.nbytes
    if at != len(data):
        raise ValueError(f"process {process} sent {len(data)} bytes of parts, not {at}")


def _unpack(leaves, data: bytes) -> list[np.ndarray]:
    """The whole arrays from process 0's bytes, in ``leaves``' shapes and dtypes."""
    out, at = [], 0
    for a in leaves:
        dtype = np.dtype(a.dtype) if hasattr(a, "dtype") else np.asarray(a).dtype  # a number too
        shape = np.shape(a)
        size = int(np.prod(shape, dtype=np.int64))
        out.append(np.frombuffer(data, dtype, size, at).reshape(shape).copy())
        at += size * dtype.itemsize
    if at != len(data):
        raise ValueError(f"process 0 sent {len(data)} bytes, not {at}")
    return out
