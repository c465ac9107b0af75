"""Checks of the NumPy reference of Table 1 (tests/reference_table1.py) and
comparison of pi2jax.maths.pi2.pi2_update against it.

The reference is an independent, loop-by-loop transcription of Table 1 of
Buchli, Stulp, Theodorou, Schaal, "Learning Variable Impedance Control",
IJRR 2011, with the project conventions (groups, DOFs, automatic
temperature, invalid roll-outs) documented in the reference module.
"""

import itertools
import math
import pathlib
import sys

import numpy as np
import pytest

_TESTS = pathlib.Path(__file__).resolve().parent
_ROOT = _TESTS.parent
for _p in (str(_ROOT), str(_TESTS)):
    if _p not in sys.path:
        sys.path.insert(0, _p)

from reference_table1 import (  # noqa: E402
    projection_matrix,
    reference_n_excluded,
    reference_pi2,
)

RTOL = 1e-10
H = 10.0
GROUPS = ("traj", "gain")


# --------------------------------------------------------------------------
# Random inputs
# --------------------------------------------------------------------------

def _dmp_basis(N, B, normalise_with_phase):
    """DMP-like basis (Eqs. 15-17, 22): phase s, Gaussian activations w."""
    alpha = 3.0
    t = np.linspace(0.0, 1.0, N)
    s = np.exp(-alpha * t)
    centres = np.exp(-alpha * np.linspace(0.0, 1.0, B))
    if B > 1:
        widths = 1.0 / (np.diff(centres, append=centres[-1] * 0.5) ** 2)
    else:
        widths = np.ones(1)
    w = np.exp(-0.5 * widths[None, :] * (s[:, None] - centres[None, :]) ** 2)
    w = w + 1e-3  # keep every activation clearly positive
    g = w / w.sum(axis=1, keepdims=True)
    if normalise_with_phase:
        g = g * s[:, None]  # Eq. (15), with (goal - start) = 1
    return g, w


def make_case(seed, K, N, D, B, control_weight, B_gain=None, cost_scale=1.0,
              noise=0.5, D_gain=None):
    rng = np.random.default_rng(seed)
    Bs = {"traj": B, "gain": B if B_gain is None else B_gain}
    Ds = {"traj": D, "gain": D if D_gain is None else D_gain}
    theta, eps, basis, activations = {}, {}, {}, {}
    for grp in GROUPS:
        b = Bs[grp]
        g, w = _dmp_basis(N, b, normalise_with_phase=(grp == "traj"))
        # perturb so the basis is not exactly DMP-structured
        g = g * rng.uniform(0.5, 1.5, size=g.shape)
        w = w * rng.uniform(0.5, 1.5, size=w.shape)
        theta[grp] = rng.normal(size=(Ds[grp], b))
        eps[grp] = noise * rng.normal(size=(K, N, Ds[grp], b))
        basis[grp] = g
        activations[grp] = w
    state_costs = cost_scale * rng.uniform(0.0, 1.0, size=(K, N))
    terminal_costs = cost_scale * rng.uniform(0.0, 5.0, size=(K,))
    return dict(theta=theta, eps=eps, basis=basis, activations=activations,
                state_costs=state_costs, terminal_costs=terminal_costs,
                control_weight=dict(control_weight), h=H, valid=None)


CW_ZERO = {"traj": 0.0, "gain": 0.0}
CW_NONZERO = {"traj": 0.3, "gain": 1e-2}
CW_MIXED = {"traj": 0.0, "gain": 2.0}


