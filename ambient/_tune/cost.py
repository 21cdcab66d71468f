"""A differentiable Monte-Carlo cost: the mean running cost of a closed loop over sampled
initial states, as a JAX function of the system and the controller.

The per-trajectory cost is [``trajectory_cost``][ambient.trajectory_cost], written for one initial
state on top of [``ambient.solve_closed_loop``][] (the function [``ambient.simulate_batch``][]
batches), and the mean over a sample is ``jax.vmap`` of it inside chunks. Gradients with respect to
any array field of the system or the controller are one ``jax.grad`` (or
[``MonteCarloCost.value_and_grad``][ambient.MonteCarloCost.value_and_grad]), through the fixed-step
solve.

Memory is bounded twice over: diffrax's ``RecursiveCheckpointAdjoint`` keeps
``O(log n_steps)`` checkpoints per trajectory instead of every step, and each chunk is wrapped
in ``jax.checkpoint`` so that the backward pass holds one chunk's residuals at a time.
"""

from __future__ import annotations

from collections.abc import Callable

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._batch.chunks import Chunks
from .._core.controller import AbstractController
from .._core.system import AbstractSystem
from .._design.checks import weight_matrix
from .._errors import ArgumentError, ShapeError
from .._simulation.fixed_step import step_count
from .._simulation.options import SolveOptions
from .._simulation.sampled import check_sampling
from .._simulation.simulate import check_modules
from .._simulation.solve import Integrator, solve
from .._simulation.solvers import RK4
from .._simulation.stability import check_initial_states
from .._simulation.status import SUCCESS, Bounds, judge, names
from .._validate import as_real_array, check_finite, positive_int, positive_number, shape_str

#: ``running_cost(t, x, u, x_ref, u_ref) -> scalar``, written for one time and one state.
RunningCost = Callable[..., jax.Array]


class QuadraticMetricCost(eqx.Module):
    """The default running cost ``l = sum_k metric_k(x, x_ref)^2 + rho |u - u_ref|^2``.

    ``metric_k`` are the system's [``metrics``][ambient.AbstractSystem.metrics] (for the rigid body
    ``||R - R_ref||``, ``||Omega - Omega_ref||`` and the drift ``||R^T R - I||``): squared
    norms, so ``l`` is smooth, and ``rho = control_weight > 0`` keeps the optimal gains finite.
    """

    system: AbstractSystem
    control_weight: float = eqx.field(static=True)

    def __call__(self, t, x, u, x_ref, u_ref) -> jax.Array:
        m = self.system.metrics(x, x_ref)
        du = u - u_ref
        return sum(v**2 for v in m.values()) + self.control_weight * (du @ du)


class QuadraticCost(eqx.Module):
    """The running cost ``l = dx^T Q dx + du^T R du``, ``dx = x - x_ref``, ``du = u - u_ref``,
    on the flat (ambient) coordinates: the LQR's own cost, smooth everywhere (on SO(3) the
    attitude term is chordal, ``||R - R_ref||_F^2`` weighted, with no geodesic angle whose
    derivative is singular at 0 and 180 degrees or which needs an exact rotation).

    **Arguments:** ``Q`` ``(n, n)`` symmetric positive semi-definite, ``R`` ``(m, m)``
    symmetric positive semi-definite.

    **Raises:** [``ShapeError``][ambient.ShapeError], [``NonFiniteError``][ambient.NonFiniteError]
    or [``GainConditionError``][ambient.GainConditionError] for weights that are not square,
    finite and positive semi-definite.
    """

    Q: jax.Array
    R: jax.Array

    def __init__(self, Q, R):
        out = []
        for name, W in (("Q", Q), ("R", R)):
            W = np.asarray(as_real_array(name, W), dtype=np.float64)
            if W.ndim != 2 or W.shape[0] != W.shape[1]:
                raise ShapeError(f"{name} must be square, got shape {shape_str(W.shape)}.")
            out.append(jnp.asarray(weight_matrix(name, W, W.shape[0], definite=False)))
        self.Q, self.R = out

    def __call__(self, t, x, u, x_ref, u_ref) -> jax.Array:
        dx, du = x - x_ref, u - u_ref
        return dx @ self.Q @ dx + du @ self.R @ du


