"""Sensors of an attitude trajectory: a gyro ``omega_m = Omega + b + n_g`` and direction sensors
``y_i = R^T a_i + n_i``.

They act on arrays of rotations and body rates, so they serve any model whose state holds a
rotation (use [``attitude_of``][ambient.estimation.attitude_of] to read them off a trajectory
through the model's layout). Every function is written for one trajectory; batch with
``jax.vmap`` over keys.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._errors import (
    ArgumentError,
    ArgumentTypeError,
    CovarianceError,
    NonFiniteError,
    SampleRateError,
    ShapeError,
)
from .._manifolds import so3
from .._validate import (
    as_real_array,
    check_finite,
    describe,
    is_concrete,
    positive_number,
    shape_str,
    standard_deviation,
)

BIAS_MODELS = ("zero", "constant", "random_walk")


def _array(name: str, x) -> jax.Array:
    """``x`` as a JAX array of its own dtype (so a valid value is stored as given), or an
    [``ArgumentTypeError``][ambient.ArgumentTypeError] naming ``name`` for a value that is no
    real numeric array (``None``, a string, a ragged list, an int beyond int64)."""
    if isinstance(x, jax.core.Tracer):
        return x
    try:
        arr = jnp.asarray(x)
    except (TypeError, ValueError, OverflowError):
        arr = None
    if arr is None or not (
        jnp.issubdtype(arr.dtype, jnp.floating)
        or jnp.issubdtype(arr.dtype, jnp.integer)
        or arr.dtype == jnp.bool_
    ):
        raise ArgumentTypeError(f"{name} must be a real numeric array, got {describe(x)}.")
    return arr


def _references(x) -> jax.Array:
    return _array("references", x)


def _direction_std(x) -> jax.Array:
    return _array("direction_std", x)


def check_sensor_model(sensors, by: str) -> SensorModel:
    """``sensors`` if it is a [``SensorModel``][ambient.estimation.SensorModel]; an
    [``ArgumentTypeError``][ambient.ArgumentTypeError] naming ``by`` (what needs it)
    otherwise."""
    if not isinstance(sensors, SensorModel):
        raise ArgumentTypeError(
            f"{by} needs sensors that are an ambient.estimation.SensorModel (such as "
            f"ambient.experiments.benchmark_sensors()), got {describe(sensors)}."
        )
    return sensors


class SensorModel(eqx.Module):
    """What the sensors are and how noisy: the model the scenarios draw data from and the
    filters assume.

    **Arguments:**

    - ``references``: the directions ``a_i`` in the world frame, shape ``(p, 3)`` (for the
      benchmark, gravity ``(0, 0, -9.81)`` and the magnetic field ``(0.33, 0, -0.95)``).
    - ``direction_std``: white-noise standard deviation of each direction sensor, per axis and
      per sample, shape ``(p,)``.
    - ``gyro_std``: gyro white noise per axis and per sample, rad/s.
    - ``dt``: the sample period shared by all sensors, s.
    - ``bias``: ``"zero"``, ``"constant"`` (drawn once per run with ``bias_std`` per axis) or
      ``"random_walk"`` (starting at a constant draw and walking with ``bias_walk_std``
      rad/s/sqrt(s)).
    """

    references: jax.Array = eqx.field(converter=_references)
    direction_std: jax.Array = eqx.field(converter=_direction_std)
    gyro_std: float = eqx.field(static=True)
    dt: float = eqx.field(static=True)
    bias: str = eqx.field(static=True, default="zero")
    bias_std: float = eqx.field(static=True, default=0.0)
    bias_walk_std: float = eqx.field(static=True, default=0.0)

    def __check_init__(self):
        refs = self.references
        if refs.ndim != 2 or refs.shape[1] != 3 or refs.shape[0] < 1:
            raise ShapeError(
                f"references must have shape (p, 3) with p >= 1, got shape "
                f"{shape_str(refs.shape)}."
            )
        if self.direction_std.shape != (refs.shape[0],):
            raise ShapeError(
                f"direction_std must have shape ({refs.shape[0]},), one per reference, got "
                f"shape {shape_str(self.direction_std.shape)}."
            )
        _check_direction_std(self.direction_std)
        if is_concrete(refs):
            refs = np.asarray(refs)
            check_finite("references", refs)
            if np.any(np.linalg.norm(refs, axis=1) == 0):
                raise ArgumentError(f"references must be non-zero directions, got {refs}.")
        if not isinstance(self.bias, str) or self.bias not in BIAS_MODELS:
            raise ArgumentError(
                f"bias must be one of {', '.join(BIAS_MODELS)}, got {self.bias!r}."
            )
        positive_number("dt", self.dt)
        standard_deviation("gyro_std", self.gyro_std)
        standard_deviation("bias_std", self.bias_std)
        standard_deviation("bias_walk_std", self.bias_walk_std)

    @property
    def num_directions(self) -> int:
        return int(self.references.shape[0])

    def noiseless(self) -> SensorModel:
        """The same sensors without noise (a bias, if any, is kept)."""
        return SensorModel(
            self.references,
            jnp.zeros_like(self.direction_std),
            0.0,
            self.dt,
            self.bias,
            self.bias_std,
            0.0,
        )


def _check_direction_std(std) -> None:
    """Refuse a ``direction_std`` that is not real (booleans included), or holds NaN,
    infinity or a negative entry (concrete values only: a traced one passes)."""
    if std.dtype == jnp.bool_ or not (
        jnp.issubdtype(std.dtype, jnp.floating) or jnp.issubdtype(std.dtype, jnp.integer)
    ):
        raise ArgumentTypeError(
            f"direction_std must be real standard deviations, one per reference, got "
            f"{describe(std)}."
        )
    if is_concrete(std):
        s = np.asarray(std)
        if not np.all(np.isfinite(s) & (s >= 0)):
            raise ArgumentError(
                f"direction_std must hold finite standard deviations >= 0 (one per reference, "
                f"per axis and sample), got {s}."
            )


class SensorData(eqx.Module):
    """Sensor samples at ``t_k = k dt``, ``k = 0..N``.

    - ``gyro``: shape ``(N+1, 3)``, ``omega_m`` at ``t_k``.
    - ``directions``: shape ``(N+1, p, 3)``, ``y_i`` at ``t_k``.
    - ``dt``: the sample period of both streams.
    """

    gyro: jax.Array
    directions: jax.Array
    dt: float = eqx.field(static=True)

    @property
    def num_steps(self) -> int:
        return int(self.gyro.shape[-2]) - 1

    def step_samples(self) -> tuple[jax.Array, jax.Array]:
        """The samples an attitude estimator's step ``k = 1..N`` takes: the previous gyro
        sample and the current directions, ``(gyro[:-1], directions[1:])``, shapes
        ``(N, 3)`` and ``(N, p, 3)``."""
        return self.gyro[:-1], self.directions[1:]


def check_sensor_data(data: SensorData, sensors: SensorModel) -> SensorData:
    """Raise unless ``data`` (one run, concrete) fits ``sensors``: same sample period, streams
    of equal length, finite values.

    **Raises:** [``SampleRateError``][ambient.SampleRateError] for streams of different lengths
    or a period other than ``sensors.dt``; [``ShapeError``][ambient.ShapeError];
    [``NonFiniteError``][ambient.NonFiniteError] for NaN or infinite samples.
    """
    if not isinstance(data, SensorData):
        raise ArgumentTypeError(
            f"data must be an ambient.estimation.SensorData (gyro, directions, dt), got "
            f"{describe(data)}."
        )
    g = as_real_array("gyro samples", data.gyro)
    y = as_real_array("direction samples", data.directions)
    positive_number("data.dt", data.dt)
    p = sensors.num_directions
    if g.ndim != 2 or g.shape[1] != 3:
        raise ShapeError(f"gyro samples must have shape (N+1, 3), got {shape_str(g.shape)}.")
    if y.ndim != 3 or y.shape[1:] != (p, 3):
        raise ShapeError(
            f"direction samples must have shape (N+1, {p}, 3), got {shape_str(y.shape)}."
        )
    if g.shape[0] != y.shape[0]:
        raise SampleRateError(
            f"the gyro has {g.shape[0]} samples but the direction sensors {y.shape[0]}: the "
            "estimators fuse one gyro and one direction sample per period. Resample both "
            "streams to the same rate (repeat or drop samples) first."
        )
    if not np.isclose(data.dt, sensors.dt, rtol=1e-12, atol=0.0):
        raise SampleRateError(
            f"the data are sampled every {data.dt!r} s but the estimator was built for "
            f"dt = {sensors.dt!r} s. Build the estimator with SensorModel(..., dt={data.dt!r})."
        )
    if g.shape[0] < 2:
        raise ShapeError(f"sensor data need at least 2 samples, got {g.shape[0]}.")
    for name, arr in (("gyro samples", g), ("direction samples", y)):
        try:
            check_finite(name, arr)
        except NonFiniteError as e:
            raise NonFiniteError(
                f"{e} Drop or interpolate missing samples before filtering: a NaN would "
                "propagate into every later estimate."
            ) from None
    return data


def check_initial_estimate(R0, P0=None, *, dim: int = 3) -> tuple[jax.Array, jax.Array | None]:
    """Check an initial attitude estimate (a rotation within 1e-6) and, if given, its covariance
    (symmetric positive definite, shape ``(dim, dim)``).

    **Raises:** [``NotOnManifoldError``][ambient.NotOnManifoldError],
    [``CovarianceError``][ambient.CovarianceError], [``ShapeError``][ambient.ShapeError].
    """
    R0 = so3.check(as_real_array("R0_hat", R0).astype(jnp.float64), 1e-6, name="R0_hat")
    if P0 is None:
        return R0, None
    P = np.asarray(as_real_array("P0", P0), dtype=np.float64)
    if P.shape != (dim, dim):
        raise ShapeError(f"P0 must have shape ({dim}, {dim}), got {shape_str(P.shape)}.")
    if not np.all(np.isfinite(P)):
        raise CovarianceError(f"P0 must be finite, got {P}.")
    asym = float(np.max(np.abs(P - P.T)))
    eig = np.linalg.eigvalsh(0.5 * (P + P.T))
    if asym > 1e-12 * max(1.0, float(np.max(np.abs(P)))) or eig[0] <= 0:
        raise CovarianceError(
            f"P0 must be symmetric positive definite; max |P0 - P0^T| = {asym:.3g}, "
            f"eigenvalues {np.array2string(eig, precision=4)}. Use e.g. "
            "(10 deg)^2 I for a 10-degree initial uncertainty."
        )
    return R0, jnp.asarray(P)


def attitude_of(system, xs, *, rotation: str = "R", rate: str = "Omega"):
    """Rotations and body rates of a trajectory's states ``xs`` (shape ``(T, n)``) read
    through ``system.layout``: shapes ``(T, 3, 3)`` and ``(T, 3)``."""
    parts = system.layout.unpack(xs)
    return parts[rotation], parts[rate]


def gyro_samples(key, Omegas, sensors: SensorModel):
    """Gyro samples ``omega_m = Omega + b + n_g`` for body rates ``Omegas`` (shape ``(N+1, 3)``).

    **Returns:** ``(omega_m, b)``, both shape ``(N+1, 3)``: the samples and the bias.
    """
    kb, kw, kn = jax.random.split(key, 3)
    n = Omegas.shape[0]
    b0 = sensors.bias_std * jax.random.normal(kb, (3,))
    if sensors.bias == "zero":
        b = jnp.zeros_like(Omegas)
    elif sensors.bias == "constant":
        b = jnp.broadcast_to(b0, Omegas.shape)
    else:
        steps = sensors.bias_walk_std * np.sqrt(sensors.dt) * jax.random.normal(kw, (n, 3))
        b = b0 + jnp.cumsum(steps.at[0].set(0.0), axis=0)
    return Omegas + b + sensors.gyro_std * jax.random.normal(kn, Omegas.shape), b


def direction_samples(key, Rs, sensors: SensorModel):
    """Direction samples ``y_i = R^T a_i + n_i`` for rotations ``Rs`` (shape ``(N+1, 3, 3)``).

    **Returns:** shape ``(N+1, p, 3)``.
    """
    clean = jnp.einsum("kji,pj->kpi", Rs, sensors.references)
    noise = jax.random.normal(key, clean.shape) * sensors.direction_std[None, :, None]
    return clean + noise


def measure(key, Rs, Omegas, sensors: SensorModel) -> tuple[SensorData, jax.Array]:
    """Gyro and direction samples of one attitude trajectory (``Rs`` shape ``(N+1, 3, 3)``,
    ``Omegas`` shape ``(N+1, 3)``), and the gyro bias, shape ``(N+1, 3)``."""
    kg, ky = jax.random.split(key)
    gyro, bias = gyro_samples(kg, Omegas, sensors)
    return SensorData(gyro, direction_samples(ky, Rs, sensors), sensors.dt), bias
