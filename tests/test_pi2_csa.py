"""PI²-CSA (pi2jax/methods/pi2_csa.py): its adaptation against the NumPy loops of
tests/reference_variants.py, its mean update PI²'s, no drift of the step under random selection,
jit against eager, and the optimizer on a quadratic and a black-box problem."""

import pathlib
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from pi2jax.learner import optimizer
from pi2jax.maths import dmp
from pi2jax.methods import resolve
from pi2jax.methods.base import Basis, Elites, Params, update_with_elites
from pi2jax.methods.pi2_csa import CSAParams, CSAState, null_covariance, update_matrices

_TESTS = pathlib.Path(__file__).resolve().parent
if str(_TESTS) not in sys.path:
    sys.path.insert(0, str(_TESTS))

from reference_variants import reference_csa, reference_time_average  # noqa: E402
from test_variants import GROUPS, make_case, quadratic  # noqa: E402

SETTINGS = dict(path_rate=3.0, damping=1.5, shape_rate=0.2, min_ratio=1e-3, max_ratio=50.0)


def csa_state(case, seed):
    rng = np.random.default_rng(seed)
    return {g: (0.4 * rng.normal(size=th.shape[:1]), rng.normal(size=th.shape), rng.uniform(0.3, 3.0, th.shape))
            for g, th in case["theta"].items()}


def as_state(start):
    f = jnp.asarray
    return CSAState(*({g: f(v[i]) for g, v in start.items()} for i in range(3)))


def run_csa(case, start, jit=False, settings=SETTINGS):
    f = jnp.asarray
    groups = lambda name: {g: f(v) for g, v in case[name].items()}  # noqa: E731
    elites = Elites(groups("elite_samples"), f(case["elite_state_costs"]),
                    f(case["elite_terminal_costs"]), f(case["elite_valid"]))
    sigma2 = {"traj": f(0.8), "gain": f(0.3)}
    params = Params(sigma2, f(1.0), f(case["h"]), groups("control_weight"),
                    CSAParams(**{k: f(v) for k, v in settings.items()}))
    state = as_state(start)
    method = resolve("pi2-csa")

    def update(theta, samples, q, phi, elites, basis, params, state):
        return update_with_elites(method, theta, samples, q, phi, elites, basis, params,
                                  jnp.zeros((), jnp.int32), state)

    update = jax.jit(update) if jit else update
    told = update(groups("theta"), groups("samples"), f(case["state_costs"]), f(case["terminal_costs"]),
                  elites, Basis(groups("basis"), groups("activations")), params, state)
    return told, {g: float(v) for g, v in sigma2.items()}


@pytest.mark.parametrize("per_step", [False, True])
def test_pi2_csa_is_the_reference(x64, per_step):
    case = make_case(11, per_step=per_step, N=12)
    start = csa_state(case, 0)
    told, sigma2 = run_csa(case, start)
    P = np.asarray(told.info.probabilities).copy()
    K = case["state_costs"].shape[0]
    P[K:] = 0.0  # the path sees the new roll-outs' part of the update only
    for g in GROUPS:
        eps = np.concatenate([case["samples"][g], case["elite_samples"][g]]) - case["theta"][g]
        eps = eps if per_step else np.repeat(eps[:, None], P.shape[1], 1)
        fresh = reference_time_average(P, eps, case["basis"][g], case["activations"][g])
        ref_step, ref_path, ref_shape = reference_csa(
            P, fresh, eps, case["basis"][g], case["activations"][g], *start[g], sigma2[g], per_step, True,
            **SETTINGS)
        np.testing.assert_allclose(np.asarray(told.state.path[g]), ref_path, rtol=1e-8, atol=1e-10)
        np.testing.assert_allclose(np.asarray(told.state.log_step[g]), ref_step, rtol=1e-8, atol=1e-10)
        np.testing.assert_allclose(np.asarray(told.state.shape[g]), ref_shape, rtol=1e-8, atol=1e-10)
        assert not np.allclose(ref_step, start[g][0]) and not np.allclose(ref_shape, start[g][2])  # they moved
    # the mean update is PI²'s, bit for bit
    from test_variants import run_core

    pi2 = run_core(case, "pi2")
    for g in GROUPS:
        np.testing.assert_array_equal(np.asarray(told.delta[g]), np.asarray(pi2.delta[g]))


