"""PI^BB and PI²-CMA (pi2jax.methods): against the NumPy loops of tests/reference_variants.py,
jit against eager, the library optimizer on a quadratic cost, the names checked."""

import pathlib
import sys
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from pi2jax.maths import dmp
from pi2jax.learner import optimizer
from pi2jax.learner import iteration as it
from pi2jax.methods import METHODS, resolve
from pi2jax.methods.base import Basis, Elites, Params, update_with_elites
from pi2jax.methods.pi2_cma import CMAParams, CMAState
from pi2jax.methods import with_method

_TESTS = pathlib.Path(__file__).resolve().parent
if str(_TESTS) not in sys.path:
    sys.path.insert(0, str(_TESTS))

from reference_variants import reference_step  # noqa: E402
from test_library_api import tell_on_the_iterations_rollouts  # noqa: E402

GROUPS = ("traj", "gain")
RTOL, ATOL = 1e-9, 1e-11


def make_case(seed, per_step=False, K=5, E=3, N=30, D=2, B=6, B_gain=4):
    """K new roll-outs (one with a NaN cost, one with an inf terminal cost) and E elites (one slot
    empty), float64, a DMP-like basis; the covariance a random SPD matrix per DOF."""
    rng = np.random.default_rng(seed)
    sizes = {"traj": B, "gain": B_gain}
    theta, samples, elite_samples, basis, activations, covariance = {}, {}, {}, {}, {}, {}
    lead = (N,) if per_step else ()
    for g, b in sizes.items():
        grid = dmp.basis(b, N, 0.01)
        basis[g] = np.asarray(grid.psi * (grid.s[:, None] if g == "traj" else 1.0)) * rng.uniform(0.5, 1.5, (N, b))
        activations[g] = np.asarray(grid.w) * rng.uniform(0.5, 1.5, (N, b))
        theta[g] = rng.normal(size=(D, b))
        samples[g] = theta[g] + 0.7 * rng.normal(size=(K, *lead, D, b))
        elite_samples[g] = theta[g] + 0.7 * rng.normal(size=(E, *lead, D, b))
        a = rng.normal(size=(D, b, b))
        covariance[g] = np.einsum("dij,dkj->dik", a, a) / b + 0.1 * np.eye(b)
    q = rng.uniform(0.0, 1.0, (K, N))
    phi = rng.uniform(0.0, 5.0, (K,))
    q[1, 7] = np.nan
    phi[3] = np.inf
    elite_q = rng.uniform(0.0, 1.0, (E, N))
    elite_phi = rng.uniform(0.0, 5.0, (E,))
    elite_valid = np.array([True] * (E - 1) + [False])
    return dict(theta=theta, samples=samples, state_costs=q, terminal_costs=phi, elite_samples=elite_samples,
                elite_state_costs=elite_q, elite_terminal_costs=elite_phi, elite_valid=elite_valid, basis=basis,
                activations=activations, control_weight={"traj": 0.02, "gain": 0.005}, h=10.0,
                covariance=covariance, min_variance={"traj": 0.05, "gain": 0.02})


class Out(NamedTuple):
    delta: dict
    elites: Elites
    info: object
    valid: object
    finite: object
    covariance: object


def run_core(case, method, jit=False):
    """The shared update (methods.base.update_with_elites) of ``method`` on a case, eager (its
    operations' compiles are shared by the tests) or jitted. The case's min_variance is PI²-CMA's
    floor rho sigma2 gamma^(n+1) with sigma2 = min_variance, rho = gamma = 1."""
    f = lambda x: jnp.asarray(x)  # noqa: E731
    groups = lambda name: {g: f(v) for g, v in case[name].items()}  # noqa: E731
    elites = Elites(groups("elite_samples"), f(case["elite_state_costs"]),
                    f(case["elite_terminal_costs"]), f(case["elite_valid"]))
    strategy = resolve(method)
    params = Params(groups("min_variance"), f(1.0), f(case["h"]), groups("control_weight"),
                    CMAParams(f(1.0)) if method == "pi2-cma" else ())
    state = CMAState(groups("covariance")) if method == "pi2-cma" else ()

    def update(theta, samples, q, phi, elites, basis, params, state):
        return update_with_elites(strategy, theta, samples, q, phi, elites, basis, params,
                                  jnp.zeros((), jnp.int32), state)

    update = jax.jit(update) if jit else update
    told = update(groups("theta"), groups("samples"), f(case["state_costs"]), f(case["terminal_costs"]),
                  elites, Basis(groups("basis"), groups("activations")), params, state)
    covariance = told.state.covariance if method == "pi2-cma" else None
    return Out(told.delta, told.elites, told.info, told.valid, told.finite, covariance)


