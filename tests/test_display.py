"""A task's figures come from what its TaskInfo.display declares (pi2jax.learner.display): a user task that
declares an object gets its object figure, one that does not gets none; plots.py knows no task.
The figures are drawn from synthetic rows and snapshots (no roll-out, no compilation)."""

import ast
import subprocess
import sys
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest

from pi2jax.learner import display
from pi2jax.figures import plots, run_figures
from pi2jax.learner.display import ObjectAngle, SuccessTerm, ViaPoints
from pi2jax.learner.task import TaskInfo
from pi2jax.tasks import build, mjcf

# One controlled hinge pushes a lid on a hinge of its own (no actuator): the lid is qpos 1.
MJCF = """
<mujoco model="lid">
  <option timestep="0.01"/>
  <worldbody>
    <body name="arm">
      <joint name="arm" type="hinge" axis="0 0 1" range="-1 1" limited="true"/>
      <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.02" mass="0.5"/>
      <site name="tip" pos="0.3 0 0"/>
    </body>
    <body name="lid" pos="0.5 0 0">
      <joint name="lid" type="hinge" axis="0 1 0" damping="0.1"/>
      <geom type="box" size="0.1 0.1 0.01" mass="0.2"/>
    </body>
  </worldbody>
  <actuator><motor joint="arm" ctrlrange="-5 5"/></actuator>
</mujoco>
"""
N, DT = 100, 0.01
THRESHOLD = 0.4  # rad: the lid counts as open past this


def lid_cost(record, plan, c, dt):
    """Gains per step, and a terminal cost that is zero once the lid ends past its threshold."""
    lid = record.qpos[-1, c["lid_qpos"]]
    return ({"gain": c["w_gain"] * jnp.sum(plan.kp, axis=1)},
            {"lid": c["w_lid"] * jnp.maximum(c["threshold"] - lid, 0.0)})


@pytest.fixture(scope="module")
def lid_task():
    """A task of the user's own, with the lid's angle declared for its figures."""
    lid_qpos = mjcf.joint_qpos_index(MJCF, "lid")
    task = build.make(name="lid_task", model=build.Model(MJCF, ("arm",), sites=("tip",)),
                      motion=build.Motion(DT, start=(0.0,), goal=(0.8,), duration=N * DT),
                      gains=build.Gains(initial=5.0, k_min=1.0, k_max=50.0),
                      cost=build.Cost(lid_cost, {"lid_qpos": np.int32(lid_qpos), "threshold": THRESHOLD,
                                                 "w_lid": 100.0, "w_gain": 1.0 / N}),
                      exploration=build.Exploration(sigma2_traj=1.0, sigma2_gain=1.0, gamma=0.9,
                                                    n_rollouts=4))
    lid = ObjectAngle("lid", lid_qpos, THRESHOLD, 0.01, ylabel="lid angle [rad]",
                      threshold_label="lid open")
    return task.replace_info(figures=("trajectories", "gain_schedules", "object_angle"),
                             display=(lid, SuccessTerm("lid")))


def _rows(lid_costs):
    return [{"update": u, "rollouts": 4 * u, "cost": v + 1.0, "cost_gain": 1.0, "cost_lid": v}
            for u, v in enumerate(lid_costs)]


def _snapshot(onset):
    """A snapshot dict as pi2jax.files.recorder.snapshot keeps it; the lid opens from step onset on
    (None: it stays shut)."""
    t = np.arange(N) * DT
    q = 0.8 * np.sin(t)[:, None]
    qpos = np.zeros((N, 2))
    qpos[:, 0] = q[:, 0]
    if onset is not None:
        qpos[onset:, 1] = 0.02 * np.arange(N - onset)
    return {"q": q, "q_d": q + 0.01, "kp": np.full((N, 1), 5.0), "sites": np.zeros((N, 1, 3)),
            "qpos": qpos}


def _lines(fig, gid):
    return [line for ax in fig.axes for line in ax.lines if line.get_gid() == gid]


