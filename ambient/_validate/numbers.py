"""Numbers: real scalars, positive and finite numbers, tolerances and counts."""

from __future__ import annotations

import jax
import numpy as np

from .._errors import AmbientError, ArgumentError, ArgumentTypeError, ShapeError
from .arrays import describe, shape_str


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
