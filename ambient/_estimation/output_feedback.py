"""Output feedback: a plant's controller closed on an estimator's estimate, as one sampled-data
controller of the contract.

[``OutputFeedback``][ambient.estimation.OutputFeedback] composes a controller (written for the
full state), an attitude estimator and the sensors that feed it. Every sample period it reads
the plant state through the plant's layout, draws the gyro and direction samples, steps the
estimator (propagate with the previous gyro sample, correct with the current directions) and
holds the input ``u_k = controller(t_k, x_hat_k, z_c)`` until the next sample (zero-order
hold). The closed loop's state is the plant's ``x`` and the controller state ``z``, which
holds the estimator's state, the last gyro sample, ``x_hat``, ``u`` and the inner
controller's own state. Since it is an
[``AbstractSampledController``][ambient.AbstractSampledController], [``ambient.simulate``][],
[``ambient.simulate_batch``][], the report and [``ambient.tune``][] take it unchanged; the
solve core applies the samples on a fixed step that divides the period.

The noise of a trajectory is drawn from its own key, ``key`` folded with the bits of the
initial state ``x(ts[0])`` (kept in ``z``); sample ``k`` uses ``fold_in(row_key, k)``. So every
row of a batch (or of a Monte-Carlo cost) has independent noise, and a row re-run alone with
the same initial state draws the same noise: the same trajectory.
"""

from __future__ import annotations

import abc
from collections.abc import Callable
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree

from .._core.controller import AbstractController, AbstractSampledController
from .._core.layout import StateLayout
from .._core.system import AbstractSystem
from .._errors import ArgumentError, ArgumentTypeError, SampleRateError, ShapeError
from .._manifolds import so3
from .._validate import describe, positive_number, random_key, shape_str
from .base import DEFAULT_P0_STD, AbstractAttitudeEstimator, EstimatorState
from .navigation import NavigationEKF, NavigationSensors, NavigationState
from .sensors import SensorModel, check_initial_estimate, direction_samples


def _key_data(key) -> jax.Array:
    """``key`` (an int seed or a PRNG key, checked by ``random_key``) as key data: uint32,
    shape ``(2,)``."""
    key = random_key(key)
    if jnp.issubdtype(key.dtype, jax.dtypes.prng_key):
        key = jax.random.key_data(key)
    if key.shape != (2,) or key.dtype != jnp.uint32:
        raise ArgumentTypeError(
            f"key must be an int seed or a jax.random.PRNGKey (uint32, shape (2,)), got "
            f"{describe(key)}."
        )
    return key


def _row_key(key, x0) -> jax.Array:
    words = jax.lax.bitcast_convert_type(jnp.asarray(x0, jnp.float64), jnp.uint32)
    key = jax.lax.fori_loop(
        0,
        words.size,
        lambda i, k: jax.random.fold_in(k, words.reshape(-1)[i]),
        jax.random.wrap_key_data(key),
    )
    return jax.random.key_data(key)


def _check_kinds(*triples) -> None:
    for obj, kind, name in triples:
        if not isinstance(obj, kind):
            raise ArgumentTypeError(
                f"{name} must be an ambient {kind.__name__}, got {describe(obj)}."
            )


def _check_same_period(estimator, sensors) -> None:
    if estimator is not None and not np.isclose(
        estimator.sensors.dt, sensors.dt, rtol=1e-12, atol=0.0
    ):
        raise SampleRateError(
            f"the estimator was built for dt = {estimator.sensors.dt!r} s but the sensors "
            f"are sampled every {sensors.dt!r} s; build both with the same dt."
        )


def _check_same_directions(assumed: SensorModel, sensors: SensorModel, estimator) -> None:
    """Raise unless the estimator's direction sensors (``assumed``) are as many as the loop's."""
    p, q = assumed.num_directions, sensors.num_directions
    if p != q:
        raise ShapeError(
            f"the estimator ({type(estimator).__name__}) was built for {p} direction "
            f"sensor(s) (references of shape {shape_str(assumed.references.shape)}) but the "
            f"loop's sensors have {q} (references of shape "
            f"{shape_str(sensors.references.shape)}); build the estimator on the same "
            "direction sensors as the loop."
        )


