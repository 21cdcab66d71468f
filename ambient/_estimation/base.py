"""What every attitude estimator shares: its state, one step, and a run over sensor data.

An estimator is a pure ``init``/``step`` pair over an
[``EstimatorState``][ambient.estimation.EstimatorState], written for one run; a run is one
``jax.lax.scan`` over the samples, and many runs are ``jax.vmap`` over it. At step ``k`` the
estimator propagates with the previous gyro sample ``omega_m[k-1]`` and then corrects with the
current directions ``y[k]`` (the UKF-M benchmark's order). That scan, ``scan_run``, is the one
loop of every estimator's run, the navigation EKF's included.
"""

from __future__ import annotations

import abc
from collections.abc import Callable
from typing import Any, Protocol

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._errors import CovarianceError
from .._manifolds import so3
from .._validate import is_concrete
from .sensors import SensorData, SensorModel, check_initial_estimate, check_sensor_data

DEFAULT_P0_STD = float(np.deg2rad(10.0))


class EstimatorState(eqx.Module):
    """An estimator's state after a step.

    - ``R``: the attitude estimate, shape ``(3, 3)`` (for the ambient estimators a point of
      R^{3x3} that the constraint term keeps near SO(3); for the others a rotation).
    - ``b``: the gyro-bias estimate, shape ``(3,)`` (zero when the bias is not estimated).
    - ``P``: the filter's covariance in its own coordinates, shape ``(m, m)``; ``(0, 0)`` for
      observers.
    """

    R: jax.Array
    b: jax.Array
    P: jax.Array


class Estimates(eqx.Module):
    """A run's estimates at ``t_k = k dt``, ``k = 0..N``.

    - ``R_hat``: shape ``(N+1, 3, 3)``; ``b_hat``: ``(N+1, 3)``.
    - ``P``: the attitude covariance in the body-frame error ``R = R_hat exp(dtheta)``,
      ``(N+1, 3, 3)`` (NaN for observers, which carry none).
    - ``drift``: ``||R_hat^T R_hat - I||``, ``(N+1,)``.
    """

    R_hat: jax.Array
    b_hat: jax.Array
    P: jax.Array
    drift: jax.Array


class AbstractAttitudeEstimator(eqx.Module):
    """An attitude estimator driven by a gyro and direction sensors.

    Subclasses give ``sensors`` (the [``SensorModel``][ambient.estimation.SensorModel] they
    assume), [``init``][ambient.estimation.AbstractAttitudeEstimator.init],
    [``step``][ambient.estimation.AbstractAttitudeEstimator.step] and
    [``attitude_covariance``][ambient.estimation.AbstractAttitudeEstimator.attitude_covariance].
    """

    sensors: eqx.AbstractVar[SensorModel]

    @abc.abstractmethod
    def init(self, R0_hat, P0) -> EstimatorState:
        """The state at ``t = 0`` from the initial estimate ``R0_hat`` (shape ``(3, 3)``) and
        its covariance ``P0`` in the body-frame error (shape ``(3, 3)``)."""

    @abc.abstractmethod
    def step(self, state: EstimatorState, gyro_prev, directions) -> EstimatorState:
        """One sample period: propagate with ``gyro_prev`` (shape ``(3,)``), then correct with
        ``directions`` (shape ``(p, 3)``)."""

    def attitude_covariance(self, state: EstimatorState) -> jax.Array:
        """The attitude covariance in the body-frame error ``R = R_hat exp(dtheta)``, shape
        ``(3, 3)`` (default NaN: an observer has none)."""
        return jnp.full((3, 3), jnp.nan)

    def bias_prior(self) -> jax.Array:
        """The covariance of the initial bias estimate ``b_hat(0) = 0``, shape ``(3, 3)``:
        ``bias_std^2 I`` of the sensors, or ``(1 deg/s)^2 I`` when they name none."""
        std = self.sensors.bias_std if self.sensors.bias_std > 0 else float(np.deg2rad(1.0))
        return std**2 * jnp.eye(3)

    def run(self, data: SensorData, R0_hat, P0=None) -> Estimates:
        """Filter one run of ``data`` from ``R0_hat`` (shape ``(3, 3)``) with initial covariance
        ``P0`` (shape ``(3, 3)``, default ``(10 deg)^2 I``).

        Concrete inputs are checked first; under ``jax.vmap`` (a batch of runs) only shapes
        are.

        **Raises:** [``SampleRateError``][ambient.SampleRateError],
        [``NonFiniteError``][ambient.NonFiniteError] (NaN samples),
        [``NotOnManifoldError``][ambient.NotOnManifoldError] (``R0_hat`` not a rotation),
        [``CovarianceError``][ambient.CovarianceError] (``P0`` not SPD),
        [``ShapeError``][ambient.ShapeError].
        """
        check_sensor_data(data, self.sensors)
        if is_concrete(R0_hat) and (P0 is None or is_concrete(P0)):
            R0_hat, P0 = check_initial_estimate(R0_hat, P0)
        P0 = DEFAULT_P0_STD**2 * jnp.eye(3) if P0 is None else jnp.asarray(P0)
        return _run(self, data, jnp.asarray(R0_hat, dtype=jnp.float64), P0)


