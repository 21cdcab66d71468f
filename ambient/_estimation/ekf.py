"""The ambient extended Kalman filter: the state is the nine entries of ``R_hat`` (and
``b_hat``), the covariance lives in those ambient coordinates, the propagation is the
modified ambient dynamics ``X - grad V`` with its autodiff Jacobian, and the update uses the
autodiff Jacobian of the direction measurements and is applied as a flow.

**The update as a flow.** The Kalman correction ``K nu`` is a vector at the prediction
``R-``. Added to it, it would leave SO(3) at second order: ``K`` has no normal part (to
rounding, as ``P`` has none), so ``R- + R- hat(theta)`` is off by
``||hat(theta)^T hat(theta)||``, up to 0.52 over 500 benchmark runs (the first update of a
42-degree initial error, a 35-degree correction). Instead the correction is read as a body
rate ``theta`` (the tangent vector ``R- hat(theta)`` nearest to it, by the pseudo-inverse of
the tangent basis; the bias part as it is) and applied as the time-1 flow of the ambient field
``R hat(theta)``, which, like the process model's ``X``, is tangent to SO(3) on SO(3), so
SO(3) is invariant under it. The flow is ``update_substeps`` classical RK4 steps; the field is
linear in ``R``, so it is ``R- M(theta)``, and ``M`` leaves SO(3) by RK4's error only,
``|theta|^6 / (72 n^5)`` (1e-8 for that 35-degree correction with ``n = 8``). The constraint
term removes that during the following propagations at rate ``2 k_e``; with ``k_e = 0`` it
stays.

**The normal directions of the covariance.** ``P`` is ``(9, 9)`` (``(12, 12)`` with the bias),
but only three (six) directions at ``R_hat`` are tangent to SO(3) (x R^3). ``P(0)`` is the
body-frame ``P0`` pushed forward by ``theta -> R0 exp(theta)``: it has rank 3 and no normal
part. The propagation Jacobian of the modified dynamics scales the normal block by
``exp(-2 k_e dt)`` per step (the constraint term's ``-2 k_e`` modes), and the gyro noise enters
through ``d(step)/d(omega_m)``, tangent to SO(3). The update's Joseph form uses the gain the
mean gets to first order, and ``P`` is then carried through the flow's Jacobian
``dR -> dR M``, which maps the tangent space at ``R-`` onto the one at ``R- M``; so the normal
part of ``P`` stays at the level of the nonlinearity.

**What is and is not projected.** Projected: the correction ``K nu``, onto the tangent space
at ``R-`` (what that drops is at rounding level, since ``K`` has no normal part). Not
projected: the estimate (never normalised, never polar-decomposed: only the flows and the
constraint term keep it on SO(3)), the covariance and the gain. The reported attitude
covariance (NEES, 3-sigma bands) is the tangent block, read through the pseudo-inverse of the
tangent basis ``vec(R_hat hat(e_i))``.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from .._linalg import spd_solve
from .._manifolds import so3
from .._validate import check_bool, positive_int
from .base import (
    AbstractAttitudeEstimator,
    EstimatorState,
    check_measurement_noise,
    direction_noise,
    joseph_update,
)
from .observer import rk4_step
from .process import AttitudeKinematics
from .sensors import SensorModel, check_sensor_model


def tangent_basis(R) -> jax.Array:
    """``d vec(R exp(theta)) / d theta`` at 0, i.e. the columns ``vec(R hat(e_i))``, shape
    ``(9, 3)`` (autodiff of the body-frame chart)."""
    return jax.jacfwd(lambda th: (R @ so3.exp(th)).reshape(9))(jnp.zeros(3))


def correction_flow(theta, substeps: int) -> jax.Array:
    """The time-1 flow of ``dR/ds = R hat(theta)`` from ``R = I`` by ``substeps`` classical RK4
    steps, shape ``(3, 3)`` ([``AmbientEKF.correction_flow``][ambient.estimation.AmbientEKF.correction_flow])."""
    h = 1.0 / substeps

    def body(_, M):
        return rk4_step(lambda X, w: X @ so3.hat(w), M, theta, h)

    # Unrolled: a rolled loop inside the estimators' scan costs a third of a batched EKF step.
    return jax.lax.fori_loop(0, substeps, body, jnp.eye(3, dtype=theta.dtype), unroll=True)


class AmbientEKF(AbstractAttitudeEstimator):
    """An EKF on the ambient state ``x = (vec R_hat[, b_hat])`` (module docstring).

    **Propagation** with the previous gyro sample: ``x- = Phi(x, omega_m)``, one classical
    RK4 step of ``dt`` of the process model's
    [``vector_field``][ambient.AbstractSystem.vector_field]
    (``R hat(omega_m - b) - k_e R (R^T R - I)``); ``F = dPhi/dx`` and ``G = dPhi/d omega_m`` by
    autodiff; ``P- = F P F^T + G (gyro_std^2 I) G^T`` (+ ``bias_walk_std^2 dt`` on the bias).

    **Update** with the current directions: ``h(x) = (R_hat^T a_i)_i``, ``H = dh/dx`` by
    autodiff, the Kalman gain ``K``; the correction ``K (y - h(x-))`` as a body rate ``theta``
    and a bias step ``db``; ``R+ = R- M(theta)``
    ([``correction_flow``][ambient.estimation.AmbientEKF.correction_flow], the flow of
    ``R hat(theta)``), ``b+ = b- + db``; the Joseph-form covariance, carried by ``dR -> dR M``.

    **Arguments:** ``sensors``; ``k_e`` (default 1); ``estimate_bias`` (default ``False``);
    ``update_substeps`` (RK4 steps of the update's flow, default 8).

    **Raises:** [``ArgumentError``][ambient.ArgumentError] for ``update_substeps`` not a
    positive integer, or ``k_e < 0``; [``ArgumentTypeError``][ambient.ArgumentTypeError] for
    ``estimate_bias`` not a bool; [``CovarianceError``][ambient.CovarianceError] for sensors
    with a zero ``direction_std`` (such as ``sensors.noiseless()``).
    """

    sensors: SensorModel
    process: AttitudeKinematics
    estimate_bias: bool = eqx.field(static=True)
    update_substeps: int = eqx.field(static=True)

    def __init__(
        self,
        sensors: SensorModel,
        *,
        k_e: float = 1.0,
        estimate_bias: bool = False,
        update_substeps: int = 8,
    ):
        check_sensor_model(sensors, "AmbientEKF")
        fix = " (e.g. AmbientEKF(ambient.experiments.benchmark_sensors()))"
        check_measurement_noise("AmbientEKF", direction_noise(sensors), fix=fix)
        self.sensors = sensors
        self.process = AttitudeKinematics(k_e, estimate_bias)
        self.estimate_bias = check_bool("estimate_bias", estimate_bias)
        self.update_substeps = positive_int("update_substeps", update_substeps)

    def _pack(self, R, b):
        return self.process.layout.pack(R, *([b] if self.estimate_bias else []))

    def _unpack(self, x):
        parts = self.process.layout.unpack(x)
        return parts["R"], parts["b"] if self.estimate_bias else jnp.zeros(3)

    def measurement(self, x) -> jax.Array:
        """``h(x) = (R_hat^T a_i)_i``, shape ``(3p,)``."""
        R, _ = self._unpack(x)
        return (self.sensors.references @ R).reshape(-1)

    def init(self, R0_hat, P0) -> EstimatorState:
        T = tangent_basis(R0_hat)
        P = T @ P0 @ T.T
        if self.estimate_bias:
            P = jax.scipy.linalg.block_diag(P, self.bias_prior())
        return EstimatorState(R0_hat, jnp.zeros(3), P)

    def step(self, state: EstimatorState, gyro_prev, directions) -> EstimatorState:
        dt = self.sensors.dt

        def flow(x, w):
            return rk4_step(self.process.vector_field, x, w, dt)

        x = self._pack(state.R, state.b)
        x_pred = flow(x, gyro_prev)
        F, G = jax.jacfwd(flow, argnums=(0, 1))(x, gyro_prev)
        P = F @ state.P @ F.T + self.sensors.gyro_std**2 * G @ G.T
        if self.estimate_bias:
            P = P.at[9:, 9:].add(self.sensors.bias_walk_std**2 * dt * jnp.eye(3))
        H = jax.jacfwd(self.measurement)(x_pred)
        Rm = direction_noise(self.sensors)
        S = H @ P @ H.T + Rm
        K = spd_solve(S, H @ P).T
        nu = directions.reshape(-1) - self.measurement(x_pred)
        # The correction K nu read as a body rate (the tangent vector R hat(theta) nearest to
        # it; K has no normal part to rounding, P having none) and the bias step as it is.
        R_pred, b_pred = self._unpack(x_pred)
        T = tangent_basis(R_pred)
        Kc = jnp.concatenate([spd_solve(T.T @ T, T.T @ K[:9]), K[9:]])
        c = Kc @ nu
        M = self.correction_flow(c[:3])
        R, b = R_pred @ M, b_pred + c[3:] if self.estimate_bias else b_pred
        # Joseph form with the gain the mean gets to first order, then P carried by the
        # flow's Jacobian dR -> dR M, which maps the tangent space at R_pred onto R's.
        P = joseph_update(P, H, jnp.concatenate([T @ Kc[:3], Kc[3:]]), Rm)
        J = jnp.eye(P.shape[0]).at[:9, :9].set(jnp.kron(jnp.eye(3), M.T))
        return EstimatorState(R, b, J @ P @ J.T)

    def correction_flow(self, theta) -> jax.Array:
        """``M(theta)``: the time-1 flow of ``dR/ds = R hat(theta)`` from ``R = I``, by
        ``update_substeps`` classical RK4 steps, shape ``(3, 3)``. The field is linear in ``R``,
        so its flow from any ``R`` is ``R M(theta)``; it is tangent to SO(3) on SO(3), so ``M``
        is a rotation up to RK4's error, ``||M^T M - I|| ~ |theta|^6 / (72 n^5)``."""
        return correction_flow(theta, self.update_substeps)

    def attitude_covariance(self, state: EstimatorState) -> jax.Array:
        """The tangent block of ``P`` in the body-frame error: ``T^+ P_RR T^+T`` with
        ``T = vec(R_hat hat(e_i))``, shape ``(3, 3)``."""
        T = tangent_basis(state.R)
        Tp = spd_solve(T.T @ T, T.T)  # the pseudo-inverse of the full-rank T
        return Tp @ state.P[:9, :9] @ Tp.T

    def normal_variance(self, state: EstimatorState) -> jax.Array:
        """The trace of ``P`` on the six directions normal to SO(3) at ``R_hat``
        (``vec(R_hat S)``, ``S`` symmetric): what the constraint term keeps small."""
        R = state.R
        basis = []
        for i in range(3):
            for j in range(i, 3):
                S = jnp.zeros((3, 3)).at[i, j].set(1.0).at[j, i].set(1.0)
                v = (R @ S).reshape(9)
                basis.append(v / jnp.linalg.norm(v))
        N = jnp.stack(basis, axis=1)
        return jnp.trace(N.T @ state.P[:9, :9] @ N)
