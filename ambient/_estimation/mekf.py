"""The multiplicative EKF (Markley 2003), the baseline filter: the attitude is a rotation
matrix, the error is the body-frame ``dtheta`` in ``R = R_hat exp(dtheta)``, and the error is
folded back into ``R_hat`` (and reset to zero) after each update.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from .._linalg import spd_solve
from .._manifolds import so3
from .._validate import check_bool
from .base import (
    AbstractAttitudeEstimator,
    EstimatorState,
    check_measurement_noise,
    direction_noise,
    joseph_update,
)
from .sensors import SensorModel, check_sensor_model


class MEKF(AbstractAttitudeEstimator):
    """Markley's multiplicative EKF, written by the book.

    **Propagation** with ``w = omega_m[k-1] - b_hat``: ``R_hat <- R_hat exp(w dt)``;
    the error transition is ``Phi = [[exp(w dt)^T, -dt I], [0, I]]``, and the noise
    ``Q = diag((gyro_std dt)^2 I, bias_walk_std^2 dt I)`` (per-sample gyro noise).

    **Update** with ``y_i = R^T a_i + n_i``: ``h_i = R_hat^T a_i``, ``H_i = [hat(h_i), 0]``
    (from ``R^T a = exp(-dtheta) R_hat^T a``), the Kalman gain, the Joseph-form covariance,
    then the reset ``R_hat <- R_hat exp(dtheta)``, ``b_hat <- b_hat + db``. The covariance is
    kept through the reset (its reset Jacobian is ``I`` to first order).

    **Arguments:** ``sensors``, the assumed [``SensorModel``][ambient.estimation.SensorModel];
    ``estimate_bias`` (default ``False``): add the gyro bias to the state.

    **Raises:** [``ArgumentTypeError``][ambient.ArgumentTypeError] for ``estimate_bias`` not a
    bool; [``CovarianceError``][ambient.CovarianceError] for sensors with a zero
    ``direction_std`` (such as ``sensors.noiseless()``).
    """

    sensors: SensorModel
    estimate_bias: bool = eqx.field(static=True, default=False)

    def __check_init__(self):
        check_sensor_model(self.sensors, "MEKF")
        check_bool("estimate_bias", self.estimate_bias)
        check_measurement_noise(
            "MEKF",
            direction_noise(self.sensors),
            fix=" (e.g. MEKF(ambient.experiments.benchmark_sensors()))",
        )

    @property
    def error_dim(self) -> int:
        return 6 if self.estimate_bias else 3

    def init(self, R0_hat, P0) -> EstimatorState:
        P = P0 if not self.estimate_bias else jax.scipy.linalg.block_diag(P0, self.bias_prior())
        return EstimatorState(R0_hat, jnp.zeros(3), P)

    def step(self, state: EstimatorState, gyro_prev, directions) -> EstimatorState:
        dt, m = self.sensors.dt, self.error_dim
        w = gyro_prev - state.b
        E = so3.exp(w * dt)
        R = state.R @ E
        Phi = jnp.eye(m).at[:3, :3].set(E.T)
        Q = jnp.zeros((m, m)).at[:3, :3].set((self.sensors.gyro_std * dt) ** 2 * jnp.eye(3))
        if self.estimate_bias:
            Phi = Phi.at[:3, 3:].set(-dt * jnp.eye(3))
            Q = Q.at[3:, 3:].set(self.sensors.bias_walk_std**2 * dt * jnp.eye(3))
        P = Phi @ state.P @ Phi.T + Q

        h = self.sensors.references @ R  # rows R^T a_i, shape (p, 3)
        H = jnp.concatenate([jax.vmap(so3.hat)(h).reshape(-1, 3), jnp.zeros((h.size, m - 3))], 1)
        Rm = direction_noise(self.sensors)
        S = H @ P @ H.T + Rm
        K = spd_solve(S, H @ P).T
        dx = K @ (directions - h).reshape(-1)
        P = joseph_update(P, H, K, Rm)
        b = state.b + dx[3:] if self.estimate_bias else state.b
        return EstimatorState(R @ so3.exp(dx[:3]), b, P)

    def attitude_covariance(self, state: EstimatorState) -> jax.Array:
        return state.P[:3, :3]