def _abstract_call(fn, *args):
    """The output shape of ``fn(*args)`` traced abstractly (``args`` shapes), or the error
    that tracing it raised."""
    try:
        return jax.eval_shape(fn, *args).shape, None
    except (TypeError, ValueError, IndexError) as e:
        return None, e


def _check_controller(system, controller) -> None:
    """Raise unless ``controller`` takes the plant's state and returns its input."""
    n, m = system.layout.size, int(system.input_dim)
    x = jax.ShapeDtypeStruct((n,), jnp.float64)
    t = jax.ShapeDtypeStruct((), jnp.float64)
    shape, err = _abstract_call(controller, t, x, controller.init_state())
    if shape != (m,):
        got = f"fails on it ({err})" if err is not None else f"returns shape {shape_str(shape)}"
        raise ShapeError(
            f"the controller ({type(controller).__name__}) does not fit the plant "
            f"({type(system).__name__}), whose input has shape ({m},): "
            f"{system.layout.describe()} The controller {got}. Build the controller for "
            "this plant."
        )


def _refuse_random_walk(bias: str, loop: str) -> None:
    if bias == "random_walk":
        raise ArgumentError(
            f"{loop} draws a 'zero' or 'constant' gyro bias; a random-walk bias "
            "is not supported in the loop yet (use bias='constant')."
        )


def _check_parts(system, controller, estimator, sensors, rate, rotation, angular_velocity):
    """Raise unless the parts of an output-feedback loop fit together (``OutputFeedback``)."""
    _check_kinds(
        (system, AbstractSystem, "system"),
        (controller, AbstractController, "controller"),
        (sensors, SensorModel, "sensors"),
    )
    if estimator is not None and not isinstance(estimator, AbstractAttitudeEstimator):
        raise ArgumentTypeError(
            "estimator must be an ambient.estimation estimator (AmbientEKF, "
            f"AmbientObserver, MEKF, Mahony) or None, got {describe(estimator)}."
        )
    layout = system.layout
    for name, size in ((rotation, 9), (angular_velocity, 3)):
        if (
            not isinstance(name, str)
            or name not in layout.names
            or layout.component(name).size != size
        ):
            raise ArgumentTypeError(
                f"output feedback reads a rotation {rotation!r} (3, 3) and an angular "
                f"velocity {angular_velocity!r} (3,) from the plant's state, but "
                f"{layout.describe()} Name them with rotation=..., angular_velocity=..."
            )
    if rate is not None:
        rate = positive_number("rate", rate)
        if not np.isclose(1.0 / rate, sensors.dt, rtol=1e-12, atol=0.0):
            raise SampleRateError(
                f"rate = {rate!r} Hz but the sensors are sampled every {sensors.dt!r} s; "
                f"build them with SensorModel(..., dt={1.0 / rate!r}) or drop rate=."
            )
    _check_controller(system, controller)
    _check_same_period(estimator, sensors)
    if estimator is not None:
        if not isinstance(estimator.sensors, SensorModel):
            raise ArgumentTypeError(
                f"the estimator's sensors must be an ambient.estimation.SensorModel, got "
                f"{describe(estimator.sensors)}."
            )
        _check_same_directions(estimator.sensors, sensors, estimator)
    _refuse_random_walk(sensors.bias, "output feedback")


