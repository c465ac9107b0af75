"""The typed settings: a run's RunConfig (its JSON form is a checkpoint's config) and the groups
of pi2jax.tasks.build.make, each refusing a bad value in one line that names it."""

import dataclasses
import json
import subprocess
import sys

import numpy as np
import pytest

from pi2jax import train
from pi2jax.learner.run_config import BOUNDS, ConfigError, RunConfig
from pi2jax.tasks import build

# The keys of a checkpoint's config, as every checkpoint since --randomize holds them.
KEYS = ["task", "seed", "seeds", "n_rollouts", "n_elite", "bound_gain_weights", "engine", "updates",
        "method", "randomize"]


def one_line(err) -> str:
    text = str(err.value)
    assert "\n" not in text and text, text
    return text


@pytest.mark.parametrize("config", [
    RunConfig(task="phantom_viapoint"),
    RunConfig(task="examples.planar_dwell:make_task", seed=7, seeds=3, n_rollouts=6, n_elite=2,
              bound_gain_weights=True, engine="mujoco", updates=40, method="pi2-cma"),
    RunConfig(task="kuka_viapoint", seed=2**32 - 1, n_elite=0, method="my.module:Method",
              randomize="mass=0.2,torque=0.1,delay=2"),
])
def test_the_json_round_trip_gives_an_equal_config(config):
    data = config.to_json()
    assert list(data) == KEYS
    again = RunConfig.from_json(json.loads(json.dumps(data)), where="x")
    assert again == config and again.to_json() == data


def test_the_config_is_frozen_and_replace_checks_again():
    config = RunConfig(task="phantom_viapoint")
    with pytest.raises(dataclasses.FrozenInstanceError):
        config.seed = 3
    assert config.replace(updates=200).updates == 200 and config.updates == 100
    with pytest.raises(ConfigError) as err:
        config.replace(seeds=0)
    assert one_line(err).startswith("seeds = 0: must be an integer from 1 to 4096")


@pytest.mark.parametrize("field, value, rule", [
    ("task", "", "a non-empty string"),
    ("task", 3, "a non-empty string"),
    ("seed", -1, "an integer from 0 to 4294967295"),
    ("seed", 2**32, "an integer from 0 to 4294967295"),
    ("seed", True, "an integer"),
    ("seeds", 0, "an integer from 1 to 4096"),
    ("seeds", 4097, "an integer from 1 to 4096"),
    ("seeds", 2.0, "an integer"),
    ("n_rollouts", 1, "an integer >= 2, or None"),
    ("n_rollouts", 6.0, "an integer >= 2, or None"),
    ("n_elite", -1, "an integer >= 0, or None"),
    ("bound_gain_weights", 1, "True or False"),
    ("bound_gain_weights", None, "True or False"),
    ("engine", "warp", "must be one of mjx, mujoco"),
    ("engine", 3, "must be one of mjx, mujoco"),  # None: the task's own
    ("updates", 0, "an integer >= 1"),
    ("updates", None, "an integer >= 1"),
    ("method", "bogus", "must be one of pi2, pibb, pi2-cma"),
    ("randomize", "delay=2,mass=0.2", "the canonical text of a randomisation"),  # not in order
    ("randomize", "mass=1.5", "the canonical text of a randomisation"),
    ("randomize", None, "the canonical text of a randomisation"),
])
def test_every_fields_bad_value_is_refused_in_one_line(field, value, rule):
    good = RunConfig(task="phantom_viapoint").to_json()
    with pytest.raises(ConfigError) as err:
        RunConfig(**{**good, field: value})
    text = one_line(err)
    assert text.startswith(f"{field} = {value!r}: ") and rule in text, text
    assert (err.value.field, err.value.value) == (field, value)
    # the same value in a checkpoint's config: the file, the field, the value and the rule
    with pytest.raises(ValueError) as err:
        RunConfig.from_json({**good, field: value}, where="run/checkpoint.npz")
    text = one_line(err)
    where = "run/checkpoint.npz: its config has"
    assert text.startswith(f"{where} {field} = {value!r}, which no run has (")
    assert rule in text


