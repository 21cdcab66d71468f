"""Closed-loop simulation on diffrax.

[``solve_closed_loop``][ambient.solve_closed_loop] is the pure, single-trajectory core
(``solve.py``): batch it with ``jax.vmap``. [``simulate``][ambient.simulate] validates inputs, runs the core once and wraps
the result in a [``Trajectory``][ambient.Trajectory].
"""

from __future__ import annotations

import diffrax
import equinox as eqx
import jax

from .._core.controller import AbstractController
from .._core.system import AbstractSystem
from .._errors import ArgumentTypeError, SimulationError
from .._validate import check_bool, describe
from .options import SolveOptions
from .sampled import check_sampling
from .solve import Integrator, solve
from .stability import check_initial_states
from .trajectory import Trajectory


def solve_closed_loop(
    system: AbstractSystem,
    controller: AbstractController,
    x0: jax.Array,
    ts: jax.Array,
    solver: diffrax.AbstractSolver,
    stepsize_controller: diffrax.AbstractStepSizeController,
    dt0: float | jax.Array | None,
    max_steps: int,
    adjoint: diffrax.AbstractAdjoint | None = None,
):
    """Integrate ``dx/dt = system.vector_field(x, controller(t, x, z))`` with the controller
    state ``z``, saving at ``ts``: the solve core that [``simulate``][ambient.simulate],
    [``simulate_batch``][ambient.simulate_batch] and the differentiable cost use, with the
    diffrax pieces given one by one.

    Works on one initial state ``x0`` (shape ``(n,)``); ``jax.vmap`` it over ``x0`` for a batch.
    Never raises on a failed solve. ``adjoint`` is diffrax's (default
    ``diffrax.RecursiveCheckpointAdjoint``, ``log(max_steps)`` checkpoints).

    **Returns:** ``(xs, zs, us, ok)``: shapes ``(T, n)``, ``(T, p)``, ``(T, m)``, and a boolean
    that is ``True`` when diffrax reported success and every saved value is finite. After a
    failure diffrax fills the remaining rows with ``inf``. A sampled controller on a traced
    ``dt0`` that does not divide its period gives ``ok`` ``False``.

    **Raises:** [``ArgumentError``][ambient.ArgumentError] for a sampled controller without a
    fixed step, or with a concrete ``dt0`` that does not divide its period.
    """
    check_sampling(controller, stepsize_controller, dt0)  # while dt0 is still concrete
    return _solve_closed_loop(
        system, controller, x0, ts, solver, stepsize_controller, dt0, max_steps, adjoint
    )


@eqx.filter_jit
def _solve_closed_loop(system, controller, x0, ts, solver, stepsize_controller, dt0,
                       max_steps, adjoint):  # fmt: skip
    integrator = Integrator(solver, stepsize_controller, dt0, max_steps, adjoint)
    sol = solve(system, controller, x0, ts, integrator)
    return sol.xs, sol.zs, sol.us, sol.ok


def check_modules(system, controller) -> None:
    """Raise [``ArgumentTypeError``][ambient.ArgumentTypeError] unless ``system`` is an
    [``AbstractSystem``][ambient.AbstractSystem] and ``controller`` an
    [``AbstractController``][ambient.AbstractController] (the contract's base classes, not a
    model's type)."""
    _require(
        system,
        AbstractSystem,
        "system",
        "a model package's system, ambient.ConstrainedSystem(...)",
    )
    _require(
        controller,
        AbstractController,
        "controller",
        "a model package's controller, ambient.StateFeedback(...)",
    )


def _require(obj, kind: type, name: str, examples: str) -> None:
    if not isinstance(obj, kind):
        raise ArgumentTypeError(
            f"{name} must be an ambient.{kind.__name__} (e.g. {examples}), got {describe(obj)}."
        )


def simulate(
    system: AbstractSystem,
    controller: AbstractController,
    x0,
    ts,
    *,
    options: SolveOptions | None = None,
    throw: bool = True,
    **solve_options,
) -> Trajectory:
    """Simulate a closed loop from one initial state.

    **Arguments:**

    - ``system``: the ambient system integrated (e.g.
      [``RigidBody``][ambient.rigid_body.RigidBody], whose ``k_e`` sets the constraint term).
    - ``controller``: any [``AbstractController``][ambient.AbstractController].
    - ``x0``: initial state, shape ``(n,)``.
    - ``ts``: save times, shape ``(T,)``, increasing, ``T >= 2``; the run spans
      ``[ts[0], ts[-1]]``.
    - ``options``: a [``SolveOptions``][ambient.SolveOptions]: the solver, a fixed step ``dt``
      or tolerances ``rtol``/``atol``, ``max_steps``, ``manifold_tol`` (how far ``x0`` may be
      from the state manifold), ``drift_tol`` (how far the manifold error may rise before the
      run counts as ``"left_manifold"``) and ``check_step`` (refuse a fixed ``dt`` that the
      solver cannot keep stable for the constraint term's normal modes: ``dt * 2 k_e > 2.785``
      for RK4 on the rigid body).
    - ``**solve_options``: instead of ``options``, its fields as keywords
      (``solver=ambient.RK4(), dt=0.01``), with the defaults of
      [``SolveOptions``][ambient.SolveOptions].
    - ``throw``: raise [``SimulationError``][ambient.SimulationError] on a failed run. With
      ``False`` the trajectory is returned with ``status`` set instead (``"max_steps"``,
      ``"non_finite"``, ``"left_manifold"`` or ``"diverged"``).

    **Returns:** a [``Trajectory``][ambient.Trajectory].

    **Raises:** [``ShapeError``][ambient.ShapeError], [``NonFiniteError``][ambient.NonFiniteError],
    [``NotOnManifoldError``][ambient.NotOnManifoldError],
    [``NotRegularError``][ambient.NotRegularError] (``J_f`` lacks rank at ``x0``),
    [``UnstableStepError``][ambient.UnstableStepError], [``ArgumentError``][ambient.ArgumentError],
    [``ArgumentTypeError``][ambient.ArgumentTypeError] on bad input (both ``options`` and a
    keyword among them); [``SimulationError``][ambient.SimulationError].
    """
    check_modules(system, controller)
    throw = check_bool("throw", throw)
    opts = SolveOptions.collect(options, solve_options)
    ts = opts.check_span(ts)
    x0 = system.check_state(x0, None)  # shape and finiteness; the manifold just below, once
    check_initial_states(system, False, x0[None], opts, name=lambda i: "x0", row=lambda i: system)
    sol = solve(system, controller, x0, ts, opts.integrator(ts))
    traj = Trajectory.from_arrays(
        system, controller, ts, sol.xs, sol.zs, sol.us, int(sol.code), n_steps=int(sol.n_steps),
        options=opts, x0=x0, t_stalled=float(sol.t_stalled),
    )  # fmt: skip
    if throw and traj.status != "success":
        raise SimulationError(traj.message)
    return traj
