"""Finite-horizon, time-varying LQR along a reference: the Riccati differential equation,
integrated backward in time with diffrax."""

from __future__ import annotations

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._errors import ArgumentTypeError, SimulationError
from .._validate import positive_int, time_span, tolerance
from .checks import weight_matrix
from .linearize import TrajectoryLinearization


class TimeVaryingGain(eqx.Module):
    """``K(t) = R^-1 B(t)^T P(t)``, with ``P`` the Riccati solution stored on a time grid.

    Call it with a scalar time: ``gain(t)`` has shape ``(m, n)``. Between grid points ``P``
    is interpolated linearly; outside ``[t0, t1]`` it is held at the end values.
    """

    linearization: TrajectoryLinearization
    R_inv: jax.Array
    ts: jax.Array
    Ps: jax.Array

    @eqx.filter_jit
    def P(self, t) -> jax.Array:
        """The Riccati solution ``P(t)``, shape ``(n, n)``."""
        n = self.Ps.shape[1]
        t = jnp.clip(t, self.ts[0], self.ts[-1])
        flat = self.Ps.reshape(self.ts.shape[0], n * n)
        return diffrax.LinearInterpolation(self.ts, flat).evaluate(t).reshape(n, n)

    @eqx.filter_jit
    def __call__(self, t) -> jax.Array:
        return self.R_inv @ self.linearization.B(t).T @ self.P(t)


@eqx.filter_jit
def _solve_riccati(lin, Q, R_inv, Q_final, ts_back, rtol, atol):
    n = Q.shape[0]

    def rate(t, p, args):
        P = p.reshape(n, n)
        A, B = lin.A(t), lin.B(t)
        PB = P @ B
        # dP/dt = -(A^T P + P A - P B R^-1 B^T P + Q); symmetrised against round-off drift.
        dP = -(A.T @ P + P @ A - PB @ R_inv @ PB.T + Q)
        return (0.5 * (dP + dP.T)).reshape(n * n)

    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(rate),
        diffrax.Tsit5(),
        t0=ts_back[0],
        t1=ts_back[-1],
        dt0=None,
        y0=Q_final.reshape(n * n),
        saveat=diffrax.SaveAt(ts=ts_back),
        stepsize_controller=diffrax.PIDController(rtol=rtol, atol=atol),
        max_steps=100_000,
        throw=False,
    )
    return sol.ys, sol.result == diffrax.RESULTS.successful


def tvlqr(
    linearization: TrajectoryLinearization,
    Q,
    R,
    t_span: tuple[float, float],
    *,
    Q_final=None,
    num_points: int = 401,
    rtol: float = 1e-8,
    atol: float = 1e-10,
) -> TimeVaryingGain:
    """Time-varying LQR along a reference ``(Sigma:tilde:ell:t)``.

    Solves ``-dP/dt = A^T P + P A - P B R^-1 B^T P + Q`` backward from ``P(t1) = Q_final``
    with diffrax (Tsit5, adaptive) and returns ``K(t) = R^-1 B(t)^T P(t)``, which minimises
    ``int_t^t1 dx^T Q dx + du^T R du + dx(t1)^T Q_final dx(t1)``. Over a long horizon ``K(t)``
    near ``t0`` approaches the infinite-horizon gain; take ``t1`` beyond the time you simulate.

    **Arguments:** ``linearization`` from [``ambient.linearize_along``][]; ``Q`` ``(n, n)``
    positive semi-definite, ``R`` ``(m, m)`` positive definite; ``t_span = (t0, t1)`` with
    ``t0 < t1``; ``Q_final`` (default ``Q``); ``num_points``: grid on which ``P`` is stored.

    **Returns:** a [``TimeVaryingGain``][ambient.TimeVaryingGain]; pass it to
    [``TimeVaryingStateFeedback``][ambient.TimeVaryingStateFeedback].

    **Raises:** [``GainConditionError``][ambient.GainConditionError] for bad weights
    ([``ArgumentTypeError``][ambient.ArgumentTypeError] for complex ones);
    [``ArgumentError``][ambient.ArgumentError] for a bad ``t_span``, ``num_points``, or a
    tolerance ``rtol``/``atol`` that is not finite and positive;
    [``SimulationError``][ambient.SimulationError] when the Riccati integration fails.
    """
    lin = linearization
    if not isinstance(lin, TrajectoryLinearization):
        raise ArgumentTypeError(
            "linearization must be an ambient.TrajectoryLinearization (from "
            f"ambient.linearize_along), got {type(lin).__name__}."
        )
    n, m = lin.system.state_dim, lin.system.input_dim
    Q = weight_matrix("Q", Q, n, definite=False)
    R = weight_matrix("R", R, m, definite=True)
    Q_final = Q if Q_final is None else weight_matrix("Q_final", Q_final, n, definite=False)
    t0, t1 = time_span("t_span", t_span)
    num_points = positive_int("num_points", num_points, least=2)
    rtol, atol = tolerance("rtol", rtol), tolerance("atol", atol)
    ts = np.linspace(t0, t1, num_points)
    ys, ok = _solve_riccati(
        lin,
        jnp.asarray(Q),
        jnp.asarray(np.linalg.inv(R)),
        jnp.asarray(Q_final),
        jnp.asarray(ts[::-1]),
        rtol,
        atol,
    )
    Ps = np.asarray(ys)[::-1].reshape(-1, n, n)
    if not bool(ok) or not np.all(np.isfinite(Ps)):
        raise SimulationError(
            f"The Riccati differential equation failed on [{t0:g}, {t1:g}] (integrated "
            f"backward from t1)."
        )
    return TimeVaryingGain(lin, jnp.asarray(np.linalg.inv(R)), jnp.asarray(ts), jnp.asarray(Ps))
