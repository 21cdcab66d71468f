"""The small unrolled solve (ambient/_linalg.py) against NumPy's LAPACK solve, batched, with a
pivot it cannot do without, and its gradient against central differences."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ambient._linalg import solve


@pytest.mark.parametrize("n", [2, 3, 4, 6])
def test_solve_matches_numpy_one_and_batched(n):
    rng = np.random.default_rng(n)
    A = rng.normal(size=(16, n, n))
    b = rng.normal(size=(16, n))
    want = np.linalg.solve(A, b[..., None])[..., 0]
    got = np.asarray(jax.vmap(solve)(jnp.asarray(A), jnp.asarray(b)))
    np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(np.asarray(solve(A[0], b[0])), want[0], rtol=1e-10, atol=1e-12)


def test_a_zero_leading_entry_needs_the_pivot():
    A = np.array([[0.0, 2.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 3.0]])
    b = np.array([1.0, 2.0, 3.0])
    np.testing.assert_allclose(np.asarray(solve(A, b)), np.linalg.solve(A, b), rtol=1e-13)


def test_gradient_matches_central_differences():
    rng = np.random.default_rng(7)
    A, b, w = rng.normal(size=(4, 4)) + 3 * np.eye(4), rng.normal(size=4), rng.normal(size=4)

    def f(A, b):
        return jnp.dot(w, solve(A, b))

    gA, gb = jax.grad(f, argnums=(0, 1))(jnp.asarray(A), jnp.asarray(b))
    eps = 1e-6
    for i, j in [(0, 0), (1, 2), (3, 1)]:
        E = np.zeros((4, 4))
        E[i, j] = eps
        fd = (float(f(A + E, b)) - float(f(A - E, b))) / (2 * eps)
        assert float(gA[i, j]) == pytest.approx(fd, rel=1e-6, abs=1e-9)
    # d(w^T A^-1 b)/db = A^-T w, in closed form
    np.testing.assert_allclose(np.asarray(gb), np.linalg.solve(A.T, w), rtol=1e-10)
