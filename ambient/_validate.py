"""Input checks shared by the public API.

Checks on shapes are static and run under ``jit``/``vmap`` too. Checks on values need
concrete arrays and are skipped for tracers, so functions stay transformable.
"""

from __future__ import annotations

from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from ._errors import (
    ArgumentError,
    ArgumentTypeError,
    GainConditionError,
    NonFiniteError,
    ShapeError,
)


def is_concrete(x) -> bool:
    return not isinstance(x, jax.core.Tracer)


def describe(x) -> str:
    """A short description of a value for messages: its type, and the shapes of a tuple's
    items (``"a tuple of 2 items of shapes (3, 3), (3,)"``)."""
    if isinstance(x, tuple | list):
        shapes = ", ".join(
            shape_str(np.shape(v)) if _is_arraylike(v) else type(v).__name__ for v in x[:4]
        )
        more = ", ..." if len(x) > 4 else ""
        return f"a {type(x).__name__} of {len(x)} items ({shapes}{more})"
    if _is_arraylike(x):
        return f"an array of shape {shape_str(np.shape(x))} and dtype {np.asarray(x).dtype}"
    return f"{type(x).__name__} {x!r}" if isinstance(x, str | int | float) else type(x).__name__


def _is_arraylike(v) -> bool:
    return isinstance(v, np.ndarray | jax.Array | np.generic)


def as_real_array(name: str, x, *, hint: str = ""):
    """``x`` as a real JAX array (integers and booleans become float64); raise
    [``ArgumentTypeError``][ambient.ArgumentTypeError] naming ``name`` for anything that is not a
    real numeric array (``None``, strings, complex numbers, ragged tuples such as ``(R, Omega)``).
    Tracers pass through (their dtype is checked)."""
    extra = f" {hint}" if hint else ""
    if x is None or isinstance(x, str | bytes | dict):
        raise ArgumentTypeError(f"{name} must be a real numeric array, got {describe(x)}.{extra}")
    try:
        arr = jnp.asarray(x)
    except (TypeError, ValueError) as e:
        raise ArgumentTypeError(
            f"{name} must be one real numeric array, got {describe(x)} ({e}).{extra}"
        ) from None
    if jnp.issubdtype(arr.dtype, jnp.complexfloating):
        raise ArgumentTypeError(
            f"{name} must be real, got complex dtype {arr.dtype}; pass the real part "
            f"explicitly if that is what you mean.{extra}"
        )
    if not jnp.issubdtype(arr.dtype, jnp.floating):
        if not (jnp.issubdtype(arr.dtype, jnp.integer) or arr.dtype == jnp.bool_):
            raise ArgumentTypeError(
                f"{name} must be a real numeric array, got dtype {arr.dtype}.{extra}"
            )
        arr = arr.astype(jnp.float64)
    return arr


def real_scalar(name: str, value, *, what: str = "a real number") -> float:
    """``value`` as a Python float (NaN and infinity pass; the caller checks the range).

    **Raises:** [``ArgumentTypeError``][ambient.ArgumentTypeError] for anything that is not a real
    number or a 0-d real array (a matrix, a complex number, a string, ``None``), and for a traced
    value.
    """
    if isinstance(value, jax.core.Tracer):
        raise ArgumentTypeError(
            f"{name} must be a concrete number, not a JAX tracer (build this outside jit)."
        )
    if isinstance(value, bool | str | bytes) or value is None:
        raise ArgumentTypeError(f"{name} must be {what}, got {describe(value)}.")
    try:
        arr = np.asarray(value)
    except Exception:
        raise ArgumentTypeError(f"{name} must be {what}, got {describe(value)}.") from None
    if arr.ndim != 0:
        raise ShapeError(
            f"{name} must be {what} (a scalar), got an array of shape {shape_str(arr.shape)}."
        )
    if np.iscomplexobj(arr):
        raise ArgumentTypeError(f"{name} must be {what}, got the complex number {value!r}.")
    if not (np.issubdtype(arr.dtype, np.floating) or np.issubdtype(arr.dtype, np.integer)):
        raise ArgumentTypeError(f"{name} must be {what}, got {describe(value)}.")
    return float(arr)


