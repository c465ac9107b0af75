"""PI² core: transformations, robustness. (Table 1 line by line: test_pi2_reference.py.)"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from pi2jax.maths import dmp
from pi2jax.maths.pi2 import pi2_update, probabilities

K, N, D, B = 4, 50, 3, 5


def inputs(seed=0, scale=1.0):
    rng = np.random.default_rng(seed)
    b = dmp.basis(B, N, 0.01)
    f = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
    return dict(
        theta={"traj": f(rng.normal(size=(D, B))), "gain": f(rng.normal(size=(D, B)))},
        eps={"traj": f(rng.normal(size=(K, N, D, B))), "gain": f(rng.normal(size=(K, N, D, B)))},
        basis={"traj": f(b.psi * b.s[:, None]), "gain": f(b.psi)},
        activations={"traj": f(b.w), "gain": f(b.w)},
        state_costs=f(scale * rng.uniform(0, 1, (K, N))),
        terminal_costs=f(scale * rng.uniform(0, 10, (K,))),
        control_weight={"traj": f(0.01), "gain": f(0.0)},
        h=f(10.0),
    )


def test_jit_equals_eager():
    x = inputs()
    eager = pi2_update(**x)
    jitted = jax.jit(pi2_update)(**x)
    for a, b in zip(jax.tree.leaves(eager), jax.tree.leaves(jitted)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-5, atol=1e-6)


def test_vmap_equals_loop():
    xs = [inputs(seed) for seed in range(3)]
    stacked = jax.tree.map(lambda *a: jnp.stack(a), *xs)
    batched = jax.vmap(pi2_update)(**stacked)
    for i, x in enumerate(xs):
        single = pi2_update(**x)
        for a, b in zip(jax.tree.leaves(single), jax.tree.leaves(batched)):
            np.testing.assert_allclose(np.asarray(a), np.asarray(b)[i], rtol=1e-5, atol=1e-6)


def test_second_call_with_other_numbers_does_not_recompile():
    f = jax.jit(pi2_update)
    f(**inputs(0))
    size = f._cache_size()
    x = inputs(1)
    x["h"] = jnp.float32(3.0)
    x["control_weight"] = {"traj": jnp.float32(1.0), "gain": jnp.float32(2.0)}
    f(**x)
    assert f._cache_size() == size


def test_lower_cost_rollout_pulls_the_update():
    x = inputs()
    # roll-out 0 is far cheaper everywhere: the update is (almost) its projected noise
    x["state_costs"] = x["state_costs"].at[0].set(-100.0)
    r = pi2_update(**x)
    assert np.all(np.asarray(r.probabilities[0]) > 0.99)
    single = pi2_update(**{**x, "eps": jax.tree.map(lambda e: jnp.broadcast_to(e[:1], e.shape), x["eps"])})
    for g in ("traj", "gain"):
        np.testing.assert_allclose(np.asarray(r.delta[g]), np.asarray(single.delta[g]), atol=5e-3)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_rollouts_get_zero_probability_and_are_counted(bad):
    x = inputs()
    x["state_costs"] = x["state_costs"].at[1, 10].set(bad)
    x["terminal_costs"] = x["terminal_costs"].at[2].set(bad)
    r = pi2_update(**x)
    assert int(r.n_excluded) == 2
    P = np.asarray(r.probabilities)
    assert np.all(P[2] == 0) and np.all(P[1] == 0)  # a NaN at step 10 rules roll-out 1 out at every step
    np.testing.assert_allclose(P.sum(axis=0), 1.0, rtol=1e-5)
    assert all(np.all(np.isfinite(np.asarray(d))) for d in r.delta.values())
    # the result equals the update over the remaining roll-outs alone
    keep = np.array([0, 3])
    sub = {**x, "eps": jax.tree.map(lambda e: e[keep], x["eps"]), "state_costs": x["state_costs"][keep],
           "terminal_costs": x["terminal_costs"][keep]}
    ref = pi2_update(**sub)
    np.testing.assert_allclose(P[keep], np.asarray(ref.probabilities), rtol=1e-5)
    for g in ("traj", "gain"):
        np.testing.assert_allclose(np.asarray(r.delta[g]), np.asarray(ref.delta[g]), rtol=1e-5, atol=1e-7)


def test_all_rollouts_invalid_gives_zero_update():
    x = inputs()
    r = pi2_update(**x, valid=jnp.zeros((K,), bool))
    assert int(r.n_excluded) == K
    assert all(np.all(np.asarray(d) == 0) for d in r.delta.values())


@pytest.mark.parametrize("costs", ["equal", "huge", "tiny-differences"])
def test_probabilities_stay_finite(costs):
    S = {"equal": np.full((K, N), 3.0), "huge": np.full((K, N), 1e30) * np.arange(1, K + 1)[:, None],
         "tiny-differences": 1.0 + 1e-12 * np.arange(K)[:, None] * np.ones((K, N))}[costs]
    P = np.asarray(probabilities(jnp.asarray(S, jnp.float32), jnp.float32(10.0)))
    assert np.all(np.isfinite(P))
    np.testing.assert_allclose(P.sum(axis=0), 1.0, rtol=1e-6)
    if costs == "huge":
        assert np.all(P[0] > P[-1])
    else:  # equal in float32: uniform
        np.testing.assert_allclose(P, 1.0 / K, rtol=1e-6)