def _record(estimator: AbstractAttitudeEstimator, s: EstimatorState):
    return s.R, s.b, estimator.attitude_covariance(s), so3.orthogonality_error(s.R)


class _Filter(Protocol):
    """What ``scan_run`` asks of an estimator (an attitude estimator, the navigation EKF): its
    state at ``t = 0`` and one step with the samples of a period."""

    def init(self, x0_hat, P0) -> Any: ...

    @property
    def step(self) -> Callable[..., Any]: ...


class _Data(Protocol):
    """What ``scan_run`` asks of a run's data: the samples of each period ``k = 1..N``."""

    def step_samples(self) -> tuple[jax.Array, ...]: ...


def scan_run(estimator: _Filter, data: _Data, x0_hat, P0, record, truth=None):
    """Filter one run (unchecked) and keep ``record(s_k, truth_k)`` at every ``t_k``,
    ``k = 0..N``, stacked: the one loop of every run. Step ``k`` is
    ``estimator.step(s_{k-1}, *samples_k)`` with ``samples_k`` row ``k - 1`` of
    ``data.step_samples()``. ``truth`` is a pytree of arrays with leading axis ``N + 1`` handed
    to ``record`` sample by sample (``None``: nothing)."""
    s0 = estimator.init(x0_hat, P0)

    def body(s, inputs):
        samples, truth_k = inputs
        s = estimator.step(s, *samples)
        return s, record(s, truth_k)

    head = jax.tree_util.tree_map(lambda a: a[0], truth)
    rest = jax.tree_util.tree_map(lambda a: a[1:], truth)
    _, hist = jax.lax.scan(body, s0, (data.step_samples(), rest))
    first = record(s0, head)
    return jax.tree_util.tree_map(lambda f, h: jnp.concatenate([f[None], h]), first, hist)


@eqx.filter_jit
def _run(estimator: AbstractAttitudeEstimator, data: SensorData, R0_hat, P0) -> Estimates:
    R, b, P, drift = scan_run(estimator, data, R0_hat, P0, lambda s, _: _record(estimator, s))
    return Estimates(R, b, P, drift)


def direction_noise(sensors: SensorModel) -> jax.Array:
    """The stacked direction-noise covariance ``diag(sigma_i^2 I_3)``, shape ``(3p, 3p)``."""
    return jnp.diag(jnp.repeat(sensors.direction_std**2, 3))


def check_measurement_noise(estimator: str, Rm, *, fix: str = "") -> None:
    """Refuse a measurement covariance ``Rm`` (diagonal, shape ``(q, q)``) that is not
    positive definite: the innovation covariance ``H P H^T + Rm`` would be singular (``P`` has
    rank 3 or 6 in the ambient coordinates) and the first update NaN. Concrete values only.

    **Raises:** [``CovarianceError``][ambient.CovarianceError] naming ``estimator`` and the
    variances."""
    if not is_concrete(Rm):
        return
    var = np.diag(np.asarray(Rm))
    if not np.all(var > 0):
        raise CovarianceError(
            f"{estimator} needs a positive definite measurement covariance, but its sensors "
            f"give the variances {np.array2string(var, precision=4)} (eigenvalues of Rm): the "
            "innovation covariance would be singular and the first update NaN. Build the "
            f"filter on the sensors' noise model{fix} and feed it the noiseless data, or give "
            "every sensor a standard deviation > 0."
        )


def joseph_update(P, H, K, Rm):
    """``(I - K H) P (I - K H)^T + K Rm K^T``: the covariance after a Kalman update, symmetric
    and positive semi-definite by construction."""
    IKH = jnp.eye(P.shape[0]) - K @ H
    P = IKH @ P @ IKH.T + K @ Rm @ K.T
    return 0.5 * (P + P.T)