class _EstimateLoop(AbstractSampledController):
    """What ``OutputFeedback`` and ``NavigationFeedback`` share: the controller state
    ``z = (k, key, estimator state, last sensor sample, x_hat, u, controller state)``, the
    held input, per-trajectory keys and the readers of ``z``. A subclass gives the estimator
    state's template, the width of the held sample and ``discrete_update``."""

    controller: eqx.AbstractVar[AbstractController]
    sensors: eqx.AbstractVar[Any]  # a SensorModel or NavigationSensors: both have dt
    key: eqx.AbstractVar[jax.Array]
    layout: eqx.AbstractVar[StateLayout]
    input_dim: eqx.AbstractVar[int]

    @abc.abstractmethod
    def _template(self) -> eqx.Module:
        """The estimator state's shape (its flattening is the block of ``z`` it takes)."""

    @abc.abstractmethod
    def _sample_width(self) -> int:
        """The size of the sensor sample held from one period to the next."""

    # -- per-trajectory keys ---------------------------------------------------------------
    def with_key(self, key):
        """The same loop with another noise key (an int seed or a PRNG key)."""
        return eqx.tree_at(lambda c: c.key, self, _key_data(key))

    def row_key(self, x0) -> jax.Array:
        """The noise key of the trajectory from ``x0`` (shape ``(n,)``): ``key`` folded with
        each 32-bit word of ``x0``, as key data (uint32, shape ``(2,)``)."""
        return _row_key(self.key, x0)

    # -- the controller state ----------------------------------------------------------------
    def _sizes(self) -> tuple[int, int, int]:
        e = ravel_pytree(self._template())[0].shape[0]
        return e, self.layout.size, self.input_dim

    def _split(self, z):
        e, n, m = self._sizes()
        cuts = np.cumsum([1, 2, e, self._sample_width(), n, m])
        k, key, est, sample, xhat, u, zc = jnp.split(z, cuts)
        return k[0], key, est, sample, xhat, u, zc

    def sample_period(self) -> float:
        return self.sensors.dt

    def estimate(self, z):
        """The estimator's state held in the controller state ``z`` (shape ``(p,)``)."""
        return ravel_pytree(self._template())[1](self._split(z)[2])

    def state_estimate(self, z) -> jax.Array:
        """``x_hat``, the state the inner controller sees, shape ``(n,)``."""
        return self._split(z)[4]

    def __call__(self, t, x, z):
        return self._split(z)[5]

    def state_rate(self, t, x, z):
        xhat, zc = self._split(z)[4], self._split(z)[6]
        held = jnp.zeros(z.shape[0] - zc.shape[0])
        return jnp.concatenate([held, self.controller.state_rate(t, xhat, zc)])

    def reference(self, t):
        return self.controller.reference(t)