def trajectory_cost(
    system: AbstractSystem,
    controller: AbstractController,
    x0: jax.Array,
    ts: jax.Array,
    solver: diffrax.AbstractSolver,
    dt0: jax.Array,
    max_steps: int,
    running_cost: RunningCost,
    checkpoints: int | None = None,
    *,
    drift_bound: float | jax.Array | None = None,
) -> jax.Array:
    """``J(x0) = int_{ts[0]}^{ts[-1]} l(t, x, u, x_ref, u_ref) dt`` for one trajectory.

    The integral is the trapezoidal rule on the save grid ``ts`` of
    [``ambient.solve_closed_loop``][] (with ``ts`` on the step grid it uses every step).
    Works on one ``x0`` (shape ``(n,)``); ``jax.vmap`` it for a batch. A trajectory that
    fails (non-finite state, solver failure, a state out of the bounds the system declares
    with its [``state_margin``][ambient.AbstractSystem.state_margin], or with ``drift_bound``
    a manifold error rising more than that above its start: the statuses of
    [``ambient.simulate``][], computed by the same function) gives ``nan``, so a failure is
    never silently a low cost. ``checkpoints`` is the number of states
    ``diffrax.RecursiveCheckpointAdjoint`` keeps for the backward pass (``None``:
    ``log(max_steps)``).

    **Returns:** a scalar.
    """
    inf = jnp.asarray(jnp.inf)
    bounds = Bounds(inf if drift_bound is None else jnp.asarray(drift_bound), inf)
    return _cost_and_status(
        system, controller, x0, ts, solver, dt0, max_steps, running_cost, checkpoints, bounds
    )[0]


def _cost_and_status(
    system, controller, x0, ts, solver, dt0, max_steps, running_cost, checkpoints, bounds
):
    """``(J, status code, t_failure)`` of one trajectory (the status by ``status.judge``, as
    ``simulate``'s)."""
    adjoint = diffrax.RecursiveCheckpointAdjoint(checkpoints=checkpoints)
    integrator = Integrator(solver, diffrax.ConstantStepSize(), dt0, max_steps, adjoint)
    system = system.prepare()
    sol = solve(system, controller, x0, ts, integrator)
    xs, us = sol.xs, sol.us
    x_refs, u_refs = jax.vmap(controller.reference)(ts)
    ell = jax.vmap(running_cost)(ts, xs, us, x_refs, u_refs)
    total = jnp.sum(0.5 * (ell[1:] + ell[:-1]) * jnp.diff(ts))
    verdict = judge(system, ts, xs, us, x_refs, sol.code, bounds)
    code, t_failure = verdict.status, verdict.t_failure
    ok = sol.ok & (code == SUCCESS)
    return jnp.where(ok, total, jnp.nan), code, t_failure


