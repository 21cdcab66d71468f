"""The ambient extended Kalman filter: the state is the nine entries of ``R_hat`` (and
``b_hat``), the covariance lives in those ambient coordinates, the propagation is the
modified ambient dynamics ``X - grad V`` with its autodiff Jacobian, and the update uses the
autodiff Jacobian of the direction measurements.

**The normal directions of the covariance.** ``P`` is ``(9, 9)`` (``(12, 12)`` with the bias),
but only three (six) directions at ``R_hat`` are tangent to SO(3) (x R^3). ``P(0)`` is the
body-frame ``P0`` pushed forward by ``theta -> R0 exp(theta)``: it has rank 3 and no normal
part. The propagation Jacobian of the modified dynamics scales the normal block by
``exp(-2 k_e dt)`` per step (the constraint term's ``-2 k_e`` modes), and the gyro noise enters
through ``d(step)/d(omega_m)``, tangent to SO(3); so the normal part of ``P`` stays at the level
of the nonlinearity (the tangent space turning between steps). Nothing is projected: not the
covariance, not the gain, not the estimate. The additive update ``R_hat + dR`` leaves SO(3) at
second order in the correction, and the constraint term pulls it back during the next
propagation. Only the reported attitude covariance (NEES, 3-sigma bands) is the tangent block,
read through the pseudo-inverse of the tangent basis ``vec(R_hat hat(e_i))``.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from ..manifolds import so3
from .base import AbstractAttitudeEstimator, EstimatorState, direction_noise, joseph_update
from .linalg import spd_solve
from .observer import rk4_step
from .process import AttitudeKinematics
from .sensors import SensorModel


def tangent_basis(R) -> jax.Array:
    """``d vec(R exp(theta)) / d theta`` at 0, i.e. the columns ``vec(R hat(e_i))``, shape
    ``(9, 3)`` (autodiff of the body-frame chart)."""
    return jax.jacfwd(lambda th: (R @ so3.exp(th)).reshape(9))(jnp.zeros(3))


class AmbientEKF(AbstractAttitudeEstimator):
    """An EKF on the ambient state ``x = (vec R_hat[, b_hat])`` (module docstring).

    **Propagation** with the previous gyro sample: ``x- = Phi(x, omega_m)``, one classical
    RK4 step of ``dt`` of the process model's
    [``vector_field``][ambient.AbstractSystem.vector_field]
    (``R hat(omega_m - b) - k_e R (R^T R - I)``); ``F = dPhi/dx`` and ``G = dPhi/d omega_m`` by
    autodiff; ``P- = F P F^T + G (gyro_std^2 I) G^T`` (+ ``bias_walk_std^2 dt`` on the bias).

    **Update** with the current directions: ``h(x) = (R_hat^T a_i)_i``, ``H = dh/dx`` by
    autodiff, the Kalman gain and the Joseph-form covariance; ``x+ = x- + K (y - h(x-))``.

    **Arguments:** ``sensors``; ``k_e`` (default 1); ``estimate_bias`` (default ``False``).
    """

    sensors: SensorModel
    process: AttitudeKinematics
    estimate_bias: bool = eqx.field(static=True)

    def __init__(self, sensors: SensorModel, *, k_e: float = 1.0, estimate_bias: bool = False):
        self.sensors = sensors
        self.process = AttitudeKinematics(k_e, estimate_bias)
        self.estimate_bias = bool(estimate_bias)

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
        x_new = x_pred + K @ (directions.reshape(-1) - self.measurement(x_pred))
        R, b = self._unpack(x_new)
        return EstimatorState(R, b, joseph_update(P, H, K, Rm))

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
