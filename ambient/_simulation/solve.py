"""The solve core: one closed-loop term and one ``diffrax.diffeqsolve`` for one trajectory.

[``ambient.simulate``][], every chunk of [``ambient.simulate_batch``][] (standard or scalarized)
and the differentiable cost ([``ambient.trajectory_cost``][]) all integrate through
``solve``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp

from .._core.controller import AbstractController, AbstractSampledController, sample_period
from .._core.system import AbstractSystem
from . import compile as _compile
from . import fixed_step as _fixed_step
from . import scalarize as _scalarize
from .sampled import SampleClock, SampledSolver, check_sampling, clock_status, snap_to_steps
from .status import MAX_STEPS, NON_FINITE, SUCCESS, solver_code


class Integrator(eqx.Module):
    """How one closed loop is stepped: the diffrax part of a
    [``SolveOptions``][ambient.SolveOptions] (``SolveOptions.integrator(ts)``), as a pytree that
    travels into ``jit`` (``dt0`` traced, so runs differing only in ``dt`` share a
    compilation). ``adjoint`` is diffrax's (``None``: ``RecursiveCheckpointAdjoint()``,
    ``log(max_steps)`` checkpoints)."""

    solver: diffrax.AbstractSolver
    stepsize_controller: diffrax.AbstractStepSizeController
    dt0: float | jax.Array | None
    max_steps: int = eqx.field(static=True)
    adjoint: diffrax.AbstractAdjoint | None = None
    # k steps of dt0 per save interval: the lean fixed-step path (fixed_step.py); set by
    # ``solve`` or ``fixed_step.on_grid`` from concrete ts and dt0, None for diffeqsolve.
    steps_per_save: int | None = eqx.field(static=True, default=None)


class Solution(NamedTuple):
    """What ``solve`` returns for one trajectory: states ``xs`` ``(T, n)``, controller states
    ``zs`` ``(T, p)``, inputs ``us`` ``(T, m)``, the solver's verdict ``code``
    (``status.solver_code``), the number of steps taken, and ``t_stalled``: for an adaptive
    run that ended ``NON_FINITE`` on trial steps it rejected (``NonFiniteWatch``), the start
    of the last such step, where it stalled (``nan`` otherwise)."""

    xs: jax.Array
    zs: jax.Array
    us: jax.Array
    code: jax.Array
    n_steps: jax.Array
    t_stalled: jax.Array

    @property
    def ok(self) -> jax.Array:
        """``True`` when diffrax reported success and every saved value is finite."""
        finite = jnp.all(jnp.isfinite(self.xs)) & jnp.all(jnp.isfinite(self.zs))
        return (self.code == SUCCESS) & finite


class Route(NamedTuple):
    """How one closed loop is integrated and compiled (``route``): ``scalarized``, the fast
    path's transform of its field (``scalarize.py``, falling back to the standard field at
    trace time when a primitive has no scalar rule); ``lean``, fixed steps on the save grid as
    a scan of solver steps (``fixed_step.py``) instead of ``diffeqsolve``; ``compiler``, the
    XLA options of the compilation that holds it: ``"fast"``, ``"lean"`` or ``"standard"``."""

    scalarized: bool
    lean: bool
    compiler: str


def route(controller: AbstractController, integrator: Integrator, fast: bool) -> Route:
    """The one rule by which a closed loop's path is chosen, for ``solve`` and every chunk.

    A sampled controller is integrated by ``diffeqsolve`` on its sample clock
    (``sampled.py``): never scalarized, never lean. Otherwise ``fast`` (a batch's ``fast=``,
    [``simulate_batch``][ambient.simulate_batch]'s default from ``fixed_step.default_fast``)
    scalarizes, and a fixed step on the save grid (``integrator.steps_per_save``, decided once
    by ``SolveOptions.integrator``) takes the lean scan. The compilation takes the fast path's
    options whenever ``fast`` is asked, else the lean path's on the grid, else XLA's own.
    """
    sampled = sample_period(controller) is not None
    on_grid = integrator.steps_per_save is not None
    compiler = "fast" if fast else ("lean" if on_grid else "standard")
    return Route(fast and not sampled, on_grid and not sampled, compiler)


def closed_loop_field(system: AbstractSystem, controller: AbstractController) -> Callable:
    """The closed-loop field ``(t, y) -> dy/dt`` on ``y = (x, z)`` of one trajectory:
    ``dx/dt = system.vector_field(x, controller(t, x, z))``, ``dz/dt =
    controller.state_rate(t, x, z)``."""
    n = system.state_dim

    def field(t, y):
        x, z = y[:n], y[n:]
        u = controller(t, x, z)
        return jnp.concatenate([system.vector_field(x, u), controller.state_rate(t, x, z)])

    return field


def solve(
    system: AbstractSystem,
    controller: AbstractController,
    x0: jax.Array,
    ts: jax.Array,
    integrator: Integrator,
    *,
    scalarized: bool = False,
) -> Solution:
    """Integrate the closed loop from one ``x0`` (shape ``(n,)``), saving at ``ts``; never
    raises on a failed solve (after a failure diffrax fills the remaining rows with ``inf``).
    ``jax.vmap`` it for a batch.

    ``scalarized`` runs the field through the scalarizing transform (``scalarize.py``: every
    small array held as scalars, the state a tuple of rows), the fast batch path; a field
    with a primitive the transform lacks runs the standard path instead, with one warning per
    reason. A sampled-data controller (one with a
    [``AbstractSampledController``][ambient.AbstractSampledController]) always runs the standard
    path, with its discrete updates applied at the sample times (``sampled.py``).

    **Raises:** [``ArgumentError``][ambient.ArgumentError] for a sampled controller without a
    fixed step that divides its period.
    """
    check_sampling(controller, integrator.stepsize_controller, integrator.dt0)
    path = route(controller, integrator, scalarized)
    if path.scalarized:
        try:
            return integrate(system, controller, x0, ts, integrator, True)
        except _scalarize.Unsupported as e:
            _scalarize.warn_fallback(str(e))
    # The lean path's own compiler options apply at the top level; inside a caller's trace
    # (a chunk, a cost) the caller's compilation sets them.
    top = path.lean and not isinstance(x0, jax.core.Tracer)
    run = _integrate_lean_jit if top else _integrate_jit
    return run(system, controller, x0, ts, integrator, False)


def integrate(system, controller, x0, ts, integrator: Integrator, scalarized: bool):
    """One integration along the path ``integrator`` names (lean fixed-step when
    ``integrator.steps_per_save`` is set, else ``diffeqsolve``), without ``solve``'s choice
    of path or its fallback; raises ``scalarize.Unsupported`` when ``scalarized`` fails."""
    n = x0.shape[0]
    path = route(controller, integrator, scalarized)
    system = system.prepare()  # derived quantities from the fields as traced here
    field = closed_loop_field(system, controller)
    z0 = controller.init_state()
    solver, stepsize = integrator.solver, integrator.stepsize_controller
    if isinstance(controller, AbstractSampledController):  # sample ts[0] acts on the start
        z0 = controller.discrete_update(ts[0], x0, z0)
        solver = SampledSolver(solver, ts[0], n, controller.sample_period())
        stepsize = SampleClock()  # steps of dt that start on every sample time
        save_ts = snap_to_steps(ts, integrator.dt0)
    else:
        save_ts = ts
    y0 = jnp.concatenate([x0, z0])
    y_init: Any
    if scalarized:  # raises Unsupported before anything is solved
        term, y_init, stack = _scalarize.scalarized_term(field, y0, ts.dtype)
    else:
        term, y_init, stack = diffrax.ODETerm(lambda t, y, args: field(t, y)), y0, _same
    k = integrator.steps_per_save
    if path.lean and k is not None:  # (path.lean implies k; the test is mypy's)
        ys, n_steps = _fixed_step.integrate(term, integrator.solver, ts, integrator.dt0, y_init, k)
        nan = jnp.asarray(jnp.nan, dtype=ts.dtype)
        return _solution(controller, ts, stack(ys), n, jnp.asarray(SUCCESS), n_steps, nan)
    adjoint = integrator.adjoint
    watched = isinstance(stepsize, diffrax.AbstractAdaptiveStepSizeController)
    if isinstance(stepsize, diffrax.AbstractAdaptiveStepSizeController):
        stepsize = NonFiniteWatch(stepsize)
    sol = diffrax.diffeqsolve(
        term,
        solver,
        t0=ts[0],
        t1=ts[-1],
        dt0=integrator.dt0,
        y0=y_init,
        saveat=diffrax.SaveAt(ts=save_ts, controller_state=watched),
        stepsize_controller=stepsize,
        max_steps=integrator.max_steps,
        args=controller if isinstance(solver, SampledSolver) else None,
        throw=False,
        adjoint=diffrax.RecursiveCheckpointAdjoint() if adjoint is None else adjoint,
    )
    ys = stack(sol.ys)
    code = solver_code(sol.result)
    if isinstance(solver, SampledSolver):  # a traced dt0 is checked here only
        code = clock_status(code, solver.period, integrator.dt0)
    t_stalled = jnp.asarray(jnp.nan, dtype=ts.dtype)
    if watched:
        t_bad = sol.controller_state[1]
        blamed = _blame_non_finite_steps(code, ts, ys, t_bad)
        t_stalled = jnp.where(blamed != code, t_bad, t_stalled)
        code = blamed
    return _solution(controller, ts, ys, n, code, sol.stats["num_steps"], t_stalled)


def _solution(controller, ts, ys, n, code, n_steps, t_stalled) -> Solution:
    xs, zs = ys[:, :n], ys[:, n:]  # ys: (T, n + p)
    us = jax.vmap(controller)(ts, xs, zs)
    return Solution(xs, zs, us, code, jnp.asarray(n_steps), t_stalled)


class NonFiniteWatch(diffrax.AbstractAdaptiveStepSizeController):
    """``inner``, an adaptive step-size controller, unchanged in every step it takes, that
    also keeps in its state the start time of the last trial step whose candidate state was
    not finite (``-inf`` while there was none).

    Why: an adaptive solver rejects a step into a region where the field is NaN or infinite
    and retries with a fifth of the step, again and again; the step size collapses until the
    run hits ``max_steps``, and the non-finite states are never saved. This record tells such
    a run apart from one that ran out of steps on a stiff, finite problem."""

    inner: diffrax.AbstractAdaptiveStepSizeController
    # diffrax reads these of an adaptive controller (an implicit solver's root finder): the
    # inner controller's, unchanged.
    rtol: Any
    atol: Any
    norm: Callable = eqx.field(static=True)

    def __init__(self, inner: diffrax.AbstractAdaptiveStepSizeController):
        self.inner = inner
        self.rtol, self.atol, self.norm = inner.rtol, inner.atol, inner.norm

    def wrap(self, direction):
        return NonFiniteWatch(self.inner.wrap(direction))

    def init(self, terms, t0, t1, y0, dt0, args, func, error_order):
        t, state = self.inner.init(terms, t0, t1, y0, dt0, args, func, error_order)
        return t, (state, jnp.full((), -jnp.inf, dtype=jnp.result_type(t0, float)))

    def adapt_step_size(self, t0, t1, y0, y1_candidate, args, y_error, error_order, state):
        inner_state, t_bad = state
        keep, t_next0, t_next1, jump, inner_state, result = self.inner.adapt_step_size(
            t0, t1, y0, y1_candidate, args, y_error, error_order, inner_state
        )
        leaves = jax.tree_util.tree_leaves(y1_candidate)
        bad = ~jnp.all(jnp.stack([jnp.all(jnp.isfinite(leaf)) for leaf in leaves]))
        t_bad = jnp.where(bad, jax.lax.stop_gradient(t0), t_bad).astype(t_bad.dtype)
        return keep, t_next0, t_next1, jump, (inner_state, t_bad), result


def _blame_non_finite_steps(code, ts, ys, t_bad):
    """``NON_FINITE`` for a run that hit ``max_steps`` after a trial step from the last
    finite save time on (``t_bad``, from ``NonFiniteWatch``) gave a non-finite state: the
    solver stalled there rejecting steps into a region where the field is not finite (the
    controller's output, mostly), even when no saved state shows it. Any other code is
    returned as it is."""
    finite = jnp.all(jnp.isfinite(ys), axis=1)
    k = jnp.argmin(jnp.append(finite, False)) - 1  # the last finite save; -1: none
    t_k = ts[jnp.maximum(k, 0)]
    return jnp.where((code == MAX_STEPS) & (t_bad >= t_k), NON_FINITE, code)


def _same(ys):
    return ys


_integrate_jit = eqx.filter_jit(integrate)
_integrate_lean_jit = _compile.filter_jit(integrate, _compile.LEAN_COMPILER_OPTIONS)