def check_against_reference(case, method):
    ref = reference_step(method, **case)
    out = run_core(case, method)
    for g in GROUPS:
        np.testing.assert_allclose(np.asarray(out.delta[g]), ref["delta"][g], rtol=RTOL, atol=ATOL)
    np.testing.assert_allclose(np.asarray(out.info.probabilities), ref["probabilities"], rtol=RTOL, atol=ATOL)
    np.testing.assert_array_equal(np.asarray(out.valid), ref["usable"])
    assert int(out.info.n_excluded) == ref["n_excluded"] == 3  # a NaN, an inf, an empty elite slot
    assert np.all(np.asarray(out.info.probabilities)[~np.asarray(ref["usable"])] == 0.0)
    usable = np.asarray(ref["usable"])
    np.testing.assert_allclose(np.asarray(out.info.cost_to_go)[usable, 0], ref["total"][usable], rtol=RTOL)
    # the kept elites: the E best by total cost (all E usable here), their samples and costs
    q_all = np.concatenate([case["state_costs"], case["elite_state_costs"]])
    for slot, k in enumerate(ref["best"]):
        assert bool(out.elites.valid[slot])
        np.testing.assert_array_equal(np.asarray(out.elites.state_costs[slot]), q_all[k])
        for g in GROUPS:
            both = np.concatenate([case["samples"][g], case["elite_samples"][g]])
            np.testing.assert_array_equal(np.asarray(out.elites.samples[g][slot]), both[k])
    if method == "pi2-cma":
        for g in GROUPS:
            np.testing.assert_allclose(np.asarray(out.covariance[g]), ref["covariance"][g], rtol=1e-8, atol=1e-11)
            lam = np.linalg.eigvalsh(np.asarray(out.covariance[g]))
            assert lam.min() >= case["min_variance"][g] * (1 - 1e-9)
        if case["samples"]["traj"].ndim == 3:  # the bound is active: 5 usable samples in B = 6 dimensions
            # give rank 5 at most, one eigenvalue raised to the bound (per-step noise: full rank)
            assert np.isclose(np.linalg.eigvalsh(np.asarray(out.covariance["traj"])).min(), case["min_variance"]["traj"])
    else:
        assert out.covariance is None
    return out, ref


def test_pibb_is_the_reference(x64):
    out, ref = check_against_reference(make_case(0), "pibb")
    # one probability per roll-out: every column the same
    P = np.asarray(out.info.probabilities)
    np.testing.assert_array_equal(P, np.broadcast_to(P[:, :1], P.shape))
    np.testing.assert_allclose(P[:, 0].sum(), 1.0, rtol=1e-12)


def test_pibb_is_not_pi2(x64):
    case = make_case(1)
    pibb, pi2 = run_core(case, "pibb"), run_core(case, "pi2")
    assert not np.allclose(np.asarray(pibb.delta["traj"]), np.asarray(pi2.delta["traj"]), rtol=1e-3)


@pytest.mark.parametrize("per_step", [False, True])
def test_pi2_cma_is_the_reference(x64, per_step):
    case = make_case(2, per_step=per_step)
    out, _ = check_against_reference(case, "pi2-cma")
    # the mean update is PI²'s, bit for bit
    pi2 = run_core(case, "pi2")
    for g in GROUPS:
        np.testing.assert_array_equal(np.asarray(out.delta[g]), np.asarray(pi2.delta[g]))


