"""How a run ended: one vocabulary of named statuses, [``Status``][ambient.Status], shared by
[``Trajectory``][ambient.Trajectory], [``BatchResult``][ambient.BatchResult], sweep chunk files
and reports. Inside ``jit``/``vmap`` a status is a small integer code; it becomes a name as it
leaves the compiled computation (``names``).

- ``success`` (a single run), or in a batch ``converged`` / ``not_converged``.
- ``diverged``: the solver stopped early for a reason other than the step limit, or the state
  left the bounds its system declares
  ([``state_margin``][ambient.AbstractSystem.state_margin] not positive: a vehicle 1 km off its
  reference), or a sampled loop ran on a traced step that does not divide its period (a
  concrete one is refused before the run).
- ``non_finite``: the state (or the controller's output) became NaN or infinite.
- ``max_steps``: the solver took ``max_steps`` steps before reaching ``ts[-1]``.
- ``left_manifold``: the state stayed finite, but its manifold error rose more than
  ``drift_tol`` above its initial value.
"""

from __future__ import annotations

import enum

import diffrax
import jax
import jax.numpy as jnp
import numpy as np


class Status(enum.StrEnum):
    """The named statuses of a run (``str`` values: ``traj.status == "success"`` holds, and a
    batch's ``status`` is an array of these names)."""

    SUCCESS = "success"
    CONVERGED = "converged"
    NOT_CONVERGED = "not_converged"
    DIVERGED = "diverged"
    NON_FINITE = "non_finite"
    MAX_STEPS = "max_steps"
    LEFT_MANIFOLD = "left_manifold"


# The codes inside jit. SUCCESS = 0 splits into CONVERGED = 0 and NOT_CONVERGED = 1 in a batch.
SUCCESS = 0
CONVERGED = 0
NOT_CONVERGED = 1
DIVERGED = 2
NON_FINITE = 3
MAX_STEPS = 4
LEFT_MANIFOLD = 5
FAILURES = (Status.DIVERGED, Status.NON_FINITE, Status.MAX_STEPS, Status.LEFT_MANIFOLD)
_FAILURE_CODES = (DIVERGED, NON_FINITE, MAX_STEPS, LEFT_MANIFOLD)
#: Names by code, for a single run and for a batch.
RUN_NAMES = {SUCCESS: Status.SUCCESS, **dict(zip(_FAILURE_CODES, FAILURES, strict=True))}
BATCH_NAMES = (Status.CONVERGED, Status.NOT_CONVERGED, *FAILURES)
#: The longest name, so an array of names has one fixed-width dtype.
NAME_DTYPE = f"<U{max(len(s.value) for s in Status)}"


def run_status(code: int) -> Status:
    """The name of a single run's code."""
    return RUN_NAMES[int(code)]


def run_names(codes) -> np.ndarray:
    """An array of single-run codes as an array of names (dtype ``NAME_DTYPE``)."""
    table = np.array([RUN_NAMES.get(i, Status.DIVERGED).value for i in range(6)], NAME_DTYPE)
    return table[np.asarray(codes, dtype=np.intp)]


def batch_names(codes) -> np.ndarray:
    """An array of batch codes as an array of names (dtype ``NAME_DTYPE``)."""
    table = np.array([s.value for s in BATCH_NAMES], dtype=NAME_DTYPE)
    return table[np.asarray(codes, dtype=np.intp)]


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


def classify(code, ts, xs, drift, drift_bound, margin=None):
    """``(status, t_failure, max_drift)`` of one trajectory.

    **Arguments:** ``code`` from ``solver_code``; ``ts`` (``(T,)``); ``xs``
    (``(T, n)``); ``drift``, the manifold error at each save time (``(T,)``);
    ``drift_bound``, ``drift_tol`` (``inf`` for none); ``margin``, the system's
    ``state_margin`` at each save time (``(T,)``, ``None``: no bounds): a finite trajectory
    whose margin is not positive at some save time is ``DIVERGED``.

    **Returns:** the status code (``SUCCESS`` or a failure), the first save time at which
    the trajectory failed (``nan`` when it did not: for the solver failures the first save
    time not reached or not finite, for ``left_manifold`` the first save time beyond the
    drift bound, for a state out of bounds the first save time out of them) and the largest finite manifold error over the save times.
    """
    finite = jnp.all(jnp.isfinite(xs), axis=1)
    off = drift > drift[0] + drift_bound  # NaN compares False; inf (outside W) counts
    out = jnp.zeros(ts.shape, bool) if margin is None else margin <= 0  # NaN compares False
    # The solver's own verdict first (after a failure diffrax fills the rest with inf).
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