class MonteCarloCost(eqx.Module):
    """The mean of [``trajectory_cost``][ambient.trajectory_cost] over a fixed sample of initial
    states.

    ``cost(system, controller)`` is a JAX scalar, differentiable with respect to every array field
    of both (``jax.grad``, ``eqx.filter_grad``, or
    [``value_and_grad``][ambient.MonteCarloCost.value_and_grad]). Build it once (the inputs are
    validated here) and call it with gains that change. Every call on concrete modules first
    makes the checks of [``ambient.simulate_batch``][] ([``check``][ambient.MonteCarloCost.check]):
    the initial states on the manifold, a stable fixed step; a trajectory that fails anyway costs
    ``nan``, and [``status``][ambient.MonteCarloCost.status] says how each one ended.

    **Arguments:**

    - ``x0s``: initial states, shape ``(N, n)``, real and finite.
    - ``ts``: save times, shape ``(T,)``, strictly increasing; the cost integrates over
      ``[ts[0], ts[-1]]`` on this grid.
    - ``options``: a [``SolveOptions``][ambient.SolveOptions] with a fixed step ``dt`` (the
      differentiable path is fixed-step); its ``manifold_tol``, ``drift_tol`` and
      ``check_step`` apply as in a sweep. Or, instead, its fields as keywords
      (``**solve_options``: ``dt=0.01``, ``solver=``, ...), where the solver defaults to
      [``ambient.RK4``][]. ``max_steps`` is the exact step count.
    - ``running_cost``: ``l(t, x, u, x_ref, u_ref)``, one time and state, a scalar; default
      [``QuadraticMetricCost``][ambient.QuadraticMetricCost] of the system given at the first call,
      with ``control_weight``.
    - ``chunk_size``: trajectories vmapped together; the backward pass keeps one chunk's
      residuals at a time (default: all ``N`` in one chunk).
    - ``checkpoints``: states per trajectory that the backward pass keeps
      (``diffrax.RecursiveCheckpointAdjoint``); memory grows with it, the recomputation
      shrinks. Default 32 (``min`` with the number of steps); ``None``: ``log(n_steps)``.
    - ``failure_cost``: ``None`` (default): a failed trajectory costs ``nan``, and so does the
      mean. A finite number ``>= 0``: a trajectory whose status is not ``"success"`` (or whose
      cost is not finite) costs this penalty instead, with zero gradient, so one failure
      neither turns the mean into ``nan`` nor its gradient; the failures are counted by
      [``failures``][ambient.MonteCarloCost.failures] and named by
      [``status``][ambient.MonteCarloCost.status]. Each call then runs the sample once more,
      forward only, to find the failures before differentiating the rest.

    **Raises:** [``ShapeError``][ambient.ShapeError], [``NonFiniteError``][ambient.NonFiniteError],
    [``ArgumentError``][ambient.ArgumentError], [``ArgumentTypeError``][ambient.ArgumentTypeError]
    (complex states among them) on bad input.
    """

    x0s: jax.Array  # (n_chunks, chunk, n), padded with copies of the last row
    weights: jax.Array  # (n_chunks, chunk): 1/N for real rows, 0 for padding
    ts: jax.Array
    dt0: jax.Array  # options.dt, traced: costs differing only in dt share a compilation
    bounds: Bounds  # options.bounds (drift_tol, saturation_tol), traced likewise
    # The exact step count of ts at dt (not options.max_steps): the adjoint keeps
    # log(max_steps) checkpoints, so the backward pass grows with it.
    max_steps: int = eqx.field(static=True)
    control_weight: float = eqx.field(static=True)
    checkpoints: int | None = eqx.field(static=True)
    failure_cost: float | None = eqx.field(static=True)
    options: SolveOptions = eqx.field(static=True)
    running_cost: RunningCost | None

    def __init__(
        self,
        x0s,
        ts,
        *,
        options: SolveOptions | None = None,
        running_cost: RunningCost | None = None,
        control_weight: float = 0.1,
        chunk_size: int | None = None,
        checkpoints: int | None = 32,
        failure_cost: float | None = None,
        **solve_options,
    ):
        opts = SolveOptions.collect(options, solve_options, solver=RK4())
        if opts.dt is None:
            raise ArgumentError(
                "MonteCarloCost integrates with a fixed step (the differentiable path): give "
                "dt=... or options=ambient.SolveOptions(dt=...)."
            )
        ts = opts.check_span(ts)
        x0s = np.asarray(as_real_array("x0s", x0s), dtype=np.float64)
        if x0s.ndim != 2 or x0s.shape[0] < 1:
            raise ShapeError(f"x0s must have shape (N, n), N >= 1, got {shape_str(x0s.shape)}.")
        check_finite("x0s", x0s)
        n = x0s.shape[0]
        chunks = Chunks.at_most(n, n if chunk_size is None else chunk_size, name="chunk_size")
        shape = (chunks.count, chunks.size)  # padded with the last row, weighing 0
        self.x0s = jnp.asarray(chunks.pad(x0s).reshape(*shape, -1))
        self.weights = jnp.asarray(chunks.weights().reshape(shape))
        self.ts = ts
        self.dt0 = jnp.asarray(opts.dt, dtype=jnp.float64)
        self.bounds = opts.bounds
        self.options = opts
        # The steps taken (diffrax's count), with the slack this budget has always had.
        self.max_steps = step_count(float(ts[-1] - ts[0]), opts.dt) + len(ts) + 2
        self.control_weight = positive_number("control_weight", control_weight, allow_zero=True)
        if checkpoints is not None:
            checkpoints = min(positive_int("checkpoints", checkpoints), self.max_steps)
        self.checkpoints = checkpoints
        self.failure_cost = positive_number(
            "failure_cost", failure_cost, allow_zero=True, allow_none=True,
            what="a finite penalty >= 0 for a failed trajectory, or None (a failure costs nan)",
        )  # fmt: skip
        self.running_cost = running_cost

    @property
    def solver(self) -> diffrax.AbstractSolver:
        """The solver of ``options``."""
        return self.options.solver

    @property
    def n_trajectories(self) -> int:
        return int(np.count_nonzero(np.asarray(self.weights)))

    def check(self, system: AbstractSystem, controller: AbstractController) -> None:
        """The checks [``ambient.simulate_batch``][] makes before a run, on these modules: their
        kinds, the shape of the initial states, each one on the manifold (``manifold_tol``) at
        a regular value, and the fixed step stable for the constraint term (``check_step``).
        Made by every call on concrete modules; a traced call (inside ``jax.grad``) skips them.

        **Raises:** [``ArgumentTypeError``][ambient.ArgumentTypeError],
        [``ShapeError``][ambient.ShapeError], [``NotOnManifoldError``][ambient.NotOnManifoldError],
        [``NotRegularError``][ambient.NotRegularError],
        [``UnstableStepError``][ambient.UnstableStepError].
        """
        check_modules(system, controller)
        rows = np.asarray(self.x0s).reshape(-1, self.x0s.shape[-1])[: self.n_trajectories]
        if rows.shape[1] != system.state_dim:
            raise ShapeError(
                f"x0s has shape {shape_str(rows.shape)}, but the system's states have shape "
                f"({system.state_dim},). {system.layout.describe()}"
            )
        check_initial_states(system, False, rows, self.options,
                             name=lambda i: f"x0s[{i}]", row=lambda i: system)  # fmt: skip

    def per_trajectory(self, system: AbstractSystem, controller: AbstractController):
        """Every trajectory's cost, shape ``(N,)`` (``nan`` for a failed one, or
        ``failure_cost`` when that is set)."""
        _check_if_concrete(self, system, controller)
        costs = _chunk_costs(self, system, controller)[0]
        return costs.reshape(-1)[self._real()]

    def status(self, system: AbstractSystem, controller: AbstractController) -> np.ndarray:
        """How each trajectory ended, shape ``(N,)``: [``Status``][ambient.Status] names
        (``"success"``, ``"non_finite"``, ``"max_steps"``, ``"left_manifold"``,
        ``"diverged"``), computed by the one status function of [``ambient.simulate``][], so
        each is what ``simulate`` reports for that trajectory (a vehicle that falls out of its
        system's bounds is ``"diverged"`` here too)."""
        _check_if_concrete(self, system, controller)
        return names(np.asarray(_chunk_costs(self, system, controller)[1]).reshape(-1))[
            self._real()
        ]

    def failures(self, system: AbstractSystem, controller: AbstractController) -> int:
        """How many trajectories did not end in ``"success"`` (those that cost
        ``failure_cost``, or ``nan`` without it)."""
        return int(np.count_nonzero(self.status(system, controller) != "success"))

    def __call__(self, system: AbstractSystem, controller: AbstractController) -> jax.Array:
        """The mean cost over the sample, a JAX scalar (``nan`` if any trajectory failed and
        ``failure_cost`` is ``None``)."""
        _check_if_concrete(self, system, controller)
        return jnp.sum(_chunk_costs(self, system, controller)[0] * self.weights)

    def value_and_grad(self, system: AbstractSystem, controller: AbstractController):
        """``(J, (dJ/dsystem, dJ/dcontroller))``: the gradients as modules of the same kind
        whose array fields hold ``dJ/dfield`` (``None`` for non-array fields)."""
        value, grads, _ = self.value_grad_and_status(system, controller)
        return value, grads

    def value_grad_and_status(self, system: AbstractSystem, controller: AbstractController):
        """``(J, (dJ/dsystem, dJ/dcontroller), status)``: as
        [``value_and_grad``][ambient.MonteCarloCost.value_and_grad], with the
        [``status``][ambient.MonteCarloCost.status] of every trajectory from the same run."""
        _check_if_concrete(self, system, controller)
        (value, codes), grads = _value_and_grad(self, (system, controller))
        return value, grads, names(np.asarray(codes).reshape(-1))[self._real()]

    def _real(self) -> np.ndarray:
        return np.asarray(self.weights).reshape(-1) > 0


