"""Arrays: what a value is, its shape, finiteness and dtype, and how a message shows it."""

from __future__ import annotations

from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from .._errors import ArgumentTypeError, NonFiniteError, ShapeError


def is_concrete(x) -> bool:
    return not isinstance(x, jax.core.Tracer)


def describe(x) -> str:
    """A short description of a value for messages: its type, and the shapes of a tuple's
    items (``"a tuple of 2 items of shapes (3, 3), (3,)"``)."""
    if isinstance(x, tuple | list):
        shapes = ", ".join(
            shape_str(np.shape(v)) if is_arraylike(v) else type(v).__name__ for v in x[:4]
        )
        more = ", ..." if len(x) > 4 else ""
        return f"a {type(x).__name__} of {len(x)} items ({shapes}{more})"
    if is_arraylike(x):
        return f"an array of shape {shape_str(np.shape(x))} and dtype {np.asarray(x).dtype}"
    return f"{type(x).__name__} {x!r}" if isinstance(x, str | int | float) else type(x).__name__


def is_arraylike(v) -> bool:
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
    except (TypeError, ValueError, OverflowError) as e:  # OverflowError: an int beyond int64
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
