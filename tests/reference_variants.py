"""Slow, obvious NumPy references of the episode-based variants of PI^2 and of one update with elites.

Plain Python loops over roll-outs k, time steps i, DOFs d and basis functions b, in float64, like
tests/reference_table1.py (whose reference_pi2 gives the PI^2 mean update here). To be checked
against, not to be fast.

PI^BB (Stulp and Sigaud 2012, "Policy improvement methods: between black-box optimization and
episodic reinforcement learning"), with the project's control cost and roll-out exclusion:

    J_k      = phi_k + sum_{i=0}^{N-1} q_{i,k}
               + 1/2 sum_{j=1}^{N-1} sum_groups sum_d (theta_d + eps_{k,d})^T R (theta_d + eps_{k,d})
    P_k      = exp(-h (J_k - min_k J_k) / (max_k J_k - min_k J_k)) / sum_k (same)
    dtheta   = sum_k P_k eps_k

PI^2-CMA (Stulp and Sigaud, ICML 2012): the PI^2 mean update (Table 1 of Buchli et al. 2011) and

    Sigma_{t_i,d} = sum_k P_{i,k} eps_{i,k,d} eps_{i,k,d}^T
    Sigma_d       = sum_i (N - i) Sigma_{t_i,d} / sum_i (N - i)
    Sigma_d       = V diag(max(lambda, min_variance)) V^T        (eigenvalues bounded below)

and, when no roll-out is usable, the previous covariance.

reference_step: one update over K new roll-outs and E elites as pi2jax.methods.base.update_with_elites
makes it: elites appended after the new roll-outs, a roll-out with any non-finite cost or an
empty elite slot excluded (probability 0), the E best by total cost kept.
"""

import math

import numpy as np

from reference_table1 import projection_matrix, reference_pi2


def _finite_row(q_row, phi):
    return math.isfinite(phi) and all(math.isfinite(x) for x in q_row)


def reference_probabilities(costs, h, usable):
    """P_k over one list of costs, the usable ones only (Table 1's automatic temperature)."""
    K = len(costs)
    P = np.zeros(K)
    eligible = [k for k in range(K) if usable[k] and math.isfinite(costs[k])]
    if not eligible:
        return P
    lo = min(costs[k] for k in eligible)
    hi = max(costs[k] for k in eligible)
    if hi == lo:
        for k in eligible:
            P[k] = 1.0 / len(eligible)
        return P
    total = 0.0
    for k in eligible:
        P[k] = math.exp(-h * (costs[k] - lo) / (hi - lo))
        total += P[k]
    for k in eligible:
        P[k] /= total
    return P


def reference_pibb(theta, eps, state_costs, terminal_costs, control_weight, h, valid=None):
    """One PI^BB update. theta {group: (D, B)}; eps {group: (K, D, B)}; state_costs (K, N);
    terminal_costs (K,); control_weight {group: r}. Returns {"delta", "probabilities" (K,),
    "cost": (K,) J_k}."""
    q = np.asarray(state_costs, np.float64)
    phi = np.asarray(terminal_costs, np.float64)
    K, N = q.shape
    valid = [True] * K if valid is None else [bool(v) for v in valid]
    J = np.zeros(K)
    for k in range(K):
        total = phi[k]
        for i in range(N):
            total += q[k, i]
        for grp in theta:
            th = np.asarray(theta[grp], np.float64)
            e = np.asarray(eps[grp], np.float64)
            r = float(control_weight[grp])
            D, B = th.shape
            for d in range(D):
                v = th[d] + e[k, d]
                c = 0.0
                for b in range(B):
                    c += v[b] * r * v[b]
                for _j in range(1, N):  # the steps j = 1 .. N-1 of S(tau_0)
                    total += 0.5 * c
        J[k] = total
    P = reference_probabilities(J, h, valid)
    delta = {}
    for grp in theta:
        e = np.asarray(eps[grp], np.float64)
        D, B = e.shape[1:]
        out = np.zeros((D, B))
        for k in range(K):
            if P[k] == 0.0:
                continue
            for d in range(D):
                for b in range(B):
                    out[d, b] += P[k] * e[k, d, b]
        delta[grp] = out
    return {"delta": delta, "probabilities": P, "cost": J}


