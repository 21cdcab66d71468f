"""The estimators' small dense linear algebra against NumPy and SciPy."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg

from ambient._linalg import polar3, spd_solve


@pytest.mark.parametrize("n", [3, 6, 12])
def test_spd_solve_is_numpy_solve(n):
    rng = np.random.default_rng(n)
    M = rng.normal(size=(n, n))
    A, B, b = M @ M.T + n * np.eye(n), rng.normal(size=(n, 4)), rng.normal(size=n)
    np.testing.assert_allclose(
        spd_solve(jnp.asarray(A), jnp.asarray(B)), np.linalg.solve(A, B), atol=1e-13
    )
    np.testing.assert_allclose(
        spd_solve(jnp.asarray(A), jnp.asarray(b)), np.linalg.solve(A, b), atol=1e-13
    )


def test_polar3_is_scipy_polar():
    rng = np.random.default_rng(0)
    R = scipy.linalg.expm(np.array([[0, -1, 0.3], [1, 0, -0.2], [-0.3, 0.2, 0]]))
    M = R + 0.1 * rng.normal(size=(3, 3))
    np.testing.assert_allclose(polar3(jnp.asarray(M)), scipy.linalg.polar(M)[0], atol=1e-14)
