"""Small dense solves written out in JAX operations, for model code that runs at every step.

XLA:CPU runs batched LAPACK (``jnp.linalg.solve`` on a batch of matrices, which ``vmap`` over
plants that differ produces) on a shared thread pool. Two such computations in flight at once,
as a sweep's two chunks are, were seen to wait on each other forever on a 2-core machine (every
thread asleep, the quadrotor Monte-Carlo with one plant per trajectory). A 3x3 or 4x4 solve
written out costs little more and batches as elementwise code does.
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
