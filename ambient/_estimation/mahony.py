"""Mahony's passive complementary filter with bias estimation (Mahony, Hamel and Pflimlin,
IEEE TAC 2008, eq. (32) with vector measurements)."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp

from .._errors import ArgumentTypeError, GainConditionError, ShapeError
from .._manifolds import so3
from .._validate import check_bool, describe, positive_number
from .base import AbstractAttitudeEstimator, EstimatorState
from .sensors import SensorModel, check_sensor_model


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

    **Raises:** [``GainConditionError``][ambient.GainConditionError] for ``k_P`` or a weight
    ``k_i`` that is not a finite number ``> 0``, or ``k_I`` not ``>= 0`` (the filter's
    convergence needs them); [``ShapeError``][ambient.ShapeError] for ``k_i`` without one
    weight per direction sensor; [``ArgumentTypeError``][ambient.ArgumentTypeError] for a
    gain that is no number (booleans included) or ``estimate_bias`` not a bool.
    """

    sensors: SensorModel
    estimate_bias: bool = eqx.field(static=True, default=True)
    k_P: float = eqx.field(static=True, default=1.0)
    k_I: float = eqx.field(static=True, default=0.3)
    k_i: tuple[float, ...] | None = eqx.field(static=True, default=None)

    def __check_init__(self):
        check_sensor_model(self.sensors, "Mahony")
        check_bool("estimate_bias", self.estimate_bias)
        gain = "a finite number > 0 (the filter converges for k_P > 0; default 1)"
        positive_number("k_P", self.k_P, what=gain, error=GainConditionError)
        bias_gain = "a finite number >= 0 (the bias gain; 0 learns no bias; default 0.3)"
        positive_number("k_I", self.k_I, allow_zero=True, what=bias_gain, error=GainConditionError)
        if self.k_i is None:
            return
        p = self.sensors.num_directions
        if not isinstance(self.k_i, tuple | list):
            raise ArgumentTypeError(
                f"k_i must be a tuple of {p} weights, one per direction sensor, got "
                f"{describe(self.k_i)}."
            )
        if len(self.k_i) != p:
            raise ShapeError(
                f"k_i must hold one weight per direction sensor ({p}), got {len(self.k_i)}: "
                f"{self.k_i!r}."
            )
        for i, k in enumerate(self.k_i):
            positive_number(f"k_i[{i}]", k, what="a finite weight > 0", error=GainConditionError)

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