def test_pi2_cma_without_a_usable_rollout_keeps_its_covariance(x64):
    case = make_case(3)
    case["state_costs"][:] = np.nan
    case["elite_valid"][:] = False
    out = run_core(case, "pi2-cma")
    assert not bool(jnp.any(out.valid))
    for g in GROUPS:
        np.testing.assert_array_equal(np.asarray(out.covariance[g]), case["covariance"][g])
        np.testing.assert_array_equal(np.asarray(out.delta[g]), 0.0)


@pytest.mark.parametrize("method", ["pibb", "pi2-cma"])
def test_jit_equals_eager(x64, method):
    case = make_case(4)
    eager, jitted = run_core(case, method), run_core(case, method, jit=True)
    for a, b in zip(jax.tree.leaves(eager), jax.tree.leaves(jitted)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-10, atol=1e-12)


def test_pibb_refuses_per_step_noise():
    with pytest.raises(ValueError, match="constant over the roll-out") as err:
        run_core(make_case(5, per_step=True), "pibb")
    assert "\n" not in str(err.value)


def quadratic(b=5, n=20):
    """A policy a_t = g_t^T theta that should reach a fixed target: cost sum_t (a_t - 1)^2."""
    grid = dmp.basis(b, n, 0.01, 3.0)
    g = jnp.asarray(grid.psi, jnp.float32)

    def costs(samples):  # (K, 2, B) -> (K, N)
        a = jnp.einsum("nb,kdb->knd", g, samples)
        return jnp.sum((a - 1.0) ** 2, axis=-1)

    return g, jnp.asarray(grid.w, jnp.float32), costs


@pytest.mark.parametrize("method", ["pibb", "pi2-cma"])
def test_the_variants_reduce_a_quadratic_cost(method):
    g, w, costs = quadratic()
    opt = optimizer.make(g, w, n_rollouts=8, n_elite=2, method=method)
    assert opt.method.name == method
    params = opt.default_params._replace(sigma2=jnp.float32(0.3), gamma=jnp.float32(0.98))
    state = opt.init(None, jnp.zeros((2, 5), jnp.float32), params)
    if method == "pi2-cma":
        np.testing.assert_array_equal(np.asarray(state.method_state.covariance), np.broadcast_to(0.3 * np.eye(5, dtype=np.float32), (2, 5, 5)))
    else:
        assert state.method_state == ()

    @jax.jit
    def one(state, key):
        samples, state = opt.ask(key, state, params)
        return opt.tell(None, samples, costs(samples), state, params)

    before = float(jnp.sum(costs(state.mean[None])))
    for key in jax.random.split(jax.random.PRNGKey(0), 40):
        state, metrics = one(state, key)
    after = float(jnp.sum(costs(state.mean[None])))
    assert after < 0.05 * before, (before, after)
    np.testing.assert_allclose(np.asarray(metrics.probabilities.sum(0)), 1.0, rtol=1e-5)
    if method == "pi2-cma":  # adapted: no longer sigma2 I, and never below its bound rho sigma2 gamma^n
        lam = np.linalg.eigvalsh(np.asarray(state.method_state.covariance, np.float64))
        assert lam.min() >= 0.01 * 0.3 * 0.98 ** 40 * (1 - 1e-3)
        assert not np.allclose(np.asarray(state.method_state.covariance), 0.3 * np.eye(5), atol=1e-3)


def test_pi2_cma_samples_with_its_covariance():
    g, w, _ = quadratic()
    opt = optimizer.make(g, w, n_rollouts=4000, method="pi2-cma")
    sigma = np.array([[0.5, 0.2, 0.0, 0.0, 0.0], [0.2, 0.3, 0.0, 0.0, 0.0]] + [[0.0] * 5] * 3)
    sigma[2:, 2:] = 0.1 * np.eye(3)
    state = opt.init(None, jnp.ones(5, jnp.float32))._replace(method_state=CMAState(jnp.asarray(sigma, jnp.float32)))
    samples, _ = opt.ask(jax.random.PRNGKey(1), state, opt.default_params)
    np.testing.assert_allclose(np.cov(np.asarray(samples - 1.0).T), sigma, atol=0.03)