def _check_if_concrete(cost: MonteCarloCost, system, controller) -> None:
    leaves = jax.tree_util.tree_leaves((system, controller))
    if not any(isinstance(leaf, jax.core.Tracer) for leaf in leaves):
        cost.check(system, controller)


@eqx.filter_jit
def _value_and_grad(cost: MonteCarloCost, modules):
    def mean(m):
        costs, codes, _ = _chunk_costs(cost, *m)
        return jnp.sum(costs * cost.weights), codes

    return eqx.filter_value_and_grad(mean, has_aux=True)(modules)


@eqx.filter_jit
def _chunk_costs(cost: MonteCarloCost, system, controller):
    """Costs, status codes and failure times of every (padded) trajectory, each shape
    ``(n_chunks, chunk)``."""
    # At trace time, with the concrete options.dt: the cost's dt0 is traced in the solve.
    check_sampling(controller, diffrax.ConstantStepSize(), cost.options.dt)
    ell = cost.running_cost
    if ell is None:
        ell = QuadraticMetricCost(system, cost.control_weight)

    def run(modules, x0):
        return _cost_and_status(*modules, x0, cost.ts, cost.solver, cost.dt0,
                                cost.max_steps, ell, cost.checkpoints, cost.bounds)  # fmt: skip

    def one(x0):
        if cost.failure_cost is None:
            return run((system, controller), x0)
        # The double where: masking a failed row's cost is not enough, since the backward
        # pass through its diverged solve multiplies a zero cotangent by inf (nan). So find
        # the failures in a forward pass first, then differentiate a safe row in their place
        # (the reference state at ts[0], which the controller holds) and mask that out.
        fixed = jax.tree_util.tree_map(
            lambda a: jax.lax.stop_gradient(a) if eqx.is_array(a) else a, (system, controller)
        )
        value, code, t_failure = run(fixed, x0)
        ok = (code == SUCCESS) & jnp.isfinite(value)
        x_safe = jax.lax.stop_gradient(controller.reference(cost.ts[0])[0])
        total = run((system, controller), jnp.where(ok, x0, x_safe))[0]
        total = jnp.where(ok & jnp.isfinite(total), total, cost.failure_cost)
        return total, code, t_failure

    # Each chunk is recomputed on the backward pass, so only its inputs are stored.
    return jax.lax.map(jax.checkpoint(jax.vmap(one)), cost.x0s)