def positive_number(name: str, value, *, allow_zero: bool = False, allow_none: bool = False):
    """``value`` as a finite float ``> 0`` (``>= 0`` with ``allow_zero``; ``None`` passes with
    ``allow_none``); raise [``ArgumentError``][ambient.ArgumentError] naming ``name`` otherwise
    ([``ArgumentTypeError``][ambient.ArgumentTypeError] for a value that is no real number)."""
    if value is None and allow_none:
        return None
    what = ("a number >= 0" if allow_zero else "a positive number") + (
        " or None" if allow_none else ""
    )
    v = real_scalar(name, value, what=what)
    if not (np.isfinite(v) and (v >= 0 if allow_zero else v > 0)):
        raise ArgumentError(f"{name} must be {what}, got {value!r}.")
    return v


def positive_int(name: str, value, *, least: int = 1) -> int:
    """``value`` as an ``int >= least``; raise [``ArgumentError``][ambient.ArgumentError] naming
    ``name`` otherwise ([``ArgumentTypeError``][ambient.ArgumentTypeError] for a value that is no
    number). An integral float such as ``1e3`` is accepted."""
    what = "a positive integer" if least == 1 else f"an integer >= {least}"
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        if not isinstance(value, float | np.floating):
            raise ArgumentTypeError(f"{name} must be {what}, got {describe(value)}.")
        if not float(value).is_integer():
            raise ArgumentError(f"{name} must be {what}, got {value!r}.")
        value = int(value)
    if value < least:
        raise ArgumentError(f"{name} must be {what}, got {value!r}.")
    return int(value)


def shape_str(shape: Sequence[int]) -> str:
    # Python's tuple notation, so a 1-d shape reads "(3,)" as NumPy prints it.
    return str(tuple(int(s) for s in shape))


def check_shape(name: str, x, shape: Sequence[int], *, hint: str = "") -> jax.Array:
    """Return ``x`` as a float array after checking that its shape is ``shape``.

    **Raises:** [``ShapeError``][ambient.ShapeError];
    [``ArgumentTypeError``][ambient.ArgumentTypeError] for a value that is no real numeric array
    (see ``as_real_array``).
    """
    x = as_real_array(name, x, hint=hint)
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
        raise ArgumentTypeError(
            f"{name} must be a concrete array, not a JAX tracer (build it outside jit)."
        )
    arr = np.asarray(as_real_array(name, x), dtype=np.float64)
    if arr.shape != tuple(shape):
        raise ShapeError(
            f"{name} must have shape {shape_str(shape)}, got shape {shape_str(arr.shape)}."
        )
    check_finite(name, arr)
    return arr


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
            f"{name} must be positive definite; its eigenvalues are {format_values(eig)}."
        )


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


def worst_violation(residual, tol: float) -> int | None:
    """Index of the largest entry of ``residual`` (shape ``(T,)``, NaN counting as largest)
    if it exceeds ``tol``, else ``None``."""
    r = np.asarray(residual)
    i = int(np.argmax(np.where(np.isfinite(r), r, np.inf)))
    return i if not np.isfinite(r[i]) or r[i] > tol else None


def format_values(values) -> str:
    """Numbers (eigenvalues, say) as ``[a, b+cj, ...]`` to 4 significant digits, for messages."""
    vals = np.atleast_1d(values)
    parts = []
    for v in vals:
        if np.iscomplexobj(v) and abs(v.imag) > 1e-12:
            parts.append(f"{v.real:.4g}{v.imag:+.4g}j")
        else:
            parts.append(f"{np.real(v):.4g}")
    return "[" + ", ".join(parts) + "]"
