"""Closed-loop simulation on diffrax.

[``solve_closed_loop``][ambient.solve_closed_loop] is the pure, single-trajectory core: batch it
with ``jax.vmap``. [``simulate``][ambient.simulate] validates inputs, runs the core once and wraps
the result in a [``Trajectory``][ambient.Trajectory].
"""

from __future__ import annotations

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp

from .._core.controller import AbstractController
from .._core.system import AbstractSystem
from .._errors import ArgumentTypeError, SimulationError
from .._validate import check_bool, describe
from .options import SolveOptions
from .stability import check_initial_states
from .status import SUCCESS, solver_code
from .trajectory import Trajectory


@eqx.filter_jit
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
    state ``z``, saving at ``ts``.

    Works on one initial state ``x0`` (shape ``(n,)``); ``jax.vmap`` it over ``x0`` for a batch.
    Never raises on a failed solve. ``adjoint`` is diffrax's (default
    ``diffrax.RecursiveCheckpointAdjoint``, ``log(max_steps)`` checkpoints).

    **Returns:** ``(xs, zs, us, ok)``: shapes ``(T, n)``, ``(T, p)``, ``(T, m)``, and a boolean
    that is ``True`` when diffrax reported success and every saved value is finite. After a
    failure diffrax fills the remaining rows with ``inf``. ``solve_closed_loop_status``
    also says how the run ended.
    """
    xs, zs, us, code, _ = solve_closed_loop_status(
        system, controller, x0, ts, solver, stepsize_controller, dt0, max_steps, adjoint
    )
    ok = (code == SUCCESS) & jnp.all(jnp.isfinite(xs)) & jnp.all(jnp.isfinite(zs))
    return xs, zs, us, ok


@eqx.filter_jit
def solve_closed_loop_status(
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
    state ``z``, saving at ``ts``.

    **Returns:** ``(xs, zs, us, code, n_steps)``: as
    [``solve_closed_loop``][ambient.solve_closed_loop], then the solver's verdict
    (``ambient._simulation.status.solver_code``: success, step limit, non-finite or another
    failure) and the number of steps taken.
    """
    n = x0.shape[0]

    def field(t, y, args):
        x, z = y[:n], y[n:]
        u = controller(t, x, z)
        return jnp.concatenate([system.vector_field(x, u), controller.state_rate(t, x, z)])

    y0 = jnp.concatenate([x0, controller.init_state()])
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(field),
        solver,
        t0=ts[0],
        t1=ts[-1],
        dt0=dt0,
        y0=y0,
        saveat=diffrax.SaveAt(ts=ts),
        stepsize_controller=stepsize_controller,
        max_steps=max_steps,
        throw=False,
        adjoint=diffrax.RecursiveCheckpointAdjoint() if adjoint is None else adjoint,
    )
    ys = sol.ys
    xs, zs = ys[:, :n], ys[:, n:]
    us = jax.vmap(controller)(ts, xs, zs)
    return xs, zs, us, solver_code(sol.result), sol.stats["num_steps"]


def check_modules(system, controller) -> None:
    """Raise [``ArgumentTypeError``][ambient.ArgumentTypeError] unless ``system`` is an
    [``AbstractSystem``][ambient.AbstractSystem] and ``controller`` an
    [``AbstractController``][ambient.AbstractController] (the contract's base classes, not a
    model's type)."""
    _require(
        system,
        AbstractSystem,
        "system",
        "ambient.rigid_body.RigidBody(), ambient.ConstrainedSystem(...)",
    )
    _require(
        controller,
        AbstractController,
        "controller",
        "ambient.rigid_body.PDStabilizer(...), ambient.StateFeedback(...)",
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
    solver: diffrax.AbstractSolver | None = None,
    dt: float | None = None,
    rtol: float = 1e-9,
    atol: float = 1e-10,
    max_steps: int = 200_000,
    manifold_tol: float | None = 1e-6,
    drift_tol: float | None = 1e-3,
    check_step: bool = True,
    throw: bool = True,
) -> Trajectory:
    """Simulate a closed loop from one initial state.

    **Arguments:**

    - ``system``: the ambient system integrated (e.g.
      [``RigidBody``][ambient.rigid_body.RigidBody], whose ``k_e`` sets the constraint term).
    - ``controller``: any [``AbstractController``][ambient.AbstractController].
    - ``x0``: initial state, shape ``(n,)``.
    - ``ts``: save times, shape ``(T,)``, increasing, ``T >= 2``; the run spans
      ``[ts[0], ts[-1]]``.
    - ``solver``: a diffrax solver (default ``diffrax.Tsit5``).
    - ``dt``: ``None`` for adaptive steps with tolerances ``rtol``/``atol``, or a fixed step.
    - ``manifold_tol``: how far ``x0`` may be from the state manifold; ``None`` allows any.
    - ``drift_tol``: how far the manifold error may rise above its initial value before the run
      counts as ``"left_manifold"`` (``None``: never); see
      [``SolveOptions``][ambient.SolveOptions].
    - ``check_step``: refuse a fixed ``dt`` that the solver cannot keep stable for the
      constraint term's normal modes (``dt * 2 k_e > 2.785`` for RK4 on the rigid body).
    - ``throw``: raise [``SimulationError``][ambient.SimulationError] on a failed run. With
      ``False`` the trajectory is returned with ``status`` set instead (``"max_steps"``,
      ``"non_finite"``, ``"left_manifold"`` or ``"diverged"``).

    **Returns:** a [``Trajectory``][ambient.Trajectory].

    **Raises:** [``ShapeError``][ambient.ShapeError], [``NonFiniteError``][ambient.NonFiniteError],
    [``NotOnManifoldError``][ambient.NotOnManifoldError],
    [``NotRegularError``][ambient.NotRegularError] (``J_f`` lacks rank at ``x0``),
    [``UnstableStepError``][ambient.UnstableStepError], [``ArgumentError``][ambient.ArgumentError],
    [``ArgumentTypeError``][ambient.ArgumentTypeError] on bad input;
    [``SimulationError``][ambient.SimulationError].
    """
    check_modules(system, controller)
    opts = SolveOptions.create(
        ts,
        solver=solver,
        dt=dt,
        rtol=rtol,
        atol=atol,
        max_steps=max_steps,
        manifold_tol=manifold_tol,
        drift_tol=drift_tol,
        check_step=check_step,
    )
    throw = check_bool("throw", throw)
    x0 = system.check_state(x0, opts.manifold_tol)
    check_initial_states(system, False, x0[None], opts, name=lambda i: "x0", row=lambda i: system)
    ts = opts.ts
    xs, zs, us, code, n_steps = solve_closed_loop_status(
        system, controller, x0, ts, opts.solver, opts.stepsize_controller, opts.dt0, opts.max_steps
    )
    traj = Trajectory.from_arrays(
        system, controller, ts, xs, zs, us, int(code), n_steps=int(n_steps), options=opts
    )
    if throw and traj.status != "success":
        raise SimulationError(traj.message)
    return traj
