"""Tests for pi2jax.figures.plots (matplotlib figures without pyplot, PNG output)."""

import subprocess
import sys

import matplotlib.pyplot as plt
import numpy as np
import pytest

from pi2jax.figures import plots

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
N, D = 50, 3
NAMES = ["SR", "SFE", "EB"]


def _is_png(path):
    data = path.read_bytes()
    return len(data) > 100 and data.startswith(PNG_MAGIC)


def _minjerk(t, a, b):
    s = (t / t[-1])[:, None]
    return a + (b - a) * (10 * s**3 - 15 * s**4 + 6 * s**5)


@pytest.fixture
def t():
    return np.linspace(0.0, 2.0, N)


@pytest.fixture
def snapshots(t):
    q_d = _minjerk(t, np.array([0.0, 0.3, 2.0]), np.array([-0.6, 0.8, 1.4]))
    out = []
    for k, (label, style) in enumerate([("update 0", "thin"), ("update 30", "dashed"),
                                        ("update 100", "thick")]):
        kp = 6.0 + 10.0 * k * np.exp(-((t[:, None] - 0.8) / 0.2) ** 2) * np.ones(D)
        out.append(plots.Snapshot(label, q_d - 0.02 * (k + 1), q_d, kp, style))
    return out


@pytest.fixture
def history():
    u = np.arange(12)
    via = 100.0 * np.exp(-u / 3.0)
    gain = 5.0 + np.exp(-u / 5.0)
    return {"update": u, "rollouts": 4 * u, "cost": via + gain, "cost_via": via,
            "cost_gain": gain, "cost_acc": np.zeros(u.size)}


def test_importing_and_drawing_changes_no_matplotlib_setting(tmp_path):
    """No backend switch and no pyplot: a notebook's inline backend stays as it was."""
    code = ("import sys, numpy as np, matplotlib; before = matplotlib.rcParams._get_backend_or_none(); "
            "import pi2jax.figures.plots as p; "
            f"p.learning_curve({{'update': np.arange(3), 'cost': np.ones(3)}}, {str(tmp_path / 'c.png')!r}); "
            "print(matplotlib.rcParams._get_backend_or_none() == before, 'matplotlib.pyplot' in sys.modules)")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    assert run.stdout.split() == ["True", "False"] and (tmp_path / "c.png").is_file()


@pytest.mark.parametrize("x", ["update", "rollouts"])
def test_learning_curve_png_with_zero_component(tmp_path, history, x):
    path = tmp_path / "lc.png"
    plots.learning_curve(history, path, components=("via", "gain", "acc"), title="t", x=x)
    assert _is_png(path)
    assert plt.get_fignums() == []


def test_learning_curve_all_nonpositive(tmp_path, history):
    h = dict(history, cost=np.zeros(12), cost_via=-np.ones(12))
    path = tmp_path / "lc0.png"
    plots.learning_curve(h, path, components=("via", "acc"))
    assert _is_png(path)
    assert plt.get_fignums() == []


def test_learning_curve_validation(tmp_path, history):
    with pytest.raises(ValueError, match="equal length"):
        plots.learning_curve(dict(history, cost_via=np.ones(5)), tmp_path / "a.png",
                             components=("via",))
    with pytest.raises(ValueError, match="cost_jerk"):
        plots.learning_curve(history, tmp_path / "b.png", components=("jerk",))
    with pytest.raises(ValueError, match="1-D"):
        plots.learning_curve(dict(history, cost=np.ones((12, 2))), tmp_path / "c.png")
    assert plt.get_fignums() == []
    assert not list(tmp_path.iterdir())


def test_trajectories_png(tmp_path, t, snapshots):
    path = tmp_path / "sub" / "traj.png"
    plots.trajectories(t, snapshots, path, joint_names=NAMES,
                       via_points=[(0, 0.4, -0.2), (1, 0.8, 0.4), (2, 1.2, 1.5)], title="x")
    assert _is_png(path)
    path2 = tmp_path / "traj2.png"
    plots.trajectories(t, snapshots[:1], path2, joint_names=NAMES, joints=[2],
                       via_points=[(0, 0.4, -0.2)])
    assert _is_png(path2)
    assert plt.get_fignums() == []


