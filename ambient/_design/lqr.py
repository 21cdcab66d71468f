"""Infinite-horizon LQR on a linear(ized) system, via SciPy's algebraic Riccati solver."""

from __future__ import annotations

import numpy as np
import scipy.linalg

from .._errors import GainConditionError, NotStabilizableError
from .._validate import format_values
from .checks import weight_matrix
from .linear_system import LinearSystem, linear_system_argument


def lqr(linear_system: LinearSystem, Q, R) -> np.ndarray:
    """The gain ``K`` minimising ``int dx^T Q dx + du^T R du`` for ``d(dx)/dt = A dx + B du``.

    ``du = -K dx`` with ``K = R^-1 B^T P``, ``P`` the stabilizing solution of the continuous
    algebraic Riccati equation (``scipy.linalg.solve_continuous_are``).

    **Arguments:** ``linear_system`` (a [``LinearSystem``][ambient.LinearSystem], e.g. from
    [``ambient.linearize``][]); ``Q``, shape ``(n, n)``, symmetric positive semi-definite;
    ``R``, shape ``(m, m)``, symmetric positive definite (scalars mean multiples of ``I``).

    **Returns:** ``K``, shape ``(m, n)``.

    **Raises:** [``NotStabilizableError``][ambient.NotStabilizableError] listing the uncontrollable
    eigenvalues not in the open left half-plane (and saying when a positive constraint gain would
    make them stable); [``GainConditionError``][ambient.GainConditionError] for bad ``Q``/``R`` or
    when ``Q`` leaves a mode on the imaginary axis unobserved;
    [``ShapeError``][ambient.ShapeError].
    """
    lin = linear_system_argument(linear_system)
    n, m = lin.state_dim, lin.input_dim
    Q = weight_matrix("Q", Q, n, definite=False)
    R = weight_matrix("R", R, m, definite=True)
    if not lin.is_stabilizable():
        raise NotStabilizableError(lin.describe_unstabilizable())
    try:
        P = scipy.linalg.solve_continuous_are(lin.A, lin.B, Q, R)
    except (np.linalg.LinAlgError, ValueError) as e:
        raise GainConditionError(
            f"The Riccati equation has no stabilizing solution for this Q ({e}); Q must "
            f"observe every mode of A on the imaginary axis."
        ) from e
    K = np.linalg.solve(R, lin.B.T @ P)
    closed = np.linalg.eigvals(lin.A - lin.B @ K)
    if np.any(closed.real >= 0):
        raise GainConditionError(
            f"The LQR closed loop is not Hurwitz (eigenvalues {format_values(closed)}): Q "
            f"must observe every mode of A on the imaginary axis."
        )
    return K
