"""pi2jax.files.recorder from synthetic host metrics (no training, no compilation): history rows, the
snapshots kept, summaries of one and of several learners, checkpoint content and resume."""

import csv
import json
from types import SimpleNamespace
from typing import NamedTuple

import numpy as np
import pytest

from pi2jax.files import checkpoint
from pi2jax.files import recorder as rc

N, D, NQ = 6, 2, 3


class Metrics(NamedTuple):
    cost: np.ndarray
    components: dict
    n_failed: np.ndarray
    skipped: np.ndarray


class Plan(NamedTuple):
    q_d: np.ndarray
    qd_d: np.ndarray
    kp: np.ndarray
    kd: np.ndarray


class Record(NamedTuple):
    q: np.ndarray
    qpos: np.ndarray
    sites: np.ndarray


class Evaluation(NamedTuple):
    plan: Plan
    record: Record


def metrics(u, s=None, failed=0, skipped=False):
    """Call u's host metrics: cost 10 + u (+ 100 s per learner s of an S axis)."""
    if s is None:
        return Metrics(np.float32(10 + u), {"via": np.float32(u), "gain": np.float32(10)},
                       np.int32(failed), np.bool_(skipped))
    cost = np.array([10.0 + u + 100 * k for k in range(s)], np.float32)
    return Metrics(cost, {"via": cost - 10, "gain": np.full(s, 10.0, np.float32)},
                   np.full(s, failed, np.int32), np.array([skipped] * s))


def evaluation(u, s=None):
    """Call u's evaluation: every array filled with u (+ 100 k for learner k of an S axis)."""

    def full(*shape):
        if s is None:
            return np.full(shape, float(u))
        return np.stack([np.full(shape, u + 100.0 * k) for k in range(s)])

    return Evaluation(Plan(full(N, D), full(N, D), full(N, D), full(N, D)),
                      Record(full(N, D), full(N, NQ), full(N, 1, 3)))


def state(s=None):
    """A host LearnerState stand-in (theta, update, elites; a pytree of NumPy arrays, as a
    checkpoint stores any), with a leading S axis if s."""
    lead = () if s is None else (s,)
    groups = ("traj", "gain")
    elites = dict(samples={g: np.zeros((*lead, 1, D, 4)) for g in groups},
                  state_costs=np.zeros((*lead, 1, N)),
                  terminal_costs=np.zeros((*lead, 1)), valid=np.zeros((*lead, 1), bool))
    return dict(theta={g: np.ones((*lead, D, 4)) for g in groups},
                update=np.zeros(lead, np.int32), elites=elites)


def run(rec, calls, s=None, failures=()):
    """Record calls (with their evaluations where wanted) as train.main does."""
    said = []
    for u in calls:
        said.append(rec.record(u, metrics(u, s, failed=1 if u in failures else 0,
                                          skipped=u in failures), wall=0.5 * u))
        if rec.wants_evaluation(u):
            rec.evaluated(u, evaluation(u, s))
    return said


def test_rows_of_one_learner(tmp_path):
    rec = rc.Recorder(tmp_path, [7], n_rollouts=4, updates=3, snapshot_at=(0,))
    assert rec.dirs == [tmp_path] and rec.start == 0 and not rec.batched
    said = run(rec, range(4), failures=(1, 3))
    assert said == [[], [0], [], []]  # call 3 is the last: its update is discarded
    (rows,) = rec.rows
    assert [r["update"] for r in rows] == [0, 1, 2, 3]
    assert [r["rollouts"] for r in rows] == [0, 4, 8, 12]
    assert rows[1] == {"update": 1, "rollouts": 4, "cost": 11.0, "cost_via": 1.0, "cost_gain": 10.0,
                       "n_failed": 0, "skipped": 0, "wall_s": 0.5}
    # call u's failures describe update u + 1: they show in row u + 1
    assert [r["n_failed"] for r in rows] == [0, 0, 1, 0]
    assert [r["skipped"] for r in rows] == [0, 0, 1, 0]
    assert all(isinstance(r["cost"], float) and isinstance(r["n_failed"], int) for r in rows)
    rec.write_histories()
    with open(tmp_path / "history.csv") as f:
        lines = list(csv.DictReader(f))
    assert list(lines[0]) == list(rows[0]) and [float(x["cost"]) for x in lines] == [10, 11, 12, 13]


def test_rows_of_several_learners(tmp_path):
    rec = rc.Recorder(tmp_path, [3, 4], n_rollouts=2, updates=2)
    assert rec.batched and rec.dirs == [tmp_path / "seed_3", tmp_path / "seed_4"]
    assert run(rec, range(3), s=2, failures=(0,)) == [[0, 1], [], []]
    assert [r["cost"] for r in rec.rows[1]] == [110.0, 111.0, 112.0]
    assert [r["cost_via"] for r in rec.rows[1]] == [100.0, 101.0, 102.0]
    assert [r["skipped"] for r in rec.rows[0]] == [0, 1, 0]


