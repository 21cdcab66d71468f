"""How a run ended: one vocabulary of named statuses, [``Status``][ambient.Status], and one
function that computes it (``judge``), asked by every place that reports a run:
[``Trajectory``][ambient.Trajectory] (``simulate``), each row of a
[``BatchResult``][ambient.BatchResult] (``simulate_batch``, sweep chunk files, reports) and each
trajectory of a [``MonteCarloCost``][ambient.MonteCarloCost]. Inside ``jit``/``vmap`` a status
is a small integer code, one per name (``Status.code``); it becomes a name as it leaves the
compiled computation (``names``).

The names, their codes and what they mean are in [``Status``][ambient.Status].
"""

from __future__ import annotations

import enum
from typing import NamedTuple

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np


class Status(enum.StrEnum):
    """The named statuses of a run: ``str`` values, so ``traj.status == "success"`` holds, and
    a batch's ``status`` is an array of these names. One function computes them for a single
    run ([``Trajectory``][ambient.Trajectory]), a batch row
    ([``BatchResult``][ambient.BatchResult]) and a trajectory of a
    [``MonteCarloCost``][ambient.MonteCarloCost], so a failure has the same name everywhere.

    | name | code | meaning |
    | --- | ---: | --- |
    | ``success`` | 0 | a run that did not fail (a single run, or a trajectory of a cost) |
    | ``converged`` | 1 | a batch row that did not fail and ended within the batch's threshold |
    | ``not_converged`` | 2 | a batch row that did not fail and ended above the threshold |
    | ``diverged`` | 3 | the solver stopped early for a reason other than the step limit, or the state left the bounds its system declares ([``state_margin``][ambient.AbstractSystem.state_margin] not positive: a vehicle 1 km off its reference, or one that fell), or a sampled loop ran on a traced step that does not divide its period (a concrete one is refused before the run) |
    | ``non_finite`` | 4 | the state (or the controller's output) became NaN or infinite |
    | ``max_steps`` | 5 | the solver took ``max_steps`` steps before reaching ``ts[-1]`` |
    | ``left_manifold`` | 6 | the state stayed finite, but its manifold error rose more than ``drift_tol`` above its initial value |
    | ``saturated`` | 7 | asked for with [``SolveOptions``][ambient.SolveOptions]'s ``saturation_tol``: the commanded input was beyond the limits the system declares ([``input_excess``][ambient.AbstractSystem.input_excess] positive) at more than that fraction of the save times |

    A batch asks one more question than a single run (did the error end below the threshold?), so
    its rows that did not fail are ``converged`` or ``not_converged`` where a single run is
    ``success``; the failures are the same names, computed the same way, everywhere.
    """

    SUCCESS = "success"
    CONVERGED = "converged"
    NOT_CONVERGED = "not_converged"
    DIVERGED = "diverged"
    NON_FINITE = "non_finite"
    MAX_STEPS = "max_steps"
    LEFT_MANIFOLD = "left_manifold"
    SATURATED = "saturated"

    @property
    def code(self) -> int:
        """The integer code of this status inside ``jit`` (its place in this enum)."""
        return _ORDER.index(self)

    @property
    def failed(self) -> bool:
        """Whether this status is a failure (``diverged``, ``non_finite``, ``max_steps``,
        ``left_manifold``, ``saturated``)."""
        return self in FAILURES


_ORDER = tuple(Status)
SUCCESS = Status.SUCCESS.code
CONVERGED = Status.CONVERGED.code
NOT_CONVERGED = Status.NOT_CONVERGED.code
DIVERGED = Status.DIVERGED.code
NON_FINITE = Status.NON_FINITE.code
MAX_STEPS = Status.MAX_STEPS.code
LEFT_MANIFOLD = Status.LEFT_MANIFOLD.code
SATURATED = Status.SATURATED.code
FAILURES = (
    Status.DIVERGED, Status.NON_FINITE, Status.MAX_STEPS, Status.LEFT_MANIFOLD, Status.SATURATED
)  # fmt: skip
#: The longest name, so an array of names has one fixed-width dtype.
NAME_DTYPE = f"<U{max(len(s.value) for s in Status)}"
_NAMES = np.array([s.value for s in _ORDER], dtype=NAME_DTYPE)


def status_of(code) -> Status:
    """The [``Status``][ambient.Status] of one code."""
    return _ORDER[int(code)]


def names(codes) -> np.ndarray:
    """An array of codes as an array of names (dtype ``NAME_DTYPE``, the same shape)."""
    return _NAMES[np.asarray(codes, dtype=np.intp)]


def solver_code(result) -> jax.Array:
    """diffrax's result as ``SUCCESS``, ``MAX_STEPS`` (step limit, or too many rejected
    steps), ``NON_FINITE`` (diffrax saw NaN or infinity) or ``DIVERGED`` (anything else)."""
    R = diffrax.RESULTS
    steps = (result == R.max_steps_reached) | (result == R.max_steps_rejected)
    nonfinite = (result == R.nonfinite) | (result == R.nonfinite_input)
    return jnp.where(
        result == R.successful,
        SUCCESS,
        jnp.where(steps, MAX_STEPS, jnp.where(nonfinite, NON_FINITE, DIVERGED)),
    )


