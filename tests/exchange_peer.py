"""One process of tests/test_host_exchange.py's two: ``python tests/exchange_peer.py PORT ID``.
Exchanges trees whose arrays are split over the 4 devices of 2 processes (2 each), three calls of
one exchange then two of a second, and prints one JSON line: per call, whether every array came
back whole and right, and process 0's flag; the calls whose keys are left in the store."""

from __future__ import annotations

import json
import sys

from pi2jax import distributed
from pi2jax.base import runtime


def main(port: int, process_id: int) -> None:
    runtime.configure_cpu()
    distributed.initialize(distributed.Setup(f"127.0.0.1:{port}", 2, process_id, 60), "exchange_peer")
    import jax
    import numpy as np
    from jax.sharding import Mesh, NamedSharding, PartitionSpec
    from jax._src import distributed as jd

    mesh = Mesh(np.array(jax.devices()), ("d",))
    split, whole = NamedSharding(mesh, PartitionSpec("d")), NamedSharding(mesh, PartitionSpec())
    calls = []
    for exchange, n_calls in ((distributed.host_exchange(), 3), (distributed.host_exchange(), 2)):
        for n in range(n_calls):
            want = {"x": np.arange(24, dtype=np.float32).reshape(8, 3) + 100 * n + 1000 * len(calls),
                    "b": np.arange(8) % (n + 2) == 0, "r": np.array([n, 1, 2], np.int32),
                    "h": np.float64(n)}

            def on(value, sharding):
                return jax.make_array_from_callback(value.shape, sharding, lambda index: value[index])

            tree = {"x": on(want["x"], split), "b": on(want["b"], split), "r": on(want["r"], whole),
                    "h": want["h"]}
            flag = n == 1 if process_id == 0 else True  # process 0's flag wins
            got, agreed = exchange(tree, flag)
            calls.append({"right": all(np.array_equal(got[k], want[k])
                                       and np.asarray(got[k]).dtype == np.asarray(want[k]).dtype
                                       for k in want), "flag": agreed})
    # {exchange: its calls whose keys are still in the store}
    left: dict = {}
    for k, _ in jd.global_state.client.key_value_dir_get_bytes("pi2jax/update/"):
        left.setdefault(k.split("/")[2], set()).add(k.split("/")[3])
    print(json.dumps({"process": process_id, "calls": calls,
                      "left": {e: sorted(c) for e, c in left.items()}}), flush=True)
    distributed.barrier("done")
    distributed.finish(0)


if __name__ == "__main__":
    main(int(sys.argv[1]), int(sys.argv[2]))
