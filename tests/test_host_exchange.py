"""The training loop's per-update exchange (pi2jax/host_exchange.py): in one process a copy; over
two processes of two devices each (a real distributed runtime on loopback), every process gets
every array whole, and process 0's flag, a second exchange in the same runtime too, and a call's
keys are gone from the store by the next call."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_one_process_copies_the_tree_and_keeps_the_flag():
    import jax.numpy as jnp

    from pi2jax import distributed

    exchange = distributed.host_exchange()
    tree = {"a": jnp.arange(3.0), "b": (jnp.array(True),)}
    got, flag = exchange(tree, True)
    assert isinstance(got["a"], np.ndarray) and np.array_equal(got["a"], [0.0, 1.0, 2.0])
    assert bool(got["b"][0]) and flag is True and exchange(tree, False)[1] is False


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_two_processes_get_every_array_whole_and_process_0s_flag():
    import os

    port = _free_port()
    env = dict(os.environ, JAX_NUM_CPU_DEVICES="2",
               PYTHONPATH=os.pathsep.join([str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])]))
    procs = [subprocess.Popen([sys.executable, str(ROOT / "tests" / "exchange_peer.py"), str(port), str(i)],
                              cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for i in (0, 1)]
    outs = [p.communicate(timeout=300) for p in procs]
    for p, (_, err) in zip(procs, outs):
        assert p.returncode == 0, err[-2000:]
    results = [json.loads(out.strip().splitlines()[-1]) for out, _ in outs]
    for r in results:
        assert [c["right"] for c in r["calls"]] == [True] * 5, r
        assert [c["flag"] for c in r["calls"]] == [False, True, False, False, True], r
    # two exchanges, keys of their own; process 0 deleted a call's keys at the next call, after
    # it put that call's whole arrays (process 1 may look before that delete)
    assert results[0]["left"] == {"0": ["2"], "1": ["1"]}, results
    assert set(results[1]["left"]["0"]) <= {"2"} and set(results[1]["left"]["1"]) <= {"0", "1"}, results
