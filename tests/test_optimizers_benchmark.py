"""benchmarks.optimizers: the peers' coordinates and budget accounting, the missing extra, and a quick run."""

import json
import shutil
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from benchmarks import optimizers


def test_without_the_extra_it_says_so_in_one_line_and_exits_2(monkeypatch, capsys):
    optimizers.require_extra("python -m benchmarks.optimizers", ("pi2", "pibb", "pi2-cma"))  # PI² needs none
    monkeypatch.setitem(sys.modules, "cma", None)  # import cma raises ImportError
    with pytest.raises(SystemExit) as exit_info:
        optimizers.require_extra("python -m benchmarks.optimizers", ("pi2", "pycma"))
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and 'pip install ".[compare]"' in err and "cma" in err


def test_peers_search_in_units_of_each_groups_exploration_and_skip_unexplored_groups():
    task = SimpleNamespace(theta0={"traj": np.arange(6.0).reshape(2, 3), "gain": np.full((2, 4), 10.0)},
                           hyper=SimpleNamespace(sigma2={"traj": 0.0, "gain": 4.0}))
    coords = optimizers.Coordinates(task)
    assert coords.groups == ["gain"] and coords.n == 8
    np.testing.assert_array_equal(coords.theta(np.zeros(8))["traj"], task.theta0["traj"])
    x = np.zeros((3, 8))
    x[1, 5] = 1.0
    theta = coords.theta(x)
    assert theta["gain"].shape == (3, 2, 4) and theta["traj"].shape == (3, 2, 3)
    assert theta["gain"][1, 1, 1] == 12.0  # one unit = sqrt(sigma2_gain) = 2
    assert np.count_nonzero(theta["gain"] - 10.0) == 1


def test_peer_population_fills_whole_batches_and_the_budget_is_a_step_function():
    for n, k in ((60, 4), (140, 5), (32, 6)):
        lam = optimizers.peer_population(n, k)
        assert (lam + 1) % (k + 1) == 0 and abs(lam - (4 + int(3 * np.log(n)))) <= (k + 1) // 2 + 1
    counts = np.array([0, 14, 28, 42])
    costs = np.array([[9.0, 7.0, 5.0, 3.0]])
    assert optimizers.at_budget(counts, costs, 30)[0] == 5.0  # the last generation within 30 roll-outs
    assert optimizers.at_budget(counts, costs, 42)[0] == 3.0


def test_decay_over_the_run_ends_at_the_papers_final_exploration(dwell_task):
    base = optimizers.PI2Method(dwell_task, [0])
    slow = optimizers.PI2Method(dwell_task, [0], gamma_power=1 / 5)
    gamma = float(dwell_task.hyper.gamma)
    assert float(base.params.gamma) == pytest.approx(gamma)
    assert float(slow.params.gamma) ** 500 == pytest.approx(gamma ** 100, rel=1e-4)  # 5x the updates
    assert optimizers.parser().parse_args(["--decay-over-run"]).decay_over_run


