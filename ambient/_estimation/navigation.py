"""Navigation on the ambient embedding: position, velocity and attitude from an IMU, a position
fix and direction sensors (issue 19, item 3).

The process model is strapdown inertial navigation written as a system of the contract,
[``NavigationKinematics``][ambient.estimation.NavigationKinematics]: state ``(p, v, vec R[, b])``
in R^3 x R^3 x R^{3x3} (x R^3), input the IMU sample ``(omega_m, a_m)``,

    dp/dt = v,    dv/dt = g + R a_m,    dR/dt = R hat(omega_m - b) - k_e R (R^T R - I)

with ``g`` the gravity vector in the world frame and ``a_m`` the accelerometer's specific force
in the body frame (what it measures: ``R^T (dv/dt - g)``, not the gravity direction). The SO(3)
constraint ``f = R^T R - I``, ``S = k_e/2 I`` gives the last term ``(rigid:tilde:eq)``.

[``NavigationEKF``][ambient.estimation.NavigationEKF] is the ambient EKF of
[``AmbientEKF``][ambient.estimation.AmbientEKF] on that state: the covariance lives in the
ambient coordinates (``(15, 15)``, ``(18, 18)`` with the bias), the propagation is one RK4 step
of the modified dynamics with autodiff Jacobians, and the update (position fix and directions,
autodiff ``H``) is read in the error coordinates ``(dp, dv, theta[, db])`` by the
pseudo-inverse of the error basis (identity on the Euclidean parts, ``vec(R hat(e_i))`` on
``R``) and applied as a flow: Euclidean parts added, ``R+ = R- M(theta)``
([``correction_flow``][ambient.estimation.correction_flow]). The normal directions are
treated as in the attitude EKF: ``P(0)`` has none, the constraint term damps them at
``2 k_e``, the Joseph update and the flow's Jacobian keep them at the level of the
nonlinearity.

**Observability.** The position fix makes ``p`` and ``v`` observable, and through
``dv/dt = g + R a_m`` the tilt too while the specific force is not zero. The heading is not: at
hover ``a_m = -(f/m) e3`` is along the body's thrust axis, and ``R a_m`` does not change when
``R`` turns about it; a direction sensor that is not vertical (a magnetometer) is what fixes
yaw. Without one the yaw error grows with the gyro's noise.
"""

from __future__ import annotations

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._core.layout import Component, StateLayout
from .._errors import ArgumentTypeError, NonFiniteError, SampleRateError, ShapeError
from .._linalg import spd_solve
from .._manifolds import so3
from .._manifolds.so3_constraint import SO3Constraint, check_gain
from .._simulation.solvers import RK4
from .._validate import (
    as_real_array,
    check_bool,
    check_finite,
    check_shape,
    describe,
    is_concrete,
    positive_int,
    positive_number,
    shape_str,
    standard_deviation,
)
from .base import check_measurement_noise, direction_noise, joseph_update, scan_run
from .ekf import correction_flow, tangent_basis
from .process import AbstractProcess
from .sensors import SensorModel, check_initial_estimate


def _layout(bias: bool) -> StateLayout:
    comps = [Component.euclidean("p", 3), Component.euclidean("v", 3), so3.component("R")]
    return StateLayout(tuple(comps + ([Component.euclidean("b", 3)] if bias else [])))


class NavigationKinematics(AbstractProcess):
    """Strapdown kinematics in R^3 x R^3 x R^{3x3} (x R^3) (module docstring).

    State ``(p, v, R.reshape(9)[, b])``, shape ``(15,)`` or ``(18,)``; input the IMU sample
    ``(omega_m, a_m)``, shape ``(6,)``. ``dynamics`` is ``(v, g + R a_m, R hat(omega_m - b)[, 0])``.

    **Arguments:** ``gravity``, the gravity vector in the world frame, shape ``(3,)`` (for
    Lee's frame, ``e3`` down: ``(0, 0, 9.81)``); ``k_e >= 0`` (default 1); ``estimate_bias``
    (default ``False``).

    **Raises:** [``ShapeError``][ambient.ShapeError] for ``gravity`` of another shape;
    [``ArgumentError``][ambient.ArgumentError] for a negative or non-finite ``k_e``.
    """

    gravity: jax.Array
    k_e: jax.Array
    estimate_bias: bool = eqx.field(static=True)
    state_dim: int = eqx.field(static=True)
    input_dim: int = eqx.field(static=True)

    def __init__(self, gravity, k_e: float = 1.0, estimate_bias: bool = False):
        g = check_shape("gravity", gravity, (3,)).astype(jnp.float64)
        check_finite("gravity", g)
        self.gravity = g
        self.k_e = check_gain(k_e)
        self.estimate_bias = check_bool("estimate_bias", estimate_bias)
        self.state_dim, self.input_dim = (18 if estimate_bias else 15), 6

    @property
    def layout(self) -> StateLayout:
        return _layout(self.estimate_bias)

    @property
    def manifold(self) -> SO3Constraint:
        return SO3Constraint.of(self.layout, "R", self.k_e)

    def dynamics(self, x, u) -> jax.Array:
        parts = self.layout.unpack(x)
        R, u = parts["R"], check_shape("u", u, (6,))
        b = parts["b"] if self.estimate_bias else jnp.zeros(3)
        dR = R @ so3.hat(u[:3] - b)
        rest = [jnp.zeros(3)] if self.estimate_bias else []
        return jnp.concatenate([parts["v"], self.gravity + R @ u[3:], dR.reshape(9)] + rest)


