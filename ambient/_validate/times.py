"""Time spans and time grids."""

from __future__ import annotations

import numpy as np

from .._errors import ArgumentError, ArgumentTypeError, ShapeError
from .arrays import as_real_array, check_finite, describe, is_concrete, shape_str
from .numbers import real_scalar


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