def test_trajectories_validation(tmp_path, t, snapshots):
    bad_kp = snapshots[:2] + [snapshots[2]._replace(kp=np.ones((N - 1, D)))]
    with pytest.raises(ValueError, match=r"kp has shape \(49, 3\), expected \(N, D\) = \(50, 3\)"):
        plots.trajectories(t, bad_kp, tmp_path / "a.png", joint_names=NAMES)
    bad_q = [snapshots[0]._replace(q=np.ones((N, D + 1)))]
    with pytest.raises(ValueError, match="q has shape"):
        plots.trajectories(t, bad_q, tmp_path / "b.png", joint_names=NAMES)
    with pytest.raises(ValueError, match="joint_names"):
        plots.trajectories(t, snapshots, tmp_path / "c.png", joint_names=NAMES[:2])
    with pytest.raises(ValueError, match="joints"):
        plots.trajectories(t, snapshots, tmp_path / "d.png", joint_names=NAMES, joints=[3])
    with pytest.raises(ValueError, match="via_points"):
        plots.trajectories(t, snapshots, tmp_path / "e.png", joint_names=NAMES,
                           via_points=[(5, 0.4, 0.0)])
    with pytest.raises(ValueError, match="style"):
        plots.trajectories(t, [snapshots[0]._replace(style="bold")], tmp_path / "f.png",
                           joint_names=NAMES)
    with pytest.raises(ValueError, match="t must be 1-D"):
        plots.trajectories(t[:, None], snapshots, tmp_path / "g.png", joint_names=NAMES)
    assert plt.get_fignums() == []
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("d", [3, 6])
def test_gain_schedules_png(tmp_path, d):
    t = np.linspace(0.0, 1.0, N)
    kp = 60.0 + 20.0 * np.exp(-((t[:, None] - 0.45) / 0.1) ** 2) * np.ones(d)
    snaps = [plots.Snapshot("update 0", None, None, np.full((N, d), 60.0), "thin"),
             plots.Snapshot("update 100", None, None, kp)]
    path = tmp_path / "gains.png"
    plots.gain_schedules(t, snaps, path, joint_names=[f"A{i + 1}" for i in range(d)], title="k")
    assert _is_png(path)
    assert plt.get_fignums() == []


def test_gain_schedules_validation(tmp_path, t, snapshots):
    with pytest.raises(ValueError, match="kp has shape"):
        plots.gain_schedules(t[:-1], snapshots, tmp_path / "a.png", joint_names=NAMES)
    assert plt.get_fignums() == []


def test_end_effector_paths_png(tmp_path):
    t = np.linspace(0.0, 1.0, 40)
    x0 = _minjerk(t, np.array([0.5, 0.0, 0.4]), np.array([0.6, 0.5, 0.3]))
    bump = np.exp(-((t[:, None] - 0.5) / 0.2) ** 2) * np.array([0.1, 0.0, -0.2])
    entries = [("update 0", x0, "thin"), ("update 30", x0 + 0.5 * bump, "dashed"),
               ("update 100", (x0 + bump)[:30], "thick")]
    path = tmp_path / "ee.png"
    plots.end_effector_paths(entries, path, via_point=np.array([0.7, 0.3, 0.1]), title="ee")
    assert _is_png(path)
    plots.end_effector_paths(entries[:1], tmp_path / "ee2.png")
    assert _is_png(tmp_path / "ee2.png")
    two = np.array([[0.7, 0.3, 0.1], [0.5, 0.2, 0.4]])  # (V, 3): one circle per via-point
    fig = plots.end_effector_paths(entries[:1], tmp_path / "ee3.png", via_point=two)
    (circles,) = [line for line in fig.axes[1].lines if line.get_marker() == "o"]
    assert list(circles.get_xdata()) == [0.7, 0.5] and list(circles.get_ydata()) == [0.1, 0.4]
    assert plt.get_fignums() == []


def test_end_effector_paths_validation(tmp_path):
    x = np.zeros((10, 3))
    with pytest.raises(ValueError, match=r"expected \(N, 3\)"):
        plots.end_effector_paths([("a", np.zeros((10, 2)), "thin")], tmp_path / "a.png")
    with pytest.raises(ValueError, match="via_point"):
        plots.end_effector_paths([("a", x, "thin")], tmp_path / "b.png", via_point=np.zeros(2))
    with pytest.raises(ValueError, match=r"\(3,\) or \(V, 3\)"):
        plots.end_effector_paths([("a", x, "thin")], tmp_path / "b.png", via_point=np.zeros((2, 2)))
    with pytest.raises(ValueError, match="style"):
        plots.end_effector_paths([("a", x, "wavy")], tmp_path / "c.png")
    assert plt.get_fignums() == []
    assert not list(tmp_path.iterdir())


def test_learning_curve_over_seeds(tmp_path):
    costs = np.array([[10.0, 5.0, 2.0], [12.0, 6.0, np.nan], [9.0, 4.0, 1.0]])
    path = tmp_path / "seeds.png"
    plots.learning_curve_seeds(np.arange(3), costs, path, title="t", seeds=[4, 5, 6])
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(ValueError, match="costs must be"):
        plots.learning_curve_seeds(np.arange(4), costs, path)
    panel = plots.SeedPanel("via-point distance", "distance [cm]", costs / 10, 1.0, 1)
    fig = plots.learning_curve_seeds(np.arange(3), costs, path, panel=panel)
    assert len(fig.axes) == 3 and fig.axes[2].get_title() == "via-point distance"
    assert _lines(fig, "criterion")[0].get_ydata()[0] == 1.0
    assert _lines(fig, "claim's update")[0].get_xdata()[0] == 1
    with pytest.raises(ValueError, match=r"panel\.values must be"):
        plots.learning_curve_seeds(np.arange(3), costs, path, panel=panel._replace(values=costs[:2]))