class OutputFeedback(_EstimateLoop):
    """``controller`` closed on ``estimator``'s estimate from ``sensors`` sampled every
    ``sensors.dt`` (module docstring).

    ``x_hat`` is the sampled plant state with its rotation component replaced by the estimate
    ``R_hat`` and its angular-velocity component by the bias-corrected gyro sample
    ``omega_m - b_hat`` (the estimators give no rate estimate; the gyro is the rate sensor).
    Other components of the state are passed through as sampled. With ``estimator=None``,
    ``x_hat`` is the exact sampled state: the full-state loop with the same sampling and hold.

    **Arguments:**

    - ``system``: the plant ([``AbstractSystem``][ambient.AbstractSystem]); only its layout
      and input size are read.
    - ``controller``: any [``AbstractController``][ambient.AbstractController] written for
      the full state.
    - ``estimator``: an
      [``AbstractAttitudeEstimator``][ambient.estimation.AbstractAttitudeEstimator] built for
      sensors of the same period, or ``None``.
    - ``sensors``: the [``SensorModel``][ambient.estimation.SensorModel] the samples are drawn
      from (bias ``"zero"`` or ``"constant"``).
    - ``key``: an int seed or a PRNG key; a trajectory's noise key is ``key`` folded with the
      bits of its initial state, and sample ``k`` draws from ``fold_in(row_key, k)``.
    - ``rate``: the sample rate in Hz, default ``1 / sensors.dt``; it must equal it.
    - ``initial_error_std``: the initial estimate is ``R(0) exp(initial_error_std N(0, I))``
      (rad, default 10 degrees as in the benchmark; ``0``: a perfect initial estimate).
    - ``P0``: the filters' initial covariance in the body-frame error, shape ``(3, 3)``
      (default ``(10 deg)^2 I``).
    - ``rotation``, ``angular_velocity``: the names of those components in
      ``system.layout`` (default ``"R"`` and ``"Omega"``).

    **Raises:** [``ArgumentTypeError``][ambient.ArgumentTypeError] for a wrong kind of
    argument or a layout without those components; [``SampleRateError``][ambient.SampleRateError]
    when ``rate``, ``sensors.dt`` and the estimator's period differ;
    [``ArgumentError``][ambient.ArgumentError] for a random-walk bias, a negative
    ``initial_error_std`` or a seed outside int64; [``CovarianceError``][ambient.CovarianceError]
    for a ``P0`` that is not SPD; [``ShapeError``][ambient.ShapeError] for a controller that
    does not take the plant's state or return its input, or an estimator built for another
    number of direction sensors (the message names both parts).
    """

    controller: AbstractController
    estimator: AbstractAttitudeEstimator | None
    sensors: SensorModel
    key: jax.Array
    P0: jax.Array
    initial_error_std: float = eqx.field(static=True)
    layout: StateLayout = eqx.field(static=True)
    input_dim: int = eqx.field(static=True)
    rotation: str = eqx.field(static=True)
    angular_velocity: str = eqx.field(static=True)

    def __init__(
        self,
        system: AbstractSystem,
        controller: AbstractController,
        estimator: AbstractAttitudeEstimator | None,
        sensors: SensorModel,
        *,
        key=0,
        rate: float | None = None,
        initial_error_std: float = DEFAULT_P0_STD,
        P0=None,
        rotation: str = "R",
        angular_velocity: str = "Omega",
    ):
        _check_parts(system, controller, estimator, sensors, rate, rotation, angular_velocity)
        P0 = DEFAULT_P0_STD**2 * jnp.eye(3) if P0 is None else check_initial_estimate(
            jnp.eye(3), P0
        )[1]  # fmt: skip
        self.controller, self.estimator, self.sensors = controller, estimator, sensors
        self.key, self.P0 = _key_data(key), jnp.asarray(P0, dtype=jnp.float64)
        self.initial_error_std = float(
            positive_number("initial_error_std", initial_error_std, allow_zero=True)
        )
        self.layout, self.input_dim = system.layout, int(system.input_dim)
        self.rotation, self.angular_velocity = rotation, angular_velocity

    def _template(self) -> EstimatorState:
        if self.estimator is None:
            return EstimatorState(jnp.eye(3), jnp.zeros(3), jnp.zeros((0, 0)))
        return self.estimator.init(jnp.eye(3), self.P0)

    def _sample_width(self) -> int:
        return 3  # the gyro

    def init_state(self) -> jax.Array:
        """Placeholders (sample count 0); the sample at ``ts[0]`` fills them."""
        e, n, m = self._sizes()
        est = ravel_pytree(self._template())[0]
        return jnp.concatenate(
            [jnp.zeros(3), est, jnp.zeros(3 + n + m), self.controller.init_state()]
        )

    def discrete_update(self, t, x, z):
        k, key, est_flat, gyro_prev, _, _, zc = self._split(z)
        unravel = ravel_pytree(self._template())[1]
        s = self.sensors
        parts = self.layout.unpack(x)
        R, Omega = parts[self.rotation], parts[self.angular_velocity]
        # uint32 words are exact in float64, so the row key travels in z
        key = jax.lax.cond(
            k == 0, lambda: self.row_key(x), lambda: jax.lax.stop_gradient(key).astype(jnp.uint32)
        )
        k_bias, k_noise, k_init = jax.random.split(jax.random.wrap_key_data(key), 3)
        bias = s.bias_std * jax.random.normal(k_bias, (3,)) if s.bias == "constant" else 0.0
        k_gyro, k_dir = jax.random.split(jax.random.fold_in(k_noise, k.astype(jnp.int32)))
        gyro = Omega + bias + s.gyro_std * jax.random.normal(k_gyro, (3,))
        if self.estimator is None:
            x_hat = x
        else:
            est_r = self.estimator
            directions = direction_samples(k_dir, R[None], s)[0]

            def first():
                dtheta = self.initial_error_std * jax.random.normal(k_init, (3,))
                return est_r.init(R @ so3.exp(dtheta), self.P0)

            def later():
                return est_r.step(unravel(est_flat), gyro_prev, directions)

            est = jax.lax.cond(k == 0, first, later)
            est_flat = ravel_pytree(est)[0]
            x_hat = x.at[self.layout.slice(self.rotation)].set(est.R.reshape(9))
            x_hat = x_hat.at[self.layout.slice(self.angular_velocity)].set(gyro - est.b)
        u = self.controller(t, x_hat, zc)
        key_f = key.astype(jnp.float64)
        return jnp.concatenate([(k + 1)[None], key_f, est_flat, gyro, x_hat, u, zc])


