"""Ambient designs for the quadrotor, as plain uses of the design toolkit.

LQR at hover: [``ambient.linearize``][] at ``(x, 0, I, 0)`` with ``u0 = (m g, 0)``, then
[``ambient.lqr``][] and [``ambient.StateFeedback``][]. The ambient pair is stabilizable but
not controllable: the six directions normal to SO(3) (symmetric ``Delta R``) sit at
``-2 k_e`` and no input reaches them (``(linear:rigid:a)``).

TV-LQR along a flat reference: [``ambient.linearize_along``][], [``ambient.tvlqr``][] and
[``ambient.TimeVaryingStateFeedback``][].

The weights ([``default_weights``][ambient.quadrotor.default_weights]) follow Bryson's rule:
``Q = diag(1/dx^2)`` for acceptable excursions of 0.2 m in position, 1 m/s in velocity, 0.05 in
each entry of ``R`` and 1 rad/s in rate, and the input weight charges rotor thrust, ``10 N`` per
rotor: ``R_u = A^-T (I / 10^2) A^-1``, so a torque is as dear as the rotor thrusts it takes (a yaw
torque costs ``1 / (4 c)`` newtons of thrust per newton metre). The excursions were picked from a
handful of candidates as the first that flies both of Lee's cases; with 0.1 for ``R`` the LQR at
hover falls away in case 2 (README, "Quadrotor").
"""

from __future__ import annotations

import numpy as np

from .._design.feedback import StateFeedback, TimeVaryingStateFeedback
from .._design.linear_system import LinearSystem
from .._design.linearize import linearize
from .._design.lqr import lqr
from .._design.tvlqr import tvlqr
from .._validate import positive_number
from .model import Quadrotor, hover_state
from .reference import FlatReference


def default_weights(
    quadrotor: Quadrotor,
    *,
    position: float = 0.2,
    velocity: float = 1.0,
    attitude: float = 0.05,
    rate: float = 1.0,
    rotor_thrust: float = 10.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Bryson's-rule weights ``(Q, R_u)``, shapes ``(18, 18)`` and ``(4, 4)``.

    **Arguments:** the acceptable excursion of each state component (position in m, velocity
    in m/s, each entry of ``R``, rate in rad/s) and of each rotor thrust (N).

    **Returns:** ``Q = diag(1/excursion^2)`` in the state layout's order, and
    ``R_u = A^-T diag(1/rotor_thrust^2) A^-1`` with ``A`` the rotor allocation.
    """
    for name, v in (
        ("position", position),
        ("velocity", velocity),
        ("attitude", attitude),
        ("rate", rate),
        ("rotor_thrust", rotor_thrust),
    ):
        positive_number(name, v)
    scales = [position] * 3 + [velocity] * 3 + [attitude] * 9 + [rate] * 3
    Q = np.diag(1.0 / np.square(scales))
    A_inv = np.linalg.inv(np.asarray(quadrotor.allocation()))
    R_u = A_inv.T @ A_inv / rotor_thrust**2
    return Q, 0.5 * (R_u + R_u.T)


def hover_linearization(quadrotor: Quadrotor, position=(0.0, 0.0, 0.0)) -> LinearSystem:
    """[``ambient.linearize``][] at the hover ``(position, 0, I, 0)``, ``u0 = (m g, 0)``:
    ``A`` (18, 18), ``B`` (18, 4)."""
    return linearize(quadrotor, hover_state(position), quadrotor.hover_input())


def hover_lqr(
    quadrotor: Quadrotor, Q=None, R=None, *, position=(0.0, 0.0, 0.0)
) -> tuple[StateFeedback, LinearSystem]:
    """Ambient LQR at hover: ``u = (m g, 0) - K (x - x_hover)``.

    **Arguments:** ``Q`` (18, 18) and ``R`` (4, 4), default
    [``default_weights``][ambient.quadrotor.default_weights]; ``position``, where to hover.

    **Returns:** ``(controller, linearization)``; the linearization reports the uncontrollable part
    ([``uncontrollable_modes``][ambient.LinearSystem.uncontrollable_modes]: six modes at
    ``-2 k_e``).

    **Raises:** [``NotStabilizableError``][ambient.NotStabilizableError] with ``k_e = 0`` (those
    six modes at 0), naming them as normal to M.
    """
    lin = hover_linearization(quadrotor, position)
    Q0, R0 = default_weights(quadrotor)
    K = lqr(lin, Q0 if Q is None else Q, R0 if R is None else R)
    return StateFeedback(K, lin.x0, lin.u0), lin


def tracking_tvlqr(
    quadrotor: Quadrotor,
    reference: FlatReference,
    t_span: tuple[float, float],
    Q=None,
    R=None,
    *,
    num_points: int = 1001,
    check_points: int = 1001,
) -> TimeVaryingStateFeedback:
    """Ambient TV-LQR along a flat reference:
    ``u = u_d(t) - K(t) (x - x_d(t))``.

    ``linearize_along`` checks the reference (to 1e-10) at ``check_points`` times in
    ``t_span``; ``tvlqr`` integrates the Riccati equation backward from ``t_span[1]`` with
    ``P(t1) = Q`` and stores ``P`` on ``num_points`` times. Take ``t_span[1]`` beyond the
    simulated horizon so the gain near its end is not the terminal one.

    **Returns:** a [``TimeVaryingStateFeedback``][ambient.TimeVaryingStateFeedback].
    """
    t0, t1 = (float(t) for t in t_span)
    lin = reference.linearize(quadrotor, np.linspace(t0, t1, int(check_points)))
    Q0, R0 = default_weights(quadrotor)
    gain = tvlqr(
        lin, Q0 if Q is None else Q, R0 if R is None else R, (t0, t1), num_points=num_points
    )
    return TimeVaryingStateFeedback(reference.state, reference.u, gain)
