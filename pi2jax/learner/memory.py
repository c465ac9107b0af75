"""What a run's roll-outs need in memory, and a refusal before compiling when this machine lacks it.

An iteration holds, per roll-out, its plan (Eq. 14, Eqs. 20-22: four (N, D) arrays), its record
(:class:`pi2jax.physics.rollout.Record`) and its per-step costs, for K new roll-outs plus the
evaluation, for every learner. :func:`iteration_bytes` estimates that (float32, with a factor for
XLA's temporaries), and :func:`check_fits` refuses, in one line, a run that could not fit in the
machine's memory, before anything is compiled or written (a ``--rollouts 100000000`` would
otherwise end in an out-of-memory error after start-up). What grows with the updates is counted
too: the history rows the recorder keeps (one per learner and update) and the snapshots of the
noiseless roll-out kept for the figures (``TaskInfo.snapshots``), so that ``--updates 10**12``
is refused at start rather than running out of memory days later.
"""

from __future__ import annotations

import os

from pi2jax.learner.task import snapshot_updates

TEMPORARIES = 3  # XLA's copies and temporaries, over the arrays an iteration returns
BYTES = 4  # float32
ROW_BYTES = 2048  # one history row in Python (pi2jax.files.recorder.row): a dict of ~10 numbers


def rollout_floats(task) -> int:
    """Numbers one roll-out holds over its N steps: plan, record and per-step costs."""
    spec = task.spec
    n, d = spec.dmp.n_steps, spec.dmp.n_dofs
    model = task.model
    record = 4 * d + int(model.nq) + int(model.nv) + 3 * len(spec.wiring.site_ids)
    return n * (4 * d + record + 8)


def iteration_bytes(task, n_seeds: int = 1) -> int:
    """Estimated bytes of one iteration's roll-outs: (K + 1) roll-outs per learner."""
    rows = task.spec.n_rollouts * task.spec.n_models + 1
    return TEMPORARIES * BYTES * rows * n_seeds * rollout_floats(task)


def snapshot_floats(task) -> int:
    """Numbers one kept snapshot holds (:func:`pi2jax.files.recorder.snapshot`): q, q_d, kp
    (N, D), sites (N, n_sites, 3), qpos (N, nq)."""
    spec = task.spec
    n, d = spec.dmp.n_steps, spec.dmp.n_dofs
    return n * (3 * d + 3 * len(spec.wiring.site_ids) + int(task.model.nq))


def run_bytes(task, n_seeds: int = 1, updates: int = 0) -> int:
    """Estimated bytes of a run of ``updates`` updates: one iteration (:func:`iteration_bytes`),
    the history rows kept ((U + 1) per learner) and the snapshots kept (at most one per wanted
    update in U, plus the first and last)."""
    kept = len(snapshot_updates(task.info.snapshots, updates))
    return (iteration_bytes(task, n_seeds)
            + n_seeds * (updates + 1) * ROW_BYTES
            + n_seeds * kept * BYTES * snapshot_floats(task))


def machine_bytes() -> int | None:
    """This machine's physical memory in bytes (None where the system does not say)."""
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return None


def _size(x: float) -> str:
    for unit, scale in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6)):
        if x >= scale:
            return f"{x / scale:.1f} {unit}"
    return f"{x:.0f} B"


def check_fits(task, n_seeds: int = 1, available: int | None = None, updates: int = 0) -> None:
    """ValueError (one line) when ``updates`` updates of ``n_seeds`` learners of ``task`` need
    more than ``available`` bytes (default: this machine's memory): one iteration's roll-outs,
    or what the run keeps of every update."""
    available = machine_bytes() if available is None else available
    if available is None:
        return
    need = iteration_bytes(task, n_seeds)
    if need > available:
        k = task.spec.n_rollouts
        raise ValueError(f"{k} roll-outs per update x {n_seeds} learner(s) of {task.spec.dmp.n_steps} "
                         f"steps need about {_size(need)} of memory, more than this machine's "
                         f"{_size(available)}: use fewer roll-outs or learners")
    need = run_bytes(task, n_seeds, updates)
    if need > available:
        raise ValueError(f"{updates} updates x {n_seeds} learner(s) keep about {_size(need)} of "
                         f"history and snapshots in memory, more than this machine's "
                         f"{_size(available)}: use fewer updates or learners")