def _check_navigation_parts(system, controller, estimator, sensors, specific_force, names):
    """Raise unless the parts of a navigation loop fit together (``NavigationFeedback``)."""
    _check_kinds(
        (system, AbstractSystem, "system"),
        (controller, AbstractController, "controller"),
        (sensors, NavigationSensors, "sensors"),
    )
    if estimator is not None and not isinstance(estimator, NavigationEKF):
        raise ArgumentTypeError(
            f"estimator must be an ambient.estimation.NavigationEKF or None, got "
            f"{describe(estimator)}."
        )
    if not callable(specific_force):
        raise ArgumentTypeError(
            "specific_force must be a function (x, u) -> the accelerometer's specific force "
            f"in the body frame, shape (3,), such as the plant's own specific-force method; got "
            f"{describe(specific_force)}."
        )
    layout = system.layout
    for name, size in zip(names, (3, 3, 9, 3), strict=True):
        if (
            not isinstance(name, str)
            or name not in layout.names
            or layout.component(name).size != size
        ):
            raise ArgumentTypeError(
                "navigation feedback reads a position, a velocity (3,), a rotation (3, 3) and "
                f"an angular velocity (3,) named {names} from the plant's state, but "
                f"{layout.describe()} Name them with position=..., velocity=..., "
                "rotation=..., angular_velocity=..."
            )
    _check_controller(system, controller)
    _check_specific_force(system, specific_force)
    _check_same_period(estimator, sensors)
    if estimator is not None:
        _check_same_directions(estimator.sensors.directions, sensors.directions, estimator)
    _refuse_random_walk(sensors.directions.bias, "navigation feedback")


def _check_specific_force(system, specific_force) -> None:
    """Raise unless ``specific_force(x, u)`` takes the plant's state and input and returns
    shape ``(3,)``."""
    n, m = system.layout.size, int(system.input_dim)
    x, u = (jax.ShapeDtypeStruct((k,), jnp.float64) for k in (n, m))
    shape, err = _abstract_call(specific_force, x, u)
    if shape != (3,):
        got = f"fails on them ({err})" if err is not None else f"returns shape {shape_str(shape)}"
        raise ShapeError(
            f"specific_force must take the plant's ({type(system).__name__}) state, shape "
            f"({n},), and input, shape ({m},), and return the body-frame specific force, "
            f"shape (3,), but it {got}."
        )