def reference_covariance(P, eps, previous, min_variance):
    """PI^2-CMA's covariance of one group. P (K, N); eps (K, D, B) or (K, N, D, B);
    previous (D, B, B); min_variance: a number. Returns (D, B, B)."""
    P = np.asarray(P, np.float64)
    eps = np.asarray(eps, np.float64)
    K, N = P.shape
    if eps.ndim == 3:
        eps = np.stack([eps] * N, axis=1)  # the same eps at every step
    D, B = eps.shape[2:]
    if not any(P[k, i] > 0 for k in range(K) for i in range(N)):
        return np.array(previous, np.float64)
    out = np.zeros((D, B, B))
    weight_sum = sum(N - i for i in range(N))
    for d in range(D):
        sigma = np.zeros((B, B))
        for i in range(N):
            step = np.zeros((B, B))
            for k in range(K):
                if P[k, i] == 0.0:
                    continue
                e = eps[k, i, d].reshape(B, 1)
                step += P[k, i] * (e @ e.T)
            sigma += (N - i) * step / weight_sum
        lam, v = np.linalg.eigh(sigma)
        lam = np.array([max(x, min_variance) for x in lam])
        out[d] = v @ np.diag(lam) @ v.T
    return out


def reference_step(method, theta, samples, state_costs, terminal_costs, elite_samples, elite_state_costs,
                   elite_terminal_costs, elite_valid, basis, activations, control_weight, h,
                   covariance=None, min_variance=None):
    """One update with elites. samples {group: (K, [N,] D, B)} theta + eps; elite_* the E elites
    (samples {group: (E, [N,] D, B)}, costs (E, N) and (E,), valid (E,)). Returns {"delta",
    "probabilities" (K + E, N), "total" (K + E,), "covariance" or None, "best" (E,) indices of the
    kept elites into the K + E, "n_excluded"}."""
    groups = list(theta)
    q = np.concatenate([np.asarray(state_costs, np.float64), np.asarray(elite_state_costs, np.float64)])
    phi = np.concatenate([np.asarray(terminal_costs, np.float64), np.asarray(elite_terminal_costs, np.float64)])
    n_new, n_elite = np.asarray(state_costs).shape[0], len(elite_valid)
    K, N = q.shape
    usable = [(k < n_new or bool(elite_valid[k - n_new])) and _finite_row(q[k], phi[k]) for k in range(K)]
    q_used = np.array([q[k] if usable[k] else np.zeros(N) for k in range(K)])
    phi_used = np.array([phi[k] if usable[k] else 0.0 for k in range(K)])
    eps = {g: np.concatenate([np.asarray(samples[g], np.float64), np.asarray(elite_samples[g], np.float64)])
           - np.asarray(theta[g], np.float64) for g in groups}
    covariance_new = None
    if method == "pibb":
        ref = reference_pibb(theta, eps, q_used, phi_used, control_weight, h, usable)
        delta, P = ref["delta"], np.stack([ref["probabilities"]] * N, axis=1)
        total = ref["cost"]
    else:
        per_step = {g: e if e.ndim == 4 else np.stack([e] * N, axis=1) for g, e in eps.items()}
        ref = reference_pi2(theta, per_step, basis, activations, q_used, phi_used, control_weight, h, usable)
        delta, P, total = ref["delta"], ref["probabilities"], ref["cost_to_go"][:, 0]
        if method == "pi2-cma":
            covariance_new = {g: reference_covariance(P, eps[g], covariance[g], float(min_variance[g])) for g in groups}
    ranked = sorted(range(K), key=lambda k: (0, total[k]) if usable[k] else (1, k))
    return {"delta": delta, "probabilities": P, "total": total, "covariance": covariance_new,
            "best": ranked[:n_elite], "usable": usable, "n_excluded": sum(not u for u in usable)}


def reference_time_average(P, eps, basis, activations):
    """Table 1's update for fixed probabilities: dtheta_{t_i} = sum_k P_{i,k} M_{t_i} eps_{i,k},
    then [dtheta]_j = sum_i (N - i) w_{j,t_i} [dtheta_{t_i}]_j / sum_i (N - i) w_{j,t_i}.
    P (K, N); eps (K, N, D, B); basis, activations (N, B). Returns (D, B)."""
    K, N = P.shape
    D, B = eps.shape[2:]
    M = [projection_matrix(basis[i], 1.0) for i in range(N)]
    out = np.zeros((D, B))
    for d in range(D):
        for b in range(B):
            num = den = 0.0
            for i in range(N):
                step = 0.0
                for k in range(K):
                    step += P[k, i] * (M[i] @ eps[k, i, d])[b]
                num += (N - i) * activations[i, b] * step
                den += (N - i) * activations[i, b]
            out[d, b] = num / den
    return out