def test_method_names_are_checked():
    g, w, _ = quadratic()
    cases = [
        (lambda: optimizer.make(g, n_rollouts=4, method="bogus"), r"unknown method 'bogus'; choose one of pi2, pibb, pi2-cma"),
        (lambda: optimizer.make(g, n_rollouts=4, method="pibb", noise_per_step=True), "noise constant over the roll-out"),
    ]
    for call, message in cases:
        with pytest.raises(ValueError, match=message) as err:
            call()
        assert "\n" not in str(err.value)
    assert METHODS.names()[:3] == ("pi2", "pibb", "pi2-cma")


def test_with_method_sets_the_spec(phantom_task):
    for method in METHODS.names()[:3]:
        task = with_method(phantom_task, method)
        assert task.spec.method.name == method and task.theta0 is phantom_task.theta0
    assert phantom_task.spec.method.name == "pi2"
    assert with_method(phantom_task, "pibb").spec != phantom_task.spec  # another compiled iteration
    with pytest.raises(ValueError, match="unknown method 'cma'") as err:
        with_method(phantom_task, "cma")
    assert "\n" not in str(err.value)
    per_step = phantom_task.replace(spec=phantom_task.spec.replace(noise_per_step=True))
    with pytest.raises(ValueError, match="constant over the roll-out"):
        with_method(per_step, "pibb")
    state = it.init(with_method(phantom_task, "pi2-cma"))
    assert state.method_state.covariance["traj"].shape == (3, 10, 10) and it.init(phantom_task).method_state == ()
    np.testing.assert_allclose(np.asarray(state.method_state.covariance["gain"][0]),
                               float(phantom_task.hyper.sigma2["gain"]) * np.eye(10), rtol=1e-6)


@pytest.mark.slow  # a physics compile per method; "pi2" is tests/test_library_api.py's
@pytest.mark.parametrize("method", ["pibb", "pi2-cma"])
def test_the_optimizer_on_the_tasks_rollouts_is_the_iteration(dwell_task, method):
    """tell() fed the roll-outs that iteration() simulates gives iteration's theta, elites and
    covariance, for each variant: one core."""
    task = with_method(dwell_task, method)
    key = jax.random.PRNGKey(7)
    # the physics does not depend on the method: one compile
    told, _, new, metrics, state, _ = tell_on_the_iterations_rollouts(task, dwell_task, key)
    k = task.spec.n_rollouts
    for g in GROUPS:
        np.testing.assert_allclose(np.asarray(told.mean[g]), np.asarray(new.theta[g]), rtol=1e-5, atol=1e-5)
        np.testing.assert_allclose(np.asarray(told.elites.samples[g]), np.asarray(new.elites.samples[g]), rtol=1e-5, atol=1e-5)
        if method == "pi2-cma":
            np.testing.assert_allclose(np.asarray(told.method_state.covariance[g]), np.asarray(new.method_state.covariance[g]), rtol=1e-4, atol=1e-7)
            assert not np.allclose(np.asarray(new.method_state.covariance[g]), np.asarray(state.method_state.covariance[g]))
    assert (new.method_state == ()) == (method != "pi2-cma")
    # and the next iteration samples with the adapted covariance
    if method == "pi2-cma":
        again = it.iteration_samples(task, new, key)
        plain = it.iteration_samples(task, state, key)
        assert not np.allclose(np.asarray(again["traj"][:k] - new.theta["traj"]), np.asarray(plain["traj"][:k] - state.theta["traj"]))
    assert np.isfinite(float(metrics.cost))


# the command line and checkpoints

