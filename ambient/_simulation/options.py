"""The options that every simulation shares, validated once for [``ambient.simulate``][] and
[``ambient.simulate_batch``][]."""

from __future__ import annotations

import dataclasses
import math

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
    """How a closed loop is integrated and checked; build it with
    [``create``][ambient.SolveOptions.create].

    **Attributes:**

    - ``ts``: save times, shape ``(T,)``, strictly increasing, ``T >= 2``.
    - ``solver``: a diffrax solver (default ``diffrax.Tsit5``).
    - ``dt``: ``None`` for adaptive steps with ``rtol``/``atol``, or a fixed step ``> 0``
      no longer than ``ts[-1] - ts[0]``.
    - ``rtol``, ``atol``: positive tolerances of adaptive stepping.
    - ``max_steps``: a positive integer, the solver's step limit. A fixed step that needs
      more steps than this is refused before the run.
    - ``manifold_tol``: how far an initial state may be from the state manifold (a number
      ``>= 0``), or ``None`` to allow any.
    - ``drift_tol``: how far the manifold error
      ([``manifold_error``][ambient.AbstractSystem.manifold_error], ``||R^T R - I||`` for the rigid
      body) may rise above its initial value at any save time before the run is flagged
      ``"left_manifold"`` (a number ``>= 0``, default ``1e-3``), or ``None`` never to flag it.
    - ``check_step``: refuse ([``UnstableStepError``][ambient.UnstableStepError]) a fixed ``dt``
      outside the solver's stability region for the constraint term's modes normal to M (see
      [``ambient.stable_step_limit``][]); ``False`` runs it anyway, to study the instability.
    """

    ts: jax.Array
    solver: diffrax.AbstractSolver
    dt: float | None
    rtol: float
    atol: float
    max_steps: int
    manifold_tol: float | None
    drift_tol: float | None = 1e-3
    check_step: bool = True

    @classmethod
    def create(
        cls,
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
    ) -> SolveOptions:
        """Validate every option.

        **Raises:** [``ArgumentError``][ambient.ArgumentError] (a ``ValueError``) or
        [``ArgumentTypeError``][ambient.ArgumentTypeError] (a ``TypeError``) naming the offending
        option; [``ShapeError``][ambient.ShapeError], [``NonFiniteError``][ambient.NonFiniteError]
        for ``ts``.
        """
        ts = check_ts(ts)
        solver = diffrax.Tsit5() if solver is None else solver
        if not isinstance(solver, diffrax.AbstractSolver):
            raise ArgumentTypeError(
                f"solver must be a diffrax solver (diffrax.Tsit5(), ambient.RK4(), ...), got "
                f"{type(solver).__name__}."
            )
        span = float(ts[-1] - ts[0])
        max_steps = positive_int("max_steps", max_steps)
        if dt is not None:
            dt = float(positive_number("dt", dt, allow_none=True))
            if dt > span:
                raise ArgumentError(
                    f"dt = {dt!r} is longer than the whole time span ts[-1] - ts[0] = {span:g}; "
                    "a fixed step must fit in it (take dt <= the span, or a finer one)."
                )
            needed = math.ceil(span / dt * (1 - 1e-12))
            if needed > max_steps:
                raise ArgumentError(
                    f"dt = {dt:g} over [{float(ts[0]):g}, {float(ts[-1]):g}] takes {needed} "
                    f"steps, more than max_steps = {max_steps}; raise max_steps to at least "
                    f"{needed} or take a larger dt."
                )
        elif isinstance(solver, RK4):
            raise ArgumentError("RK4 has no error estimate: give a fixed step dt=... to use it.")
        rtol, atol = positive_number("rtol", rtol), positive_number("atol", atol)
        manifold_tol = positive_number(
            "manifold_tol", manifold_tol, allow_zero=True, allow_none=True
        )
        drift_tol = positive_number("drift_tol", drift_tol, allow_zero=True, allow_none=True)
        check_step = check_bool("check_step", check_step)
        return cls(ts, solver, dt, rtol, atol, max_steps, manifold_tol, drift_tol, check_step)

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

    def to_json(self) -> dict:
        """The options as JSON values (for a sweep's manifest)."""
        return {
            "ts": np.asarray(self.ts).tolist(),
            "solver": type(self.solver).__name__,
            "dt": self.dt,
            "rtol": None if self.dt is not None else self.rtol,
            "atol": None if self.dt is not None else self.atol,
            "max_steps": self.max_steps,
            "manifold_tol": self.manifold_tol,
            "drift_tol": self.drift_tol,
        }
