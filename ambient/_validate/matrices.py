"""Matrices: gains, symmetric positive definite and Hurwitz matrices."""

from __future__ import annotations

import numpy as np

from .._errors import AmbientError, ArgumentTypeError, GainConditionError
from .arrays import as_real_array, concrete_matrix, format_values, is_concrete


def gain_matrix(name: str, x, n: int = 3) -> np.ndarray:
    """A gain given as a scalar (meaning ``x * I``) or an ``(n, n)`` matrix."""
    if not is_concrete(x):
        raise ArgumentTypeError(
            f"{name} must be a concrete gain, not a JAX tracer (build it outside jit)."
        )
    arr = np.asarray(as_real_array(name, x), dtype=np.float64)
    if arr.ndim == 0:
        arr = np.where(np.eye(n, dtype=bool), float(arr), 0.0)
    return concrete_matrix(name, arr, (n, n))


def check_symmetric_positive_definite(
    name: str,
    m: np.ndarray,
    *,
    tol: float = 1e-12,
    semidefinite: bool = False,
    above: float | None = None,
    error: type[AmbientError] = GainConditionError,
    context: str = "",
) -> np.ndarray:
    """The one check of symmetric (semi-)definite matrices; returns the eigenvalues of the
    symmetric part, ascending.

    ``m`` (a concrete ``(n, n)`` float array) must be symmetric to ``1e-10`` of its scale and
    have eigenvalues ``> tol * scale`` (``>= -tol * scale`` with ``semidefinite``; ``> above``
    when ``above`` is given). Raises ``error`` (default
    [``GainConditionError``][ambient.GainConditionError]) saying which, with the eigenvalues.
    """
    scale = max(1.0, float(np.max(np.abs(m))))
    asym = float(np.max(np.abs(m - m.T)))
    extra = f" {context}" if context else ""
    if not asym <= 1e-10 * scale:
        raise error(f"{name} must be symmetric; max |{name} - {name}^T| = {asym:.3g}.{extra}")
    eig = np.linalg.eigvalsh(0.5 * (m + m.T))
    if above is not None:
        bad, what = eig[0] <= above, f"symmetric with eigenvalues > {above:g}"
    elif semidefinite:
        bad, what = eig[0] < -tol * scale, "positive semi-definite"
    else:
        bad, what = eig[0] <= tol * scale, "positive definite"
    if bad:
        raise error(f"{name} must be {what}; its eigenvalues are {format_values(eig)}.{extra}")
    return eig


def check_hurwitz(name: str, m: np.ndarray, *, what: str = "") -> np.ndarray:
    """Raise unless every eigenvalue of ``m`` has a negative real part; return them."""
    eig = np.linalg.eigvals(m)
    bad = eig[eig.real >= 0]
    if bad.size:
        label = f" ({what})" if what else ""
        raise GainConditionError(
            f"{name}{label} must be Hurwitz, but {bad.size} of its eigenvalues have "
            f"non-negative real part: {format_values(bad)}."
        )
    return eig
