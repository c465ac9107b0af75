"""The CLI's figures (pi2jax.figures.run_figures.write_figures, write_run_figures) from synthetic histories and
snapshots (no training): which PNGs a switch-, door- or via-point-like task gets from what its
TaskInfo.display declares, their markers, and snapshots with and without "qpos"."""

from types import SimpleNamespace

import matplotlib.pyplot as plt
import numpy as np
import pytest

from pi2jax.files import checkpoint
from pi2jax.figures import plots, run_figures
from pi2jax.learner.display import ObjectAngle, SuccessTerm, ViaPoints
from pi2jax.learner.task import TaskInfo

N, DT = 200, 0.01
HINGE = 3


def _model(ranges):
    """A stand-in for the mjx.Model fields the figures read: hinge joints at qpos 0..J-1."""
    ranges = np.asarray(ranges, float)
    j = len(ranges)
    return SimpleNamespace(jnt_qposadr=np.arange(j), jnt_type=np.full(j, HINGE),
                           jnt_limited=np.ones(j, bool), jnt_range=ranges)


def _task(names, display, components, figures, ranges):
    spec = SimpleNamespace(dmp=SimpleNamespace(n_steps=N, dt=DT),
                           wiring=SimpleNamespace(qpos_idx=tuple(range(len(names)))))
    info = TaskInfo(name="fake", components=components, joint_names=tuple(names),
                    figures=figures, display=display)
    return SimpleNamespace(spec=spec, info=info, model=_model(ranges))


def _snapshot(d, nq, obj_qpos, onset, gain):
    """A snapshot dict as pi2jax.files.recorder.snapshot keeps it; the object (qpos obj_qpos) opens
    from step onset on (None: it never moves)."""
    t = np.arange(N) * DT
    q = np.outer(np.sin(t), np.linspace(0.2, 1.0, d))
    qpos = np.zeros((N, nq))
    qpos[:, :d] = q
    if onset is not None:
        qpos[onset:, obj_qpos] = np.minimum(0.01 * np.arange(N - onset), 0.6)
    return {"q": q, "q_d": q + 0.01, "kp": np.full((N, d), gain), "sites": np.zeros((N, 1, 3)),
            "qpos": qpos}


def _rows(name, values):
    return [{"update": u, "rollouts": 4 * u, "cost": v + 1.0, "cost_gain": 1.0, f"cost_{name}": v}
            for u, v in enumerate(values)]


@pytest.fixture
def switch_task():
    lever = ObjectAngle("lever", np.int32(3), 0.35, 0.02, "lever angle [rad]", "switch threshold")
    return _task(["SR", "SFE", "EB"], (lever, SuccessTerm("switch")), ("gain", "switch"),
                 ("gain_schedules", "trajectories", "object_angle"),
                 [(-1.0, 1.0), (-0.5, 1.2), (0.61, 2.7), (0.0, 0.7)])


@pytest.fixture
def door_task():
    door = ObjectAngle("door", 7, 0.3, 0.005, increasing_only=True)
    names = ("SFE", "SAA", "HR", "EB", "WR", "WFE", "WAA")
    return _task(names, (door, SuccessTerm("door")), ("gain", "door"),
                 ("trajectories", "gain_schedules", "object_angle"),
                 [(-0.8, 3.0)] * 7 + [(0.0, 0.6)])


@pytest.mark.slow  # full tier: the default tier draws the Phantom's figures
def test_switch_figures(tmp_path, switch_task):
    snaps = {0: _snapshot(3, 4, 3, None, 0.2), 4: _snapshot(3, 4, 3, 120, 1.0),
             6: _snapshot(3, 4, 3, 100, 2.0)}
    run_figures.write_figures(tmp_path, switch_task, _rows("switch", [500.0, 500.0, 0.0]), snaps)
    for png in ("learning_curve", "trajectories", "gain_schedules", "object_angle"):
        assert (tmp_path / f"{png}.png").read_bytes()[:4] == b"\x89PNG"
    assert plt.get_fignums() == []


@pytest.mark.slow  # full tier: the default tier draws the Phantom's figures
def test_door_figures_are_readable(tmp_path, door_task):
    snaps = {0: _snapshot(7, 8, 7, None, 10.0), 6: _snapshot(7, 8, 7, 50, 30.0)}
    run_figures.write_figures(tmp_path, door_task, _rows("door", [3000.0, 400.0, 0.0]), snaps)
    for png in ("trajectories", "gain_schedules", "object_angle", "learning_curve"):
        assert plt.imread(tmp_path / f"{png}.png").shape[1] <= plots.MAX_WIDTH_IN * plots.DPI