def _special_cases():
    cases = {}

    # Equal costs everywhere (no control cost): P must be uniform 1/K.
    c = make_case(101, 5, 30, 3, 6, CW_ZERO)
    c["state_costs"][:] = c["state_costs"][0]
    c["terminal_costs"][:] = c["terminal_costs"][0]
    cases["equal_costs_K5"] = c

    c = make_case(102, 2, 7, 1, 3, CW_ZERO)
    c["state_costs"][:] = c["state_costs"][0]
    c["terminal_costs"][:] = c["terminal_costs"][0]
    cases["equal_costs_K2"] = c

    # Equal only from the middle on: uniform late, non-uniform early.
    c = make_case(103, 5, 30, 3, 6, CW_ZERO)
    c["state_costs"][:, 15:] = c["state_costs"][0, 15:]
    c["terminal_costs"][:] = c["terminal_costs"][0]
    cases["equal_costs_late_steps"] = c

    # One NaN state cost (roll-out 1, step N//2) and one invalid roll-out (3).
    for N in (7, 30):
        c = make_case(104 + N, 5, N, 3, 6, CW_NONZERO)
        c["state_costs"][1, N // 2] = np.nan
        c["valid"] = np.array([True, True, True, False, True])
        cases[f"nan_and_invalid_N{N}"] = c

    # NaN terminal cost, +inf state cost, -inf state cost, one invalid.
    c = make_case(110, 5, 30, 1, 3, CW_MIXED)
    c["terminal_costs"][0] = np.nan
    c["state_costs"][2, 20] = np.inf
    c["state_costs"][4, 5] = -np.inf
    c["valid"] = np.array([True, True, True, True, False])
    cases["nonfinite_mix"] = c

    # Only one roll-out takes part at every step: it gets P = 1.
    c = make_case(111, 2, 7, 3, 3, CW_NONZERO)
    c["valid"] = np.array([True, False])
    cases["single_eligible"] = c

    # No roll-out takes part: P = 0 and delta = 0.
    c = make_case(112, 5, 7, 3, 3, CW_NONZERO)
    c["valid"] = np.zeros(5, dtype=bool)
    cases["all_invalid"] = c

    c = make_case(113, 2, 7, 1, 3, CW_NONZERO)
    c["state_costs"][0, 3] = np.nan
    c["valid"] = np.array([False, True])
    cases["all_invalid_early_steps"] = c  # roll-out 1 invalid, 0 NaN up to 3

    # Huge costs: a naive exp(-S/lambda) would underflow everywhere.
    c = make_case(114, 5, 30, 3, 6, CW_NONZERO, cost_scale=1e30)
    cases["costs_1e30"] = c
    c = make_case(115, 2, 7, 1, 3, CW_ZERO, cost_scale=1e30)
    cases["costs_1e30_K2"] = c

    # Costs differing by ~1e-12.  Chosen as integer multiples of 2**-40 so
    # that every partial sum is exact whatever the summation order; with no
    # control cost, both implementations must then see identical S values
    # and the automatic temperature blows the 1e-12 spread up to O(1).
    for K, N in ((5, 30), (2, 7)):
        c = make_case(116 + K, K, N, 3, 6, CW_ZERO)
        rng = np.random.default_rng(200 + K)
        ulp = 2.0 ** -40  # ~9.1e-13
        c["state_costs"] = 1.0 + ulp * rng.integers(0, 4, size=(K, N))
        c["terminal_costs"] = 2.0 + ulp * rng.integers(0, 4, size=(K,))
        cases[f"costs_differ_1e-12_K{K}"] = c

    # Groups with different numbers of basis functions.
    cases["groups_different_B"] = make_case(120, 5, 30, 3, 6, CW_NONZERO,
                                            B_gain=3)
    cases["groups_different_D_and_B"] = make_case(122, 5, 7, 1, 6, CW_MIXED,
                                                  B_gain=3, D_gain=3)
    # Explicit all-True valid mask must equal valid=None.
    c = make_case(121, 5, 7, 3, 6, CW_NONZERO)
    c["valid"] = np.ones(5, dtype=bool)
    cases["valid_all_true"] = c
    return cases


SPECIAL_CASES = _special_cases()

# Every (K, N, D, B) combination once; control_weight zero / nonzero in a
# balanced pattern (each setting meets each value of K, N, D and B 4 times).
# JAX compilation per shape dominates the run time, hence not 2 x 16.
GRID = [
    (K, N, D, B,
     "zero" if ((K == 2) + (N == 7) + (D == 1) + (B == 3)) % 2 else "nonzero")
    for K, N, D, B in itertools.product((2, 5), (7, 30), (1, 3), (3, 6))
]
CW_BY_NAME = {"zero": CW_ZERO, "nonzero": CW_NONZERO}


def _grid_case(K, N, D, B, cw_name):
    seed = 1000 * K + 100 * N + 10 * D + B + (7 if cw_name == "nonzero" else 0)
    return make_case(seed, K, N, D, B, CW_BY_NAME[cw_name])


# --------------------------------------------------------------------------
# Pure-reference sanity tests (these can fail if the reference is wrong)
# --------------------------------------------------------------------------

def test_reference_lower_cost_rollout_more_probable_K2():
    rng = np.random.default_rng(0)
    N, D, B = 12, 2, 4
    case = make_case(1, 2, N, D, B, CW_ZERO)
    q0 = rng.uniform(0.0, 1.0, size=N)
    case["state_costs"] = np.stack([q0, q0 + rng.uniform(0.1, 1.0, size=N)])
    case["terminal_costs"] = np.array([1.0, 1.5])
    out = reference_pi2(**case)
    S, P = out["cost_to_go"], out["probabilities"]
    assert np.all(S[0] < S[1])
    assert np.all(P[0] > 0.5)
    # Automatic temperature: normalised costs are exactly 0 and 1.
    np.testing.assert_allclose(P[0], 1.0 / (1.0 + math.exp(-H)), rtol=1e-14)
    np.testing.assert_allclose(P.sum(axis=0), 1.0, rtol=1e-14)

    # Same with a control cost, checking S rather than assuming it.
    case = make_case(2, 2, N, D, B, CW_NONZERO)
    case["state_costs"][1] = case["state_costs"][0] + 100.0
    out = reference_pi2(**case)
    assert np.all(out["cost_to_go"][0] < out["cost_to_go"][1])
    assert np.all(out["probabilities"][0] > 0.5)


@pytest.mark.parametrize("r", [0.0, 2.0, 0.25])
def test_reference_single_basis_single_step_is_weighted_noise(r):
    # One group, B = 1, N = 1: M = 1 and the time average is trivial, so
    # delta = sum_k P_k eps_k.  Basis and activation are powers of two so
    # that M and the averaging weights are exactly 1 in floating point.
    rng = np.random.default_rng(3)
    K = 4
    eps = rng.normal(size=(K, 1, 1, 1))
    case = dict(
        theta={"traj": np.array([[0.7]])},
        eps={"traj": eps},
        basis={"traj": np.array([[0.5]])},
        activations={"traj": np.array([[2.0]])},
        state_costs=rng.uniform(size=(K, 1)),
        terminal_costs=rng.uniform(size=K),
        control_weight={"traj": r},
        h=H,
    )
    out = reference_pi2(**case)
    P = out["probabilities"][:, 0]
    expected = 0.0
    for k in range(K):
        expected += P[k] * eps[k, 0, 0, 0]
    assert out["delta"]["traj"].shape == (1, 1)
    assert out["delta"]["traj"][0, 0] == expected
    # N = 1: S = phi + q_0, no control term (sum over j = i+1..N-1 is empty).
    np.testing.assert_array_equal(
        out["cost_to_go"][:, 0],
        case["terminal_costs"] + case["state_costs"][:, 0])


def test_reference_cost_to_go_by_hand():
    # g = e_0 gives M = diag(1, 0): theta + M eps = (theta_0 + eps_0, theta_1).
    r = 3.0
    theta = np.array([[0.5, -2.0]])
    eps = np.array([0.1, 0.2, 0.3]).reshape(1, 3, 1, 1) * np.array([1.0, 7.0])
    q = np.array([[1.0, 2.0, 4.0]])
    phi = np.array([8.0])
    case = dict(theta={"g": theta}, eps={"g": eps},
                basis={"g": np.tile([1.0, 0.0], (3, 1))},
                activations={"g": np.ones((3, 2))},
                state_costs=q, terminal_costs=phi, control_weight={"g": r},
                h=H)
    out = reference_pi2(**case)

    def ctrl(j):
        return 0.5 * r * ((0.5 + eps[0, j, 0, 0]) ** 2 + (-2.0) ** 2)

    expected = [8.0 + 7.0 + ctrl(1) + ctrl(2), 8.0 + 6.0 + ctrl(2), 8.0 + 4.0]
    np.testing.assert_allclose(out["cost_to_go"][0], expected, rtol=1e-15)
    # K = 1: one roll-out, max == min, P = 1; delta_t = M eps = (eps_0, 0).
    np.testing.assert_array_equal(out["probabilities"], 1.0)
    w = np.array([3.0, 2.0, 1.0])
    np.testing.assert_allclose(
        out["delta"]["g"][0],
        [np.sum(w * eps[0, :, 0, 0]) / w.sum(), 0.0], rtol=1e-15, atol=0)


def test_reference_projection_matrix_properties():
    rng = np.random.default_rng(4)
    g = rng.uniform(0.1, 1.0, size=5)
    for r in (0.0, 1e-3, 1.0, 50.0):
        M = projection_matrix(g, r)
        np.testing.assert_allclose(M @ M, M, atol=1e-15)
        np.testing.assert_allclose(M @ g, g, rtol=1e-14)
        np.testing.assert_allclose(M, np.outer(g, g) / (g @ g), rtol=1e-14)


def test_reference_invalid_and_nonfinite_rules():
    c = SPECIAL_CASES["nan_and_invalid_N30"]
    out = reference_pi2(**c)
    P, S = out["probabilities"], out["cost_to_go"]
    assert np.all(P[3] == 0.0)                  # invalid
    assert np.all(P[1] == 0.0)                  # NaN at step 15 -> S NaN for i <= 15: out at every step
    assert np.all(np.isnan(S[1, :16])) and np.all(np.isfinite(S[1, 16:]))
    np.testing.assert_allclose(P.sum(axis=0), 1.0, rtol=1e-14)
    assert reference_n_excluded(c["state_costs"], c["terminal_costs"],
                               c["valid"]) == 2

    out = reference_pi2(**SPECIAL_CASES["all_invalid"])
    assert np.all(out["probabilities"] == 0.0)
    for grp in GROUPS:
        assert np.all(out["delta"][grp] == 0.0)

    out = reference_pi2(**SPECIAL_CASES["single_eligible"])
    np.testing.assert_array_equal(out["probabilities"][0], 1.0)
    np.testing.assert_array_equal(out["probabilities"][1], 0.0)

    out = reference_pi2(**SPECIAL_CASES["equal_costs_K5"])
    np.testing.assert_array_equal(out["probabilities"], 0.2)

    out = reference_pi2(**SPECIAL_CASES["costs_differ_1e-12_K5"])
    P = out["probabilities"]
    # the 1e-12 spread is normalised to [0, 1]: far from uniform
    assert np.any(P.max(axis=0) - P.min(axis=0) > 0.1)


# --------------------------------------------------------------------------
# Comparison with pi2jax.maths.pi2.pi2_update
# --------------------------------------------------------------------------

@pytest.fixture
def pi2_update(x64):
    """pi2jax's Table 1 in float64 (conftest's x64 fixture), compared with the NumPy reference."""
    from pi2jax.maths.pi2 import pi2_update as fn

    return fn


def _to_jax(case):
    import jax.numpy as jnp

    def conv(x):
        return jnp.asarray(np.asarray(x, dtype=np.float64))

    out = dict(
        theta={g: conv(v) for g, v in case["theta"].items()},
        eps={g: conv(v) for g, v in case["eps"].items()},
        basis={g: conv(v) for g, v in case["basis"].items()},
        activations={g: conv(v) for g, v in case["activations"].items()},
        state_costs=conv(case["state_costs"]),
        terminal_costs=conv(case["terminal_costs"]),
        control_weight=dict(case["control_weight"]),
        h=case["h"],
        valid=None if case["valid"] is None else jnp.asarray(case["valid"]),
    )
    return out


def _run_and_compare(pi2_update, case, label):
    ref = reference_pi2(**case)
    res = pi2_update(**_to_jax(case))
    K, N = np.asarray(case["state_costs"]).shape

    P = np.asarray(res.probabilities)
    S = np.asarray(res.cost_to_go)
    assert P.shape == (K, N), label
    assert S.shape == (K, N), label
    assert P.dtype == np.float64, f"{label}: probabilities dtype {P.dtype}"

    # Cost-to-go: finite entries match; non-finite entries are non-finite.
    S_ref = ref["cost_to_go"]
    fin = np.isfinite(S_ref)
    np.testing.assert_array_equal(np.isfinite(S), fin,
                                  err_msg=f"{label}: cost_to_go finiteness")
    np.testing.assert_allclose(S[fin], S_ref[fin], rtol=RTOL, atol=0,
                               err_msg=f"{label}: cost_to_go")

    # Probabilities; exact zeros must be exact.
    P_ref = ref["probabilities"]
    np.testing.assert_allclose(P, P_ref, rtol=RTOL, atol=1e-15,
                               err_msg=f"{label}: probabilities")
    np.testing.assert_array_equal(P[P_ref == 0.0], 0.0,
                                  err_msg=f"{label}: exact zero probabilities")

    # Parameter update per group.
    assert set(res.delta.keys()) == set(ref["delta"].keys()), label
    for grp, d_ref in ref["delta"].items():
        d = np.asarray(res.delta[grp])
        assert d.shape == d_ref.shape, f"{label}: delta[{grp}] shape"
        scale = max(1.0, float(np.max(np.abs(case["eps"][grp]))))
        np.testing.assert_allclose(d, d_ref, rtol=RTOL, atol=1e-13 * scale,
                                   err_msg=f"{label}: delta[{grp}]")

    n_ref = reference_n_excluded(case["state_costs"], case["terminal_costs"],
                                case["valid"])
    assert int(np.asarray(res.n_excluded)) == n_ref, f"{label}: n_excluded"
    return ref, res


@pytest.mark.parametrize("K,N,D,B,cw_name", GRID,
                         ids=[f"K{K}-N{N}-D{D}-B{B}-cw_{c}"
                              for K, N, D, B, c in GRID])
def test_pi2_update_matches_reference_random(pi2_update, K, N, D, B, cw_name):
    case = _grid_case(K, N, D, B, cw_name)
    _run_and_compare(pi2_update, case, f"grid K={K} N={N} D={D} B={B} "
                                       f"cw={cw_name}")


@pytest.mark.parametrize("name", sorted(SPECIAL_CASES))
def test_pi2_update_matches_reference_special(pi2_update, name):
    case = SPECIAL_CASES[name]
    _run_and_compare(pi2_update, case, name)