class NavigationFeedback(_EstimateLoop):
    """``controller`` closed on a [``NavigationEKF``][ambient.estimation.NavigationEKF]'s
    position, velocity and attitude estimates from an IMU, a position fix and direction
    sensors sampled every ``sensors.dt``: the sibling of
    [``OutputFeedback``][ambient.estimation.OutputFeedback] for a plant whose position and
    velocity are estimated too.

    Every sample ``t_k`` it reads the plant state through the plant's layout and draws the gyro
    ``Omega + b + n``, the accelerometer ``specific_force(x, u_{k-1}) + n`` (the specific force
    of the input held over the last period: under the zero-order hold, its mean over that
    period for a plant whose specific force depends on the input only, as a quadrotor's), the
    position fix and the directions; steps the filter over the period (the gyro samples at
    both ends, this accelerometer sample), and holds ``u_k = controller(t_k, x_hat_k, z_c)``.
    ``x_hat`` is the sampled state with the position, velocity and rotation components
    replaced by the estimate and the angular velocity by the bias-corrected gyro
    ``omega_m - b_hat``; other components pass through as sampled. With ``estimator=None``,
    ``x_hat`` is the exact sampled state. Noise keys as in ``OutputFeedback``.

    **Arguments:**

    - ``system``, ``controller``: the plant and a controller written for its full state.
    - ``estimator``: a ``NavigationEKF`` built for sensors of the same period, or ``None``.
    - ``sensors``: the [``NavigationSensors``][ambient.estimation.NavigationSensors] the samples
      are drawn from (bias ``"zero"`` or ``"constant"``).
    - ``specific_force``: a function ``(x, u) -> (3,)``, what the accelerometer reads in the
      body frame (for the quadrotor ``Quadrotor.specific_force``).
    - ``key``: an int seed or a PRNG key.
    - ``P0``: the filter's initial covariance in its error coordinates ``(dp, dv, theta[,
      db])``, shape ``(d, d)`` (default ``diag((5 cm)^2 I, (0.1 m/s)^2 I, (5 deg)^2 I[,
      bias_std^2 I])``); the initial estimate's error is drawn from it (its first nine
      coordinates; the bias estimate starts at 0), times ``initial_error_scale`` (``0``: a
      perfect initial estimate).
    - ``position``, ``velocity``, ``rotation``, ``angular_velocity``: the components' names in
      ``system.layout`` (default ``"x"``, ``"v"``, ``"R"``, ``"Omega"``).

    **Raises:** [``ArgumentTypeError``][ambient.ArgumentTypeError] for a wrong kind of
    argument or a layout without those components; [``SampleRateError``][ambient.SampleRateError]
    when the estimator's period is not the sensors'; [``ArgumentError``][ambient.ArgumentError]
    for a random-walk bias, a negative ``initial_error_scale`` or a seed outside int64;
    [``CovarianceError``][ambient.CovarianceError] for a ``P0`` that is not SPD;
    [``ShapeError``][ambient.ShapeError] for a controller or ``specific_force`` that does not
    fit the plant's state and input, or a filter built for another number of direction
    sensors.
    """

    controller: AbstractController
    estimator: NavigationEKF | None
    sensors: NavigationSensors
    specific_force: Callable
    key: jax.Array
    P0: jax.Array
    initial_error_scale: float = eqx.field(static=True)
    layout: StateLayout = eqx.field(static=True)
    input_dim: int = eqx.field(static=True)
    names: tuple[str, str, str, str] = eqx.field(static=True)

    def __init__(
        self,
        system: AbstractSystem,
        controller: AbstractController,
        estimator: NavigationEKF | None,
        sensors: NavigationSensors,
        specific_force: Callable,
        *,
        key=0,
        P0=None,
        initial_error_scale: float = 1.0,
        position: str = "x",
        velocity: str = "v",
        rotation: str = "R",
        angular_velocity: str = "Omega",
    ):
        names = (position, velocity, rotation, angular_velocity)
        _check_navigation_parts(system, controller, estimator, sensors, specific_force, names)
        d = 9 if estimator is None else estimator.error_dim
        if P0 is None:
            bias = sensors.directions.bias_std or float(np.deg2rad(1.0))
            stds = [0.05] * 3 + [0.1] * 3 + [float(np.deg2rad(5.0))] * 3 + [bias] * (d - 9)
            P0 = jnp.diag(jnp.asarray(stds) ** 2)
        else:
            P0 = check_initial_estimate(jnp.eye(3), P0, dim=d)[1]
        self.controller, self.estimator, self.sensors = controller, estimator, sensors
        self.specific_force = specific_force
        self.key, self.P0 = _key_data(key), jnp.asarray(P0, dtype=jnp.float64)
        self.initial_error_scale = float(
            positive_number("initial_error_scale", initial_error_scale, allow_zero=True)
        )
        self.layout, self.input_dim, self.names = system.layout, int(system.input_dim), names

    def _template(self) -> NavigationState:
        if self.estimator is None:
            return NavigationState(jnp.zeros(0), jnp.zeros((0, 0)))
        n = self.estimator.process.state_dim
        return NavigationState(jnp.zeros(n), jnp.zeros((n, n)))

    def _sample_width(self) -> int:
        return 6  # the gyro and the accelerometer

    def init_state(self) -> jax.Array:
        """Placeholders (sample count 0); the sample at ``ts[0]`` fills them."""
        e, n, m = self._sizes()
        return jnp.concatenate([jnp.zeros(3 + e + 6 + n + m), self.controller.init_state()])

    def discrete_update(self, t, x, z):
        k, key, est_flat, imu_prev, _, u_prev, zc = self._split(z)
        s, d = self.sensors, self.sensors.directions
        pos, vel, rot, ang = self.names
        parts = self.layout.unpack(x)
        p, v, R, Omega = parts[pos], parts[vel], parts[rot], parts[ang]
        key = jax.lax.cond(
            k == 0, lambda: self.row_key(x), lambda: jax.lax.stop_gradient(key).astype(jnp.uint32)
        )
        k_bias, k_noise, k_init = jax.random.split(jax.random.wrap_key_data(key), 3)
        bias = d.bias_std * jax.random.normal(k_bias, (3,)) if d.bias == "constant" else 0.0
        k_g, k_a, k_p, k_d = jax.random.split(jax.random.fold_in(k_noise, k.astype(jnp.int32)), 4)
        gyro = Omega + bias + d.gyro_std * jax.random.normal(k_g, (3,))
        # the accelerometer over the last period, under the input held over it
        accel = self.specific_force(x, u_prev) + s.accel_std * jax.random.normal(k_a, (3,))
        imu = jnp.concatenate([gyro, accel])
        if self.estimator is None:
            x_hat = x
        else:
            ekf = self.estimator
            fix = p + s.position_std * jax.random.normal(k_p, (3,))
            outputs = jnp.concatenate([fix, direction_samples(k_d, R[None], d)[0].reshape(-1)])
            unravel = ravel_pytree(self._template())[1]

            def first():
                L = jnp.linalg.cholesky(self.P0[:9, :9])
                e = self.initial_error_scale * (L @ jax.random.normal(k_init, (9,)))
                b0 = [jnp.zeros(3)] if ekf.estimate_bias else []
                x0 = ekf.layout.pack(p - e[:3], v - e[3:6], R @ so3.exp(-e[6:9]), *b0)
                return ekf.init(x0, self.P0)

            def later():
                return ekf.step(unravel(est_flat), imu_prev, imu, outputs)

            est = jax.lax.cond(k == 0, first, later)
            est_flat = ravel_pytree(est)[0]
            xe = ekf.layout.unpack(est.x)
            x_hat = x.at[self.layout.slice(pos)].set(xe["p"])
            x_hat = x_hat.at[self.layout.slice(vel)].set(xe["v"])
            x_hat = x_hat.at[self.layout.slice(rot)].set(xe["R"].reshape(9))
            x_hat = x_hat.at[self.layout.slice(ang)].set(gyro - ekf.bias(est.x))
        u = self.controller(t, x_hat, zc)
        key_f = key.astype(jnp.float64)
        return jnp.concatenate([(k + 1)[None], key_f, est_flat, imu, x_hat, u, zc])