def test_an_unknown_method_is_one_line_and_exit_2(capsys):
    from pi2jax import train

    try:
        code = train.main(["--task", "phantom_viapoint", "--method", "bogus"])
    except SystemExit as exit_:
        code = exit_.code
    err = capsys.readouterr().err
    assert code == 2 and "invalid choice: 'bogus'" in err and "pi2-cma" in err
    assert len(err.strip().splitlines()) == 1, err


def test_a_checkpoint_keeps_the_covariance(phantom_task, tmp_path):
    from pi2jax.files import checkpoint

    key = np.array([1, 2], np.uint32)
    cma = jax.device_get(it.init(with_method(phantom_task, "pi2-cma")))
    cma = cma._replace(method_state=CMAState({g: c * 0.5 + 0.01 for g, c in cma.method_state.covariance.items()}))
    snaps = {0: {"q": np.ones((3, 2)), "q_d": np.zeros((3, 2)), "kp": np.ones((3, 2)), "sites": np.zeros((3, 1, 3))}}
    common = dict(config={"task": "x"}, key=key, next_call=2, n_failed=0, snapshots=snaps)
    checkpoint.save(tmp_path, state=cma, **common)
    ck = checkpoint.load(tmp_path, expect=checkpoint.expected_members(cma, key))
    for g in GROUPS:
        np.testing.assert_array_equal(ck["state"]["method_state"]["covariance"][g], cma.method_state.covariance[g])
    # a checkpoint of a PI² run has none, and one that lacks it does not fit a pi2-cma run
    plain = jax.device_get(it.init(phantom_task))
    checkpoint.save(tmp_path, state=plain, **common)
    ck = checkpoint.load(tmp_path, expect=checkpoint.expected_members(plain, key))
    assert "method_state" not in ck["state"]
    assert not any(name.startswith("covariance") for name in checkpoint.expected_members(plain, key))
    with pytest.raises(ValueError, match="lacks member method_state_covariance_gain; the checkpoint does not fit") as err:
        checkpoint.load(tmp_path, expect=checkpoint.expected_members(cma, key))
    assert "\n" not in str(err.value)


@pytest.mark.slow  # three runs of the example task (one compile, then the persistent cache)
def test_a_resumed_pi2_cma_run_is_the_uninterrupted_run(tmp_path, capsys):
    import csv

    from pi2jax.files import checkpoint
    from pi2jax import train

    def history(directory):
        with open(directory / "history.csv") as f:
            return [{k: v for k, v in row.items() if k != "wall_s"} for row in csv.DictReader(f)]

    straight, split = tmp_path / "straight", tmp_path / "split"
    common = ["--task", "examples.planar_dwell:make_task", "--rollouts", "4", "--elites", "1", "--seed", "2",
              "--method", "pi2-cma", "--no-plots"]
    assert train.main([*common, "--updates", "4", "--out", str(straight)]) == 0
    assert train.main([*common, "--updates", "2", "--out", str(split)]) == 0
    ck = checkpoint.load(split)
    covariance = ck["state"]["method_state"]["covariance"]
    assert ck["config"]["method"] == "pi2-cma" and covariance["traj"].shape == (2, 8, 8)
    assert not np.allclose(covariance["traj"][0], covariance["traj"][0][0, 0] * np.eye(8))
    capsys.readouterr()
    assert train.main(["--resume", str(split), "--method", "pi2", "--no-plots"]) == 2
    err = capsys.readouterr().err
    assert "holds a run with method = 'pi2-cma', not 'pi2'" in err and len(err.strip().splitlines()) == 1
    assert train.main(["--resume", str(split), "--task", "examples.planar_dwell:make_task", "--updates", "4",
                       "--no-plots"]) == 0
    assert history(split) == history(straight) and len(history(split)) == 5
    a, b = np.load(split / "policy.npz"), np.load(straight / "policy.npz")
    assert set(a.files) == set(b.files) and all(np.array_equal(a[k], b[k]) for k in a.files)
    assert "theta_traj" in a.files and not any("covariance" in k for k in a.files)  # policies store theta
