"""User tasks through the CLI: ``--task module:function``, every CLI feature, and one-line errors for bad ones."""

import csv
import json
import textwrap

import jax.numpy as jnp
import numpy as np
import pytest

from pi2jax import replay, train
from pi2jax.tasks import make_task

DWELL = "examples.planar_dwell:make_task"


def history(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def user_module(tmp_path, monkeypatch, name, body):
    """Write ``tmp_path/name.py`` and make it importable; returns "name:make_task"."""
    (tmp_path / f"{name}.py").write_text(textwrap.dedent(body))
    monkeypatch.syspath_prepend(str(tmp_path))
    return f"{name}:make_task"


def run_cli(args, capsys):
    try:
        code = train.main(args)
    except SystemExit as exit_:
        code = exit_.code
    return code, capsys.readouterr().err


@pytest.mark.slow  # full tier: the CLI, resume and replay have their own tests
def test_a_user_task_trains_resumes_and_replays(tmp_path, capsys):
    out = tmp_path / "dwell"
    code, err = run_cli(["--task", DWELL, "--updates", "2", "--out", str(out), "--checkpoint-every", "1"], capsys)
    assert code == 0, err
    code, err = run_cli(["--resume", str(out), "--task", DWELL, "--updates", "4"], capsys)
    assert code == 0 and "resumed at update 2" in err, err
    rows = history(out / "history.csv")
    assert [int(r["update"]) for r in rows] == [0, 1, 2, 3, 4]
    assert float(rows[-1]["cost"]) < float(rows[0]["cost"])
    policy = np.load(out / "policy.npz")
    assert str(policy["task"]) == "planar_dwell" and str(policy["task_ref"]) == DWELL
    assert policy["kp"].shape == (250, 2) and len(str(policy["model_sha256"])) == 64
    assert replay.main(["--policy", str(out / "policy.npz"), "--task", DWELL]) == 0
    printed = capsys.readouterr().out
    assert "planar_dwell: replayed" in printed and "dwell_error_max_m" in printed
    diff = float(printed.split("replay differs by ")[1].split(" %")[0])
    assert abs(diff) <= 10.0, printed


@pytest.mark.slow  # full tier: learn_seeds equals single runs in test_library_api.py
def test_seeds_train_together_and_match_single_runs(tmp_path, capsys):
    out = tmp_path / "seeds"
    code, err = run_cli(["--task", DWELL, "--updates", "3", "--seeds", "2", "--seed", "5", "--out", str(out)], capsys)
    assert code == 0, err
    assert "2 seeds (5-6)" in err and "median over 2 seeds" in err  # the program of --seeds 2 runs
    summary = json.loads((out / "summary.json").read_text())
    assert summary["seeds"] == [5, 6] and summary["cost_final_q25"] <= summary["cost_final_median"] <= summary["cost_final_q75"]
    assert (out / "learning_curve.png").read_bytes()[:4] == b"\x89PNG"
    finals = [float(history(out / f"seed_{s}" / "history.csv")[-1]["cost"]) for s in (5, 6)]
    assert len(set(finals)) == 2  # independent learners
    single = tmp_path / "single"
    code, err = run_cli(["--task", DWELL, "--updates", "3", "--seed", "6", "--out", str(single), "--no-plots"], capsys)
    assert code == 0, err
    batched, alone = history(out / "seed_6" / "history.csv"), history(single / "history.csv")
    # the same keys; float32 physics batched differently
    np.testing.assert_allclose([float(r["cost"]) for r in batched], [float(r["cost"]) for r in alone], rtol=1e-3)
    a, b = np.load(out / "seed_6" / "policy.npz"), np.load(single / "policy.npz")
    np.testing.assert_allclose(a["kp"], b["kp"], rtol=1e-3, atol=1e-3)


@pytest.mark.slow  # full tier: single-learner resume is in test_resume.py
def test_seeds_resume_exactly(tmp_path, capsys):
    straight, split = tmp_path / "straight", tmp_path / "split"
    common = ["--task", DWELL, "--seeds", "2", "--no-plots"]
    assert run_cli([*common, "--updates", "3", "--out", str(straight)], capsys)[0] == 0
    assert run_cli([*common, "--updates", "1", "--out", str(split)], capsys)[0] == 0
    code, err = run_cli(["--resume", str(split), "--task", DWELL, "--updates", "3", "--no-plots"], capsys)
    assert code == 0 and "resumed at update 1" in err, err
    for s in (0, 1):
        strip = lambda rows: [{k: v for k, v in r.items() if k != "wall_s"} for r in rows]  # noqa: E731
        assert strip(history(split / f"seed_{s}" / "history.csv")) == strip(history(straight / f"seed_{s}" / "history.csv"))
        a, b = np.load(split / f"seed_{s}" / "policy.npz"), np.load(straight / f"seed_{s}" / "policy.npz")
        assert all(np.array_equal(a[k], b[k]) for k in a.files)
    code, err = run_cli(["--resume", str(split), "--seeds", "3"], capsys)
    assert code == 2 and "seeds = 2, not 3" in err, err


RIGGED = """
    import jax.numpy as jnp
    from examples import planar_dwell

    def cost(record, plan, c, dt):
        step, terminal = planar_dwell.cost(record, plan, c, dt)
        # a roll-out whose first gain strays above THRESHOLD "diverges": NaN, like exploding physics
        blown = plan.kp[0, 0] > c["threshold"]
        return step, {**terminal, "rest": jnp.where(blown, jnp.nan, terminal["rest"])}

    def make_task(threshold=10.5):
        task = planar_dwell.make_task(n_rollouts=4, n_elite=1, duration=0.6)
        hp = task.hyper
        return task.replace(spec=task.spec.replace(cost_fn=cost),
                            hyper=hp._replace(cost={**hp.cost, "threshold": jnp.float32(threshold)}))

    def make_task_always_nan():
        return make_task(threshold=-1.0)
"""


@pytest.mark.slow  # full tier: failed roll-outs: test_iteration.py
def test_diverging_rollouts_are_counted_and_never_reach_the_policy(tmp_path, monkeypatch, capsys):
    name = user_module(tmp_path, monkeypatch, "rigged_dwell", RIGGED)
    out = tmp_path / "rigged"
    code, err = run_cli(["--task", name, "--updates", "4", "--out", str(out), "--no-plots"], capsys)
    assert code == 0, err
    rows = history(out / "history.csv")
    failed = [int(r["n_failed"]) for r in rows]
    assert sum(failed) > 0 and max(failed) <= 4, failed  # roll-outs blew up, and were counted
    assert sum(int(r["skipped"]) for r in rows) < 4  # the others still learned
    policy = np.load(out / "policy.npz")
    for k in ("theta_traj", "theta_gain", "q_d", "kp", "kd"):
        assert np.all(np.isfinite(policy[k])), k


def test_an_update_where_every_rollout_fails_is_skipped_and_reported(tmp_path, monkeypatch, capsys):
    name = user_module(tmp_path, monkeypatch, "rigged_dwell_all", RIGGED).replace(":make_task", ":make_task_always_nan")
    out = tmp_path / "all"
    code, err = run_cli(["--task", name, "--updates", "2", "--out", str(out), "--no-plots"], capsys)
    assert code == 0, err
    assert "update 1: every roll-out failed (NaN or inf cost); parameters left unchanged" in err
    rows = history(out / "history.csv")
    assert [int(r["skipped"]) for r in rows] == [0, 1, 1] and [int(r["n_failed"]) for r in rows] == [0, 4, 4]
    policy = np.load(out / "policy.npz")
    theta0 = make_task(name).theta0
    np.testing.assert_array_equal(policy["theta_traj"], np.asarray(theta0["traj"]))
    np.testing.assert_array_equal(policy["theta_gain"], np.asarray(theta0["gain"]))


TEMPLATE = """
from examples import planar_dwell
from pi2jax.tasks import build

def wide_cost(record, plan, cost, dt):
    return {"wide": record.q[:, :1]}, {}

def long_terminal(record, plan, cost, dt):
    return {"a": record.q[:, 0]}, {"end": record.q[:, 1]}

def two_terms(record, plan, cost, dt):
    return {"a": record.q[:, 0]}, {"end": record.q[-1, 1]}

def bad_key(record, plan, cost, dt):
    return {"a": record.q[:, 0] * cost["no_such_parameter"]}, {}

def make_task():
    s = {**dict(dt=0.004, duration=1.0, cost_fn=planar_dwell.cost, components=(), cost={"w_gain": 1.0},
                initial_gains=10.0, k_min=1.0, k_max=80.0, sigma2_traj=1.0, sigma2_gain=1.0, gamma=0.9,
                n_rollouts=4, n_elite=0), **CHANGES}
    return build.make(
        name="user", model=build.Model(planar_dwell.MJCF, planar_dwell.JOINTS, sites=("tip",)),
        motion=build.Motion(s["dt"], start=planar_dwell.START, goal=planar_dwell.GOAL, duration=s["duration"]),
        gains=build.Gains(s["initial_gains"], s["k_min"], s["k_max"]),
        cost=build.Cost(s["cost_fn"], s["cost"], components=s["components"]),
        exploration=build.Exploration(s["sigma2_traj"], s["sigma2_gain"], s["gamma"], s["n_rollouts"],
                                      n_elite=s["n_elite"]))
"""


def edited_model(old: str, new: str) -> str:
    """A user module whose task is the example's model with the actuator ``old`` replaced by ``new``."""
    return f"""
from examples import planar_dwell
from pi2jax.tasks import build
def make_task():
    xml = planar_dwell.MJCF.replace({old!r}, {new!r})
    return build.make(name="x", model=build.Model(xml, planar_dwell.JOINTS),
                      motion=build.Motion(0.004, start=(0, 0), goal=(1, 1), duration=1.0),
                      gains=build.Gains(1.0, k_min=0.0, k_max=1.0), cost=build.Cost(planar_dwell.cost, {{}}),
                      exploration=build.Exploration(1.0, 1.0, gamma=1.0, n_rollouts=2))
"""


def changed(**changes):
    return TEMPLATE + f"CHANGES = {changes!r}\n"


BAD = {
    "negative_noise": (changed(sigma2_traj=-1.0), "exploration variance sigma2_traj must be finite and >= 0"),
    "nan_noise": ("CHANGES = {'sigma2_gain': float('nan')}\n" + TEMPLATE, "exploration variance sigma2_gain must be finite"),
    "zero_noise": (changed(sigma2_traj=0.0, sigma2_gain=0.0), "at least one exploration variance must be > 0"),
    "zero_duration": (changed(duration=0.0), "duration must be finite and at least two control periods"),
    "inf_duration": ("CHANGES = {'duration': float('inf')}\n" + TEMPLATE, "duration must be finite"),
    "negative_weight": (changed(cost={"w_gain": -1.0}), "cost weight 'w_gain' must be >= 0"),
    "nan_weight": ("CHANGES = {'cost': {'w_acc': float('nan')}}\n" + TEMPLATE, "cost parameter 'w_acc' must be finite"),
    "gain_range": (changed(k_min=5.0, k_max=1.0), "gain range needs 0 <= K_min <= K_max"),
    "negative_k_min": (changed(k_min=-1.0), "gain range needs 0 <= K_min <= K_max"),
    "elites": (changed(n_elite=5), "n_elite = 5 exceeds n_rollouts = 4"),
    "one_rollout": (changed(n_rollouts=1), "n_rollouts must be >= 2"),
    "bad_gamma": (changed(gamma=0.0), "noise decay gamma must be in (0, 1]"),
    "wrong_timestep": (changed(dt=0.002), "expects a 0.002 s physics step, MJCF text has 0.004"),
    "bad_xml": ("""
        from examples import planar_dwell
        from pi2jax.tasks import build
        def make_task():
            return build.make(name="x", model=build.Model("<mujoco><worldbody><body></mujoco>", ("a",)),
                              motion=build.Motion(0.002, start=(0,), goal=(1,), duration=1.0),
                              gains=build.Gains(1.0, k_min=0.0, k_max=1.0), cost=build.Cost(planar_dwell.cost, {}),
                              exploration=build.Exploration(1.0, 1.0, gamma=1.0, n_rollouts=2))
        """, "cannot load MJCF text"),
    "missing_file": ("""
        from examples import planar_dwell
        from pi2jax.tasks import build
        def make_task():
            return build.make(name="x", model=build.Model("/no/such/robot.xml", ("a",)),
                              motion=build.Motion(0.002, start=(0,), goal=(1,), duration=1.0),
                              gains=build.Gains(1.0, k_min=0.0, k_max=1.0), cost=build.Cost(planar_dwell.cost, {}),
                              exploration=build.Exploration(1.0, 1.0, gamma=1.0, n_rollouts=2))
        """, "cannot load /no/such/robot.xml"),
    "missing_joint": ("""
        from examples import planar_dwell
        from pi2jax.tasks import build
        def make_task():
            return build.make(name="x", model=build.Model(planar_dwell.MJCF, ("shoulder", "wrist")),
                              motion=build.Motion(0.004, start=(0, 0), goal=(1, 1), duration=1.0),
                              gains=build.Gains(1.0, k_min=0.0, k_max=1.0), cost=build.Cost(planar_dwell.cost, {}),
                              exploration=build.Exploration(1.0, 1.0, gamma=1.0, n_rollouts=2))
        """, "MJCF text has no joint named 'wrist'"),
    "missing_actuator": (edited_model('<motor name="elbow" joint="elbow" ctrlrange="-12 12"/>', ''),
                         "MJCF text has no actuator on joint 'elbow'"),
    "position_servo": (edited_model('<motor name="elbow" joint="elbow" ctrlrange="-12 12"/>',
                                    '<position name="elbow" joint="elbow" kp="10" ctrlrange="-12 12"/>'),
                       "actuator 'elbow' on joint 'elbow' is not a torque motor (it is a servo"),
    "velocity_servo": (edited_model('<motor name="shoulder" joint="shoulder" ctrlrange="-12 12"/>',
                                    '<velocity name="sv" joint="shoulder" kv="2"/>'),
                       "actuator 'sv' on joint 'shoulder' is not a torque motor"),
    "component_typo": (changed(cost_fn="COST", components=("a", "endd")).replace("'COST'", "two_terms"),
                       "components do not match the cost function (not returned by the cost function: endd; "
                       "returned but not listed: end)"),
    "components_of_a_task_built_by_hand": (
        changed(cost_fn="COST").replace("'COST'", "two_terms")
        + "\n_make = make_task\ndef make_task():\n    return _make().replace_info(components=('via',))\n",
        "components do not match the cost function"),
    "step_cost_shape": (changed(cost_fn="COST").replace("'COST'", "wide_cost"),
                        "step cost 'wide' has shape (250, 1), expected (250,) (N = 250 control steps)"),
    "terminal_cost_shape": (changed(cost_fn="COST").replace("'COST'", "long_terminal"),
                            "terminal cost 'end' has shape (250,), expected ()"),
    "cost_crashes": (changed(cost_fn="COST").replace("'COST'", "bad_key"),
                     "KeyError: 'no_such_parameter'"),
    "not_a_task": ("def make_task():\n    return 42\n", "make_task() returned int, not a pi2jax Task"),
    "crashes": ("def make_task():\n    return {}['x']\n", "failed to build: KeyError"),
    "no_function": ("x = 1\n", "has no function make_task"),
    "import_error": ("import no_such_package_here\n", "cannot import"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_user_tasks_are_one_line_errors_and_write_nothing(tmp_path, monkeypatch, capsys, case):
    body, message = BAD[case]
    name = user_module(tmp_path, monkeypatch, f"bad_{case}", body)
    out = tmp_path / "out"
    code, err = run_cli(["--task", name, "--out", str(out)], capsys)
    assert code == 2, err
    assert message in err and len(err.strip().splitlines()) == 1, err
    assert err.startswith("python -m pi2jax.train: error: ")
    assert not out.exists() or not any(out.iterdir())


@pytest.mark.parametrize("args, message", [
    (["--task", "no_module_by_this_name:make_task"], "cannot import no_module_by_this_name"),
    (["--task", "pi2jax.tasks:nope"], "module pi2jax.tasks has no function nope"),
    (["--task", "phantom_switch", "--rollouts", "2"], "n_elite = 4 exceeds n_rollouts = 2"),
    (["--task", DWELL, "--seed", str(2**32 - 2), "--seeds", "4"], "goes past the largest seed"),
    (["--task", DWELL, "--seeds", "0"], "--seeds: must be >= 1"),
])
def test_more_bad_arguments(tmp_path, capsys, args, message):
    code, err = run_cli([*args, "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1, err


def test_the_cost_check_keeps_dt_a_python_number(tmp_path, monkeypatch):
    """The contract check runs the cost function as the iteration does: dt a Python float, so a
    cost that slices by it builds; a failure says where in the cost function it happened."""
    from examples import planar_dwell
    from pi2jax.tasks import build

    def window(record, plan, cost, dt):
        k = round(0.1 / dt)  # a step count from dt: needs dt static
        return {"late": jnp.sum(record.qdot[-k:] ** 2) * jnp.ones(record.q.shape[0]) / k}, {}

    settings = dict(name="window", model=build.Model(planar_dwell.MJCF, planar_dwell.JOINTS),
                    motion=build.Motion(0.004, start=(0, 0), goal=(1, 1), duration=1.0),
                    gains=build.Gains(1.0, k_min=0.0, k_max=1.0),
                    exploration=build.Exploration(1.0, 1.0, gamma=1.0, n_rollouts=2))
    task = build.make(cost=build.Cost(window, {}), **settings)
    assert task.info.components == ("late",)

    def broken(record, plan, cost, dt):
        return {"x": record.q[:, 0] * cost["missing"]}, {}

    with pytest.raises(ValueError, match=r"failed on a roll-out's record at .*test_user_tasks.py:\d+: KeyError") as err:
        build.make(cost=build.Cost(broken, {}), **settings)
    assert "\n" not in str(err.value)
