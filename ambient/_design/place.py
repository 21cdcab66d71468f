"""Pole placement on the controllable part of a linear(ized) system."""

from __future__ import annotations

import warnings

import numpy as np

from .._errors import ArgumentTypeError, NotStabilizableError, PolePlacementError, ShapeError
from .._validate import describe, format_values
from .linear_system import LinearSystem, linear_system_argument


def _one(v) -> str:
    return format_values(v)[1:-1]


def _as_poles(poles) -> np.ndarray:
    if poles is None or isinstance(poles, str | bytes | dict):
        raise ArgumentTypeError(f"poles must be an array of numbers, got {describe(poles)}.")
    try:
        arr = np.atleast_1d(np.asarray(poles))
    except (TypeError, ValueError):
        raise ArgumentTypeError(
            f"poles must be an array of numbers, got {describe(poles)}."
        ) from None
    if arr.dtype == np.bool_ or not (
        np.issubdtype(arr.dtype, np.number) and arr.dtype != np.object_
    ):
        raise ArgumentTypeError(f"poles must be an array of numbers, got {describe(poles)}.")
    return arr


def _check_poles(poles: np.ndarray, rank_b: int) -> None:
    """What ``scipy.signal.place_poles`` needs, checked here so the message names the pole."""
    for i, p in enumerate(poles):
        if not np.isfinite(p):
            raise PolePlacementError(
                f"poles[{i}] = {_one(p)} is not finite; every pole must be a finite number."
            )
    for i, p in enumerate(poles):
        if np.imag(p) != 0 and np.count_nonzero(poles == np.conj(p)) != np.count_nonzero(
            poles == p
        ):
            raise PolePlacementError(
                f"poles[{i}] = {_one(p)} is complex but its conjugate "
                f"{_one(np.conj(p))} is not among the poles as often: a real gain "
                "places complex poles only in conjugate pairs. Add the conjugate."
            )
    values, counts = np.unique(poles, return_counts=True)
    k = int(np.argmax(counts))
    if counts[k] > rank_b:
        raise PolePlacementError(
            f"The pole {_one(values[k])} is repeated {int(counts[k])} times, but a "
            f"pole can be placed at most rank(B) = {rank_b} times (rank of the controllable "
            "part's input matrix). Spread the repeated poles slightly (e.g. -1, -1.01, -1.02)."
        )


def place(linear_system: LinearSystem, poles) -> np.ndarray:
    """A gain ``K`` (shape ``(m, n)``) placing the controllable eigenvalues of ``A - B K``.

    The system is split by a Kalman decomposition ``T = [Vc, Vu]``; the poles are placed on
    ``(A_c, B_c)`` with ``scipy.signal.place_poles`` and ``K = K_c Vc^T``. The closed loop
    then has eigenvalues ``poles`` together with the uncontrollable modes, which no gain moves.

    **Arguments:** ``poles``, shape ``(r,)`` with ``r`` the controllable dimension
    ([``LinearSystem.controllability_rank``][ambient.LinearSystem.controllability_rank]); complex
    poles in conjugate pairs, each repeated at most ``rank B`` times.

    **Raises:** [``NotStabilizableError``][ambient.NotStabilizableError] when an uncontrollable
    mode is not in the open left half-plane; [``ShapeError``][ambient.ShapeError] for the wrong
    number of poles; [``PolePlacementError``][ambient.PolePlacementError] (an
    [``ArgumentError``][ambient.ArgumentError]) for a non-finite pole, a complex pole without
    its conjugate, or a pole repeated more than ``rank B`` times, naming the pole;
    [``ArgumentTypeError``][ambient.ArgumentTypeError] for poles that are not numbers.
    """
    lin = linear_system_argument(linear_system)
    if not lin.is_stabilizable():
        raise NotStabilizableError(lin.describe_unstabilizable())
    kd = lin.kalman_decomposition()
    r = kd.Vc.shape[1]
    poles = _as_poles(poles)
    if poles.shape != (r,):
        raise ShapeError(
            f"poles must have shape ({r},): the controllable part has dimension {r} of "
            f"{lin.state_dim} (uncontrollable modes stay at "
            f"{np.round(lin.uncontrollable_modes(), 6).tolist()}); got shape {poles.shape}."
        )
    _check_poles(poles, int(np.linalg.matrix_rank(kd.B_c)))
    import scipy.optimize
    import scipy.signal  # lazy: it costs ~1 s of every `import ambient`

    with warnings.catch_warnings():  # its non-convergence is checked below, with a message
        warnings.simplefilter("ignore", UserWarning)
        K_c = scipy.signal.place_poles(kd.A_c, kd.B_c, poles).gain_matrix
    # SciPy's iteration can stop far from the request (with only a warning): compare the
    # placed eigenvalues with the poles, matched one to one.
    got = np.linalg.eigvals(kd.A_c - kd.B_c @ K_c)
    dist = np.abs(got[:, None] - poles[None, :])
    rows, cols = scipy.optimize.linear_sum_assignment(dist)
    worst = int(np.argmax(dist[rows, cols]))
    if not dist[rows, cols][worst] <= 1e-6 * (1.0 + np.max(np.abs(poles))):
        raise PolePlacementError(
            f"scipy.signal.place_poles did not place the pole {_one(poles[cols[worst]])}: the "
            f"closed loop has {_one(got[rows[worst]])} there (eigenvalues {format_values(got)}). "
            "Its iteration failed for this set; move the poles apart or pair them differently."
        )
    return K_c @ kd.Vc.T