class Bounds(eqx.Module):
    """The bounds a run is judged by, as traced arrays (so runs that differ only in them share
    a compilation): ``drift``, [``SolveOptions``][ambient.SolveOptions]' ``drift_tol``, and
    ``saturation``, its ``saturation_tol`` (each ``inf`` for ``None``). Built by
    ``SolveOptions.bounds``."""

    drift: jax.Array
    saturation: jax.Array


class Verdict(NamedTuple):
    """What ``judge`` says of one trajectory: ``status`` (a code), ``t_failure`` (the first
    save time at which it failed, ``nan`` when it did not), ``max_drift`` (the largest finite
    manifold error over the save times, ``nan`` when there is none), ``manifold_errors``
    (the manifold error at each save time, shape ``(T,)``), ``input_excess`` (the system's
    [``input_excess``][ambient.AbstractSystem.input_excess] at each save time, ``(T,)``),
    ``saturated_fraction`` (the fraction of save times at which it is positive) and
    ``peak_input_excess`` (its largest finite value)."""

    status: jax.Array
    t_failure: jax.Array
    max_drift: jax.Array
    manifold_errors: jax.Array
    input_excess: jax.Array
    saturated_fraction: jax.Array
    peak_input_excess: jax.Array


def judge(system, ts, xs, us, x_refs, code, bounds: Bounds, converged=None) -> Verdict:
    """The status of one trajectory: the one computation behind every status the library
    reports (module docstring). Written for one trajectory; ``jax.vmap`` it for a batch.

    **Arguments:** ``system``, whose ``manifold_error``, ``state_margin`` and
    ``input_excess`` it asks; ``ts`` (``(T,)``); ``xs``, the states (``(T, n)``); ``us``, the
    commanded inputs (``(T, m)``); ``x_refs``, the reference at each save time (``(T, n)``);
    ``code``, the solver's verdict (``solver_code``); ``bounds``, a ``Bounds``;
    ``converged``, for a batch row, whether its error ended within the threshold (a boolean
    scalar; ``None`` for a single run).

    **Returns:** a ``Verdict``. Without ``converged`` a run that did not fail is ``SUCCESS``;
    with it, ``CONVERGED`` or ``NOT_CONVERGED``. A run that failed otherwise keeps that
    failure; one that did not, but whose saturated fraction exceeds ``bounds.saturation``, is
    ``SATURATED``. A status is never differentiated: its inputs pass through
    ``stop_gradient``.
    """
    xs, us, x_refs = jax.lax.stop_gradient((xs, us, x_refs))
    drift = jax.vmap(system.manifold_error)(xs)
    margin = jax.vmap(system.state_margin)(xs, x_refs)
    status, t_failure, max_drift = _classify(code, ts, xs, drift, bounds.drift, margin)
    excess = jax.vmap(system.input_excess)(xs, us)
    saturated = excess > 0  # NaN compares False: a non-finite run is non_finite already
    fraction = jnp.mean(saturated.astype(ts.dtype))
    over = (status == SUCCESS) & (fraction > bounds.saturation)
    status = jnp.where(over, SATURATED, status)
    t_failure = jnp.where(over, ts[jnp.argmax(saturated)], t_failure)
    peak = jnp.max(jnp.where(jnp.isfinite(excess), excess, -jnp.inf))
    peak = jnp.where(jnp.isneginf(peak), jnp.nan, peak)
    if converged is not None:
        finished = jnp.where(converged, CONVERGED, NOT_CONVERGED)
        status = jnp.where(status == SUCCESS, finished, status)
    return Verdict(status, t_failure, max_drift, drift, excess, fraction, peak)


def _classify(code, ts, xs, drift, drift_bound, margin):
    """``(status, t_failure, max_drift)`` from the solver's code, the states, the manifold
    errors and the state margins at each save time (``judge``). The solver's own verdict
    comes first; then a state that is not finite, one beyond the drift bound, one out of
    bounds (margin not positive). ``t_failure``: for the solver failures the first save time
    not reached or not finite, for ``left_manifold`` the first save time beyond the drift
    bound, for a state out of bounds the first save time out of them."""
    finite = jnp.all(jnp.isfinite(xs), axis=1)
    off = drift > drift[0] + drift_bound  # NaN compares False; inf (outside W) counts
    out = margin <= 0  # NaN compares False
    # After a failure diffrax fills the remaining rows with inf.
    status = jnp.where(
        code != SUCCESS,
        code,
        jnp.where(
            ~jnp.all(finite),
            NON_FINITE,
            jnp.where(jnp.any(off), LEFT_MANIFOLD, jnp.where(jnp.any(out), DIVERGED, SUCCESS)),
        ),
    )
    t_bad = jnp.where(jnp.all(finite), jnp.nan, ts[jnp.argmin(finite)])
    t_off = ts[jnp.argmax(off)]
    t_out = ts[jnp.argmax(out)]
    bounds = (code == SUCCESS) & jnp.all(finite) & ~jnp.any(off) & jnp.any(out)
    t_failure = jnp.where(
        status == SUCCESS,
        jnp.nan,
        jnp.where(status == LEFT_MANIFOLD, t_off, jnp.where(bounds, t_out, t_bad)),
    )
    max_drift = jnp.max(jnp.where(finite & ~jnp.isnan(drift), drift, -jnp.inf))
    return status, t_failure, jnp.where(jnp.isneginf(max_drift), jnp.nan, max_drift)
