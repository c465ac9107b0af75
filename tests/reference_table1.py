"""Slow, obvious NumPy reference of one PI^2 parameter update.

This follows Table 1 of Buchli, Stulp, Theodorou and Schaal, "Learning
Variable Impedance Control" (IJRR 2011), Section 3.1, with the conventions
of the pi2jax project (several parameter groups, several DOFs per group,
automatic temperature, handling of invalid / non-finite roll-outs).

It is deliberately written with plain Python loops over roll-outs k, time
steps i and j, DOFs d and groups, with explicit B x B matrices, in float64.
It exists to be checked against, not to be fast.

Notation (Table 1, indices as in the paper):

    M_{t_j}   = R^{-1} g_{t_j} g_{t_j}^T / (g_{t_j}^T R^{-1} g_{t_j})
    S_{i,k}   = phi_{t_N,k} + sum_{j=i}^{N-1} q_{t_j,k}
                + 1/2 sum_{j=i+1}^{N-1} sum_groups sum_d
                      (theta_d + M_{t_j} eps_{j,k,d})^T R (theta_d + M_{t_j} eps_{j,k,d})
    P_{i,k}   = exp(-h (S_{i,k} - min_k S_{i,k}) / (max_k S_{i,k} - min_k S_{i,k}))
                / sum_k (same)                     (automatic temperature, h = 1/lambda')
    dtheta_{t_i}   = sum_k P_{i,k} M_{t_i} eps_{i,k}
    [dtheta]_j     = sum_i (N-i) w_{j,t_i} [dtheta_{t_i}]_j / sum_i (N-i) w_{j,t_i}

Project conventions on top of the paper:
  * R = r I per group with a scalar r = control_weight[group].  For r = 0
    R^{-1} does not exist, but M does not depend on the scale of R when
    R = r I (the r cancels), so M is then built with R^{-1} replaced by I
    (the limit r -> 0); the control cost term is then exactly 0.
  * A roll-out that is not valid, or whose S_{i,k} is NaN or +-inf at any
    step i, gets P_{i,k} = 0 exactly at every step and takes no part in the
    min / max.
  * If max == min over the remaining roll-outs at a step, P is uniform over
    those roll-outs (1/K when all are valid and finite).
  * If no roll-out remains at a step, all P at that step are 0.
"""

import math

import numpy as np


def projection_matrix(g, r):
    """M = R^{-1} g g^T / (g^T R^{-1} g) for R = r I, as explicit matrices."""
    g = np.asarray(g, dtype=np.float64)
    B = g.shape[0]
    G = g.reshape(B, 1)
    if r != 0.0:
        R = float(r) * np.eye(B)
        R_inv = np.linalg.inv(R)
    else:
        # R = 0 I has no inverse; M is independent of r for R = r I, so use
        # the limit r -> 0, i.e. R^{-1} proportional to the identity.
        R_inv = np.eye(B)
    numerator = R_inv @ G @ G.T            # (B, B)
    denominator = (G.T @ R_inv @ G)[0, 0]  # scalar
    return numerator / denominator


def reference_n_excluded(state_costs, terminal_costs, valid=None):
    """Number of roll-outs that are not valid or have any non-finite cost."""
    q = np.asarray(state_costs, dtype=np.float64)
    phi = np.asarray(terminal_costs, dtype=np.float64)
    K = q.shape[0]
    if valid is None:
        valid = [True] * K
    count = 0
    for k in range(K):
        bad = not bool(valid[k])
        if not math.isfinite(phi[k]):
            bad = True
        for j in range(q.shape[1]):
            if not math.isfinite(q[k, j]):
                bad = True
        if bad:
            count += 1
    return count


