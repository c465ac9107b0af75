"""Cholesky factorisation and solve of small SPD matrices as plain XLA arithmetic (no LAPACK call).

On a CPU ``jax.scipy.linalg.cho_factor`` and ``cho_solve`` lower to LAPACK custom calls (potrf, trsm).
For the 3-8 DOF arms of the paper each call's fixed cost exceeds its arithmetic, and MJX makes several
per step. Unrolled over the matrix size, the same algorithm (Cholesky-Banachiewicz, then two
triangular solves) is a few dozen scalar operations that XLA fuses. Results agree with LAPACK to
rounding.
"""

from __future__ import annotations

import contextlib
import threading

import jax.numpy as jnp
import jax.scipy.linalg as jsl

MAX_UNROLLED = 12  # larger matrices keep LAPACK: the unrolled graph grows as n^3 / 6
_lapack_factor, _lapack_solve = jsl.cho_factor, jsl.cho_solve
_lock = threading.RLock()
_depth = 0


def cholesky_upper(a: jnp.ndarray) -> jnp.ndarray:
    """U with a = U^T U for SPD a: (..., n, n), unrolled over n (Cholesky-Banachiewicz)."""
    n = a.shape[-1]
    low = [[None] * n for _ in range(n)]
    for j in range(n):
        diag = a[..., j, j] - sum(low[j][k] ** 2 for k in range(j))
        low[j][j] = jnp.sqrt(diag)
        for i in range(j + 1, n):
            low[i][j] = (a[..., i, j] - sum(low[i][k] * low[j][k] for k in range(j))) / low[j][j]
    zero = jnp.zeros_like(a[..., 0, 0])
    return jnp.stack([jnp.stack([low[j][i] if i <= j else zero for j in range(n)], -1) for i in range(n)], -2)


def cho_solve_upper(u: jnp.ndarray, b: jnp.ndarray) -> jnp.ndarray:
    """x with (U^T U) x = b: U (..., n, n) from :func:`cholesky_upper`; b (..., n) or (..., n, m)."""
    n = u.shape[-1]
    vector = b.ndim == u.ndim - 1
    rhs = b[..., None] if vector else b
    y = [None] * n
    for i in range(n):  # U^T y = b
        y[i] = (rhs[..., i, :] - sum(u[..., k, i, None] * y[k] for k in range(i))) / u[..., i, i, None]
    x = [None] * n
    for i in reversed(range(n)):  # U x = y
        x[i] = (y[i] - sum(u[..., i, k, None] * x[k] for k in range(i + 1, n))) / u[..., i, i, None]
    out = jnp.stack(x, -2)
    return out[..., 0] if vector else out


def _cho_factor(a, lower=False, overwrite_a=False, check_finite=True):
    if lower or a.shape[-1] > MAX_UNROLLED:
        return _lapack_factor(a, lower=lower, overwrite_a=overwrite_a, check_finite=check_finite)
    return cholesky_upper(a), False


def _cho_solve(c_and_lower, b, overwrite_b=False, check_finite=True):
    c, lower = c_and_lower
    if lower or c.shape[-1] > MAX_UNROLLED:
        return _lapack_solve(c_and_lower, b, overwrite_b=overwrite_b, check_finite=check_finite)
    return cho_solve_upper(c, b)


@contextlib.contextmanager
def unrolled_cholesky():
    """While this block traces, ``jax.scipy.linalg.cho_factor`` / ``cho_solve`` (as MJX calls them)
    are the unrolled versions for matrices of at most :data:`MAX_UNROLLED` rows. Re-entrant; the
    originals are back when the outermost block ends (also on an exception)."""
    global _depth
    with _lock:
        if _depth == 0:
            jsl.cho_factor, jsl.cho_solve = _cho_factor, _cho_solve
        _depth += 1
        try:
            yield
        finally:
            _depth -= 1
            if _depth == 0:
                jsl.cho_factor, jsl.cho_solve = _lapack_factor, _lapack_solve
