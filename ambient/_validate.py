"""Input checks shared by the public API.

Checks on shapes are static and run under ``jit``/``vmap`` too. Checks on values need
concrete arrays and are skipped for tracers, so functions stay transformable.
"""

from __future__ import annotations

import importlib
import types
from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from ._errors import (
    AmbientError,
    ArgumentError,
    ArgumentTypeError,
    GainConditionError,
    MissingDependencyError,
    NonFiniteError,
    ShapeError,
    UnknownKeyError,
)


def require(module: str, extra: str, *, by: str, name: str | None = None) -> types.ModuleType:
    """The optional dependency ``module``, imported now (``"ahrs"``, ``"dask.distributed"``).

    **Arguments:** ``extra``, the extra of ``ambient-control`` that installs it; ``by``, what
    needs it, for the message (``"ambient.interop.ahrs"``); ``name``, how the message names
    the package (default ``module``).

    **Raises:** [``MissingDependencyError``][ambient.MissingDependencyError] (an
    ``ImportError``) naming the extra to install, when it cannot be imported.
    """
    try:
        return importlib.import_module(module)
    except ImportError as e:
        raise MissingDependencyError(
            f'{by} needs {name or module}: pip install "ambient-control[{extra}]".'
        ) from e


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


def positive_number(
    name: str,
    value,
    *,
    allow_zero: bool = False,
    allow_none: bool = False,
    what: str = "",
    error: type[AmbientError] = ArgumentError,
):
    """``value`` as a finite float ``> 0`` (``>= 0`` with ``allow_zero``; ``None`` passes with
    ``allow_none``); raise ``error`` (default [``ArgumentError``][ambient.ArgumentError]; a gain's
    check passes [``GainConditionError``][ambient.GainConditionError]) naming ``name`` otherwise
    ([``ArgumentTypeError``][ambient.ArgumentTypeError] for a value that is no real number,
    booleans included). ``what`` replaces the description in the message."""
    if value is None and allow_none:
        return None
    what = what or ("a number >= 0" if allow_zero else "a positive number") + (
        " or None" if allow_none else ""
    )
    v = real_scalar(name, value, what=what)
    if not (np.isfinite(v) and (v >= 0 if allow_zero else v > 0)):
        raise error(f"{name} must be {what}, got {value!r}.")
    return v


def standard_deviation(name: str, value) -> float:
    """``value`` as a finite float ``>= 0`` whose square (the variance a filter forms from it)
    is finite too; [``ArgumentError``][ambient.ArgumentError] naming ``name`` otherwise
    ([``ArgumentTypeError``][ambient.ArgumentTypeError] for a value that is no real number)."""
    v = positive_number(name, value, allow_zero=True)
    with np.errstate(over="ignore"):
        overflows = not np.isfinite(np.square(v))
    if overflows:
        raise ArgumentError(
            f"{name} must be a standard deviation >= 0 whose square (the variance) is finite "
            f"in float64, got {value!r}; give it in the units the sensor reads."
        )
    return v


def finite_number(name: str, value) -> float:
    """``value`` as a finite float; [``ArgumentError``][ambient.ArgumentError] for NaN or
    infinity, [``ArgumentTypeError``][ambient.ArgumentTypeError] for a value that is no real
    number (booleans included)."""
    v = real_scalar(name, value, what="a finite real number")
    if not np.isfinite(v):
        raise ArgumentError(f"{name} must be a finite real number, got {value!r}.")
    return v


def tolerance(name: str, value) -> float:
    """A tolerance: a finite float ``> 0``. NaN would switch a comparison off (``r > nan`` is
    never true) and a negative one would fail everything, so both are refused."""
    return positive_number(
        name,
        value,
        what="a finite positive tolerance (e.g. 1e-6; NaN and values <= 0 are refused)",
    )


def positive_int(name: str, value, *, least: int = 1) -> int:
    """``value`` as an ``int >= least`` (a count); raise [``ArgumentError``][ambient.ArgumentError]
    naming ``name`` otherwise ([``ArgumentTypeError``][ambient.ArgumentTypeError] for a value that
    is no number, booleans included). An integral float such as ``1e3`` is accepted."""
    what = "a positive integer" if least == 1 else f"an integer >= {least}"
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        if isinstance(value, bool) or not isinstance(value, float | np.floating):
            raise ArgumentTypeError(f"{name} must be {what}, got {describe(value)}.")
        if not float(value).is_integer():
            raise ArgumentError(f"{name} must be {what}, got {value!r}.")
        value = int(value)
    if value < least:
        raise ArgumentError(f"{name} must be {what}, got {value!r}.")
    return int(value)


def check_instance(name: str, value, kind: type, *, hint: str = ""):
    """``value`` if it is a ``kind`` (a contract's base class, never a model's type); an
    [``ArgumentTypeError``][ambient.ArgumentTypeError] naming ``name`` otherwise."""
    if not isinstance(value, kind):
        extra = f" {hint}" if hint else ""
        raise ArgumentTypeError(
            f"{name} must be an ambient.{kind.__name__}, got {describe(value)}.{extra}"
        )
    return value