def test_snapshots_are_kept_at_the_wanted_updates(tmp_path):
    assert rc.snapshot_updates((0, 2, 10), 5) == [0, 2, 5]
    assert rc.snapshot_updates((30,), 30) == [0, 30]
    rec = rc.Recorder(tmp_path, [0, 1], n_rollouts=2, updates=5, snapshot_at=(2, 10))
    assert [u for u in range(6) if rec.wants_evaluation(u)] == [0, 2, 5]
    run(rec, range(4), s=2)
    for k, snaps in enumerate(rec.snapshots):
        assert sorted(snaps) == [0, 2]
        assert set(snaps[2]) == {"q", "q_d", "kp", "sites", "qpos"}
        assert snaps[2]["q"].shape == (N, D) and snaps[2]["sites"].shape == (N, 1, 3)
        assert snaps[2]["qpos"].shape == (N, NQ) and np.all(snaps[2]["kp"] == 2 + 100 * k)
    # a run stopped after call 3 (its evaluation fetched) draws that policy too
    rec.evaluated(3, evaluation(3, 2))
    assert all(sorted(s) == [0, 2] for s in rec.snapshots)
    so_far = rec.snapshots_so_far()
    assert [sorted(s) for s in so_far] == [[0, 2, 3], [0, 2, 3]]
    assert np.all(so_far[1][3]["q"] == 103) and rec.final is None
    run(rec, [4, 5], s=2)
    assert sorted(rec.snapshots[0]) == [0, 2, 5] and rec.snapshots_so_far() == rec.snapshots
    assert rec.final is not None and np.all(rec.learner(rec.final, 1).plan.q_d == 105)


def summary_fn(ev, hyper, dt):
    return {"kp_mean": float(np.mean(ev.plan.kp)) * hyper.scale, "dt": dt}


def fake_task():
    spec = SimpleNamespace(dmp=SimpleNamespace(dt=0.01))
    return SimpleNamespace(info=SimpleNamespace(summary_fn=summary_fn),
                           hyper=SimpleNamespace(scale=2.0), spec=spec)


def test_summaries_of_one_learner(tmp_path):
    rec = rc.Recorder(tmp_path, [0], n_rollouts=2, updates=25)
    run(rec, range(26))
    (summary,) = rec.summaries(fake_task(), compile_s=3.14159, updates_s=2.71828)
    assert summary == {"cost_initial": 10.0, "cost_final": 35.0, "compile_s": 3.14,
                       "updates_s": 2.72, "cost_20_over_initial": 3.0, "kp_mean": 50.0, "dt": 0.01}
    short = rc.run_summary(rec.rows[0][:20], 1.0, 1.0)  # update 20 not reached
    assert "cost_20_over_initial" not in short and short["cost_final"] == 29.0
    no_fn = SimpleNamespace(**{**vars(fake_task()), "info": SimpleNamespace(summary_fn=None)})
    assert set(rec.summaries(no_fn, 1.0, 1.0)[0]) == {"cost_initial", "cost_final", "compile_s",
                                                      "updates_s", "cost_20_over_initial"}


def test_summary_of_several_learners(tmp_path):
    rec = rc.Recorder(tmp_path, [5, 6, 7], n_rollouts=2, updates=2)
    run(rec, range(3), s=3)
    per = rec.summaries(fake_task(), 1.0, 2.0)
    assert [s["cost_final"] for s in per] == [12.0, 112.0, 212.0]
    assert [s["kp_mean"] for s in per] == [4.0, 204.0, 404.0]
    seeds = rc.seeds_summary(rec.seeds, per)
    assert seeds["seeds"] == [5, 6, 7] and seeds["compile_s"] == 1.0 and seeds["updates_s"] == 2.0
    assert seeds["cost_final_median"] == 112.0
    assert seeds["cost_final_q25"] == 62.0 and seeds["cost_final_q75"] == 162.0
    assert seeds["kp_mean_median"] == 204.0 and "cost_final" not in seeds
    with_nan = rc.seeds_summary([0, 1], [{"compile_s": 1, "updates_s": 1, "x": 1.0},
                                        {"compile_s": 1, "updates_s": 1, "x": float("nan")}])
    assert with_nan["x_median"] == 1.0


