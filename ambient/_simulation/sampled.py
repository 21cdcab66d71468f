"""Sampled-data controllers in the solve core: a diffrax solver that applies a controller's
[``discrete_update``][ambient.AbstractSampledController.discrete_update] at its sample times.

An [``AbstractSampledController``][ambient.AbstractSampledController] is integrated
on a fixed step that divides the period, on its own clock (``SampleClock``): steps of exactly
``dt`` from ``ts[0]``, the last one cut short at ``ts[-1]``, so that every sample time
``t_k = ts[0] + k * period`` is a step start on a span of any length. At the start of every
step that begins on a sample time (``k >= 1``; the sample at ``ts[0]`` is applied to the
initial state), the controller state is replaced by ``discrete_update(t_k, x, z)`` and the
wrapped solver is told that the state jumped (so a carried derivative is recomputed). The
jump sits inside diffrax's loop, so the number of samples need not be known when tracing,
and ``jax.vmap``, reverse-mode gradients and ``SaveAt(ts)`` work unchanged. A save at a
sample time records the controller state held up to it (the left limit); the plant state is
continuous there.
"""

from __future__ import annotations

import math

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._core.controller import AbstractController, AbstractSampledController, sample_period
from .._errors import ArgumentError
from .._validate import is_concrete
from .status import DIVERGED

# A step start counts as a sample time within this fraction of the period (a step start
# t0 + j dt of SampleClock is one to rounding).
_SAMPLE_TOL = 1e-6


def divides(period: float, dt0):
    """Whether the step ``dt0`` (a number or an array, traced or not) divides ``period``
    into a whole number ``m >= 1`` of steps, to rounding."""
    xp = np if is_concrete(dt0) else jnp  # NumPy: a concrete answer inside a trace too
    ratio = period / xp.asarray(dt0)
    m = xp.round(ratio)
    return (m >= 1) & (xp.abs(ratio - m) <= 1e-9 * xp.maximum(1.0, ratio))


def check_sampling(controller: AbstractController, stepsize_controller, dt0) -> None:
    """Raise [``ArgumentError``][ambient.ArgumentError] unless a sampled ``controller`` runs
    on a fixed step that divides its period. The entry points call it with their concrete
    ``SolveOptions.dt``; a traced ``dt0`` is not checked here but flagged by
    ``clock_status`` in the run's status."""
    period = sample_period(controller)
    if period is None:
        return
    if not isinstance(stepsize_controller, diffrax.ConstantStepSize) or dt0 is None:
        raise ArgumentError(
            f"the controller is sampled every {period!r} s, so the closed loop needs a fixed "
            f"step that divides the period: give dt={period!r} (or {period!r}/m) instead of "
            "adaptive steps."
        )
    if is_concrete(dt0) and not bool(divides(period, float(dt0))):
        ratio = period / float(dt0)
        raise ArgumentError(
            f"dt = {float(dt0)!r} does not divide the controller's sample period "
            f"{period!r} s ({ratio:.6g} steps per sample); take dt = {period!r}/m for an "
            f"integer m, e.g. dt={period / max(1, math.ceil(ratio - 1e-9))!r}."
        )


def clock_status(code, period: float, dt0):
    """``code``, or ``DIVERGED`` where the (traced) step ``dt0`` does not divide ``period``:
    the samples would fall between steps, so such a run is flagged, never silently off."""
    return jnp.where(divides(period, dt0), code, DIVERGED)


class SampleClock(diffrax.AbstractStepSizeController):
    """Fixed steps of exactly ``dt0`` from ``t0``: step ``j`` ends at ``t0 + j dt0``, and
    ``diffeqsolve`` cuts the last one short at ``t1``. Why not ``ConstantStepSize``: on a
    span that is not a whole number of steps it steps by ``span / N``, and its step starts
    then miss the sample times ``t0 + k period`` (the loop would hold its input for good)."""

    def wrap(self, direction):
        return self

    def init(self, terms, t0, t1, y0, dt0, args, func, error_order):
        return t0 + dt0, (jnp.asarray(1, jnp.int32), t0, dt0)

    def adapt_step_size(self, t0, t1, y0, y1_candidate, args, y_error, error_order, state):
        j, origin, dt = state
        j = j + 1
        t_next = origin + j.astype(jnp.result_type(origin, dt)) * dt
        return True, t1, t_next, False, (j, origin, dt), diffrax.RESULTS.successful


class SampledSolver(diffrax.AbstractSolver):
    """``solver`` with ``controller.discrete_update`` applied at the start of each step that
    begins on a sample time ``t_origin + k * period``, ``k >= 1`` (module docstring). The
    state is ``y = (x, z)`` with ``x`` the first ``n`` entries; the controller comes in as
    the solve's ``args``, which diffrax differentiates (arrays held by a solver are not)."""

    solver: diffrax.AbstractSolver
    t_origin: jax.Array
    n: int = eqx.field(static=True)
    period: float = eqx.field(static=True)

    @property
    def term_structure(self):
        return self.solver.term_structure

    @property
    def interpolation_cls(self):  # type: ignore[override]
        return self.solver.interpolation_cls

    def order(self, terms):
        return self.solver.order(terms)

    def strong_order(self, terms):
        return self.solver.strong_order(terms)

    def error_order(self, terms):
        return self.solver.error_order(terms)

    def init(self, terms, t0, t1, y0, args):
        return self.solver.init(terms, t0, t1, y0, args)

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        s = (t0 - self.t_origin) / self.period
        k = jnp.round(s)
        hit = (k >= 1) & (jnp.abs(s - k) < _SAMPLE_TOL)
        x, z = y0[: self.n], y0[self.n :]
        controller: AbstractSampledController = args
        z = jax.lax.cond(hit, lambda: controller.discrete_update(t0, x, z), lambda: z)
        y0 = jnp.concatenate([x, z])
        return self.solver.step(terms, t0, t1, y0, args, solver_state, made_jump | hit)

    def func(self, terms, t0, y0, args):
        return self.solver.func(terms, t0, y0, args)


def snap_to_steps(ts: jax.Array, dt0) -> jax.Array:
    """``ts`` with each save time within ``1e-9 dt0`` of a step end of ``SampleClock``
    (``ts[0] + j dt0``, and ``ts[-1]``) moved onto it exactly. A save time an ulp past a
    sample time would be taken after the jump, one an ulp before it before the jump, and
    reverse-mode gradients at such a save disagree with the forward values; on the grid,
    every save at a sample time records the left limit."""
    dt0 = jnp.asarray(dt0, ts.dtype)
    j = jnp.round((ts - ts[0]) / dt0)
    grid = jnp.minimum(ts[0] + j * dt0, ts[-1]).at[0].set(ts[0]).at[-1].set(ts[-1])
    return jnp.where(jnp.abs(ts - grid) <= 1e-9 * dt0, grid, ts)
