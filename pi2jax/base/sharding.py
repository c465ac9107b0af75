"""Split the K roll-outs of an iteration over local devices (on a CPU: one JAX device per core).

MJX on one CPU device uses about 1.3 cores; with ``jax_num_cpu_devices`` set to the core count
(``pi2jax.configure_cpu()`` does, before JAX starts) and the roll-outs split with ``shard_map``, the
roll-outs of an iteration run on all cores. The model and the policy are replicated.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, PartitionSpec

AXIS = "rollouts"


def rollout_mesh(n_rollouts: int | None = None, devices=None) -> Mesh | None:
    """A 1-D mesh over ``devices`` (default: the local ones), at most ``n_rollouts`` of them (more
    would only simulate padding); None when that leaves one device."""
    devices = list(jax.local_devices() if devices is None else devices)
    if n_rollouts is not None:
        devices = devices[:max(1, n_rollouts)]
    return Mesh(np.array(devices), (AXIS,)) if len(devices) > 1 else None


def shard_rollouts(batch_fn, mesh: Mesh):
    """``batch_fn(task, samples)`` (vmapped over samples' leading axis K) split over ``mesh``.

    K need not divide by the device count: the last sample is repeated to fill and its copies are
    dropped. Every output has the leading axis K."""
    n_dev = mesh.shape[AXIS]
    # check_vma=False: shard_map's replication check rejects MJX's step; nothing here
    # communicates across devices, so there is nothing for it to check
    sharded = jax.shard_map(batch_fn, mesh=mesh, in_specs=(PartitionSpec(), PartitionSpec(AXIS)),
                            out_specs=PartitionSpec(AXIS), check_vma=False)

    def run(task, samples):
        k = jax.tree.leaves(samples)[0].shape[0]
        pad = (-k) % n_dev
        if pad:
            samples = jax.tree.map(lambda x: jnp.concatenate([x, jnp.repeat(x[-1:], pad, axis=0)]), samples)
        out = sharded(task, samples)
        return jax.tree.map(lambda x: x[:k], out) if pad else out

    return run