class NavigationSensors(eqx.Module):
    """An IMU, a position fix and direction sensors sampled together every ``dt``.

    **Arguments:**

    - ``directions``: a [``SensorModel``][ambient.estimation.SensorModel] for the gyro
      (``gyro_std``, ``bias``, ``bias_std``), the sample period ``dt`` and the direction
      sensors ``y_i = R^T a_i + n_i`` (for a magnetometer, ``a_i`` the field's direction in
      the world frame; never the gravity direction: an accelerometer on a vehicle measures
      the specific force).
    - ``accel_std``: accelerometer white noise per axis and per sample, m/s^2.
    - ``position_std``: position-fix white noise per axis and per sample, m.

    **Raises:** [``ArgumentTypeError``][ambient.ArgumentTypeError] for ``directions`` not a
    ``SensorModel``; [``ArgumentError``][ambient.ArgumentError] for a negative standard
    deviation.
    """

    directions: SensorModel
    accel_std: float = eqx.field(static=True)
    position_std: float = eqx.field(static=True)

    def __check_init__(self):
        if not isinstance(self.directions, SensorModel):
            raise ArgumentTypeError(
                f"directions must be an ambient.estimation.SensorModel, got "
                f"{describe(self.directions)}."
            )
        standard_deviation("accel_std", self.accel_std)
        standard_deviation("position_std", self.position_std)

    @property
    def dt(self) -> float:
        return self.directions.dt

    @property
    def num_outputs(self) -> int:
        """The size of one position-and-directions sample, ``3 + 3 p``."""
        return 3 + 3 * self.directions.num_directions

    def imu_noise(self) -> jax.Array:
        """``diag(gyro_std^2 I_3, accel_std^2 I_3)``, shape ``(6, 6)``."""
        return jnp.diag(
            jnp.concatenate(
                [jnp.full(3, self.directions.gyro_std**2), jnp.full(3, self.accel_std**2)]
            )
        )

    def measurement_noise(self) -> jax.Array:
        """``diag(position_std^2 I_3, sigma_i^2 I_3)``, shape ``(3 + 3p, 3 + 3p)``."""
        return jax.scipy.linalg.block_diag(
            self.position_std**2 * jnp.eye(3), direction_noise(self.directions)
        )

    def noiseless(self) -> NavigationSensors:
        """The same sensors without noise (a bias, if any, is kept)."""
        return NavigationSensors(self.directions.noiseless(), 0.0, 0.0)


class NavigationData(eqx.Module):
    """Samples at ``t_k = k dt``, ``k = 0..N``: ``imu`` ``(N+1, 6)`` (the gyro's rate at
    ``t_k``, then the accelerometer's mean specific force over ``(t_{k-1}, t_k]``; row 0's is
    not used), ``outputs`` ``(N+1, 3 + 3p)`` (position fix, then the directions)."""

    imu: jax.Array
    outputs: jax.Array
    dt: float = eqx.field(static=True)

    def step_samples(self) -> tuple[jax.Array, jax.Array, jax.Array]:
        """The samples the filter's step ``k = 1..N`` takes: the IMU at both ends of the period
        and the current outputs, ``(imu[:-1], imu[1:], outputs[1:])``."""
        return self.imu[:-1], self.imu[1:], self.outputs[1:]


class NavigationState(eqx.Module):
    """The filter's state: ``x``, the process state ``(p, v, vec R[, b])``, and ``P``, its
    covariance in those ambient coordinates (``(15, 15)`` or ``(18, 18)``)."""

    x: jax.Array
    P: jax.Array


