"""benchmarks.randomized: its tables and figures from a result, and the perturbations it runs."""

import json

from benchmarks import randomized as rb


def _policy(successes):
    rows = [{"name": n, "params": p, "success": s, "cost": 1.0} for (n, p), s in zip(ROWS, successes)]
    return {"dir": "x", "cost_final": 2.0, "cost_gain": 1.0, "success": successes[0],
            "updates_s": 1.0, "robustness": rows}


ROWS = [("nominal", {"gain_factor": 1.0, "gain_joint": None}),
        ("gains -10%", {"gain_factor": 0.9, "gain_joint": None}),
        ("mass +20%", {"gain_factor": 1.0, "gain_joint": None, "error_kind": "mass", "error_value": 0.2}),
        ("gain EB -10%", {"gain_factor": 0.9, "gain_joint": "EB"})]


def test_tables_and_figures_from_a_result(tmp_path):
    task = {"ranges": "mass=0.2", "seeds": 2,
            "nominal": {"policies": [_policy([1, 0, 0, 1]), _policy([1, 1, 0, 0])]},
            "per roll-out": {"policies": [_policy([1, 1, 1, 1]), _policy([1, 1, 1, 0])]},
            "per update": {"policies": [_policy([1, 1, 1, 1]), _policy([0, 0, 0, 0])]},
            "timing": {"ms_per_update": {"nominal": 10.0, "per roll-out": 11.0}}}
    result = {"command": "python -m benchmarks.randomized", "tasks": {"phantom_viapoint": task},
              "machine": {"cpu": "cpu", "cores": 2, "jax": "x", "mujoco": "y", "wall_s": 1.0}}
    assert rb.succeeding(task, "nominal") == {"nominal": 2, "gains -10%": 1, "mass +20%": 0,
                                              "gain EB -10%": 1}
    text = rb.tables(result)
    assert "| mass +20%: policies that succeed | 0/2 | 2/2 | 1/2 |" in text
    assert "| 10.0 | 11.0 (1.10x) |  |" in text
    assert rb.kind_of(ROWS[2][1]) == ("mass", 0.2) and rb.kind_of(ROWS[1][1])[0] == "gains (all joints)"
    assert rb.kind_of(ROWS[3][1]) is None
    report = tmp_path / "randomized.json"
    report.write_text(json.dumps(result))
    assert rb.main(["--report", str(report)]) == 0
    assert (tmp_path / "randomized-phantom_viapoint.png").stat().st_size > 0
    assert "mass +20%" in (tmp_path / "randomized.md").read_text()


def test_every_tasks_ranges_are_valid_and_the_noise_is_left_out():
    from pi2jax.base import error_spec
    from pi2jax.tasks import make_task

    for name, text in rb.RANGES.items():
        assert error_spec.canonical(text) == text, name
    chosen = rb.perturbations(make_task("phantom_viapoint"))
    assert chosen and not any(p.noisy for p in chosen)
    assert any(p.error_kind == "mass" for p in chosen)