def test_a_stored_report_is_written_again_as_it_was(tmp_path, capsys):
    """--report: the committed door run's JSON gives its committed tables again, the task named and
    its success measured; a file that is not a report is one line, exit 2."""
    results = Path(optimizers.__file__).parent / "results"
    for run in ("optimizers-5x-door", "optimizers-5x-door-wide"):
        shutil.copy(results / run / "optimizers.json", tmp_path / f"{run}.json")
        assert optimizers.main(["--report", str(tmp_path / f"{run}.json"), "--no-plot"]) == 0
        assert (tmp_path / f"{run}.md").read_text() == (results / run / "optimizers.md").read_text()
    wide = (tmp_path / "optimizers-5x-door-wide.md").read_text()
    assert "| cbi_door_wide_trajectory_noise | pi2 |" in wide and "door open 10/10" in wide
    capsys.readouterr()
    (tmp_path / "bad.json").write_text("{}")
    assert optimizers.main(["--report", str(tmp_path / "bad.json")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not a report this benchmark wrote" in err


def test_task_names_in_tables():
    assert optimizers.short("phantom_viapoint") == "phantom_viapoint"
    assert optimizers.short("examples.planar_dwell:make_task") == "planar_dwell"
    assert optimizers.short("benchmarks.variants:cbi_door_wide_trajectory_noise") == "cbi_door_wide_trajectory_noise"
    assert optimizers.success_measures("benchmarks.variants:cbi_door_wide_trajectory_noise") == optimizers.SUCCESS["cbi_door"]
    assert optimizers.success_measures("mine:arm") == []


@pytest.mark.slow  # full tier: compiles the example's roll-outs and PI²'s update
def test_the_quick_run_spends_the_same_budget_from_the_same_start(tmp_path):
    assert optimizers.main(["--quick", "--methods", "pi2", "pycma", "--sweep", "1", "--out", str(tmp_path)]) == 0
    data = json.loads((tmp_path / "optimizers-quick.json").read_text())
    (res,) = data["results"]
    budget = res["budget"]
    assert budget == 20 * res["K"] and set(res["methods"]) == {"pi2", "pycma"}
    start = []
    for m in res["methods"].values():
        counts, costs = np.asarray(m["counts"]), np.asarray(m["costs"])
        assert costs.shape == (3, len(counts)) and counts[-1] <= budget < counts[-1] + m["population"]
        assert np.all(np.diff(counts) == m["population"])
        start.append(costs[:, 0])
        assert len(m["success"][str(budget)]) == 3
    np.testing.assert_allclose(start[0], start[1], rtol=1e-5)  # both start from theta0
    assert np.median(np.asarray(res["methods"]["pi2"]["costs"])[:, -1]) < res["initial_cost"]
    # the sweep: the smallest and the default population at sigma0 = 1, on seed 100, for the budget
    sweep = res["sweep"]["pycma"]
    assert sweep["seeds"] == [100] and sweep["sigma0"] == [1.0] and len(sweep["populations"]) == 2
    assert sweep["populations"] == [7, 13] and sweep["chosen"]["1"][1] == 1.0  # K + 1 and the default
    assert res["methods"]["pycma"]["population"] == sweep["chosen"]["1"][0]
    pi2 = np.asarray(res["methods"]["pi2"]["exploration"]["traj"])
    np.testing.assert_allclose(pi2, 0.97 ** np.arange(len(pi2)), rtol=1e-5)  # PI²: gamma^n
    assert (tmp_path / "optimizers-quick-exploration.png").read_bytes()[:4] == b"\x89PNG"
    assert (tmp_path / "optimizers-quick.png").read_bytes()[:4] == b"\x89PNG"
    assert "| planar_dwell | pi2 |" in (tmp_path / "optimizers-quick.md").read_text()


def test_the_curves_figure_has_a_panel_per_task_and_refuses_bad_shapes(tmp_path):
    from pi2jax.figures import benchmark_plots

    counts = np.arange(0, 44, 4)
    curves = [{"task": t, "method": m, "counts": counts, "costs": np.exp(-counts / 20.0)[None] * (1 + np.arange(3)[:, None]),
               "budget": 40} for t in ("a", "b") for m in ("pi2", "pycma")]
    fig = benchmark_plots.optimizer_curves(curves, tmp_path / "c.png")
    assert (tmp_path / "c.png").read_bytes()[:4] == b"\x89PNG"
    assert sum(ax.get_visible() for ax in fig.axes) == 2
    with pytest.raises(ValueError, match="costs must be"):
        benchmark_plots.optimizer_curves([{**curves[0], "costs": np.ones((3, 5))}], tmp_path / "d.png")


def test_the_exploration_figure_has_a_panel_per_task_and_refuses_bad_shapes(tmp_path):
    from pi2jax.figures import benchmark_plots

    counts = np.arange(0, 44, 4)
    curves = [{"task": t, "method": m, "counts": counts, "budget": [20, 40],
               "exploration": {"traj": 0.9 ** np.arange(10), "gain": 0.8 ** np.arange(10)}}
              for t in ("a", "b", "c", "d") for m in ("pi2", "pi2-csa")]
    fig = benchmark_plots.optimizer_exploration(curves, tmp_path / "e.png")
    assert (tmp_path / "e.png").read_bytes()[:4] == b"\x89PNG"
    assert sum(ax.get_visible() for ax in fig.axes) == 4
    assert len(fig.axes[0].get_lines()) == 2 * 2 + 2 * 2  # two groups per method, two budget marks each
    with pytest.raises(ValueError, match="exploration\\['traj'\\] must be"):
        benchmark_plots.optimizer_exploration([{**curves[0], "exploration": {"traj": np.ones(5)}}], tmp_path / "f.png")


def test_the_aim_table_holds_the_adaptive_method_against_the_best_tuned_peer():
    def run(costs, successes, population=4, sigma0=None):
        return {"counts": [0, 40], "costs": [[100.0, c] for c in costs], "population": population, "sigma0": sigma0,
                "success": {"40": [{"success": float(i < successes)} for i in range(len(costs))]}}

    runs = {"pi2": run([5, 6, 7], 3), "pi2-csa": run([4, 5, 6], 3), "pycma a": run([3, 4, 9], 2, 5, 1.0),
            "evosax-snes b": run([6, 7, 8], 3, 5, 3.0)}
    res = {"task": "phantom_switch", "max_budget": 40, "runs": runs, "budgets": {"1": {"budget": 40, "runs": {
        "pi2": "pi2", "pi2-csa": "pi2-csa", "pycma": "pycma a", "evosax-snes": "evosax-snes b"}}}}
    row = optimizers.aim_table([res]).splitlines()[-1]
    # pycma's median (4) is the best peer's; pi2-csa's 5 is above it: not met, though it succeeds more
    assert row == "| phantom_switch | pycma (5, 1) | 4 | 2/3 | 5 | 3/3 | 6 | no |"
    runs["pi2-csa"] = run([3, 4, 5], 3)
    assert optimizers.aim_table([res]).splitlines()[-1].endswith("| 4 | 3/3 | 6 | yes |")
    runs["pi2-csa"] = run([3, 4, 5], 1)  # as cheap, fewer successes: not met
    assert optimizers.aim_table([res]).splitlines()[-1].endswith("| no |")


def test_an_exploration_scale_starts_every_method_off_by_it(tmp_path):
    """--exploration-scale 0.1: PI² starts with the task's sigma2 / 10 (its exploration at update
    0), pycma with its tuned sigma0 / sqrt(10); a bad value is one line and exit 2."""
    assert optimizers.main(["--quick", "--methods", "pi2", "pycma", "--sweep", "1", "--populations", "7",
                            "--exploration-scale", "0.1", "--out", str(tmp_path), "--no-plot"]) == 0
    (res,) = json.loads((tmp_path / "optimizers-quick.json").read_text())["results"]
    assert res["exploration_scale"] == 0.1
    np.testing.assert_allclose(res["runs"]["pi2"]["exploration"]["traj"][0], 0.1, rtol=1e-5)
    pycma = res["runs"]["pycma lambda=7 sigma0=1"]["exploration"]["traj"][0]
    np.testing.assert_allclose(pycma, 0.1, rtol=1e-3)  # pycma spreads its initial stds by ~1e-5
    assert "off by 0.1 in variance" in (tmp_path / "optimizers-quick.md").read_text()
    for bad in ("0", "-1", "inf"):
        with pytest.raises(SystemExit) as exit_:
            optimizers.main(["--quick", "--exploration-scale", bad])
        assert exit_.value.code == 2
