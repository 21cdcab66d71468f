"""The options that every simulation shares: one value, [``SolveOptions``][ambient.SolveOptions],
validated once when it is built and taken by [``ambient.simulate``][],
[``ambient.simulate_batch``][] and [``ambient.MonteCarloCost``][]."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

import diffrax
import jax
import jax.numpy as jnp
import numpy as np

from .._errors import ArgumentError, ArgumentTypeError, ShapeError
from .._validate import (
    as_real_array,
    check_bool,
    check_finite,
    positive_int,
    positive_number,
    shape_str,
)
from .fixed_step import on_grid, step_count
from .solve import Integrator
from .solvers import RK4


def check_ts(ts) -> jax.Array:
    """``ts`` as a float64 array of shape ``(T,)``, ``T >= 2``, finite and strictly
    increasing; raise naming the first offending entry."""
    ts = jnp.asarray(as_real_array("ts", ts), dtype=jnp.float64)
    if ts.ndim != 1 or ts.shape[0] < 2:
        raise ShapeError(f"ts must have shape (T,) with T >= 2, got shape {shape_str(ts.shape)}.")
    check_finite("ts", ts)
    steps = np.diff(np.asarray(ts))
    if not np.all(steps > 0):
        i = int(np.argmin(steps > 0))
        raise ArgumentError(
            f"ts must be strictly increasing, but ts[{i + 1}] = {float(ts[i + 1])!r} <= "
            f"ts[{i}] = {float(ts[i])!r}."
        )
    return ts


@dataclasses.dataclass(frozen=True)
class SolveOptions:
    """How a closed loop is integrated and checked, validated when it is built (like diffrax's
    ``PIDController``): ``ambient.simulate(system, controller, x0, ts,
    options=ambient.SolveOptions(solver=ambient.RK4(), dt=0.01))``. The entry points also take
    each field as a keyword shortcut (``simulate(..., solver=ambient.RK4(), dt=0.01)``); the
    defaults are these, in this one place.

    **Attributes:**

    - ``solver``: a diffrax solver (default ``diffrax.Tsit5``).
    - ``dt``: ``None`` for adaptive steps with ``rtol``/``atol``, or a fixed step ``> 0``
      (no longer than the time span of the run it is used for).
    - ``rtol``, ``atol``: positive tolerances of adaptive stepping.
    - ``max_steps``: a positive integer, the solver's step limit. A fixed step that needs
      more steps than this over a run's span is refused before the run.
    - ``manifold_tol``: how far an initial state may be from the state manifold (a number
      ``>= 0``), or ``None`` to allow any.
    - ``drift_tol``: how far the manifold error
      ([``manifold_error``][ambient.AbstractSystem.manifold_error], ``||R^T R - I||`` for the rigid
      body) may rise above its initial value at any save time before the run is flagged
      ``"left_manifold"`` (a number ``>= 0``, default ``1e-3``), or ``None`` never to flag it.
    - ``check_step``: refuse ([``UnstableStepError``][ambient.UnstableStepError]) a fixed ``dt``
      outside the solver's stability region for the constraint term's modes normal to M (see
      [``ambient.stable_step_limit``][]); ``False`` runs it anyway, to study the instability.

    **Raises:** [``ArgumentError``][ambient.ArgumentError] (a ``ValueError``) or
    [``ArgumentTypeError``][ambient.ArgumentTypeError] (a ``TypeError``) naming the offending
    option.
    """

    solver: diffrax.AbstractSolver = dataclasses.field(default_factory=diffrax.Tsit5)
    dt: float | None = None
    rtol: float = 1e-9
    atol: float = 1e-10
    max_steps: int = 200_000
    manifold_tol: float | None = 1e-6
    drift_tol: float | None = 1e-3
    check_step: bool = True

    def __post_init__(self):
        solver = diffrax.Tsit5() if self.solver is None else self.solver
        if not isinstance(solver, diffrax.AbstractSolver):
            raise ArgumentTypeError(
                f"solver must be a diffrax solver (diffrax.Tsit5(), ambient.RK4(), ...), got "
                f"{type(solver).__name__}."
            )
        dt = self.dt
        if dt is not None:
            dt = float(positive_number("dt", dt, allow_none=True))
        elif isinstance(solver, RK4):
            raise ArgumentError("RK4 has no error estimate: give a fixed step dt=... to use it.")
        tol = {"allow_zero": True, "allow_none": True}
        values = {
            "solver": solver,
            "dt": dt,
            "rtol": positive_number("rtol", self.rtol),
            "atol": positive_number("atol", self.atol),
            "max_steps": positive_int("max_steps", self.max_steps),
            "manifold_tol": positive_number("manifold_tol", self.manifold_tol, **tol),
            "drift_tol": positive_number("drift_tol", self.drift_tol, **tol),
            "check_step": check_bool("check_step", self.check_step),
        }
        for name, value in values.items():
            object.__setattr__(self, name, value)

    @classmethod
    def collect(
        cls, options: SolveOptions | None, shortcuts: Mapping[str, Any], **defaults
    ) -> SolveOptions:
        """``options``, or the keyword ``shortcuts`` of an entry point collected into one
        (over ``defaults``, an entry point's own defaults such as the cost's RK4).

        **Raises:** [``ArgumentError``][ambient.ArgumentError] when both are given;
        [``ArgumentTypeError``][ambient.ArgumentTypeError] for an unknown keyword or an
        ``options`` that is not a ``SolveOptions``.
        """
        known = [f.name for f in dataclasses.fields(cls)]
        unknown = [k for k in shortcuts if k not in known]
        if unknown:
            raise ArgumentTypeError(
                f"unexpected keyword argument {unknown[0]!r}; the solve options are {known}."
            )
        if options is None:
            return cls(**{**defaults, **shortcuts})
        if not isinstance(options, cls):
            raise ArgumentTypeError(
                f"options must be an ambient.SolveOptions, got {type(options).__name__}."
            )
        if shortcuts:
            raise ArgumentError(
                f"give the solve options either as options=SolveOptions(...) or as keywords, "
                f"not both: options= was given with {sorted(shortcuts)}."
            )
        return options

    def check_span(self, ts) -> jax.Array:
        """``ts`` checked (``check_ts``) and checked against these options: a fixed step must
        fit in ``[ts[0], ts[-1]]`` within ``max_steps`` steps.

        **Returns:** ``ts`` as a float64 array of shape ``(T,)``.

        **Raises:** [``ShapeError``][ambient.ShapeError],
        [``NonFiniteError``][ambient.NonFiniteError], [``ArgumentError``][ambient.ArgumentError].
        """
        ts = check_ts(ts)
        if self.dt is None:
            return ts
        span, dt = float(ts[-1] - ts[0]), self.dt
        if dt > span:
            raise ArgumentError(
                f"dt = {dt!r} is longer than the whole time span ts[-1] - ts[0] = {span:g}; "
                "a fixed step must fit in it (take dt <= the span, or a finer one)."
            )
        needed = step_count(span, dt)
        if needed > self.max_steps:
            raise ArgumentError(
                f"dt = {dt:g} over [{float(ts[0]):g}, {float(ts[-1]):g}] takes {needed} "
                f"steps, more than max_steps = {self.max_steps}; raise max_steps to at least "
                f"{needed} or take a larger dt."
            )
        return ts

    @property
    def stepsize_controller(self) -> diffrax.AbstractStepSizeController:
        if self.dt is None:
            return diffrax.PIDController(rtol=self.rtol, atol=self.atol)
        return diffrax.ConstantStepSize()

    @property
    def dt0(self) -> jax.Array | None:
        """The first step as a traced array: runs that differ only in ``dt`` share one
        compilation."""
        return None if self.dt is None else jnp.asarray(self.dt, dtype=jnp.float64)

    @property
    def drift_bound(self) -> jax.Array:
        """``drift_tol`` as a traced array (``inf`` for ``None``)."""
        return jnp.asarray(np.inf if self.drift_tol is None else self.drift_tol, jnp.float64)

    def integrator(self, ts, adjoint: diffrax.AbstractAdjoint | None = None) -> Integrator:
        """The diffrax part of these options over the save times ``ts`` (concrete, shape
        ``(T,)``), as the solve core takes it: with a fixed step on the save grid, the lean
        fixed-step path's steps per save (``fixed_step.on_grid``), decided here once."""
        integrator = Integrator(self.solver, self.stepsize_controller, self.dt0, self.max_steps,
                                adjoint)  # fmt: skip
        return on_grid(integrator, ts)

    def to_json(self) -> dict:
        """The options as JSON values (for a sweep's manifest)."""
        return {
            "solver": type(self.solver).__name__,
            "dt": self.dt,
            "rtol": None if self.dt is not None else self.rtol,
            "atol": None if self.dt is not None else self.atol,
            "max_steps": self.max_steps,
            "manifold_tol": self.manifold_tol,
            "drift_tol": self.drift_tol,
        }