class NavigationEstimates(eqx.Module):
    """A run's estimates at ``t_k``: ``xs`` ``(N+1, n)``; ``P`` the covariance in the error
    coordinates ``(dp, dv, theta[, db])`` with ``R = R_hat exp(theta)``, ``(N+1, d, d)``;
    ``drift`` ``||R_hat^T R_hat - I||``, ``(N+1,)``."""

    xs: jax.Array
    P: jax.Array
    drift: jax.Array


class NavigationEKF(eqx.Module):
    """The ambient EKF on ``(p, v, vec R_hat[, b_hat])`` (module docstring).

    **Propagation** with the IMU samples at both ends of the period, ``w0`` and ``w1`` (gyro,
    then specific force): ``x- = Phi(x, w0, w1)``, one classical RK4 step of ``dt`` of the
    process model's [``vector_field``][ambient.AbstractSystem.vector_field] with the gyro
    linear between the two samples and the specific force ``w1``'s
    ([``propagate``][ambient.estimation.NavigationEKF.propagate]); ``F``, ``G0``, ``G1`` its
    Jacobians by autodiff; ``P- = F P F^T + G Q_imu G^T`` with ``G = G0 + G1`` (+
    ``bias_walk_std^2 dt`` on the bias): each gyro sample bounds two periods, and over many
    periods its noise adds up as a random walk with ``G``'s variance a period, about twice
    (``G0 ~ G1``) what ``G0 Q G0^T + G1 Q G1^T`` (the periods taken as independent) gives.

    **Update** with the current position fix and directions, ``h(x) = (p, (R^T a_i)_i)``,
    ``H = dh/dx`` by autodiff; the correction ``K nu`` read in the error coordinates by the
    pseudo-inverse of the [``error_basis``][ambient.estimation.NavigationEKF.error_basis] and
    applied as a flow; the Joseph-form covariance carried by the flow's Jacobian.

    **Arguments:** ``sensors`` ([``NavigationSensors``][ambient.estimation.NavigationSensors]);
    ``gravity``, shape ``(3,)``, world frame; ``k_e`` (default 1); ``estimate_bias`` (default
    ``False``); ``update_substeps`` (RK4 steps of the attitude correction's flow, default 8).

    **Raises:** [``ArgumentTypeError``][ambient.ArgumentTypeError] for ``sensors`` of another
    kind; [``ArgumentError``][ambient.ArgumentError] for ``update_substeps`` not a positive
    integer or ``k_e < 0``; [``ShapeError``][ambient.ShapeError] for ``gravity``;
    [``CovarianceError``][ambient.CovarianceError] for a zero ``position_std`` or
    ``direction_std`` (such as ``sensors.noiseless()``).
    """

    sensors: NavigationSensors
    process: NavigationKinematics
    estimate_bias: bool = eqx.field(static=True)
    update_substeps: int = eqx.field(static=True)

    def __init__(
        self,
        sensors: NavigationSensors,
        gravity,
        *,
        k_e: float = 1.0,
        estimate_bias: bool = False,
        update_substeps: int = 8,
    ):
        if not isinstance(sensors, NavigationSensors):
            raise ArgumentTypeError(
                f"sensors must be an ambient.estimation.NavigationSensors, got {describe(sensors)}."
            )
        check_measurement_noise("NavigationEKF", sensors.measurement_noise())
        self.sensors = sensors
        self.process = NavigationKinematics(gravity, k_e, estimate_bias)
        self.estimate_bias = check_bool("estimate_bias", estimate_bias)
        self.update_substeps = positive_int("update_substeps", update_substeps)

    @property
    def layout(self) -> StateLayout:
        """The filter state's layout: ``p``, ``v``, ``R`` (and ``b``)."""
        return self.process.layout

    @property
    def error_dim(self) -> int:
        """The size of the error coordinates ``(dp, dv, theta[, db])``: 9 or 12."""
        return 12 if self.estimate_bias else 9

    def bias(self, x) -> jax.Array:
        """The bias estimate of the filter state ``x`` (zero when it is not estimated), ``(3,)``."""
        return self.layout.unpack(x)["b"] if self.estimate_bias else jnp.zeros(3)

    def error_basis(self, x) -> jax.Array:
        """``d x / d(error)`` at ``x``: the identity on the Euclidean parts and
        [``tangent_basis``][ambient.estimation.tangent_basis] ``vec(R hat(e_i))`` on ``R``, shape
        ``(n, d)``."""
        blocks = [
            tangent_basis(v) if c.name == "R" else jnp.eye(c.size)
            for c, v in zip(self.layout.components, self.layout.unpack(x).values(), strict=True)
        ]
        return jax.scipy.linalg.block_diag(*blocks)

    def measurement(self, x) -> jax.Array:
        """``h(x) = (p, (R^T a_i)_i)``, shape ``(3 + 3p,)``."""
        parts = self.layout.unpack(x)
        dirs = (self.sensors.directions.references @ parts["R"]).reshape(-1)
        return jnp.concatenate([parts["p"], dirs])

    def init(self, x0_hat, P0) -> NavigationState:
        """The state at ``t = 0`` from the initial estimate ``x0_hat`` (shape ``(n,)``, its
        ``R`` a rotation) and its covariance ``P0`` in the error coordinates (shape
        ``(d, d)``), pushed forward by the error basis (rank ``d``, no normal part)."""
        E = self.error_basis(x0_hat)
        return NavigationState(x0_hat, E @ P0 @ E.T)

    def check_initial_estimate(self, x0_hat, P0) -> tuple[jax.Array, jax.Array]:
        """``(x0_hat, P0)`` as float arrays once checked (concrete values).

        **Raises:** [``ShapeError``][ambient.ShapeError], [``NonFiniteError``][ambient.NonFiniteError],
        [``NotOnManifoldError``][ambient.NotOnManifoldError] (its ``R`` not a rotation),
        [``CovarianceError``][ambient.CovarianceError] (``P0`` not SPD).
        """
        n = self.process.state_dim
        x0 = check_shape("x0_hat", jnp.asarray(x0_hat, dtype=jnp.float64), (n,),
                         hint=f"The filter state is {self.layout.describe()}")  # fmt: skip
        check_finite("x0_hat", x0)
        _, P = check_initial_estimate(self.layout.unpack(x0)["R"], P0, dim=self.error_dim)
        return x0, jnp.asarray(P)

    def propagate(self, x, imu_prev, imu) -> jax.Array:
        """One classical RK4 step of ``dt`` of the process model from ``x`` (shape ``(n,)``),
        the gyro linear between its samples ``imu_prev[:3]`` and ``imu[:3]`` at both ends of
        the period, the specific force ``imu[3:]`` (the accelerometer's mean over the period, a
        delta-velocity over ``dt``) held."""
        dt = self.sensors.dt

        def field(t, y, args):
            w0, w1 = args
            w = w0[:3] + (t / dt) * (w1[:3] - w0[:3])
            return self.process.vector_field(y, jnp.concatenate([w, w1[3:]]))

        term = diffrax.ODETerm(field)
        args = (imu_prev, imu)
        y1, *_ = RK4().step(term, 0.0, dt, x, args, field(0.0, x, args), False)
        return y1

    def step(self, state: NavigationState, imu_prev, imu, outputs) -> NavigationState:
        """One sample period: propagate with the IMU samples at its start and end
        (``imu_prev``, ``imu``, shape ``(6,)`` each: gyro, then specific force; only the end's
        specific force is used), then correct with ``outputs`` (shape ``(3 + 3p,)``)."""
        dt, s = self.sensors.dt, self.sensors
        x_pred = self.propagate(state.x, imu_prev, imu)
        F, G0, G1 = jax.jacfwd(self.propagate, argnums=(0, 1, 2))(state.x, imu_prev, imu)
        # Each gyro sample's noise enters the two periods it bounds: a random walk of variance
        # (G0 + G1) Q (G0 + G1)^T a period (class docstring). G0 has no specific-force part.
        Q = s.imu_noise()
        G = G0 + G1
        P = F @ state.P @ F.T + G @ Q @ G.T
        if self.estimate_bias:
            P = P.at[15:, 15:].add(s.directions.bias_walk_std**2 * dt * jnp.eye(3))
        H = jax.jacfwd(self.measurement)(x_pred)
        Rm = s.measurement_noise()
        K = spd_solve(H @ P @ H.T + Rm, H @ P).T
        nu = outputs - self.measurement(x_pred)
        # The correction in the error coordinates (the tangent vector nearest to K nu; K has no
        # normal part to rounding, P having none), then applied as a flow.
        E = self.error_basis(x_pred)
        Kc = spd_solve(E.T @ E, E.T @ K)
        c = Kc @ nu
        M = correction_flow(c[6:9], self.update_substeps)
        parts = self.layout.unpack(x_pred)
        x = self.layout.pack(
            parts["p"] + c[0:3],
            parts["v"] + c[3:6],
            parts["R"] @ M,
            *([parts["b"] + c[9:12]] if self.estimate_bias else []),
        )
        # Joseph form with the gain the mean gets to first order, then P carried by the flow's
        # Jacobian dR -> dR M on the R block.
        P = joseph_update(P, H, E @ Kc, Rm)
        sl = self.layout.slice("R")
        J = jnp.eye(P.shape[0]).at[sl, sl].set(jnp.kron(jnp.eye(3), M.T))
        return NavigationState(x, J @ P @ J.T)

    def covariance(self, state: NavigationState) -> jax.Array:
        """``P`` in the error coordinates ``(dp, dv, theta[, db])``: ``E^+ P E^+T``, shape
        ``(d, d)``."""
        E = self.error_basis(state.x)
        Ep = spd_solve(E.T @ E, E.T)  # the pseudo-inverse of the full-rank E
        return Ep @ state.P @ Ep.T

    def error(self, x_hat, x_true) -> jax.Array:
        """The error of the estimate ``x_hat`` (filter state) against the truth ``x_true``
        (a filter state too, its ``R`` a rotation) in the error coordinates:
        ``(p - p_hat, v - v_hat, log(R_hat_p^T R)[, b - b_hat])`` with ``R_hat_p`` the nearest
        rotation to ``R_hat``, shape ``(d,)``."""
        a, b = self.layout.unpack(x_hat), self.layout.unpack(x_true)
        th = so3.log(so3.project(a["R"]).T @ b["R"], tol=None)
        rest = [b["b"] - a["b"]] if self.estimate_bias else []
        return jnp.concatenate([b["p"] - a["p"], b["v"] - a["v"], th] + rest)

    def run(self, data: NavigationData, x0_hat, P0) -> NavigationEstimates:
        """Filter one run of ``data`` from ``x0_hat`` (shape ``(n,)``) with covariance ``P0``
        (shape ``(d, d)``). Concrete inputs are checked; under ``jax.vmap`` only shapes are.

        **Raises:** [``SampleRateError``][ambient.SampleRateError],
        [``ShapeError``][ambient.ShapeError], [``NonFiniteError``][ambient.NonFiniteError],
        [``NotOnManifoldError``][ambient.NotOnManifoldError],
        [``CovarianceError``][ambient.CovarianceError].
        """
        check_navigation_data(data, self.sensors)
        if is_concrete(x0_hat) and is_concrete(P0):
            x0_hat, P0 = self.check_initial_estimate(x0_hat, P0)
        return _run(self, data, jnp.asarray(x0_hat), jnp.asarray(P0))


