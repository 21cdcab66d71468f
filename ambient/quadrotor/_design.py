"""Ambient designs for the quadrotor, as plain uses of the design toolkit.

LQR at hover: [``ambient.linearize``][] at ``(x, 0, I, 0)`` with ``u0 = (m g, 0)``, then
[``ambient.lqr``][] and [``ambient.StateFeedback``][]. The ambient pair is stabilizable but
not controllable: the six directions normal to SO(3) (symmetric ``Delta R``) sit at
``-2 k_e`` and no input reaches them (``(linear:rigid:a)``).

TV-LQR along a flat reference: [``ambient.linearize_along``][], [``ambient.tvlqr``][] and
[``ambient.TimeVaryingStateFeedback``][].

The weights ([``default_weights``][ambient.quadrotor.default_weights]) follow Bryson's rule
with excursions scaled from the vehicle (arm, mass, inertia, rotor limits); the input weight
charges rotor thrust: ``R_u = A^-T (I / f^2) A^-1``, so a torque is as dear as the rotor thrusts
it takes. A yaw torque costs ``1 / (4 c)`` newtons of rotor thrust per newton metre, which makes
yaw the slowest mode at hover (-1.3 for Lee's vehicle); ``yaw_thrust`` prices it apart.
Along Lee's case 1 that slow yaw mode, not the gain interpolation, the reference or the
horizon, held the TV-LQR's position error at 1.4e-4 m at 10 s
([``CASE1_WEIGHTS``][ambient.experiments.CASE1_WEIGHTS]).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
import scipy.optimize

from .._design.checks import weight_matrix
from .._design.feedback import StateFeedback, TimeVaryingStateFeedback
from .._design.linear_system import LinearSystem
from .._design.linearize import linearize
from .._design.lqi import IntegralStateFeedback, lqi
from .._design.lqr import lqr
from .._design.tvlqr import tvlqr
from .._errors import ArgumentTypeError
from .._validate import describe, positive_int, positive_number, time_span
from ._model import LAYOUT, Quadrotor, hover_state
from ._reference import FlatReference


def _check_quadrotor(quadrotor) -> Quadrotor:
    if not isinstance(quadrotor, Quadrotor):
        raise ArgumentTypeError(
            f"quadrotor must be an ambient.quadrotor.Quadrotor, got {describe(quadrotor)}."
        )
    return quadrotor


def vehicle_time_scale(quadrotor: Quadrotor) -> float:
    """``tau = sqrt(J_max / (arm m g / 4))``, in seconds: the time the hover thrust of one rotor,
    acting at one arm's length, takes to turn the vehicle by about a radian about its slowest
    axis (0.20 s for Lee's vehicle). [``default_weights``][ambient.quadrotor.default_weights]
    scales velocity and rate excursions by it."""
    _check_quadrotor(quadrotor)
    J = float(np.max(np.linalg.eigvalsh(np.asarray(quadrotor.inertia))))
    hover_rotor = float(quadrotor.mass) * float(quadrotor.gravity) / 4.0
    return float(np.sqrt(J / (float(quadrotor.arm) * hover_rotor)))


def _position_excursion(quadrotor: Quadrotor) -> float:
    # Bryson's acceptable position error: two thirds of the arm.
    return 2.0 * float(quadrotor.arm) / 3.0


def default_weights(
    quadrotor: Quadrotor,
    *,
    position: float | None = None,
    velocity: float | None = None,
    attitude: float = 0.05,
    rate: float | None = None,
    rotor_thrust: float | None = None,
    yaw_thrust: float | None = None,
    motor_time_constant: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Bryson's-rule weights ``(Q, R_u)``, shapes ``(18, 18)`` and ``(4, 4)``, scaled from the
    vehicle.

    **Arguments:** the acceptable excursion of each state component (position in m, velocity
    in m/s, each entry of ``R``, rate in rad/s) and of each rotor thrust (N). Left ``None``,
    they follow from the vehicle, with ``tau`` its
    [``vehicle_time_scale``][ambient.quadrotor.vehicle_time_scale]: ``position = 2 arm / 3``,
    ``velocity = position / tau``, ``rate = 0.2 / tau`` and ``rotor_thrust`` the hover thrust
    of one rotor ``m g / 4``, or the headroom ``f_max - m g / 4`` (or ``m g / 4 - f_min``) when
    the rotors are limited and that is smaller. For Lee's 4.34 kg vehicle: 0.21 m, 1.0 m/s, 0.98 rad/s, 10.6 N.
    ``yaw_thrust`` (default ``rotor_thrust``) is the rotor-thrust excursion a yaw torque may
    take: a yaw torque costs ``1 / (4 c)`` newtons of rotor thrust per newton metre, so yaw is
    the slowest mode unless it is priced apart (the LQR pole of yaw at hover is -1.3 for Lee's
    vehicle with the default).

    ``motor_time_constant`` (s; ``None``: no motor model) caps the closed-loop bandwidth for
    motors that lag as ``1 / (tau_m s + 1)``, which the design model lacks: when the hover LQR
    of these weights has a pole faster than ``1 / tau_m`` (by modulus, over the modes feedback
    can move; the six at ``-2 k_e`` it cannot), ``R_u`` is scaled up by the smallest factor
    that brings the fastest pole to ``1 / tau_m`` (SciPy's ``brentq`` on the factor, a
    Riccati solve each; [``hover_bandwidth``][ambient.quadrotor.hover_bandwidth]). Otherwise, and for ``None``,
    the weights are unchanged.

    **Returns:** ``Q = diag(1/excursion^2)`` in the state layout's order, and
    ``R_u = A^-T diag(1/rotor_thrust^2) A^-1`` with ``A`` the rotor allocation (times the
    factor above).

    **Raises:** [``ArgumentError``][ambient.ArgumentError] for an excursion or a
    ``motor_time_constant`` that is not a positive number, or a rotor limit with no headroom
    above hover.
    """
    tau = vehicle_time_scale(quadrotor)
    hover_rotor = float(quadrotor.mass) * float(quadrotor.gravity) / 4.0
    for name, v in (("position", position), ("velocity", velocity), ("rate", rate),
                    ("rotor_thrust", rotor_thrust)):  # fmt: skip
        positive_number(name, v, allow_none=True)  # before they are derived from each other
    if position is None:
        position = _position_excursion(quadrotor)
    if velocity is None:
        velocity = position / tau
    if rate is None:
        rate = 0.2 / tau
    if rotor_thrust is None:
        rotor_thrust = hover_rotor
        if bool(quadrotor.rotor_limits):
            room = (float(quadrotor.f_max) - hover_rotor, hover_rotor - float(quadrotor.f_min))
            rotor_thrust = min(hover_rotor, *room)
    for name, v in (
        ("position", position),
        ("velocity", velocity),
        ("attitude", attitude),
        ("rate", rate),
        ("rotor_thrust", rotor_thrust),
    ):
        positive_number(name, v)
    yaw_thrust = rotor_thrust if yaw_thrust is None else positive_number("yaw_thrust", yaw_thrust)
    scales = [position] * 3 + [velocity] * 3 + [attitude] * 9 + [rate] * 3
    Q = np.diag(1.0 / np.square(scales))
    A_inv = np.linalg.inv(np.asarray(quadrotor.allocation()))
    # The yaw torque's column of A^-1 read at the yaw excursion instead of the rotor one.
    A_inv = A_inv @ np.diag([1.0, 1.0, 1.0, rotor_thrust / yaw_thrust])
    R_u = A_inv.T @ A_inv / rotor_thrust**2
    R_u = 0.5 * (R_u + R_u.T)
    if motor_time_constant is not None:
        cap = 1.0 / positive_number("motor_time_constant", motor_time_constant)
        R_u = R_u * _bandwidth_factor(hover_linearization(quadrotor), Q, R_u, cap)
    return Q, R_u


def hover_bandwidth(quadrotor: Quadrotor, Q=None, R=None) -> float:
    """The modulus of the fastest closed-loop pole (rad/s) of the hover LQR
    ([``hover_lqr``][ambient.quadrotor.hover_lqr]) with weights ``Q``, ``R`` (default
    [``default_weights``][ambient.quadrotor.default_weights]), over the modes feedback can move
    (the uncontrollable ones, normal to SO(3), left out)."""
    lin = hover_linearization(quadrotor)
    Q0, R0 = default_weights(quadrotor)
    return _fastest_pole(lin, Q0 if Q is None else Q, R0 if R is None else R)


def _fastest_pole(lin: LinearSystem, Q, R) -> float:
    poles = list(np.linalg.eigvals(lin.A - lin.B @ lqr(lin, Q, R)))
    for mode in lin.uncontrollable_modes():  # unmoved by K: drop one matching pole each
        poles.pop(int(np.argmin(np.abs(np.asarray(poles) - mode))))
    return float(np.max(np.abs(poles)))


def _bandwidth_factor(lin: LinearSystem, Q, R, cap: float) -> float:
    # The smallest rho >= 1 with fastest_pole(Q, rho R) <= cap: costlier inputs, slower poles
    # (as rho -> inf they tend to the open loop's, at 0 and -2 k_e, so some rho always works).
    if _fastest_pole(lin, Q, R) <= cap:
        return 1.0

    def excess(log2_rho):
        return _fastest_pole(lin, Q, R * 2.0**log2_rho) - cap

    lo, hi = 0.0, 1.0  # a bracket in log2 rho, then SciPy's root
    while excess(hi) > 0:
        lo, hi = hi, 2.0 * hi
    return float(2.0 ** scipy.optimize.brentq(excess, lo, hi, xtol=1e-12, rtol=1e-15))


def hover_linearization(
    quadrotor: Quadrotor, position=(0.0, 0.0, 0.0), yaw: float = 0.0
) -> LinearSystem:
    """[``ambient.linearize``][] at the hover ``(position, 0, R_z(yaw), 0)``, ``u0 = (m g, 0)``:
    ``A`` (18, 18), ``B`` (18, 4)."""
    _check_quadrotor(quadrotor)
    return linearize(quadrotor, hover_state(position, yaw), quadrotor.hover_input())


def hover_lqr(
    quadrotor: Quadrotor, Q=None, R=None, *, position=(0.0, 0.0, 0.0), yaw: float = 0.0
) -> tuple[StateFeedback, LinearSystem]:
    """Ambient LQR at hover: ``u = (m g, 0) - K (x - x_hover)``.

    **Arguments:** ``Q`` (18, 18) and ``R`` (4, 4), default
    [``default_weights``][ambient.quadrotor.default_weights]; ``position``, where to hover, and
    ``yaw`` (rad), the heading to hold: ``R_hover = R_z(yaw)``.

    **Returns:** ``(controller, linearization)``; the linearization reports the uncontrollable part
    ([``uncontrollable_modes``][ambient.LinearSystem.uncontrollable_modes]: six modes at
    ``-2 k_e``).

    **Raises:** [``NotStabilizableError``][ambient.NotStabilizableError] with ``k_e = 0`` (those
    six modes at 0), naming them as normal to M.
    """
    lin = hover_linearization(quadrotor, position, yaw)
    Q0, R0 = default_weights(quadrotor)
    K = lqr(lin, Q0 if Q is None else Q, R0 if R is None else R)
    return StateFeedback(K, lin.x0, lin.u0), lin


def hover_lqi(
    quadrotor: Quadrotor,
    Q=None,
    R=None,
    Q_i=None,
    *,
    position=(0.0, 0.0, 0.0),
    yaw: float = 0.0,
) -> tuple[IntegralStateFeedback, LinearSystem]:
    """Ambient LQR with integral action on the position at hover ([``ambient.lqi``][]):
    ``u = (m g, 0) - K (x - x_hover) - K_i z``, ``dz/dt = x - x_d``. A mass or inertia the
    design does not know leaves no steady-state position offset, where
    [``hover_lqr``][ambient.quadrotor.hover_lqr]'s does.

    **Arguments:** as ``hover_lqr``; ``Q_i`` ``(3, 3)``, the integral's weight (default
    ``I / (5 tau p)^2``, with ``p`` the position excursion and ``tau`` the
    [``vehicle_time_scale``][ambient.quadrotor.vehicle_time_scale] of
    [``default_weights``][ambient.quadrotor.default_weights]: an integral excursion of the
    position's over five time scales).

    **Returns:** ``(controller, linearization)``.

    **Raises:** as ``hover_lqr``.
    """
    lin = hover_linearization(quadrotor, position, yaw)
    Q0, R0 = default_weights(quadrotor)
    if Q_i is None:
        excursion = 5.0 * vehicle_time_scale(quadrotor) * _position_excursion(quadrotor)
        Q_i = np.eye(3) / excursion**2
    C = np.zeros((3, LAYOUT.size))
    C[:, LAYOUT.slice("x")] = np.eye(3)
    K, K_i = lqi(lin, C, Q0 if Q is None else Q, R0 if R is None else R, Q_i)
    return IntegralStateFeedback(K, K_i, C, lin.x0, lin.u0), lin


def tracking_tvlqr(
    quadrotor: Quadrotor,
    reference: FlatReference,
    t_span: tuple[float, float],
    Q=None,
    R=None,
    *,
    num_points: int = 1001,
    check_points: int = 1001,
    tol: float = 1e-10,
) -> TimeVaryingStateFeedback:
    """Ambient TV-LQR along a flat reference:
    ``u = u_d(t) - K(t) (x - x_d(t))``.

    ``linearize_along`` checks the reference (to ``tol``, default 1e-10) at ``check_points``
    times in ``t_span`` (an interpolated reference, such as a ``rotorpy`` trajectory's, holds
    its fourth derivative only to about 1e-9); ``tvlqr`` integrates the Riccati equation backward from ``t_span[1]`` and
    stores ``P`` on ``num_points`` times.

    Past the horizon: the terminal cost is the infinite-horizon one at the final point,
    ``P(t1) = P_inf``, the stabilizing solution of the algebraic Riccati equation of the
    frozen linearization at ``t1``; for ``t > t1`` ``P`` stays at ``P_inf``, so
    ``K(t) = R^-1 B(t)^T P_inf``, which at ``t1`` is the infinite-horizon LQR gain there
    (position feedback included) and keeps the reference ``(x_d(t), u_d(t))`` moving.

    **Returns:** a [``TimeVaryingStateFeedback``][ambient.TimeVaryingStateFeedback].

    **Raises:** [``GainConditionError``][ambient.GainConditionError] when the frozen
    linearization at ``t1`` has no stabilizing Riccati solution;
    [``ArgumentError``][ambient.ArgumentError] for a ``t_span`` that is not ``(t0, t1)`` with
    ``t0 < t1`` or a ``check_points`` or ``num_points`` that is not an integer ``>= 2``;
    [``ArgumentTypeError``][ambient.ArgumentTypeError] for a ``quadrotor`` or ``reference`` of
    another kind.
    """
    _check_model_and_reference(quadrotor, reference)
    t0, t1 = time_span("t_span", t_span)
    check_points = positive_int("check_points", check_points, least=2)
    num_points = positive_int("num_points", num_points, least=2)  # before the slow linearization
    lin = reference.linearize(quadrotor, np.linspace(t0, t1, check_points), tol=tol)
    Q0, R0 = default_weights(quadrotor)
    Q = weight_matrix("Q", Q0 if Q is None else Q, 18, definite=False)
    R = weight_matrix("R", R0 if R is None else R, 4, definite=True)
    gain = tvlqr(
        lin, Q, R, (t0, t1), Q_final=_terminal_cost(lin.at(t1), Q, R), num_points=num_points
    )
    return TimeVaryingStateFeedback(reference.state, reference.u, gain)


def _check_model_and_reference(quadrotor, reference) -> None:
    _check_quadrotor(quadrotor)
    if not isinstance(reference, FlatReference):
        raise ArgumentTypeError(
            f"reference must be an ambient.quadrotor.FlatReference, got "
            f"{type(reference).__name__}; build one from a position and a heading "
            "(FlatReference(position, heading, quadrotor), or hover_reference(quadrotor))."
        )


def _terminal_cost(frozen: LinearSystem, Q, R) -> np.ndarray:
    # The infinite-horizon cost-to-go at the final point: lqr() checks the weights and the
    # pair and returns K = R^-1 B^T P; P itself from the same Riccati solve.
    lqr(frozen, Q, R)
    P = scipy.linalg.solve_continuous_are(frozen.A, frozen.B, Q, R)
    return 0.5 * (P + P.T)
