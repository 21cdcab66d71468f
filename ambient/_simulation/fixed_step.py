"""The lean fixed-step solve: diffrax's own solver step in a ``jax.lax.scan`` over the step grid.

``diffrax.diffeqsolve`` carries machinery that a fixed step saving on its own grid does not
use: the step-size controller's accept/reject logic, event handling, dense interpolation for
``SaveAt(ts)`` and the checkpointed ``while_loop`` of its adjoint. Compiling it is most of the
first call's time (issue 17: 4.7 s of XLA compilation for a chunk of the paper's PD loop). When
every save interval of ``ts`` is the same whole number ``k`` of steps ``dt``, this module steps
with the same ``solver.step`` of diffrax in two nested scans instead (over the save intervals,
and over the ``k`` steps of one), saving at the end of each interval. It writes no ODE method of
its own; results agree with ``diffeqsolve`` to rounding (the step ends sit on ``ts`` here
instead of on accumulated sums of ``dt``).

Reverse mode goes through the scans; each save interval is a ``jax.checkpoint``, so the
backward pass keeps one state per save time and recomputes the steps of one interval at a time.

``grid`` decides, from concrete values outside ``jit``, whether a run qualifies; the solve core
(``solve.py``) falls back to ``diffeqsolve`` otherwise: adaptive steps, save times off the step
grid, an adjoint other than the default, an implicit solver, or more steps than ``max_steps``
(which ``diffeqsolve`` then reports as ``"max_steps"``).
"""

from __future__ import annotations

import dataclasses

import diffrax
import jax
import jax.numpy as jnp
import jax.tree_util as jtu
import numpy as np

from .solvers import RK4

#: Relative tolerance on ``ts[i+1] - ts[i] == k * dt``: rounding only, so that saving on the
#: step grid is the same as interpolating at ``ts``.
GRID_RTOL = 1e-9

#: The explicit one-step methods whose step never fails (no Newton iteration to diverge).
_EXPLICIT = (RK4, diffrax.AbstractERK, diffrax.Euler)


def step_count(span: float, dt: float) -> int:
    """The number of fixed steps ``dt`` over ``span`` (concrete numbers), exactly as
    ``diffrax.ConstantStepSize`` counts them: ``ceil(span / nextafter(dt, inf))``, so a span
    that is a rounding error short of ``N dt`` takes ``N`` steps, not ``N + 1``. A sampled
    loop's clock (``sampled.SampleClock``) takes at most as many."""
    return int(np.ceil(float(span) / np.nextafter(float(dt), np.inf)))


def grid(integrator, ts) -> int | None:
    """``k``, the number of steps in each save interval, when ``integrator`` (a solve core
    ``Integrator``) may run on this lean path over ``ts``; ``None`` otherwise (also when
    ``ts`` or ``dt0`` is traced).

    **Arguments:** ``integrator``: its ``dt0`` concrete; ``ts``: shape ``(T,)``.
    """
    if not (
        isinstance(integrator.stepsize_controller, diffrax.ConstantStepSize)
        and isinstance(integrator.solver, _EXPLICIT)
        and integrator.adjoint is None
        and integrator.dt0 is not None
    ):
        return None
    if isinstance(ts, jax.core.Tracer) or isinstance(integrator.dt0, jax.core.Tracer):
        return None
    t = np.asarray(ts, dtype=np.float64)
    dt = float(np.asarray(integrator.dt0))
    if t.ndim != 1 or t.shape[0] < 2 or not dt > 0:
        return None
    gaps = np.diff(t)
    k = int(np.rint(gaps[0] / dt))
    if k < 1 or k * (t.shape[0] - 1) > integrator.max_steps:
        return None
    if not np.all(np.abs(gaps - k * dt) <= GRID_RTOL * k * dt):
        return None
    # diffrax's own step count (ConstantStepSize.init), so that the steps are its steps
    if step_count(t[-1] - t[0], dt) != k * (t.shape[0] - 1):
        return None
    return k


def integrate(term, solver, ts: jax.Array, dt0, y0, k: int):
    """Step ``y0`` from ``ts[0]`` to ``ts[-1]`` with ``solver.step``, ``k`` steps in each save
    interval, one trajectory. The step ends are those of ``diffrax.ConstantStepSize``
    (``t0 + dt0`` first, then ``t0 + (t1 - t0) j / n``, ``t1`` last), so every step is
    diffeqsolve's, bit for bit; only the saving differs (the step end instead of the
    interpolant at ``ts[i]``, the same point to rounding).

    **Returns:** ``(ys, n_steps)``: ``ys`` the state at every save time (the pytree of ``y0``,
    each leaf with a leading axis ``T``) and the number of steps ``n = k (T - 1)``.
    """
    t0, t1 = ts[0], ts[-1]
    n = k * (ts.shape[0] - 1)
    span = t1 - t0

    def t_end(g):  # the end of step g (0-based) as ConstantStepSize places it
        t = t0 + span * ((g + 1).astype(span.dtype) / n)
        return jnp.where(g == 0, t0 + dt0, jnp.where(g == n - 1, t1, t))

    state0 = solver.init(term, t0, t_end(jnp.asarray(0)), y0, None)

    @jax.checkpoint  # the backward pass keeps one state per save time
    def interval(carry, i):
        def step(c, j):
            y, s, ta = c
            tb = t_end(i * k + j)
            y1, _, _, s1, _ = solver.step(term, ta, tb, y, None, s, False)
            return (y1, s1, tb), None

        (y, s, ta), _ = jax.lax.scan(step, carry, jnp.arange(k))
        return (y, s, ta), y

    _, ys = jax.lax.scan(interval, (y0, state0, t0), jnp.arange(ts.shape[0] - 1))
    ys = jtu.tree_map(lambda a, b: jnp.concatenate([jnp.asarray(a)[None], b]), y0, ys)
    return ys, n


def on_grid(integrator, ts):
    """``integrator`` with ``steps_per_save`` set when ``grid`` admits it over ``ts`` (call it
    outside ``jit``, where ``ts`` and ``dt0`` are concrete); else ``integrator`` unchanged."""
    if integrator.steps_per_save is not None:
        return integrator
    k = grid(integrator, ts)
    if k is None:
        return integrator
    return dataclasses.replace(integrator, steps_per_save=k)


#: ``simulate_batch`` takes the fast path by default for fixed steps from this many
#: trajectory-steps (``N`` times the steps of one run) on: without multi-output fusion the
#: fast path still compiles a few seconds longer than the standard one, and from here its 2-3x
#: quicker steps repay that in the first call (N = 20,000 of 1000 steps: 22 s first call
#: against 29 s for ``fast=False``, loaded machine; ``benchmarks/README.md``). Smaller
#: fixed-step sweeps, and every adaptive one, take the standard path.
FAST_FROM_TRAJECTORY_STEPS = 10_000_000


def default_fast(dt: float | None, n_trajectories: int, ts, fusion: bool) -> bool:
    """The fast path's default for a sweep of ``n_trajectories`` over ``ts`` (shape ``(T,)``)
    with fixed step ``dt`` (``None``: adaptive, never fast): on when the process has
    multi-output fusion, or from ``FAST_FROM_TRAJECTORY_STEPS`` trajectory-steps on."""
    if dt is None:
        return False
    t = np.asarray(ts, dtype=np.float64)
    steps = step_count(t[-1] - t[0], dt)
    return fusion or n_trajectories * steps >= FAST_FROM_TRAJECTORY_STEPS