def test_marks_limits_and_success_of_a_door(door_task):
    snaps = {0: _snapshot(7, 8, 7, None, 10.0), 30: _snapshot(7, 8, 7, 80, 20.0),
             100: _snapshot(7, 8, 7, 50, 30.0)}
    styles = run_figures._snapshot_styles(sorted(snaps))
    assert styles == {0: "thin", 30: "dashed", 100: "thick"}
    (obj,) = run_figures._declared(door_task.info, ObjectAngle)
    assert obj.name == "door" and obj.threshold == pytest.approx(0.3)
    angles = run_figures._object_angles(obj, snaps)
    marks = run_figures._onset_marks(obj, angles, styles, DT)
    # opening 0.01 rad per step: past 0.005 rad one step after the onset
    assert marks == [("door moves (update 30)", pytest.approx(0.81), "dashed"),
                     ("door moves (update 100)", pytest.approx(0.51), "thick")]
    assert run_figures._joint_limits(door_task) == [(-0.8, 3.0)] * 7
    history = {"cost_door": np.zeros(2)}
    assert run_figures._success_column(door_task.info, history) == "cost_door"
    assert run_figures._success_column(door_task.info, {}) is None


def test_lever_moves_either_way_and_via_point_marks(switch_task, door_task):
    (obj,) = run_figures._declared(switch_task.info, ObjectAngle)
    lever = np.zeros(N)
    lever[40:] = -0.05  # the lever is pushed back: it moved
    assert obj.name == "lever" and obj.onset(lever) == 40
    assert obj.onset(np.full(N, 0.01)) is None
    (door,) = run_figures._declared(door_task.info, ObjectAngle)
    assert door.onset(lever) is None and door.onset(-lever) == 40  # a door moves when it opens
    assert run_figures._declared(switch_task.info, ViaPoints) == []
    assert run_figures._via_marks([ViaPoints(times=(0.5,))]) == [("via-point", 0.5, None)]
    per_joint = ViaPoints(times=np.array([10, 20]) * DT, joints=np.array([0, 1]),
                          angles=np.array([0.1, 0.2]))
    assert run_figures._via_marks([per_joint]) == [("via-point time", 10 * DT, None, 0),
                                             ("via-point time", 20 * DT, None, 1)]
    assert run_figures._joint_via_points([per_joint]) == [(0, 0.1, 0.1), (1, 0.2, 0.2)]
    named = ViaPoints(times=(0.1,), label="touch")
    assert run_figures._via_marks([per_joint, named])[-1] == ("touch", 0.1, None)


@pytest.mark.slow  # full tier: the default tier draws the Phantom's figures
def test_snapshots_without_qpos_skip_the_object_angle(tmp_path, switch_task):
    old = {u: {k: v for k, v in _snapshot(3, 4, 3, 100, 1.0).items() if k != "qpos"}
           for u in (0, 6)}
    run_figures.write_figures(tmp_path, switch_task, _rows("switch", [500.0, 0.0]), old)
    assert (tmp_path / "trajectories.png").exists() and not (tmp_path / "object_angle.png").exists()
    mixed = {**old, 8: _snapshot(3, 4, 3, 100, 1.0)}
    run_figures.write_figures(tmp_path, switch_task, _rows("switch", [500.0, 0.0, 0.0]), mixed)
    assert (tmp_path / "object_angle.png").exists()


def test_run_figures_of_one_and_of_several_learners(tmp_path, switch_task):
    snaps = {0: _snapshot(3, 4, 3, None, 0.2), 2: _snapshot(3, 4, 3, 100, 1.0)}
    rows = _rows("switch", [500.0, 200.0, 0.0])
    run_figures.write_run_figures(tmp_path, [tmp_path], switch_task, [rows], [snaps], [0])
    assert {p.name for p in tmp_path.glob("*.png")} == {
        "learning_curve.png", "trajectories.png", "gain_schedules.png", "object_angle.png"}
    out = tmp_path / "seeds"
    dirs = [out / "seed_3", out / "seed_4"]
    for d in dirs:
        d.mkdir(parents=True)
    run_figures.write_run_figures(out, dirs, switch_task, [rows, rows[:2]], [snaps, snaps], [3, 4])
    assert [p.name for p in out.glob("*.png")] == ["learning_curve.png"]  # median and quartiles
    for d in dirs:
        assert (d / "learning_curve.png").exists() and (d / "trajectories.png").exists()
    assert plt.get_fignums() == []


@pytest.mark.parametrize("with_qpos", [True, False])
def test_checkpoint_keeps_the_fields_it_was_given(tmp_path, with_qpos):
    snap = _snapshot(3, 4, 3, 100, 1.0)
    if not with_qpos:
        del snap["qpos"]
    elites = dict(samples={"traj": np.zeros(1)}, state_costs=np.zeros(1),
                  terminal_costs=np.zeros(1), valid=np.zeros(1, bool))
    state = dict(theta={"traj": np.zeros((3, 2))}, update=np.int32(0), elites=elites)
    one, per_learner = ({0: snap, 10: snap}, lambda s: s), ([{0: snap}, {1: snap}], lambda s: s[1])
    for snapshots, pick in (one, per_learner):
        checkpoint.save(tmp_path, config={}, state=state, key=np.zeros(2, np.uint32), next_call=1,
                        n_failed=0, rows=[], snapshots=snapshots)
        loaded = pick(checkpoint.load(tmp_path)["snapshots"])
        (u,) = [u for u in loaded if u in (1, 10)]
        assert set(loaded[u]) == set(snap)
        for k, v in snap.items():
            np.testing.assert_array_equal(loaded[u][k], v)