def test_a_checkpoints_config_names_its_tasks_engine_and_method():
    built = RunConfig(task="phantom_viapoint", n_rollouts=4, n_elite=0, engine="mjx", method="pi2").to_json()
    assert RunConfig(task="phantom_viapoint").engine is None  # a new run: the task's own
    for field in ("engine", "method"):
        with pytest.raises(ValueError, match=f"its config has {field} = None, which no run has"):
            RunConfig.from_json({**built, field: None}, where="x", built=True)


def test_seeds_past_the_largest_seed_are_refused():
    RunConfig(task="x:y", seed=2**32 - 4, seeds=4)
    with pytest.raises(ConfigError) as err:
        RunConfig(task="x:y", seed=2**32 - 4, seeds=5)
    assert "goes past the largest seed, 4294967295" in one_line(err) and err.value.field == "seeds"


@pytest.mark.parametrize("edit, message", [
    (lambda d: {k: v for k, v in d.items() if k != "seed"}, "x: its config lacks 'seed'"),
    (lambda d: {k: v for k, v in d.items() if k != "task"}, "x: its config lacks 'task'"),
    (lambda d: {**d, "elites": 2}, "x: its config has the unknown key 'elites'"),
    (lambda d: {**d, "optimizer": "pibb"}, "x: its config has both 'optimizer' and 'method'"),
    (lambda d: {**d, "n_rollouts": "4"}, "x: its config has n_rollouts = '4', which no run has"),
    (lambda d: [d], "x: its config is a list, not a JSON object"),
])
def test_from_json_is_strict(edit, message):
    with pytest.raises(ValueError) as err:
        data = RunConfig(task="phantom_viapoint", n_rollouts=4, n_elite=0).to_json()
        RunConfig.from_json(edit(data), where="x")
    assert one_line(err).startswith(message), str(err.value)


def test_a_built_runs_config_holds_its_tasks_numbers():
    data = RunConfig(task="phantom_viapoint").to_json()
    assert RunConfig.from_json(data).n_rollouts is None
    with pytest.raises(ValueError) as err:
        RunConfig.from_json(data, where="x", built=True)
    assert one_line(err).startswith("x: its config has n_rollouts = None, which no run has")


def test_an_old_checkpoints_config_is_read_as_it_was_meant():
    now = RunConfig(task="phantom_viapoint", n_rollouts=4, n_elite=0, engine="mjx", method="pi2").to_json()
    before_methods = {k: v for k, v in now.items() if k != "method"}
    assert RunConfig.from_json(before_methods, built=True).method == "pi2"
    named_optimizer = {**before_methods, "optimizer": "pi2-cma"}
    assert RunConfig.from_json(named_optimizer, built=True) == RunConfig(**{**now, "method": "pi2-cma"})
    before_seeds = {k: v for k, v in before_methods.items() if k != "seeds"}
    config = RunConfig.from_json(before_seeds, built=True)
    assert config.seeds == 1 and config.method == "pi2" and config.to_json() == now
    before_randomize = {k: v for k, v in now.items() if k != "randomize"}
    assert RunConfig.from_json(before_randomize, built=True).randomize == "none"


@pytest.mark.parametrize("field", sorted(BOUNDS))
def test_the_flags_read_the_configs_bounds(field, capsys):
    flag = train.FLAGS[field]
    lo, hi = BOUNDS[field]
    assert getattr(train.parser().parse_args([flag, str(lo)]), flag[2:]) == lo
    refused = [(lo - 1, f">= {lo}")] + ([(hi + 1, f"<= {hi}")] if hi is not None else [])
    if hi is not None:
        assert getattr(train.parser().parse_args([flag, str(hi)]), flag[2:]) == hi
    for value, rule in refused:
        with pytest.raises(SystemExit):
            train.parser().parse_args([flag, str(value)])
        err = capsys.readouterr().err
        assert f"{flag}: must be {rule}, got {value}" in err, err


