"""The attitude-estimation scenarios, each reproducible from a key: the UKF-M attitude
benchmark, the same with a constant gyro bias, and large initial errors, with the benchmark's
sensors. They are the estimation study's experiments; the sensor model and the estimators they
feed are generic (``ambient.estimation``).

**The benchmark** (as in UKF-M's attitude example): ``T = 100 s`` at 100 Hz, ``R(0) = I``; the
body rate is ``0`` for ``t < 2 s`` and ``(0, 0, 10 deg/s)`` after, and the truth propagates as
``R_k = R_{k-1} exp(omega_{k-1} dt)``; sensors from
[``benchmark_sensors``][ambient.experiments.benchmark_sensors]; initial estimate
``R(0) exp(10 deg N(0, I))`` with ``P0 = (10 deg)^2 I``.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._errors import ArgumentError
from .._estimation.sensors import SensorData, SensorModel, check_sensor_model, measure
from .._manifolds import so3
from .._validate import (
    check_bool,
    check_shape,
    finite_number,
    positive_int,
    positive_number,
    random_key,
    standard_deviation,
)

DEG = float(np.pi / 180.0)
INITIAL_MODES = ("gaussian", "angle", "haar")
#: The most sample periods a run may hold (the scan's length, an int32 sample index).
MAX_STEPS = 2**31 - 2


def benchmark_sensors(*, bias_std: float = 0.0) -> SensorModel:
    """The UKF-M attitude benchmark's sensors: 100 Hz, gyro 5 deg/s per sample, accelerometer
    ``R^T g + 0.4 N(0, I)`` with ``g = (0, 0, -9.81)``, magnetometer ``R^T b + 0.3 N(0, I)``
    with ``b = (0.33, 0, -0.95)``; with ``bias_std > 0`` (rad/s), a constant gyro bias drawn per
    run."""
    standard_deviation("bias_std", bias_std)
    return SensorModel(
        jnp.asarray(np.array([[0.0, 0.0, -9.81], [0.33, 0.0, -0.95]])),
        jnp.asarray(np.array([0.4, 0.3])),
        float(np.deg2rad(5.0)),
        0.01,
        "constant" if bias_std > 0 else "zero",
        float(bias_std),
    )


class Scenario(eqx.Module):
    """One run: the truth, the sensor data and the initial estimate.

    - ``ts``: shape ``(N+1,)``; ``R``: true rotations, ``(N+1, 3, 3)``; ``Omega``: true body
      rates, ``(N+1, 3)``; ``bias``: the true gyro bias, ``(N+1, 3)``.
    - ``data``: the [``SensorData``][ambient.estimation.SensorData].
    - ``R0_hat``: the initial estimate, ``(3, 3)``; ``P0``: its covariance in the body-frame
      error ``R = R_hat exp(dtheta)``, ``(3, 3)``.
    """

    ts: jax.Array
    R: jax.Array
    Omega: jax.Array
    bias: jax.Array
    data: SensorData
    R0_hat: jax.Array
    P0: jax.Array


def benchmark_rates(num_steps: int, dt: float) -> jax.Array:
    """The benchmark's body rates: ``0`` before ``t = 2 s``, ``(0, 0, 10 deg/s)`` after;
    shape ``(num_steps + 1, 3)``.

    **Raises:** [``ArgumentError``][ambient.ArgumentError] for ``num_steps`` not an integer in
    ``[0, MAX_STEPS]`` or ``dt`` not a positive number."""
    positive_int("num_steps", num_steps, least=0)
    positive_number("dt", dt)
    if num_steps > MAX_STEPS:
        raise ArgumentError(
            f"num_steps = {num_steps!r} is more than the {MAX_STEPS} sample periods a run can "
            "hold; shorten the run."
        )
    ts = dt * np.arange(num_steps + 1)
    w = np.zeros((num_steps + 1, 3))
    w[ts >= 2.0 - 1e-9, 2] = 10.0 * DEG
    return jnp.asarray(w)


def propagate_truth(R0, Omegas, dt: float) -> jax.Array:
    """``R_k = R_{k-1} exp(Omega_{k-1} dt)`` from ``R0``: shape ``(N+1, 3, 3)``."""

    def step(R, w):
        R = R @ so3.exp(w * dt)
        return R, R

    _, Rs = jax.lax.scan(step, R0, Omegas[:-1])
    return jnp.concatenate([R0[None], Rs])


def initial_estimate(key, R0, mode: str, value: float) -> jax.Array:
    """``R0 exp(w)`` with ``w = value * N(0, I)`` (``mode="gaussian"``, ``value`` in rad),
    ``w = value * u`` for a uniform unit axis ``u`` (``mode="angle"``), or a Haar-uniform
    rotation (``mode="haar"``).

    **Raises:** [``ArgumentError``][ambient.ArgumentError] for another ``mode``;
    [``ArgumentTypeError``][ambient.ArgumentTypeError] for a ``key`` that is no PRNG key;
    [``ShapeError``][ambient.ShapeError] for ``R0`` not ``(3, 3)`` or ``value`` not a scalar.
    """
    if not isinstance(mode, str) or mode not in INITIAL_MODES:
        raise ArgumentError(f"mode must be 'gaussian', 'angle' or 'haar', got {mode!r}.")
    key = random_key(key)
    check_shape("R0", R0, (3, 3))
    check_shape("value", value, ())
    if mode == "gaussian":
        return R0 @ so3.exp(value * jax.random.normal(key, (3,)))
    if mode == "angle":
        u = jax.random.normal(key, (3,))
        return R0 @ so3.exp(value * u / jnp.linalg.norm(u))
    return so3.random(key)  # "haar"


def scenario(
    key,
    sensors: SensorModel | None = None,
    *,
    duration: float = 100.0,
    initial: str = "gaussian",
    initial_error: float = 10.0 * DEG,
    P0_std: float = 10.0 * DEG,
) -> Scenario:
    """One run of the benchmark trajectory with ``sensors`` (default
    [``benchmark_sensors``][ambient.experiments.benchmark_sensors]) and an initial error drawn as
    ``initial`` says (see [``initial_estimate``][ambient.experiments.initial_estimate]).

    Traceable in ``key`` (an int seed or a PRNG key; ``jax.vmap(lambda k: scenario(k, ...))(keys)``
    draws a batch); ``duration``, ``initial`` and the rest are static.

    **Raises:** [``ArgumentError``][ambient.ArgumentError] for a ``duration`` that is not a
    positive whole number of sample periods ``sensors.dt``, another ``initial``, a non-finite
    ``initial_error``, a ``P0_std`` that is not positive, or a seed outside int64;
    [``ArgumentTypeError``][ambient.ArgumentTypeError] for a key that is neither, or
    ``sensors`` not a ``SensorModel``.
    """
    sensors = benchmark_sensors() if sensors is None else check_sensor_model(sensors, "scenario")
    key = random_key(key)
    n = _num_samples(duration, sensors.dt)
    if not isinstance(initial, str) or initial not in INITIAL_MODES:
        raise ArgumentError(f"initial must be 'gaussian', 'angle' or 'haar', got {initial!r}.")
    finite_number("initial_error", initial_error)
    positive_number("P0_std", P0_std)
    standard_deviation("P0_std", P0_std)
    k_meas, k_init = jax.random.split(key)
    Omegas = benchmark_rates(n, sensors.dt)
    R0 = jnp.eye(3)
    Rs = propagate_truth(R0, Omegas, sensors.dt)
    data, bias = measure(k_meas, Rs, Omegas, sensors)
    return Scenario(
        jnp.arange(n + 1) * sensors.dt,
        Rs,
        Omegas,
        bias,
        data,
        initial_estimate(k_init, R0, initial, initial_error),
        (P0_std**2) * jnp.eye(3),
    )


def _num_samples(duration, dt: float) -> int:
    """The number of sample periods in ``duration``; refused unless it is whole (to 1e-9 of a
    period): a run is ``N`` periods long, and rounding would change its length unseen."""
    duration = positive_number("duration", duration)
    steps = duration / dt
    n = int(round(steps))
    if n > MAX_STEPS:
        raise ArgumentError(
            f"duration = {duration!r} s is {steps:.6g} sample periods dt = {dt!r} s, more than "
            f"the {MAX_STEPS} a run can hold; shorten it."
        )
    if n < 1 or abs(steps - n) > 1e-9 * max(1.0, steps):
        raise ArgumentError(
            f"duration = {duration!r} s is not a whole number of sample periods dt = {dt!r} s "
            f"({steps:.6g} periods); use a multiple of dt, such as {max(n, 1) * dt!r}."
        )
    return n


def benchmark(key, *, duration: float = 100.0) -> Scenario:
    """The UKF-M attitude benchmark (module docstring), one run."""
    return scenario(key, benchmark_sensors(), duration=duration)


def bias_scenario(key, *, bias_std: float = 1.0 * DEG, duration: float = 100.0) -> Scenario:
    """The benchmark with a constant gyro bias drawn per run, ``bias_std`` rad/s per axis."""
    return scenario(key, benchmark_sensors(bias_std=bias_std), duration=duration)


def large_error_scenario(
    key, angle_deg: float | None, *, noise: bool = True, duration: float = 100.0
) -> Scenario:
    """The benchmark trajectory from an initial error of ``angle_deg`` degrees about a uniform
    axis (``None``: a Haar-uniform initial estimate), with or without sensor noise."""
    check_bool("noise", noise)
    if angle_deg is not None:
        finite_number("angle_deg", angle_deg)
    sensors = benchmark_sensors()
    sensors = sensors if noise else sensors.noiseless()
    if angle_deg is None:
        return scenario(key, sensors, duration=duration, initial="haar", P0_std=np.pi)
    return scenario(
        key,
        sensors,
        duration=duration,
        initial="angle",
        initial_error=angle_deg * DEG,
        P0_std=max(10.0, float(angle_deg)) * DEG,
    )
