"""The ambient observer: ``R_hat`` (and ``b_hat``) evolve in R^{3x3} (x R^3), pulled onto SO(3)
by the constraint term, corrected by the world-frame residuals of the direction sensors, with
a gain designed on the ambient linearization of the error dynamics.
"""

from __future__ import annotations

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._design.linear_system import LinearSystem
from .._design.linearize import linearize
from .._design.lqr import lqr
from .._design.place import place
from .._errors import NotStabilizableError
from .._manifolds import so3
from .._simulation.solvers import RK4
from .._validate import standard_deviation
from .base import AbstractAttitudeEstimator, EstimatorState
from .process import AttitudeErrorSystem, AttitudeKinematics
from .sensors import SensorModel, check_sensor_model

#: The bias random walk the default design assumes when the sensors name none, rad/s/sqrt(s).
DESIGN_BIAS_WALK = float(np.deg2rad(0.05))


class ObserverDesign(eqx.Module):
    """What [``design_observer``][ambient.estimation.design_observer] computed.

    - ``gain``: ``L``, shape ``(n, 3p)`` (``n = 9``, or 12 with the bias).
    - ``linearization``: the error system's ambient linearization at ``(E, beta) = (I, 0)``,
      a [``LinearSystem``][ambient.LinearSystem] with ``A`` ``(n, n)`` and ``B = I``.
    - ``C``: the residuals' Jacobian there, ``(3p, n)``.
    - ``poles``: the eigenvalues of the linear error ``A + L C``, shape ``(n,)``.
    """

    gain: np.ndarray
    linearization: LinearSystem
    C: np.ndarray
    poles: np.ndarray


def design_observer(
    sensors: SensorModel,
    *,
    k_e: float = 1.0,
    estimate_bias: bool = False,
    bias_walk_std: float | None = None,
    poles=None,
) -> ObserverDesign:
    """The observer gain, designed on the ambient linearization of the error dynamics.

    [``AttitudeErrorSystem``][ambient.estimation.AttitudeErrorSystem] is linearized with
    [``ambient.linearize``][] at ``(E, beta) = (I, 0)``: ``A`` has the six normal modes at
    ``-2 k_e`` and the tangent (and bias) modes at 0; its input matrix is ``I``. The residuals
    ``r_i = a_i - E a_i`` give ``C`` by autodiff. The gain is the dual of a state-feedback
    design, ``L = -K^T`` with ``K`` for ``(A^T, C^T)``:

    - by default [``ambient.lqr``][] with the noise the sensors state, as continuous-time
      densities: ``Q = G (gyro_std^2 dt) G^T`` on the tangent directions ``G = hat(e_i)``
      (plus ``bias_walk_std^2`` on the bias), ``R = diag(direction_std_i^2 dt I)``: the
      steady-state Kalman gain of the linear error. The Riccati solution vanishes on the
      normal directions (they are stable and undriven), so ``L`` corrects along SO(3) only;
    - with ``poles``, [``ambient.place``][] puts the eigenvalues of ``A + L C`` there.

    With ``k_e = 0`` the normal modes sit at 0 and three of them are invisible in the
    residuals, so the design is refused: the constraint term is what makes the ambient design
    well-posed.

    **Arguments:** ``sensors``; ``k_e``; ``estimate_bias``; ``bias_walk_std`` (the design's
    bias random walk, default the sensors' or ``DESIGN_BIAS_WALK`` when they state zero);
    ``poles``, shape ``(n,)``.

    **Raises:** [``NotStabilizableError``][ambient.NotStabilizableError] (for example with
    ``k_e = 0``); [``GainConditionError``][ambient.GainConditionError] from
    [``ambient.lqr``][].
    """
    check_sensor_model(sensors, "design_observer")
    err = AttitudeErrorSystem(sensors.references, k_e, estimate_bias)
    n = err.state_dim
    x0 = err.layout.pack(jnp.eye(3), *([jnp.zeros(3)] if estimate_bias else []))
    lin = linearize(err, x0)
    C = np.asarray(jax.jacfwd(err.residual)(x0))
    dual = LinearSystem(lin.A.T, C.T)
    if poles is None:
        Q, Rw = _noise_densities(sensors, n, estimate_bias, bias_walk_std)
    try:
        K = lqr(dual, Q, Rw) if poles is None else place(dual, poles)
    except NotStabilizableError as e:
        raise NotStabilizableError(
            f"The observer's error dynamics are not detectable from the direction residuals "
            f"(the dual of: {e}) With k_e = {float(k_e):g} the modes of R_hat normal to SO(3) "
            "that the residuals miss are not stable; use k_e > 0, which puts them at -2 k_e."
        ) from None
    L = -K.T
    return ObserverDesign(L, lin, C, np.linalg.eigvals(lin.A + lin.B @ L @ C))