def check_navigation_data(data: NavigationData, sensors: NavigationSensors) -> NavigationData:
    """Raise unless ``data`` (one run) fits ``sensors``: shapes ``(N+1, 6)`` and
    ``(N+1, 3 + 3p)``, the same ``N + 1 >= 2``, the period ``sensors.dt``, finite samples.

    **Raises:** [``ShapeError``][ambient.ShapeError], [``SampleRateError``][ambient.SampleRateError],
    [``NonFiniteError``][ambient.NonFiniteError].
    """
    if not isinstance(data, NavigationData):
        raise ArgumentTypeError(
            f"data must be an ambient.estimation.NavigationData (imu, outputs, dt), got "
            f"{describe(data)}."
        )
    w, y = as_real_array("IMU samples", data.imu), as_real_array("output samples", data.outputs)
    positive_number("data.dt", data.dt)
    q = sensors.num_outputs
    if w.ndim != 2 or w.shape[1] != 6:
        raise ShapeError(
            f"IMU samples must have shape (N+1, 6) (gyro, then specific force), got "
            f"{shape_str(w.shape)}."
        )
    if y.ndim != 2 or y.shape[1] != q:
        raise ShapeError(
            f"output samples must have shape (N+1, {q}) (position, then the directions), got "
            f"{shape_str(y.shape)}."
        )
    if w.shape[0] != y.shape[0] or w.shape[0] < 2:
        raise SampleRateError(
            f"the IMU has {w.shape[0]} samples and the position and direction sensors "
            f"{y.shape[0]}: the filter fuses one of each per period (at least 2). Resample "
            "the streams to one rate first."
        )
    if not np.isclose(data.dt, sensors.dt, rtol=1e-12, atol=0.0):
        raise SampleRateError(
            f"the data are sampled every {data.dt!r} s but the filter was built for "
            f"dt = {sensors.dt!r} s; build its sensors with that dt."
        )
    for name, arr in (("IMU samples", w), ("output samples", y)):
        try:
            check_finite(name, arr)
        except NonFiniteError as e:
            raise NonFiniteError(
                f"{e} Drop or interpolate missing samples before filtering."
            ) from None
    return data


@eqx.filter_jit
def _run(ekf: NavigationEKF, data: NavigationData, x0_hat, P0) -> NavigationEstimates:
    def record(s, _):
        return s.x, ekf.covariance(s), so3.orthogonality_error(ekf.layout.unpack(s.x)["R"])

    return NavigationEstimates(*scan_run(ekf, data, x0_hat, P0, record))