def reference_pi2(theta, eps, basis, activations, state_costs, terminal_costs,
                  control_weight, h, valid=None):
    """One PI^2 update, Table 1 of Buchli et al. (2011).

    Args:
      theta: {group: (D, B)} current parameters.
      eps: {group: (K, N, D, B)} exploration noise of roll-out k at step i.
      basis: {group: (N, B)} basis vectors g_{t_i} (projection matrices).
      activations: {group: (N, B)} activations w_{j,t_i} (time averaging).
      state_costs: (K, N) immediate state costs q_{t_j,k}.
      terminal_costs: (K,) terminal costs phi_{t_N,k}.
      control_weight: {group: r} with R = r I.
      h: scalar of the automatic temperature (paper: 10).
      valid: optional (K,) bools.

    Returns:
      dict with "delta": {group: (D, B)}, "probabilities": (K, N),
      "cost_to_go": (K, N), plus "delta_per_step": {group: (N, D, B)}.
    """
    groups = list(theta.keys())
    q = np.asarray(state_costs, dtype=np.float64)
    phi = np.asarray(terminal_costs, dtype=np.float64)
    K, N = q.shape
    h = float(h)
    if valid is None:
        valid = [True] * K
    valid = [bool(v) for v in np.asarray(valid).reshape(K)]

    th = {g: np.asarray(theta[g], dtype=np.float64) for g in groups}
    ep = {g: np.asarray(eps[g], dtype=np.float64) for g in groups}
    gb = {g: np.asarray(basis[g], dtype=np.float64) for g in groups}
    wa = {g: np.asarray(activations[g], dtype=np.float64) for g in groups}

    # Projection matrices M_{t_j} and the matrices R, per group.
    M = {}
    R = {}
    for grp in groups:
        D, B = th[grp].shape
        r = float(control_weight[grp])
        R[grp] = r * np.eye(B)
        M[grp] = [projection_matrix(gb[grp][j], r) for j in range(N)]

    # Control cost of roll-out k at step j:
    # 1/2 sum_groups sum_d (theta_d + M_j eps_{j,k,d})^T R (theta_d + M_j eps_{j,k,d})
    control_cost = np.zeros((K, N))
    for k in range(K):
        for j in range(N):
            c = 0.0
            for grp in groups:
                D, B = th[grp].shape
                for d in range(D):
                    v = th[grp][d] + M[grp][j] @ ep[grp][k, j, d]
                    c += 0.5 * float(v @ (R[grp] @ v))
            control_cost[k, j] = c

    # Cost-to-go S_{i,k}.
    S = np.zeros((K, N))
    for k in range(K):
        for i in range(N):
            s = phi[k]
            for j in range(i, N):
                s = s + q[k, j]
            for j in range(i + 1, N):
                s = s + control_cost[k, j]
            S[k, i] = s

    # Probabilities with the automatic temperature.
    P = np.zeros((K, N))
    for i in range(N):
        eligible = [k for k in range(K) if valid[k] and all(math.isfinite(S[k, j]) for j in range(N))]
        if not eligible:
            continue  # all P at this step stay exactly 0
        s_min = min(S[k, i] for k in eligible)
        s_max = max(S[k, i] for k in eligible)
        if s_max == s_min:
            for k in eligible:
                P[k, i] = 1.0 / len(eligible)
            continue
        expo = {}
        for k in eligible:
            expo[k] = math.exp(-h * (S[k, i] - s_min) / (s_max - s_min))
        total = 0.0
        for k in eligible:
            total += expo[k]
        for k in eligible:
            P[k, i] = expo[k] / total

    # Per-step update dtheta_{t_i} = sum_k P_{i,k} M_{t_i} eps_{i,k}, then
    # the time averaging weighted by (N - i) w_{j,t_i}.
    delta = {}
    delta_per_step = {}
    for grp in groups:
        D, B = th[grp].shape
        dts = np.zeros((N, D, B))
        for i in range(N):
            for d in range(D):
                acc = np.zeros(B)
                for k in range(K):
                    acc = acc + P[k, i] * (M[grp][i] @ ep[grp][k, i, d])
                dts[i, d] = acc
        delta_per_step[grp] = dts

        dth = np.zeros((D, B))
        for d in range(D):
            for b in range(B):
                num = 0.0
                den = 0.0
                for i in range(N):
                    weight = (N - i) * wa[grp][i, b]
                    num += weight * dts[i, d, b]
                    den += weight
                dth[d, b] = num / den
        delta[grp] = dth

    return {
        "delta": delta,
        "probabilities": P,
        "cost_to_go": S,
        "delta_per_step": delta_per_step,
    }
