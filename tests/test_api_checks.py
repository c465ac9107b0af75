"""Values a library user gets wrong are one-line errors at the call, not NaNs or a traceback from
deep inside: tunable numbers, parameter shapes, a demonstration's ends; and a tunable number is
changed in one call."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from pi2jax.maths import dmp
from pi2jax.learner import optimizer
from pi2jax.learner import iteration as it


def one_line(call, match):
    with pytest.raises(ValueError, match=match) as err:
        call()
    assert "\n" not in str(err.value), err.value


def test_with_hyper_changes_numbers_in_one_call(dwell_task):
    task = dwell_task
    t = task.with_hyper(h=5.0, sigma2={"traj": 100.0}, cost={"w_gain": 2 * task.hyper.cost["w_gain"]})
    assert float(t.hyper.h) == 5.0 and t.hyper.h.dtype == task.hyper.h.dtype
    assert float(t.hyper.sigma2["traj"]) == 100.0
    assert t.hyper.sigma2["gain"] is task.hyper.sigma2["gain"]  # the other key kept
    assert float(t.hyper.cost["w_gain"]) == pytest.approx(2 * float(task.hyper.cost["w_gain"]))
    assert t.spec is task.spec and float(task.hyper.h) == 10.0  # the task itself unchanged
    one_line(lambda: task.with_hyper(temperature=1.0), "Hyper has no field 'temperature'")
    one_line(lambda: task.with_hyper(sigma2={"trajectory": 1.0}), "hyper.sigma2 has no key 'trajectory'")
    one_line(lambda: task.with_hyper(k_min=np.ones(5)), r"hyper.k_min has shape \(2,\), got a value of shape \(5,\)")
    one_line(lambda: task.with_hyper(sigma2={"traj": -1.0}), r"hyper.sigma2\['traj'\] must be finite and >= 0")
    one_line(lambda: task.with_hyper(sigma2={"gain": np.nan}), r"hyper.sigma2\['gain'\] must be finite and >= 0")


def test_the_optimizer_refuses_bad_numbers_before_it_samples():
    opt = optimizer.make(jnp.eye(4), n_rollouts=3)
    params = opt.default_params
    state = opt.init(None, jnp.zeros(4), params)
    key = jax.random.PRNGKey(0)
    one_line(lambda: opt.ask(key, state, params._replace(sigma2=-0.1)), r"params.sigma2 must be finite and >= 0")
    one_line(lambda: opt.ask(key, state, params._replace(gamma=np.inf)), r"params.gamma must be finite and >= 0")
    samples, _ = opt.ask(key, state, params)
    one_line(lambda: opt.tell(None, samples, jnp.zeros((3, 4)), state, params._replace(h=np.nan)),
             r"params.h must be finite and >= 0")
    one_line(lambda: opt.init(None, jnp.zeros(4), params._replace(control_weight=-1.0)),
             r"params.control_weight must be finite and >= 0")
    # inside jit the values are not known: no check, and no error for good ones
    jax.jit(opt.ask)(key, state, params)


def test_parameters_of_the_wrong_shape_are_named(dwell_task):
    task = dwell_task
    d, b = task.theta0["traj"].shape
    bad = {**task.theta0, "traj": jnp.zeros((d, b + 1))}
    one_line(lambda: it.roll_out(task, bad), rf"parameters\['traj'\] must be \({d}, {b}\)")
    one_line(lambda: it.evaluate(task, {"traj": task.theta0["traj"]}), "must be a dict with keys 'traj' and 'gain'")
    one_line(lambda: it.evaluate(task, task.theta0["traj"]), "must be a dict with keys 'traj' and 'gain', got ndarray|got Array")


def test_a_minimum_jerk_demonstration_needs_ends_of_one_length():
    one_line(lambda: dmp.minimum_jerk([0.0, 1.0], [1.0, 2.0, 3.0], 10, 0.01),
             r"q0 and goal must be \(D,\) of one length, got shapes \(2,\) and \(3,\)")
    assert dmp.minimum_jerk([0.0, 1.0], [1.0, 2.0], 10, 0.01).q.shape == (10, 2)


def test_with_hyper_takes_one_value_for_a_dict_and_refuses_what_build_refuses(dwell_task):
    task = dwell_task
    t = task.with_hyper(sigma2=100.0)
    assert float(t.hyper.sigma2["traj"]) == float(t.hyper.sigma2["gain"]) == 100.0
    one_line(lambda: task.with_hyper(h="abc"), "hyper.h takes numbers, got 'abc'")
    one_line(lambda: task.with_hyper(gamma=-2.0), r"hyper.gamma must be in \(0, 1\]")
    one_line(lambda: task.with_hyper(gamma=1.5), r"hyper.gamma must be in \(0, 1\]")
    one_line(lambda: task.with_hyper(h=0.0), "hyper.h must be finite and > 0")
    one_line(lambda: task.with_hyper(cost={"w_gain": -1.0}), r"hyper.cost\['w_gain'\] is a weight")
    one_line(lambda: task.with_hyper(k_min=task.hyper.k_max + 1.0), "need 0 <= K_min <= K_max")
    one_line(lambda: task.with_hyper(control_weight={"gain": -0.1}), r"hyper.control_weight\['gain'\] must be")
