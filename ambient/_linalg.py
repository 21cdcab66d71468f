"""Small dense linear algebra written out in JAX operations, for code that runs at every step
(the models' dynamics, the estimators' updates).

XLA's CPU LAPACK calls (``solve``, ``cholesky``, ``svd``) run batched work on a shared thread
pool. Inside a ``lax.scan`` under ``jax.vmap`` they were seen to wait on each other forever
(every worker asleep in ``ParallelBatchMap``): the estimators under load, and the quadrotor
Monte-Carlo with one plant per trajectory, whose two chunks in flight each solved a batch of
allocation and inertia matrices. The matrices here are at most ``6 x 6``, so a solve written
out costs little more, batches as elementwise code does and calls no LAPACK. The rigid body's
Euler equations (a sweep over drawn inertias vmaps them over systems) and SO(3)'s projection
solve their ``3 x 3`` systems by cofactors ([``solve3``][]).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def solve(A, b) -> jax.Array:
    """``A^-1 b`` for a small square ``A`` (shape ``(n, n)``, ``n`` up to about 6) and ``b`` of
    shape ``(n,)``: Gaussian elimination with partial pivoting, unrolled over ``n``; no LAPACK
    call, so it batches without one. Rows are swapped and eliminated with one-hot products and
    outer products only (no gather or scatter: XLA:CPU with multi-output fusion failed to
    compile the scatter form)."""
    n = A.shape[0]
    M = jnp.concatenate([A, b[:, None]], axis=1)
    rows = jnp.arange(n)
    for k in range(n):
        below = rows >= k
        p = jnp.argmax(jnp.where(below, jnp.abs(M[:, k]), -1.0))
        e_k, e_p = (rows == k).astype(M.dtype), (rows == p).astype(M.dtype)
        row_k, row_p = M[k], e_p @ M
        M = M + jnp.outer(e_k, row_p - row_k) + jnp.outer(e_p, row_k - row_p)
        factors = jnp.where(rows > k, M[:, k] / M[k, k], 0.0)
        M = M - jnp.outer(factors, M[k])
    x: list[jax.Array] = [jnp.zeros((), M.dtype)] * n
    for i in reversed(range(n)):
        acc = sum((M[i, j] * x[j] for j in range(i + 1, n)), jnp.zeros((), M.dtype))
        x[i] = (M[i, n] - acc) / M[i, i]
    return jnp.stack(x)


def spd_solve(A, B) -> jax.Array:
    """``A^-1 B`` for a symmetric positive definite ``A`` (shape ``(n, n)``, small ``n``) and
    ``B`` of shape ``(n,)`` or ``(n, k)``, by an unrolled Cholesky factorization."""
    n = A.shape[0]
    zero = jnp.zeros((), A.dtype)
    L: list[list[jax.Array]] = [[zero] * n for _ in range(n)]
    for j in range(n):
        s = A[j, j] - sum((L[j][k] ** 2 for k in range(j)), jnp.zeros((), A.dtype))
        L[j][j] = jnp.sqrt(s)
        for i in range(j + 1, n):
            t = A[i, j] - sum((L[i][k] * L[j][k] for k in range(j)), jnp.zeros((), A.dtype))
            L[i][j] = t / L[j][j]
    vec = B.ndim == 1
    Y = B[:, None] if vec else B
    z: list[jax.Array] = []
    for i in range(n):  # L z = B
        z.append((Y[i] - sum((L[i][k] * z[k] for k in range(i)), jnp.zeros_like(Y[i]))) / L[i][i])
    x: list[jax.Array] = [jnp.zeros_like(Y[0])] * n
    for i in reversed(range(n)):  # L^T x = z
        acc = sum((L[k][i] * x[k] for k in range(i + 1, n)), jnp.zeros_like(Y[i]))
        x[i] = (z[i] - acc) / L[i][i]
    X = jnp.stack(x)
    return X[:, 0] if vec else X


def solve3(M, b) -> jax.Array:
    """``M^-1 b`` for a ``3 x 3`` matrix ``M`` and ``b`` of shape ``(3,)``, by cofactors (Cramer's
    rule): ``(c2 x c3, c3 x c1, c1 x c2) . b / det M`` with ``c_i`` the columns of ``M``. Cheaper
    to compile than [``solve``][] (three cross products and four dots), read from ``M`` itself at
    every call, so it batches over drawn ``M`` and never goes stale after ``eqx.tree_at``. For the
    well-conditioned matrices it serves (inertias, ``tr(p) I - p`` near ``2 I``) it agrees with
    LU to a few ulps times ``cond(M)``."""
    c1, c2, c3 = M[:, 0], M[:, 1], M[:, 2]
    r1, r2, r3 = jnp.cross(c2, c3), jnp.cross(c3, c1), jnp.cross(c1, c2)
    return jnp.stack([jnp.dot(r1, b), jnp.dot(r2, b), jnp.dot(r3, b)]) / jnp.dot(c1, r1)


def inverse_transpose3(M) -> jax.Array:
    """``M^-T`` of a ``3 x 3`` matrix by cofactors: columns ``c2 x c3, c3 x c1, c1 x c2`` over
    ``det M``."""
    c1, c2, c3 = M[:, 0], M[:, 1], M[:, 2]
    cof = jnp.stack([jnp.cross(c2, c3), jnp.cross(c3, c1), jnp.cross(c1, c2)], axis=1)
    return cof / jnp.dot(c1, jnp.cross(c2, c3))


def polar3(M, iterations: int = 6) -> jax.Array:
    """The rotation nearest to ``M`` (near SO(3), ``det M > 0``) by Newton's polar iteration
    ``X <- (X + X^-T) / 2``, which converges quadratically: six steps reach rounding from
    ``||M^T M - I||`` up to about 0.5."""
    X = M
    for _ in range(iterations):
        X = 0.5 * (X + inverse_transpose3(X))
    return X
