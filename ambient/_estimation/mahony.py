"""Mahony's passive complementary filter with bias estimation (Mahony, Hamel and Pflimlin,
IEEE TAC 2008, eq. (32) with vector measurements)."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp

from ..manifolds import so3
from .base import AbstractAttitudeEstimator, EstimatorState
from .sensors import SensorModel


def normalized(v):
    return v / jnp.linalg.norm(v, axis=-1, keepdims=True)


class Mahony(AbstractAttitudeEstimator):
    """Mahony's passive complementary filter on SO(3):

        dR_hat/dt = R_hat hat(omega_m - b_hat + k_P omega_mes),  db_hat/dt = -k_I omega_mes,
        omega_mes = sum_i k_i v_i x v_hat_i,

    with normalised measured directions ``v_i = y_i / |y_i|`` and estimated ones
    ``v_hat_i = R_hat^T a_i / |a_i|``.

    **Discretization** (one step per sample, split as the filters are): predict
    ``R- = R_hat exp((omega_m[k-1] - b_hat) dt)``; ``omega_mes`` from the current directions
    and ``R-``; then ``R_hat <- R- exp(k_P omega_mes dt)`` and
    ``b_hat <- b_hat - k_I omega_mes dt``. The exponentials keep ``R_hat`` a rotation, and a
    noiseless run from the truth stays on it (``omega_mes = 0``).

    **Arguments:** ``sensors``; ``estimate_bias`` (default ``True``); ``k_P`` (default 1),
    ``k_I`` (default 0.3: the bias gain), ``k_i`` (weights, default 1 each).
    """

    sensors: SensorModel
    estimate_bias: bool = eqx.field(static=True, default=True)
    k_P: float = eqx.field(static=True, default=1.0)
    k_I: float = eqx.field(static=True, default=0.3)
    k_i: tuple[float, ...] | None = eqx.field(static=True, default=None)

    def init(self, R0_hat, P0) -> EstimatorState:
        return EstimatorState(R0_hat, jnp.zeros(3), jnp.zeros((0, 0)))

    def step(self, state: EstimatorState, gyro_prev, directions) -> EstimatorState:
        dt, p = self.sensors.dt, self.sensors.num_directions
        k = jnp.ones(p) if self.k_i is None else jnp.asarray(self.k_i)
        R = state.R @ so3.exp((gyro_prev - state.b) * dt)
        v = normalized(directions)
        v_hat = normalized(self.sensors.references) @ R  # rows R_hat^T a_i / |a_i|
        w_mes = jnp.sum(k[:, None] * jnp.cross(v, v_hat), axis=0)
        b = state.b - self.k_I * w_mes * dt if self.estimate_bias else state.b
        return EstimatorState(R @ so3.exp(self.k_P * w_mes * dt), b, state.P)