def reference_csa(P, delta, eps, basis, activations, log_step, path, shape, sigma2, per_step, moved,
                  path_rate, damping, shape_rate, min_ratio, max_ratio):
    """PI²-CSA's adaptation of one group (pi2jax/methods/pi2_csa.py), the obvious way: the update
    as a linear map of the noise is found by feeding :func:`reference_time_average` one unit
    noise at a time (roll-out k, basis function b, and step i for per-step noise), C_d as the sum
    of those columns' outer products weighted by the shape S_d, then the path, the step and the
    shape of every DOF d:

        z_d = (C_d + e I)^{-1/2} delta_d / sigma_d,  sigma_d = sqrt(sigma2) exp(s_d),
        e = 1e-4 tr(C_d) / B,  r = sum_j lambda_j / (lambda_j + e) over C_d's eigenvalues
        p_d = (1 - c) p_d + sqrt(c (2 - c)) z_d,   c = path_rate / (B + path_rate)
        s_d = clip(s_d + c / damping (|p_d| / chi_r - 1), log(min_ratio) / 2, log(max_ratio) / 2)
        chi_r = sqrt(r) (1 - 1 / (4 r) + 1 / (21 r^2))
        S_d = (1 - c_mu) S_d + c_mu sum_i W_i sum_k P~_{i,k} (eps_{i,k,d} / sigma_d)^2

    with P~ the probabilities renormalised at each step (a step without any left out, W_i
    (N - i) / sum (N - i) over the steps kept), S then clipped so that exp(2 s_d) S_{d,b} stays
    within [min_ratio, max_ratio]; nothing changes when no roll-out was usable (``moved``
    False). P (K, N) (zero for the rows the path does not see); delta (D, B) the update those rows
    make; eps (K, N, D, B); basis, activations (N, B); log_step (D,); path, shape (D, B).
    Returns (log_step, path, shape)."""
    P = np.asarray(P, np.float64)
    eps = np.asarray(eps, np.float64)
    basis, activations = np.asarray(basis, np.float64), np.asarray(activations, np.float64)
    K, N = P.shape
    D, B = np.shape(delta)
    if not moved:
        return np.array(log_step, np.float64), np.array(path, np.float64), np.array(shape, np.float64)
    columns = []  # (L, weights of the noise of DOF d's basis functions)
    for k in range(K):
        for i in range(N) if per_step else [None]:
            L = np.zeros((B, B))  # the update's response to a unit noise in each basis function b
            for b in range(B):
                unit = np.zeros((K, N, 1, B))
                if i is None:
                    unit[k, :, 0, b] = 1.0  # noise constant over the roll-out
                else:
                    unit[k, i, 0, b] = 1.0  # noise at step i only
                L[:, b] = reference_time_average(P, unit, basis, activations)[0]
            columns.append(L)
    c = path_rate / (B + path_rate)
    new_step, new_path, new_shape = np.zeros(D), np.zeros((D, B)), np.zeros((D, B))
    total = [sum(P[k, i] for k in range(K)) for i in range(N)]
    kept = [i for i in range(N) if total[i] > 1e-12]
    weight_sum = sum(N - i for i in kept)
    for d in range(D):
        C = np.zeros((B, B))
        for L in columns:
            C += L @ np.diag(shape[d]) @ L.T
        lam, v = np.linalg.eigh(C)
        ridge = 1e-4 * sum(C[j, j] for j in range(B)) / B
        r = max(sum(x / (x + ridge) for x in lam), 1.0)
        inv_root = np.zeros((B, B))
        for j in range(B):
            inv_root += np.outer(v[:, j], v[:, j]) / math.sqrt(lam[j] + ridge)
        chi = math.sqrt(r) * (1 - 1 / (4 * r) + 1 / (21 * r * r))
        sigma = math.sqrt(sigma2) * math.exp(log_step[d])
        z = inv_root @ np.asarray(delta[d], np.float64) / sigma
        new_path[d] = (1 - c) * np.asarray(path[d], np.float64) + math.sqrt(c * (2 - c)) * z
        length = math.sqrt(sum(x * x for x in new_path[d]))
        s = log_step[d] + c / damping * (length / chi - 1)
        new_step[d] = min(max(s, 0.5 * math.log(min_ratio)), 0.5 * math.log(max_ratio))
        for b in range(B):
            estimate = 0.0
            for i in kept:
                for k in range(K):
                    estimate += (N - i) / weight_sum * P[k, i] / total[i] * (eps[k, i, d, b] / sigma) ** 2
            value = (1 - shape_rate) * shape[d][b] + shape_rate * estimate if kept else shape[d][b]
            room = math.exp(-2 * new_step[d])
            new_shape[d, b] = min(max(value, min_ratio * room), max_ratio * room)
    return new_step, new_path, new_shape