def test_a_joints_own_mark_is_drawn_in_its_panels_alone(tmp_path, t, snapshots):
    d = snapshots[0].q.shape[1]
    marks = [plots.TimeMark("via-point time", 0.3, None, 0), ("via-point time", 0.6, None, 1),
             plots.TimeMark("lever moves (update 100)", 0.5, "thick")]
    names = [f"j{i}" for i in range(d)]
    fig = plots.trajectories(t, snapshots, tmp_path / "traj.png", joint_names=names, marks=marks)
    own = {round(float(ln.get_xdata()[0]), 3) for ln in _lines(fig, "via-point time")}
    assert own == {0.3, 0.6} and len(_lines(fig, "via-point time")) == 2 * 2  # angle + gain panel
    assert len(_lines(fig, "lever moves (update 100)")) == 2 * d
    fig = plots.gain_schedules(t, snapshots, tmp_path / "gains.png", joint_names=names, marks=marks)
    assert len(_lines(fig, "via-point time")) == 2


# --------------------------------------------------------------------------- readability

D7 = ["SFE", "SAA", "HR", "EB", "WR", "WFE", "WAA"]


def _snapshots7(t):
    q_d = _minjerk(t, np.zeros(7), np.linspace(0.2, 1.4, 7))
    bump = np.exp(-((t[:, None] - 0.6) / 0.15) ** 2) * np.ones(7)
    return [plots.Snapshot("update 0", q_d, q_d, np.full((t.size, 7), 10.0), "thin"),
            plots.Snapshot("update 30", q_d - 0.02, q_d, 10.0 + 20.0 * bump, "dashed"),
            plots.Snapshot("update 100", q_d - 0.04, q_d, 10.0 + 40.0 * bump, "thick")]


def _width_px(path):
    return plt.imread(path).shape[1]


def _lines(fig, gid):
    return [ln for ax in fig.axes for ln in ax.get_lines() if ln.get_gid() == gid]


@pytest.mark.slow  # full tier: three joints are drawn in the default tier
def test_seven_joints_wrap_onto_a_readable_grid(tmp_path, t):
    snaps = _snapshots7(t)
    marks = [plots.TimeMark("door moves (update 100)", 1.2, "thick"),
             plots.TimeMark("door moves (update 30)", 1.5, "dashed")]
    bound = plots.MAX_WIDTH_IN * plots.DPI
    fig = plots.trajectories(t, snaps, tmp_path / "traj.png", joint_names=D7, marks=marks)
    assert 600 < _width_px(tmp_path / "traj.png") <= bound
    visible = [ax for ax in fig.axes if ax.axison]
    assert len(visible) == 2 * 7  # angle and gain panel per joint; the spare cell holds the legend
    assert {ax.get_title() for ax in visible} >= {"SFE", "EB"}
    assert fig.axes[-1].get_legend() is not None and not fig.axes[-1].axison
    # a 2 x 4 grid: four distinct panel columns, the angle panels in two block rows
    assert len({round(ax.get_position().x0, 3) for ax in visible}) == 4
    assert len(_lines(fig, "door moves (update 100)")) == 2 * 7
    fig = plots.gain_schedules(t, snaps, tmp_path / "gains.png", joint_names=D7, marks=marks)
    assert _width_px(tmp_path / "gains.png") <= bound
    assert len([ax for ax in fig.axes if ax.axison]) == 7
    six = [s._replace(q=s.q[:, :6], q_d=s.q_d[:, :6], kp=s.kp[:, :6]) for s in snaps]
    plots.trajectories(t, six, tmp_path / "six.png", joint_names=D7[:6])
    assert _width_px(tmp_path / "six.png") <= bound
    assert plt.get_fignums() == []


def test_initial_line_is_drawn_above_the_final(tmp_path, t, snapshots):
    fig = plots.trajectories(t, snapshots, tmp_path / "traj.png", joint_names=NAMES)
    initial, final = _lines(fig, "update 0"), _lines(fig, "update 100")
    assert len(initial) == len(final) == 2 * D  # angle and gain panels
    assert min(ln.get_zorder() for ln in initial) > max(ln.get_zorder() for ln in final)
    assert all(ln.get_color() == "black" for ln in initial)
    assert all(ln.get_color() != "black" for ln in final)
    assert all(ln.get_linestyle() == "--" for ln in _lines(fig, "update 30"))
    references = _lines(fig, "update 0 reference")
    assert max(ln.get_zorder() for ln in references) < min(ln.get_zorder() for ln in final)
    fig = plots.gain_schedules(t, snapshots, tmp_path / "gains.png", joint_names=NAMES)
    assert _lines(fig, "update 0")[0].get_zorder() > _lines(fig, "update 100")[0].get_zorder()
    legend = fig.legends[0]
    assert [x.get_text() for x in legend.get_texts()][:3] == ["update 0", "update 30", "update 100"]