def test_the_update_is_linear_in_the_noise(x64):
    """update_matrices: dtheta_d = sum_k L_k eps_{k,d} for noise constant over the roll-out, as
    Table 1's time average of the reference computes it for random P and eps."""
    rng = np.random.default_rng(3)
    K, N, D, B = 4, 15, 3, 5
    grid = dmp.basis(B, N, 0.01)
    g, w = np.asarray(grid.psi) * rng.uniform(0.5, 1.5, (N, B)), np.asarray(grid.w)
    P = rng.dirichlet(np.ones(K), size=N).T
    eps = rng.normal(size=(K, D, B))
    L = np.asarray(update_matrices(jnp.asarray(P), jnp.asarray(g), jnp.asarray(w)))
    ref = reference_time_average(P, np.repeat(eps[:, None], N, 1), g, w)
    np.testing.assert_allclose(np.einsum("kjb,kdb->dj", L, eps), ref, rtol=1e-10)
    shape = rng.uniform(0.5, 2.0, (D, B))
    C = np.asarray(null_covariance(jnp.asarray(P), jnp.asarray(g), jnp.asarray(w), False, jnp.asarray(shape)))
    np.testing.assert_allclose(C, np.einsum("kjb,db,klb->djl", L, shape, L), rtol=1e-12)


def test_without_a_usable_rollout_nothing_changes(x64):
    case = make_case(12)
    case["state_costs"][:] = np.nan
    case["elite_valid"][:] = False
    start = csa_state(case, 1)
    told, _ = run_csa(case, start)
    for g in GROUPS:
        for i in range(3):
            np.testing.assert_array_equal(np.asarray(told.state[i][g]), start[g][i])
        np.testing.assert_array_equal(np.asarray(told.delta[g]), 0.0)


def test_the_bounds_hold(x64):
    case = make_case(13)
    start = {g: (np.full(s.shape, 5.0), p * 100, sh * 100) for g, (s, p, sh) in csa_state(case, 2).items()}
    told, _ = run_csa(case, start)
    for g in GROUPS:
        np.testing.assert_allclose(np.asarray(told.state.log_step[g]), 0.5 * np.log(50.0), rtol=1e-12)
        variance = np.exp(2 * np.asarray(told.state.log_step[g]))[:, None] * np.asarray(told.state.shape[g])
        assert np.all(variance <= 50.0 * (1 + 1e-12))


def test_jit_equals_eager(x64):
    case = make_case(14)
    start = csa_state(case, 3)
    eager, jitted = run_csa(case, start)[0], run_csa(case, start, jit=True)[0]
    for a, b in zip(jax.tree.leaves(eager), jax.tree.leaves(jitted)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-10, atol=1e-12)


def test_no_drift_under_random_selection():
    """Costs blind to the noise: z is N(0, I) at every update, so the log step size wanders
    without a trend (its mean change per update, over 2000 updates of 64 learners and 2 DOFs, is
    near 0; the bounds are out of reach). Costs that prefer one direction lengthen the path: the
    same statistic grows."""
    g, w, _ = quadratic(b=6, n=25)
    opt = optimizer.make(g, w, n_rollouts=4, n_elite=0, method="pi2-csa")
    params = opt.default_params._replace(
        sigma2=jnp.float32(1.0), method=CSAParams(shape_rate=np.float32(0.0), min_ratio=np.float32(1e-30),
                                                  max_ratio=np.float32(1e30)))
    theta0 = jnp.zeros((2, 6), jnp.float32)
    n_updates = 2000

    def drift(selective):
        def one(state, key):
            k1, k2 = jax.random.split(key)
            samples, state = opt.ask(k1, state, params)
            blind = jax.random.uniform(k2, (4, 25))
            toward = jnp.broadcast_to(-jnp.sum(samples, axis=(1, 2))[:, None], (4, 25))  # a slope
            new, _ = opt.tell(None, samples, toward if selective else blind, state, params)
            return new, None

        def learner(key):
            state, _ = jax.lax.scan(one, opt.init(None, theta0, params), jax.random.split(key, n_updates))
            return state.method_state.log_step

        steps = jax.jit(jax.vmap(learner))(jax.random.split(jax.random.PRNGKey(0), 64))
        return float(jnp.mean(steps))

    blind = drift(False) / n_updates
    assert abs(blind) < 2e-3, blind  # the mean of 128 random walks of std ~12: ~5e-4
    assert drift(True) > 10.0  # and it can fail: a slope widens the exploration by e^10 and more


def test_pi2_csa_reduces_a_quadratic_cost_and_narrows_near_the_optimum():
    g, w, costs = quadratic()
    opt = optimizer.make(g, w, n_rollouts=4, n_elite=1, method="pi2-csa")
    params = opt.default_params._replace(sigma2=jnp.float32(0.01))

    @jax.jit
    def one(state, key):
        samples, state = opt.ask(key, state, params)
        return opt.tell(None, samples, costs(samples), state, params)

    state = opt.init(None, jnp.zeros((2, 5), jnp.float32), params)
    before = float(jnp.sum(costs(state.mean[None])))
    widest = 0.0
    for key in jax.random.split(jax.random.PRNGKey(0), 150):
        state, _ = one(state, key)
        widest = max(widest, float(opt.exploration(state, params)))
    after = float(jnp.sum(costs(state.mean[None])))
    assert after < 0.01 * before, (before, after)
    assert widest > 0.05  # far from the optimum it widened from 0.01 ...
    assert float(opt.exploration(state, params)) < widest / 10  # ... and narrowed near it