@pytest.mark.parametrize("n_seeds", [1, 2])
def test_checkpoint_content_round_trips_and_resumes(tmp_path, n_seeds):
    s = None if n_seeds == 1 else n_seeds
    seeds = list(range(n_seeds))
    rec = rc.Recorder(tmp_path, seeds, n_rollouts=2, updates=6, snapshot_at=(0, 3))
    rec.make_dirs()
    run(rec, range(5), s=s, failures=(4,))
    fields = rec.checkpoint_fields(5)
    assert fields["next_call"] == 5 and "rows" not in fields  # the rows live in history.csv
    if s is None:  # one learner: its own, as checkpoint.save takes them
        assert fields["n_failed"] == 1 and fields["skipped"] == 1
        assert sorted(fields["snapshots"]) == [0, 3]
    else:
        assert fields["n_failed"] == [1, 1]
    rec.save_checkpoint(config={"task": "x", "seeds": n_seeds}, state=state(s),
                        key=np.array([1, 2], np.uint32), next_call=5, runtime={"devices": 2})
    ck = checkpoint.load(tmp_path)
    assert ck["config"] == {"task": "x", "seeds": n_seeds} and list(ck["key"]) == [1, 2]
    assert "rows" not in ck and ck["runtime"] == {"devices": 2}
    for d in rec.dirs:  # save_checkpoint wrote the history the checkpoint needs
        assert len(rc.read_history(d / "history.csv", 5, 2)[0]) == 5
    again = rc.Recorder(tmp_path, seeds, n_rollouts=2, updates=8, snapshot_at=(0, 3), resume=ck)
    assert again.start == 5 and again.rows == rec.rows
    assert again.n_failed == rec.n_failed == [1] * n_seeds and again.skipped == [1] * n_seeds
    assert again.wanted == [0, 3, 8]  # the resumed run's own last update
    for a, b in zip(again.snapshots, rec.snapshots):
        assert sorted(a) == sorted(b) == [0, 3]
        for u in a:
            assert set(a[u]) == set(b[u])
            for k in a[u]:
                np.testing.assert_array_equal(a[u][k], b[u][k])
    # the resumed record goes on as the uninterrupted one
    run(again, [5], s=s)
    run(rec, [5], s=s)
    assert again.rows == rec.rows and again.rows[0][5]["n_failed"] == 1


def test_resume_cuts_the_rows_at_the_next_call(tmp_path):
    rows = [rc.row(u, 2 * u, 1.0, {}, 0, 0, 0.0) for u in range(5)]
    ck = {"next_call": 3, "n_failed": 2, "skipped": 0, "rows": rows, "snapshots": {0: {}}}
    rec = rc.Recorder(tmp_path, [0], n_rollouts=2, updates=4, resume=ck)
    assert rec.start == 3 and rec.rows == [rows[:3]] and rec.n_failed == [2]
    per_learner = {**ck, "n_failed": [2, 0], "skipped": [0, 1], "rows": [rows, rows[:4]],
                   "snapshots": [{}, {}]}
    rec = rc.Recorder(tmp_path, [0, 1], n_rollouts=2, updates=4, resume=per_learner)
    assert rec.rows == [rows[:3], rows[:3]] and rec.skipped == [0, 1]


def test_finish_writes_each_learners_files(tmp_path):
    """history.csv, policy.npz and summary.json (with the task's summary_fn) per learner, and the
    seeds' summary.json: a real task (built, not compiled) and a synthetic final evaluation."""
    import jax

    from examples.planar_dwell import make_task
    from pi2jax.learner import iteration
    from pi2jax.physics import rollout

    task = make_task(duration=0.6)
    n, d, nq = task.spec.dmp.n_steps, task.spec.dmp.n_dofs, 2
    rec = rc.Recorder(tmp_path, [1, 2], n_rollouts=6, updates=1)
    rec.make_dirs()
    for u in range(2):
        rec.record(u, metrics(u, 2), wall=0.1)
    plan = rollout.Plan(*(np.full((2, n, d), 10.0 + k) for k in range(4)))
    record = rollout.Record(np.zeros((2, n, d)), np.zeros((2, n, d)), np.zeros((2, n, nq)),
                            np.zeros((2, n, nq)), np.zeros((2, n, 1, 3)), np.zeros((2, n, d)))
    rec.evaluated(1, iteration.Evaluation(np.zeros(2), {}, plan, record))
    theta = jax.tree.map(lambda x: np.stack([np.asarray(x), np.asarray(x) + 1]), task.theta0)
    ref = "examples.planar_dwell:make_task"
    summary = rec.finish(task, theta, compile_s=1.0, updates_s=0.5, task_ref=ref)
    assert summary["seeds"] == [1, 2] and summary["cost_final_median"] == 61.0
    assert json.loads((tmp_path / "summary.json").read_text()) == summary
    for k, dd in enumerate(rec.dirs):
        one = json.loads((dd / "summary.json").read_text())
        assert one["cost_final"] == 11.0 + 100 * k and "dwell_error_max_m" in one
        policy = np.load(dd / "policy.npz")
        assert str(policy["task_ref"]) == ref and policy["kp"].shape == (n, d)
        np.testing.assert_array_equal(policy["theta_traj"], np.asarray(task.theta0["traj"]) + k)
        with open(dd / "history.csv") as f:
            assert [int(r["update"]) for r in csv.DictReader(f)] == [0, 1]