def test_joint_limits_drawn_only_near_the_data(tmp_path, t, snapshots):
    # joint 0 moves in [-0.64, 0]: -0.8 is near, 3.0 is far; joint 1 unlimited; joint 2 far
    limits = [(-0.8, 3.0), None, (-5.0, 5.0)]
    fig = plots.trajectories(t, snapshots, tmp_path / "traj.png", joint_names=NAMES,
                             limits=limits, marks=[("via-point", 0.8)])
    drawn = _lines(fig, "joint limit")
    assert [ln.get_ydata()[0] for ln in drawn] == [-0.8]
    legend = [x.get_text() for x in fig.legends[0].get_texts()]
    assert "joint limit" in legend and "via-point" in legend
    assert len(_lines(fig, "via-point")) == 2 * D
    fig = plots.trajectories(t, snapshots, tmp_path / "far.png", joint_names=NAMES,
                             limits=[(-9.0, 9.0)] * D)
    assert _lines(fig, "joint limit") == []
    assert "joint limit" not in [x.get_text() for x in fig.legends[0].get_texts()]
    with pytest.raises(ValueError, match="limits must have D = 3"):
        plots.trajectories(t, snapshots, tmp_path / "a.png", joint_names=NAMES, limits=[None])
    with pytest.raises(ValueError, match="style"):
        plots.gain_schedules(t, snapshots, tmp_path / "b.png", joint_names=NAMES,
                             marks=[plots.TimeMark("x", 0.5, "bold")])
    assert plt.get_fignums() == []


def test_learning_curve_success_strip(tmp_path):
    u = np.arange(8)
    switch = np.where(u >= 3, 0.0, 500.0)
    h = {"update": u, "rollouts": 4 * u, "cost": switch + 1.0, "cost_gain": np.ones(8),
         "cost_switch": switch}
    plain = plots.learning_curve(h, tmp_path / "a.png", components=("gain", "switch"))
    fig = plots.learning_curve(h, tmp_path / "b.png", components=("gain", "switch"),
                               success="cost_switch")
    assert len(fig.axes) == len(plain.axes) + 1
    strip = fig.axes[-1]
    assert [t.get_text() for t in strip.get_yticklabels()] == ["task achieved"]
    ok, ko = _lines(fig, "achieved"), _lines(fig, "not achieved")
    assert list(ok[0].get_xdata()) == [3, 4, 5, 6, 7] and list(ko[0].get_xdata()) == [0, 1, 2]
    assert strip.get_shared_x_axes().joined(strip, fig.axes[0])
    door = dict(h, cost_door=np.array([3.0, 1e-7, 0.0, np.nan, 0, 0, 0, 2.0]))
    fig = plots.learning_curve(door, tmp_path / "c.png", success="cost_door")
    assert list(_lines(fig, "achieved")[0].get_xdata()) == [1, 2, 4, 5, 6]
    with pytest.raises(ValueError, match="cost_door"):
        plots.learning_curve(h, tmp_path / "d.png", success="cost_door")
    assert _is_png(tmp_path / "b.png") and plt.get_fignums() == []


def test_object_angle_png(tmp_path, t):
    lever = np.where(t > 1.0, 0.6, 0.0)
    curves = [("update 0", np.zeros(N), "thin"), ("update 4", lever, "dashed"),
              ("update 100", lever, "thick")]
    fig = plots.object_angle(t, curves, tmp_path / "obj.png", threshold=0.35,
                             threshold_label="switch threshold", ylabel="lever angle [rad]",
                             marks=[plots.TimeMark("lever moves (update 100)", 1.0, "thick")])
    assert _is_png(tmp_path / "obj.png")
    assert _width_px(tmp_path / "obj.png") <= plots.MAX_WIDTH_IN * plots.DPI
    assert _lines(fig, "threshold")[0].get_ydata()[0] == 0.35
    assert _lines(fig, "update 0")[0].get_zorder() > _lines(fig, "update 100")[0].get_zorder()
    with pytest.raises(ValueError, match=r"expected \(N,\)"):
        plots.object_angle(t, [("a", np.zeros(N - 1), "thin")], tmp_path / "b.png",
                           threshold=0.3, threshold_label="x")
    with pytest.raises(ValueError, match="curves must not be empty"):
        plots.object_angle(t, [], tmp_path / "c.png", threshold=0.3, threshold_label="x")
    assert plt.get_fignums() == []