def test_pi2_csa_on_a_black_box_problem():
    opt = optimizer.episodic(10, n_rollouts=4, method="pi2-csa")
    params = opt.default_params._replace(sigma2=jnp.float32(1.0))
    f = lambda x: jnp.sum(x * x, axis=-1)  # noqa: E731

    @jax.jit
    def one(state, key):
        k1, k2 = jax.random.split(key)
        population, state = opt.ask(k1, state, params)
        return opt.tell(k2, population, f(population), state, params)[0]

    state = opt.init(None, jnp.full(10, 3.0), params)
    for key in jax.random.split(jax.random.PRNGKey(1), 200):
        state = one(state, key)
    assert float(f(state.mean)) < 1e-2 * 90.0


def test_a_group_not_explored_keeps_its_step(x64):
    """sigma2 = 0 for a group (the switch's trajectory): its step and path stay, nothing is NaN."""
    case = make_case(15)
    start = csa_state(case, 4)
    f = jnp.asarray
    groups = lambda name: {g: f(v) for g, v in case[name].items()}  # noqa: E731
    elites = Elites(groups("elite_samples"), f(case["elite_state_costs"]),
                    f(case["elite_terminal_costs"]), f(case["elite_valid"]))
    params = Params({"traj": f(0.0), "gain": f(0.3)}, f(1.0), f(case["h"]), groups("control_weight"),
                    CSAParams(**{k: f(v) for k, v in SETTINGS.items()}))
    state = as_state(start)
    told = update_with_elites(resolve("pi2-csa"), groups("theta"), groups("samples"), f(case["state_costs"]),
                              f(case["terminal_costs"]), elites, Basis(groups("basis"), groups("activations")),
                              params, jnp.zeros((), jnp.int32), state)
    for i in range(3):
        np.testing.assert_array_equal(np.asarray(told.state[i]["traj"]), start["traj"][i])
    assert not np.allclose(np.asarray(told.state.log_step["gain"]), start["gain"][0])
    assert all(np.all(np.isfinite(np.asarray(x))) for x in jax.tree.leaves(told.state))


@pytest.mark.slow  # two short runs of the example task in the C engine
def test_the_cli_trains_and_resumes_pi2_csa_bit_for_bit(tmp_path):
    """--method pi2-csa from the command line; 3 updates and a resume to 6 give the state of 6
    updates in one run, its step sizes and path included."""
    from pi2jax import train
    from pi2jax.files import checkpoint

    common = ["--task", "examples.planar_dwell:make_task", "--engine", "mujoco", "--no-plots", "--method", "pi2-csa"]
    assert train.main([*common, "--updates", "6", "--out", str(tmp_path / "once")]) == 0
    assert train.main([*common, "--updates", "3", "--out", str(tmp_path / "twice")]) == 0
    assert train.main(["--resume", str(tmp_path / "twice"), "--task", "examples.planar_dwell:make_task",
                       "--updates", "6", "--no-plots"]) == 0
    once, twice = checkpoint.load(tmp_path / "once"), checkpoint.load(tmp_path / "twice")
    assert once["config"]["method"] == "pi2-csa"
    steps = once["state"]["method_state"]["log_step"]
    assert set(steps) == {"traj", "gain"} and not np.allclose(steps["traj"], 0.0)  # it adapted
    for a, b in zip(jax.tree.leaves(once["state"]), jax.tree.leaves(twice["state"])):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_inverse_sqrt_by_matrix_products(x64):
    """inverse_sqrt (Newton-Schulz, no LAPACK) against NumPy's eigendecomposition, for matrices
    of condition number up to B / RIDGE, the most whitened_step gives it."""
    from pi2jax.methods.pi2_csa import RIDGE, inverse_sqrt

    rng = np.random.default_rng(5)
    for b in (4, 10, 20):
        q, _ = np.linalg.qr(rng.normal(size=(b, b)))
        lam = np.geomspace(RIDGE / b, 1.0, b)
        A = q @ np.diag(lam) @ q.T * 3.7
        ref = q @ np.diag(1 / np.sqrt(lam * 3.7)) @ q.T
        np.testing.assert_allclose(np.asarray(inverse_sqrt(jnp.asarray(A))), ref, rtol=1e-7, atol=1e-7 * np.abs(ref).max())