def check_bool(name: str, value) -> bool:
    """``value`` if it is a ``bool`` (or a NumPy bool); an
    [``ArgumentTypeError``][ambient.ArgumentTypeError] otherwise, so ``"yes"`` or ``1`` is not
    read as true."""
    if isinstance(value, bool | np.bool_):
        return bool(value)
    raise ArgumentTypeError(f"{name} must be True or False, got {describe(value)}.")


def check_optional_bool(name: str, value) -> bool | None:
    """``None`` or [``check_bool``][]."""
    if value is None:
        return None
    if isinstance(value, bool | np.bool_):
        return bool(value)
    raise ArgumentTypeError(f"{name} must be True, False or None, got {describe(value)}.")


def check_choice(name: str, value, choices, *, hint: str = ""):
    """``value`` if it is one of ``choices``; [``ArgumentError``][ambient.ArgumentError] listing
    them otherwise."""
    choices = list(choices)
    try:
        ok = value in choices
    except TypeError:  # an unhashable value among hashable choices
        ok = False
    if isinstance(value, bool | np.bool_) and not any(isinstance(c, bool) for c in choices):
        ok = False  # True == 1: a flag is not a number
    if not ok:
        extra = f" {hint}" if hint else ""
        raise ArgumentError(f"{name} must be one of {choices}, got {value!r}.{extra}")
    return value


def lookup(what: str, mapping, key, *, hint: str = ""):
    """``mapping[key]``; an [``UnknownKeyError``][ambient.UnknownKeyError] (also a ``KeyError``)
    naming ``what`` and the known keys otherwise."""
    try:
        return mapping[key]
    except (KeyError, TypeError):
        extra = f" {hint}" if hint else ""
        raise UnknownKeyError(
            f"Unknown {what} {key!r}; choose from {list(mapping)}.{extra}"
        ) from None


def random_key(key, name: str = "key") -> jax.Array:
    """A ``jax.random`` key from a key (raw ``uint32`` of shape ``(2,)`` or typed) or an ``int``
    seed; [``ArgumentTypeError``][ambient.ArgumentTypeError] for anything else (booleans
    included), [``ArgumentError``][ambient.ArgumentError] for a seed outside int64."""
    if isinstance(key, bool | np.bool_):
        raise ArgumentTypeError(f"{name} must be a jax.random key or an int seed, got {key!r}.")
    if isinstance(key, int | np.integer):
        if not -(2**63) <= int(key) < 2**63:
            raise ArgumentError(f"{name} must be an int seed in [-2^63, 2^63), got {key}.")
        return jax.random.PRNGKey(int(key))
    if isinstance(key, jax.Array) and jnp.issubdtype(key.dtype, jax.dtypes.prng_key):
        return key
    try:
        arr = jnp.asarray(key)
    except (TypeError, ValueError):
        arr = None
    if arr is None or arr.shape != (2,) or arr.dtype != jnp.uint32:
        raise ArgumentTypeError(
            f"{name} must be a jax.random key (jax.random.PRNGKey(seed)) or an int seed, got "
            f"{describe(key)}."
        )
    return arr


def time_span(name: str, span) -> tuple[float, float]:
    """``(t0, t1)`` as two finite floats with ``t0 < t1``; an
    [``ArgumentError``][ambient.ArgumentError] otherwise."""
    try:
        t0, t1 = span
    except (TypeError, ValueError):
        raise ArgumentTypeError(
            f"{name} must be a pair (t0, t1) with t0 < t1, got {describe(span)}."
        ) from None
    t0 = real_scalar(f"{name}[0]", t0, what="a finite time")
    t1 = real_scalar(f"{name}[1]", t1, what="a finite time")
    if not (np.isfinite(t0) and np.isfinite(t1) and t0 < t1):
        raise ArgumentError(f"{name} must be (t0, t1) with t0 < t1, got {span!r}.")
    return t0, t1


def time_grid(name: str, ts, *, least: int = 2) -> np.ndarray:
    """``ts`` as a finite, strictly increasing float64 array of shape ``(T,)``, ``T >= least``
    (a concrete copy); [``ShapeError``][ambient.ShapeError] for another shape,
    [``ArgumentError``][ambient.ArgumentError] naming the first out-of-order pair otherwise."""
    if not is_concrete(ts):
        raise ArgumentTypeError(f"{name} must be a concrete array of times, not a JAX tracer.")
    arr = np.asarray(as_real_array(name, ts), dtype=np.float64)
    if arr.ndim != 1 or arr.shape[0] < least:
        raise ShapeError(
            f"{name} must be a 1-d grid of at least {least} times, got shape "
            f"{shape_str(arr.shape)}."
        )
    check_finite(name, arr)
    bad = np.flatnonzero(np.diff(arr) <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        raise ArgumentError(
            f"{name} must be strictly increasing, but {name}[{i}] = {float(arr[i])!r} <= "
            f"{name}[{i - 1}] = {float(arr[i - 1])!r}. Sort the grid and drop repeated times."
        )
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