def test_a_user_task_gets_the_object_figure_it_declares(tmp_path, lid_task):
    assert lid_task.info.components == ("gain", "lid")
    snaps = {0: _snapshot(None), 3: _snapshot(40)}
    figs = run_figures.write_run_figures(tmp_path, [tmp_path], lid_task, [_rows([40.0, 20.0, 5.0, 0.0])],
                                   [snaps], [0])
    assert {p.name for p in tmp_path.glob("*.png")} == {
        "learning_curve.png", "trajectories.png", "gain_schedules.png", "object_angle.png"}
    fig = figs[tmp_path / "object_angle.png"]
    (threshold,) = _lines(fig, "threshold")
    assert list(threshold.get_ydata()) == [THRESHOLD, THRESHOLD]
    assert fig.axes[0].get_ylabel() == "lid angle [rad]"
    assert "lid open" in [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    np.testing.assert_allclose(_lines(fig, "update 3")[0].get_ydata(), snaps[3]["qpos"][:, 1])
    # the lid is 0.02 rad open one step after its onset: past the declared 0.01 rad there
    (onset,) = _lines(figs[tmp_path / "trajectories.png"], "lid moves (update 3)")[:1]
    assert onset.get_xdata()[0] == pytest.approx(41 * DT)
    # the declared success term: the learning curve marks the last update achieved
    (achieved,) = _lines(figs[tmp_path / "learning_curve.png"], "achieved")
    assert list(achieved.get_xdata()) == [3]


def test_a_task_without_the_declaration_gets_no_object_figure(tmp_path, lid_task):
    plain = lid_task.replace_info(name="lid_task_plain", display=())
    snaps = {0: _snapshot(None), 3: _snapshot(40)}
    figs = run_figures.write_run_figures(tmp_path, [tmp_path], plain, [_rows([40.0, 0.0])], [snaps], [0])
    assert {p.name for p in tmp_path.glob("*.png")} == {
        "learning_curve.png", "trajectories.png", "gain_schedules.png"}
    assert set(figs) == set(tmp_path.glob("*.png"))
    assert not _lines(figs[tmp_path / "learning_curve.png"], "achieved")  # no success term
    traj = figs[tmp_path / "trajectories.png"]
    assert not [line for ax in traj.axes for line in ax.lines if "moves" in str(line.get_gid())]


def test_declared_via_points_are_drawn(tmp_path, lid_task):
    vias = ViaPoints(times=(0.3, 0.6), joints=(0, 0), angles=(0.25, 0.5),
                     positions=((0.2, 0.1, 0.0), (0.1, 0.2, 0.0)))
    task = lid_task.replace_info(figures=("trajectories", "end_effector_paths"), display=(vias,))
    snaps = {0: _snapshot(None), 3: _snapshot(None)}
    figs = run_figures.write_figures(tmp_path, task, _rows([40.0, 0.0]), snaps)
    traj = figs[tmp_path / "trajectories.png"]
    times = sorted(line.get_xdata()[0] for line in _lines(traj, "via-point time"))
    assert times == [0.3, 0.3, 0.6, 0.6]  # joint 0's own: on its angle and its gain panel
    circles = [line for line in traj.axes[1].lines if line.get_marker() == "o"]
    assert sorted((c.get_xdata()[0], c.get_ydata()[0]) for c in circles) == [(0.3, 0.25),
                                                                              (0.6, 0.5)]
    paths = figs[tmp_path / "end_effector_paths.png"]
    xy = [line for line in paths.axes[0].lines if line.get_marker() == "o"]
    assert len(xy) == 1 and list(xy[0].get_xdata()) == [0.2, 0.1]
    assert list(xy[0].get_ydata()) == [0.1, 0.2]


def test_declarations_are_checked_and_hashable():
    vias = ViaPoints(times=np.array([0.4, 0.8]), joints=np.arange(2), angles=[0.1, 0.2])
    assert vias == ViaPoints(times=(0.4, 0.8), joints=(0, 1), angles=(0.1, 0.2))
    assert isinstance(vias.times, tuple) and type(vias.joints[0]) is int
    door = ObjectAngle("door", np.int32(7), np.float32(0.3), 0.005, increasing_only=True)
    assert door.qpos_address == 7 and type(door.qpos_address) is int
    info = TaskInfo(display=[vias, door, SuccessTerm("door")])
    assert isinstance(info.display, tuple) and hash(info) == hash(info.replace())
    with pytest.raises(ValueError, match="one entry per time"):
        ViaPoints(times=(0.4, 0.8), joints=(0,), angles=(0.1,))
    with pytest.raises(ValueError, match=r"\(V, 3\)"):
        ViaPoints(times=(0.4,), positions=(0.7, 0.3, 0.1))
    with pytest.raises(ValueError, match="must not be empty"):
        ViaPoints(times=())
    with pytest.raises(ValueError, match="finite"):
        ObjectAngle("lever", 3, float("nan"), 0.02)
    with pytest.raises(ValueError, match="qpos_address"):
        ObjectAngle("lever", -1, 0.35, 0.02)
    with pytest.raises(ValueError, match="at most one ObjectAngle"):
        TaskInfo(display=(door, door))
    with pytest.raises(ValueError, match=r"SuccessTerm; got \['str'\]"):
        TaskInfo().replace(display=("object_angle",))


def test_plots_imports_no_task_and_display_imports_neither_jax_nor_matplotlib():
    for module in (plots, run_figures):  # the figures, and which of them a run gets
        source = Path(module.__file__).read_text()
        imported = {alias.name for node in ast.walk(ast.parse(source))
                    if isinstance(node, ast.Import) for alias in node.names}
        imported |= {node.module for node in ast.walk(ast.parse(source))
                     if isinstance(node, ast.ImportFrom) and node.module}
        assert not [m for m in imported if m.startswith("pi2jax.tasks")]
        assert "hyper.cost" not in source and ".cost[" not in source
    code = "import sys, pi2jax.learner.display; print('jax' in sys.modules, 'matplotlib' in sys.modules)"
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stderr
    assert run.stdout.split() == ["False", "False"]
    assert display.check(()) == ()
