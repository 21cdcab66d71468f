"""Pole placement on the controllable part of a linear(ized) system."""

from __future__ import annotations

import warnings

import numpy as np

from .._errors import ArgumentTypeError, NotStabilizableError, PolePlacementError, ShapeError
from .._validate import describe, format_values
from .linear_system import LinearSystem, linear_system_argument


def _one(v) -> str:
    return format_values(v)[1:-1]


def _precise(v) -> str:
    # 9 digits: a miss of 2e-4 on the pole -1 must not print as -1.
    v = complex(v)
    return f"{v.real:.9g}" if v.imag == 0 else f"{v.real:.9g}{v.imag:+.9g}j"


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


#: Each pole ``p_i`` must be placed to ``RTOL |p_i| + FLOOR (1 + ||A_c||)``: relative to itself,
#: so a slow pole is held to its own scale however fast the others are.
RTOL = 1e-6
#: For poles at or near zero, where a relative check means nothing: placed to ``1e-12`` of the
#: system's own scale ``1 + ||A_c||`` (its open loop's, not the fast poles', which would let
#: a slow pole go: ``1e-12 * 1e12`` is the pole -1 itself).
FLOOR = 1e-12


def _check_placed(got: np.ndarray, poles: np.ndarray, scale: float) -> None:
    """Match each of the ``poles`` asked to its own eigenvalue among ``got``, the closed loop's
    (SciPy's iteration can stop far from the request with only a warning) and refuse the gain
    unless each is within its own tolerance (``scale``: ``||A_c||``). A tolerance of the
    spectrum's scale alone, ``1e-6 (1 + max |p|)``, let through gains whose closed loop (in
    float64: its eigenvalues by NumPy) put the pole asked at -1 at +8.9e5 when the fastest
    was -1e12: the rounding of so large a gain moves the slow poles that far."""
    import scipy.optimize

    tol = RTOL * np.abs(poles) + FLOOR * (1.0 + scale)
    ratio = np.abs(got[:, None] - poles[None, :]) / tol[None, :]  # (n, r): r <= n matched
    rows, cols = scipy.optimize.linear_sum_assignment(ratio)
    worst = int(np.argmax(ratio[rows, cols]))
    if not ratio[rows, cols][worst] <= 1.0:
        i, j = cols[worst], rows[worst]
        raise PolePlacementError(
            f"scipy.signal.place_poles did not place the pole {_one(poles[i])}: the closed "
            f"loop has {_precise(got[j])} there, {abs(got[j] - poles[i]):.3g} away where "
            f"{tol[i]:.3g} is allowed (eigenvalues {format_values(got)}). Its iteration "
            "failed for this set, or the poles spread over so many decades that the gain's "
            "rounding moves the slow ones: move the poles apart, pair them differently, or "
            "bring the fastest closer to the slowest."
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
    its conjugate, or a pole repeated more than ``rank B`` times, naming the pole, and for a
    gain whose closed loop (its eigenvalues in float64) misses a pole ``p`` by more than
    ``1e-6 |p|`` (plus ``1e-12 (1 + ||A_c||)``, for poles near zero);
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
    import scipy.signal  # lazy: it costs ~1 s of every `import ambient`

    with warnings.catch_warnings():  # its non-convergence is checked below, with a message
        warnings.simplefilter("ignore", UserWarning)
        K_c = scipy.signal.place_poles(kd.A_c, kd.B_c, poles).gain_matrix
    K = K_c @ kd.Vc.T
    # The gain returned, on the system given: eigenvalues of A - B K, not of A_c - B_c K_c
    # (going back through Vc rounds too; the uncontrollable modes stay unmatched).
    _check_placed(np.linalg.eigvals(lin.A - lin.B @ K), poles, float(np.linalg.norm(kd.A_c, 2)))
    return K
