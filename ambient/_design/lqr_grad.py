"""The LQR gain as a differentiable JAX function of the weights (and of ``A``, ``B``).

The Riccati solution comes from SciPy (``scipy.linalg.solve_continuous_are``, through
``jax.pure_callback``); its derivative comes from the implicit function theorem. Differentiating
``A^T P + P A - P B R^-1 B^T P + Q = 0`` gives the Lyapunov equation

    A_cl^T dP + dP A_cl + (dA^T P + P dA - P dB K - K^T dB^T P + K^T dR K + dQ) = 0,

``A_cl = A - B K``, ``K = R^-1 B^T P``, which is linear in ``dP`` and uniquely solvable because
``A_cl`` is Hurwitz. It is solved in JAX in its Kronecker form (``n^2`` unknowns; 144 for the
rigid body), so forward and reverse mode both work.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import scipy.linalg

from .._validate import check_finite


def _care_numpy(A, B, Q, R):
    arrays = [np.asarray(a) for a in (A, B, Q, R)]
    # NaN in, or no stabilizing solution: P is NaN, so the gain, a cost of it and its
    # gradient are NaN, which the cost and ambient.tune report (SciPy's raw ValueError or
    # LinAlgError would surface from inside the callback instead).
    if not all(np.all(np.isfinite(a)) for a in arrays):
        return np.full(arrays[0].shape, np.nan)
    try:
        P = scipy.linalg.solve_continuous_are(*arrays)
    except (np.linalg.LinAlgError, ValueError):
        return np.full(arrays[0].shape, np.nan)
    return np.asarray(0.5 * (P + P.T), dtype=np.float64)


@jax.custom_jvp
def riccati(A, B, Q, R) -> jax.Array:
    """The stabilizing solution ``P`` of ``A^T P + P A - P B R^-1 B^T P + Q = 0``.

    **Arguments:** ``A`` ``(n, n)``, ``B`` ``(n, m)``, ``Q`` ``(n, n)`` symmetric positive
    semi-definite, ``R`` ``(m, m)`` symmetric positive definite; ``(A, B)`` stabilizable.
    [``ambient.lqr``][] checks them and names what is wrong; here a failure is only ``nan``.

    **Returns:** ``P``, shape ``(n, n)``, differentiable in all four arguments; all ``nan``
    (and so are its derivatives) when an argument is not finite or SciPy finds no stabilizing
    solution.
    """
    out = jax.ShapeDtypeStruct(A.shape, jnp.float64)
    return jax.pure_callback(_care_numpy, out, A, B, Q, R, vmap_method="sequential")


@riccati.defjvp
def _riccati_jvp(primals, tangents):
    A, B, Q, R = primals
    dA, dB, dQ, dR = tangents
    P = riccati(A, B, Q, R)
    K = jnp.linalg.solve(R, B.T @ P)
    A_cl = A - B @ K
    C = dA.T @ P + P @ dA - P @ dB @ K - K.T @ dB.T @ P + K.T @ dR @ K + dQ
    n = A.shape[0]
    eye = jnp.eye(n)
    # Row-major vec: vec(M X N) = kron(M, N^T) vec(X).
    L = jnp.kron(A_cl.T, eye) + jnp.kron(eye, A_cl.T)
    dP = jnp.linalg.solve(L, -C.reshape(n * n)).reshape(n, n)
    return P, 0.5 * (dP + dP.T)


def lqr_gain(A, B, Q, R) -> jax.Array:
    """``K = R^-1 B^T P`` with ``P`` from [``riccati``][ambient.riccati]: the LQR gain, shape
    ``(m, n)``, differentiable in ``A``, ``B``, ``Q`` and ``R`` (the same ``K`` as
    [``ambient.lqr``][]).

    Inside a trace (``jit``, ``grad``), a non-finite argument or weights with no stabilizing
    solution give a gain of ``nan`` (so a cost of it is ``nan``, which
    [``MonteCarloCost``][ambient.MonteCarloCost] and [``ambient.tune``][] report), and ``nan``
    cotangents give ``nan`` derivatives.

    **Raises:** [``NonFiniteError``][ambient.NonFiniteError] naming the argument when a
    concrete argument holds NaN or infinity.
    """
    for name, a in (("A", A), ("B", B), ("Q", Q), ("R", R)):
        check_finite(name, a)  # when concrete
    A, B, Q, R = (jnp.asarray(a, dtype=jnp.float64) for a in (A, B, Q, R))
    return jnp.linalg.solve(R, B.T @ riccati(A, B, Q, R))
