"""Tests for pi2jax.plots (matplotlib figures, Agg backend, PNG output)."""

import matplotlib
import matplotlib.pyplot as plt
import numpy as np
import pytest

from pi2jax import plots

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


def test_agg_backend():
    assert matplotlib.get_backend().lower() == "agg"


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
    assert plt.get_fignums() == []


def test_end_effector_paths_validation(tmp_path):
    x = np.zeros((10, 3))
    with pytest.raises(ValueError, match=r"expected \(N, 3\)"):
        plots.end_effector_paths([("a", np.zeros((10, 2)), "thin")], tmp_path / "a.png")
    with pytest.raises(ValueError, match="via_point"):
        plots.end_effector_paths([("a", x, "thin")], tmp_path / "b.png", via_point=np.zeros(2))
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