def _noise_densities(sensors: SensorModel, n: int, estimate_bias: bool, bias_walk_std):
    """The continuous-time noise densities of the linear error: gyro on the tangent
    directions ``hat(e_i)``, the bias walk, and the direction sensors."""
    Q = np.zeros((n, n))
    hats = np.stack([np.asarray(so3.hat(e)).reshape(9) for e in np.eye(3)], axis=1)
    Q[:9, :9] = sensors.gyro_std**2 * sensors.dt * hats @ hats.T
    if estimate_bias:
        walk = sensors.bias_walk_std if bias_walk_std is None else bias_walk_std
        walk = standard_deviation("bias_walk_std", walk) or DESIGN_BIAS_WALK
        Q[9:, 9:] = walk**2 * np.eye(3)
    Rw = np.diag(np.repeat(np.asarray(sensors.direction_std) ** 2 * sensors.dt, 3))
    return Q, Rw


def rk4_step(field, x, args, dt: float):
    """One classical RK4 step of ``dx/dt = field(x, args)`` over ``dt`` (the library's
    [``RK4``][ambient.RK4] solver)."""
    term = diffrax.ODETerm(lambda t, y, a: field(y, a))
    f0 = field(x, args)
    y1, *_ = RK4().step(term, 0.0, dt, x, args, f0, False)
    return y1


class AmbientObserver(AbstractAttitudeEstimator):
    """The ambient observer on R^{3x3} (x R^3):

        dR_hat/dt = R_hat hat(omega_m - b_hat) - k_e R_hat (R_hat^T R_hat - I) + Gamma R_hat,
        db_hat/dt = -R_hat^T gamma,    (Gamma.reshape(9), gamma) = L r,
        r_i = a_i - R_hat y_i.

    The first two terms are the process model's
    [``vector_field``][ambient.AbstractSystem.vector_field]
    ([``AttitudeKinematics``][ambient.estimation.AttitudeKinematics]); no projection and no
    normalisation is done anywhere.

    **Discretization** (dt = the sample period, 0.01 s in the benchmark): a Lie-Trotter
    splitting with one classical RK4 step of ``dt`` for each part. First the process model
    with the previous gyro sample held, then the correction with the current directions
    held. Without noise a run from the truth stays on it to RK4's error in the gyro step.

    Build it with [``from_design``][ambient.estimation.AmbientObserver.from_design].
    """

    sensors: SensorModel
    process: AttitudeKinematics
    gain: jax.Array
    estimate_bias: bool = eqx.field(static=True)

    @classmethod
    def from_design(
        cls, sensors: SensorModel, *, k_e: float = 1.0, estimate_bias: bool = False, **kw
    ) -> AmbientObserver:
        """The observer with the gain of [``design_observer``][ambient.estimation.design_observer]
        (``kw`` are its options); ``k_e`` is also the observer's own constraint gain."""
        d = design_observer(sensors, k_e=k_e, estimate_bias=estimate_bias, **kw)
        return cls(
            sensors, AttitudeKinematics(k_e, estimate_bias), jnp.asarray(d.gain), estimate_bias
        )

    def with_constraint_gain(self, k_e: float) -> AmbientObserver:
        """The same gain with another constraint gain ``k_e`` in the observer (``0``: none)."""
        return eqx.tree_at(lambda o: o.process, self, AttitudeKinematics(k_e, self.estimate_bias))

    def _pack(self, R, b):
        return self.process.layout.pack(R, *([b] if self.estimate_bias else []))

    def _unpack(self, x):
        parts = self.process.layout.unpack(x)
        return parts["R"], parts["b"] if self.estimate_bias else jnp.zeros(3)

    def correction(self, x, directions) -> jax.Array:
        """The innovation term of the field at state ``x`` for ``directions`` (shape
        ``(p, 3)``), shape ``(n,)``."""
        R, _ = self._unpack(x)
        r = (self.sensors.references - directions @ R.T).reshape(-1)
        c = self.gain @ r
        dR = c[:9].reshape(3, 3) @ R
        return jnp.concatenate([dR.reshape(9)] + ([-R.T @ c[9:]] if self.estimate_bias else []))

    def init(self, R0_hat, P0) -> EstimatorState:
        return EstimatorState(R0_hat, jnp.zeros(3), jnp.zeros((0, 0)))

    def step(self, state: EstimatorState, gyro_prev, directions) -> EstimatorState:
        dt = self.sensors.dt
        x = self._pack(state.R, state.b)
        x = rk4_step(self.process.vector_field, x, gyro_prev, dt)
        x = rk4_step(self.correction, x, directions, dt)
        R, b = self._unpack(x)
        return EstimatorState(R, b, state.P)