def test_the_config_module_imports_no_jax():
    code = ("import sys, pi2jax.learner.run_config\n"
            "print(sorted(m for m in ('jax', 'numpy', 'mujoco') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


# pi2jax.tasks.build.make's groups: each refuses a bad number in one line, naming the group
EXPLORATION = dict(sigma2_traj=1.0, sigma2_gain=1.0, gamma=0.9, n_rollouts=4)
GAINS = dict(initial=1.0, k_min=0.5, k_max=2.0)


def exploration(**changes):
    return build.Exploration(**{**EXPLORATION, **changes})


def gains(**changes):
    return build.Gains(**{**GAINS, **changes})


def motion(**changes):
    return build.Motion(**{**dict(dt=0.01, start=(0.0,), goal=(1.0,), duration=1.0), **changes})


def cost(params=None, fn=lambda *a: None):
    return build.Cost(fn, {} if params is None else params)


def model(**changes):
    return build.Model(**{**dict(xml="<mujoco/>", joints=("a",)), **changes})


@pytest.mark.parametrize("make, message", [
    (lambda: exploration(sigma2_traj=-1.0),
     "Exploration: exploration variance sigma2_traj must be finite and >= 0, got -1.0"),
    (lambda: exploration(sigma2_gain=float("nan")),
     "Exploration: exploration variance sigma2_gain must be finite and >= 0, got nan"),
    (lambda: exploration(sigma2_traj=0.0, sigma2_gain=0.0),
     "Exploration: at least one exploration variance must be > 0"),
    (lambda: exploration(gamma=0.0), "Exploration: noise decay gamma must be in (0, 1], got 0.0"),
    (lambda: exploration(gamma="high"), "Exploration: gamma must be a number, got 'high'"),
    (lambda: exploration(h=0.0), "Exploration: temperature h must be > 0, got 0.0"),
    (lambda: exploration(n_rollouts=1), "Exploration: n_rollouts must be >= 2, got 1"),
    (lambda: exploration(n_rollouts=4.0), "Exploration: n_rollouts must be an integer, got 4.0"),
    (lambda: exploration(n_elite=-1), "Exploration: n_elite must be >= 0, got -1"),
    (lambda: exploration(n_elite=5), "Exploration: n_elite = 5 exceeds n_rollouts = 4"),
    (lambda: exploration(noise_per_step="yes"), "Exploration: noise_per_step must be True or False"),
    (lambda: gains(k_min=3.0), "Gains: gain range needs 0 <= K_min <= K_max (finite), got K_min 3"),
    (lambda: gains(k_min=-1.0), "Gains: gain range needs 0 <= K_min <= K_max"),
    (lambda: gains(k_max=(1.0, np.inf)), "Gains: gain range needs 0 <= K_min <= K_max"),
    (lambda: gains(initial=float("nan")), "Gains: initial gains must be finite"),
    (lambda: gains(k_min=(0.5, 0.5), k_max=(2.0, 2.0, 2.0)),
     "Gains: initial, k_min and k_max must each be one number or one per joint"),
    (lambda: gains(n_basis=0), "Gains: n_basis must be >= 1, got 0"),
    (lambda: motion(dt=0.0), "Motion: control period dt must be > 0, got 0.0"),
    (lambda: motion(duration=0.01),
     "Motion: duration must be finite and at least two control periods, got 0.01 s at dt = 0.01 s"),
    (lambda: motion(duration=None), "Motion: give demo, or start, goal and duration"),
    (lambda: motion(goal=(1.0, 2.0)), "Motion: start and goal must be finite angles, one per joint"),
    (lambda: motion(start=None, goal=None, duration=None, demo=np.zeros((1, 2))),
     "Motion: the demonstration must be a finite (N, D) array with N >= 2, got shape (1, 2)"),
    (lambda: motion(demo=np.zeros((5, 2))), "Motion: give demo, or start, goal and duration, not"),
    (lambda: motion(n_basis=2.5), "Motion: n_basis must be an integer, got 2.5"),
    (lambda: cost({"w_gain": -1.0}), "Cost: cost weight 'w_gain' must be >= 0"),
    (lambda: cost({"target": (0.0, np.nan)}), "Cost: cost parameter 'target' must be finite"),
    (lambda: cost(fn="cost"), "Cost: fn must be a cost function, got 'cost'"),
    (lambda: cost([("w", 1.0)]), "Cost: params must be a dict of the cost function's parameters"),
    (lambda: model(joints="shoulder"), "Model: joints must be a sequence of names, got 'shoulder'"),
    (lambda: model(feedforward="gravity"), "Model: feedforward must be one of none, bias"),
    (lambda: model(start_qpos=(0.0, np.nan)), "Model: start_qpos must be finite"),
])
def test_build_groups_refuse_a_bad_number_in_one_line(make, message):
    with pytest.raises(ValueError) as err:
        make()
    assert one_line(err).startswith(message), str(err.value)


def test_build_groups_keep_their_numbers_as_given():
    """Converted to floats and tuples of floats, exactly: the tasks they build are bit for bit
    those of the numbers themselves."""
    k = build.Gains(initial=np.array([60.0, 25.5]), k_min=np.float32(0.1), k_max=(300, 300.0))
    assert (k.initial, k.k_min, k.k_max) == ((60.0, 25.5), float(np.float32(0.1)), (300.0, 300.0))
    assert k == build.Gains(initial=(60.0, 25.5), k_min=float(np.float32(0.1)), k_max=300.0 * np.ones(2))
    ex = build.Exploration(np.float64(2.0), 1, 0.95, np.int64(4), n_elite=np.int32(4))
    assert (ex.sigma2_gain, ex.n_rollouts, ex.n_elite) == (1.0, 4, 4) and type(ex.n_rollouts) is int
    demo = np.linspace(0.0, 1.0, 10, dtype=np.float32)[:, None]
    m = build.Motion(0.01, demo=demo)
    assert m.demonstration().dtype == np.float64 and np.array_equal(m.demonstration(), demo)
    with pytest.raises(ValueError):
        m.demo[0, 0] = 5.0  # a copy, read-only: the group stays what it was made
    params = {"w_gain": 1.0}
    c = build.Cost(lambda *a: None, params)
    params["w_gain"] = -1.0
    assert c.params["w_gain"] == 1.0


def test_make_refuses_what_is_not_its_groups():
    from examples import planar_dwell

    groups = dict(model=build.Model(planar_dwell.MJCF, planar_dwell.JOINTS),
                  motion=build.Motion(0.004, start=(0.0, 0.0), goal=(1.0, 1.0), duration=1.0),
                  gains=build.Gains(initial=1.0, k_min=0.0, k_max=1.0),
                  cost=build.Cost(lambda record, plan, c, dt: ({"gain": plan.kp.sum(axis=1)}, {}), {}),
                  exploration=build.Exploration(1.0, 1.0, 1.0, 2))
    wrong = [("gains", GAINS, "x: gains must be a pi2jax.tasks.build.Gains, got dict"),
             ("gains", build.Gains(initial=(1.0, 1.0, 1.0), k_min=0.0, k_max=1.0),
              "x: gains.initial has 3 values for 2 joints"),
             ("motion", build.Motion(0.004, start=(0.0,), goal=(1.0,), duration=1.0),
              "x: demonstration has 1 DOFs, 2 joints named")]
    for group, value, message in wrong:
        with pytest.raises(ValueError) as err:
            build.make(name="x", **{**groups, group: value})
        assert one_line(err) == message
    assert build.make(name="x", **groups).info.components == ("gain",)
