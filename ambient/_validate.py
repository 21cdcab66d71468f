"""Input checks shared by the public API.

Checks on shapes are static and run under ``jit``/``vmap`` too. Checks on values need
concrete arrays and are skipped for tracers, so functions stay transformable.
"""

from __future__ import annotations

from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from ._errors import GainConditionError, NonFiniteError, ShapeError


def is_concrete(x) -> bool:
    return not isinstance(x, jax.core.Tracer)


def shape_str(shape: Sequence[int]) -> str:
    # Python's tuple notation, so a 1-d shape reads "(3,)" as NumPy prints it.
    return str(tuple(int(s) for s in shape))


def check_shape(name: str, x, shape: Sequence[int], *, hint: str = "") -> jax.Array:
    """Return ``x`` as a float array after checking that its shape is ``shape``."""
    x = jnp.asarray(x)
    if not jnp.issubdtype(x.dtype, jnp.floating):
        x = x.astype(jnp.float64)
    if tuple(x.shape) != tuple(shape):
        extra = f" {hint}" if hint else ""
        raise ShapeError(
            f"{name} must have shape {shape_str(shape)}, got shape {shape_str(x.shape)}.{extra}"
        )
    return x


def check_finite(name: str, x) -> None:
    if is_concrete(x):
        arr = np.asarray(x)
        if not np.all(np.isfinite(arr)):
            bad = np.argwhere(~np.isfinite(arr))
            raise NonFiniteError(
                f"{name} must be finite; it holds {len(bad)} non-finite entries, "
                f"first at index {tuple(int(i) for i in bad[0])} = {arr[tuple(bad[0])]!r}."
            )


def concrete_matrix(name: str, x, shape: Sequence[int]) -> np.ndarray:
    """A concrete, finite float64 NumPy copy of ``x`` with the given shape."""
    if not is_concrete(x):
        raise TypeError(
            f"{name} must be a concrete array, not a JAX tracer (build it outside jit)."
        )
    arr = np.asarray(x, dtype=np.float64)
    if arr.shape != tuple(shape):
        raise ShapeError(
            f"{name} must have shape {shape_str(shape)}, got shape {shape_str(arr.shape)}."
        )
    check_finite(name, arr)
    return arr


def gain_matrix(name: str, x, n: int = 3) -> np.ndarray:
    """A gain given as a scalar (meaning ``x * I``) or an ``(n, n)`` matrix."""
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim == 0:
        arr = float(arr) * np.eye(n)
    return concrete_matrix(name, arr, (n, n))


def check_symmetric_positive_definite(name: str, m: np.ndarray, *, tol: float = 1e-12) -> None:
    asym = float(np.max(np.abs(m - m.T)))
    scale = max(1.0, float(np.max(np.abs(m))))
    if asym > 1e-10 * scale:
        raise GainConditionError(
            f"{name} must be symmetric; max |{name} - {name}^T| = {asym:.3g}."
        )
    eig = np.linalg.eigvalsh(0.5 * (m + m.T))
    if eig[0] <= tol * scale:
        raise GainConditionError(
            f"{name} must be positive definite; its eigenvalues are {_fmt(eig)}."
        )


def check_hurwitz(name: str, m: np.ndarray, *, what: str = "") -> np.ndarray:
    """Raise unless every eigenvalue of ``m`` has a negative real part; return them."""
    eig = np.linalg.eigvals(m)
    bad = eig[eig.real >= 0]
    if bad.size:
        label = f" ({what})" if what else ""
        raise GainConditionError(
            f"{name}{label} must be Hurwitz, but {bad.size} of its eigenvalues have "
            f"non-negative real part: {_fmt(bad)}."
        )
    return eig


def worst_violation(residual, tol: float) -> int | None:
    """Index of the largest entry of ``residual`` (shape ``(T,)``, NaN counting as largest)
    if it exceeds ``tol``, else ``None``."""
    r = np.asarray(residual)
    i = int(np.argmax(np.where(np.isfinite(r), r, np.inf)))
    return i if not np.isfinite(r[i]) or r[i] > tol else None


def _fmt(values) -> str:
    vals = np.atleast_1d(values)
    parts = []
    for v in vals:
        if np.iscomplexobj(v) and abs(v.imag) > 1e-12:
            parts.append(f"{v.real:.4g}{v.imag:+.4g}j")
        else:
            parts.append(f"{np.real(v):.4g}")
    return "[" + ", ".join(parts) + "]"


format_values = _fmt
