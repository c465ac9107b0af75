"""One cost per roll-out: optimizer.episodic against a NumPy loop of reward-weighted averaging, on a
black-box function, and the refusal of a basis that would drop exploration."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from pi2jax.learner import optimizer


def reference_step(theta, samples, fitness, h=10.0):
    """theta + sum_k P_k (samples_k - theta), P_k = exp(-h (J_k - min J) / (max J - min J)) normalised
    over the roll-outs with a finite J (Table 1's probabilities of one cost per roll-out)."""
    theta, samples, fitness = (np.asarray(x, np.float64) for x in (theta, samples, fitness))
    ok = np.isfinite(fitness)
    lo, hi = fitness[ok].min(), fitness[ok].max()
    p = np.zeros(len(fitness))
    for k in range(len(fitness)):
        if ok[k]:
            p[k] = np.exp(-h * (fitness[k] - lo) / (hi - lo)) if hi > lo else 1.0
    p /= p.sum()
    return theta + sum(p[k] * (samples[k] - theta) for k in range(len(fitness)) if ok[k])


def test_one_update_is_reward_weighted_averaging(x64):
    opt = optimizer.episodic(5, n_rollouts=6)
    params = opt.default_params._replace(sigma2=0.3)
    theta0 = jnp.arange(5.0) / 10
    state = opt.init(None, theta0, params)
    samples, state = opt.ask(jax.random.PRNGKey(0), state, params)
    fitness = jnp.sum(samples ** 2, axis=1).at[2].set(jnp.nan)  # a failed roll-out: weight 0
    new, metrics = opt.tell(None, samples, fitness, state, params)
    np.testing.assert_allclose(np.asarray(new.theta), reference_step(theta0, samples, fitness), rtol=1e-10)
    assert int(metrics.n_excluded) == 1 and float(new.best_cost) == pytest.approx(float(jnp.nanmin(fitness)))


def test_it_minimises_a_black_box_function():
    """A shifted, badly scaled quadratic in 8 parameters: no basis, no time steps."""
    b = 8
    scale, shift = jnp.logspace(0, 2, b), jnp.linspace(-1.0, 1.0, b)

    def f(x):  # (K, B) -> (K,)
        return jnp.sum(scale * (x - shift) ** 2, axis=-1)

    opt = optimizer.episodic(b, n_rollouts=10, n_elite=3)
    params = opt.default_params._replace(sigma2=0.5, gamma=0.97)

    @jax.jit
    def step(state, key):
        key_ask, key_tell = jax.random.split(key)
        population, state = opt.ask(key_ask, state, params)
        return opt.tell(key_tell, population, f(population), state, params)

    state = opt.init(None, jnp.zeros(b), params)
    before = float(f(state.theta))
    for key in jax.random.split(jax.random.PRNGKey(1), 150):
        state, _ = step(state, key)
    assert float(f(state.theta)) < 0.01 * before, (before, float(f(state.theta)))


def test_bad_shapes_and_bases_are_one_line():
    opt = optimizer.episodic(4, n_rollouts=3)
    state = opt.init(None, jnp.zeros(4), opt.default_params)
    samples, _ = opt.ask(jax.random.PRNGKey(0), state, opt.default_params)
    cases = [
        (lambda: opt.tell(None, samples, jnp.zeros((3, 4)), state, opt.default_params),
         r"fitness has shape \(3, 4\), expected \(K,\) = \(3,\)"),
        (lambda: optimizer.make(jnp.ones((1, 6)), n_rollouts=4), r"has rank 1 < B = 6.*optimizer.episodic"),
        (lambda: optimizer.make(jnp.ones((20, 6)), n_rollouts=4), r"\(N, B\) = \(20, 6\) has rank 1 < B = 6"),
        (lambda: optimizer.episodic(0, n_rollouts=4), "n_params must be an integer >= 1"),
    ]
    for call, message in cases:
        with pytest.raises(ValueError, match=message) as err:
            call()
        assert "\n" not in str(err.value)
