"""The quadrotor on SE(3) x R^3 (tangent bundle), inside R^3 x R^3 x R^{3x3} x R^3 = R^18.

Lee, Leok and McClamroch, "Geometric tracking control of a quadrotor UAV on SE(3)" (CDC
2010), whose frame has ``e3`` pointing down:

    dx/dt = v
    m dv/dt = m g e3 - f R e3
    dR/dt = R hat(Omega) - k_e R (R^T R - I)
    J dOmega/dt + Omega x J Omega = M

**State convention:** A state is a flat array of shape ``(18,)``: position ``x`` (3), velocity
``v`` (3), attitude ``R`` (3x3, row-major) and body rate ``Omega`` (3), in that order
([``LAYOUT``][ambient.quadrotor.LAYOUT]). Use [``pack_state``][ambient.quadrotor.pack_state] and
[``unpack_state``][ambient.quadrotor.unpack_state]. The input is ``u = (f, M)``, shape ``(4,)``:
total thrust ``f`` along ``-R e3`` and body torque ``M``.

The manifold is ``R^3 x R^3 x SO(3) x R^3``; it composes the rigid body's SO(3) part
([``SO3Constraint``][ambient.SO3Constraint]): ``f = R^T R - I``, ``S = k_e/2 I``, codimension
6, domain ``det R > 0``.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .. import _linalg
from .._core.layout import Component, StateLayout, safe_norm
from .._core.system import AbstractSystem
from .._errors import ArgumentError
from .._manifolds import so3
from .._manifolds.so3_constraint import SO3Constraint, check_gain
from .._validate import (
    check_shape,
    check_symmetric_positive_definite,
    concrete_matrix,
    positive_number,
)

#: ``(x (3,), v (3,), R (3, 3), Omega (3,))``: the quadrotor's state layout.
LAYOUT = StateLayout(
    (
        Component.euclidean("x", 3),
        Component.euclidean("v", 3),
        so3.component("R"),
        Component.euclidean("Omega", 3),
    )
)
_HINT = "A quadrotor state is (x, v, R.reshape(9), Omega)."
_R_START = LAYOUT.slice("R").start

#: ``e3``, pointing down in Lee's frame.
E3 = np.array([0.0, 0.0, 1.0])

# Lee 2010, section V.
LEE_MASS = 4.34
LEE_INERTIA = np.diag([0.0820, 0.0845, 0.1377])
LEE_ARM = 0.315
LEE_C_TAU_F = 8.004e-4
GRAVITY = 9.81
# Lee's rotors: 1 on e1, 2 on e2, 3 on -e1, 4 on -e2, each turning so that its reaction torque
# about e3 has the sign below (the last row of Lee's eq. (1), [-c, c, -c, c]).
LEE_ROTOR_UNITS = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
LEE_ROTOR_DIRECTIONS = np.array([-1.0, 1.0, -1.0, 1.0])


def pack_state(x, v, R, Omega) -> jax.Array:
    """Flatten ``(x, v, R, Omega)``, shapes ``(3,)``, ``(3,)``, ``(3, 3)``, ``(3,)``, into a
    state of shape ``(18,)``."""
    return LAYOUT.pack(x, v, R, Omega)


def unpack_state(s) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
    """Split a state of shape ``(18,)`` into ``x``, ``v`` (``(3,)``), ``R`` (``(3, 3)``) and
    ``Omega`` (``(3,)``)."""
    s = check_shape("state", s, (18,), hint=_HINT)
    return s[0:3], s[3:6], s[6:15].reshape(3, 3), s[15:18]


def allocation_matrix(arm: float = LEE_ARM, c_tau_f: float = LEE_C_TAU_F) -> np.ndarray:
    """``A`` with ``(f, M) = A (f_1, ..., f_4)``, shape ``(4, 4)`` (Lee 2010, eq. (1)):

        A = [[1, 1, 1, 1], [0, -d, 0, d], [d, 0, -d, 0], [-c, c, -c, c]]

    with ``d`` the arm length and ``c = c_tau_f`` the rotor's torque-to-thrust ratio.
    """
    d, c = positive_number("arm", arm), positive_number("c_tau_f", c_tau_f)
    return np.array([[1.0, 1.0, 1.0, 1.0], [0.0, -d, 0.0, d], [d, 0.0, -d, 0.0], [-c, c, -c, c]])


class Quadrotor(AbstractSystem):
    """Lee's quadrotor with thrust-and-torque input and the constraint-attracting term.

    ``vector_field`` integrates:

        dx/dt = v,    dv/dt = g e3 - (f / m) R e3,
        dR/dt = R hat(Omega) - k_e R (R^T R - I),
        dOmega/dt = J^-1 (M - Omega x J Omega)

    where ``(f, M)`` is the input ``u`` (shape ``(4,)``), or, with rotor limits, the thrust and
    torque the four rotors can deliver: ``A clip(A^-1 u, f_min, f_max)``
    ([``applied_input``][ambient.quadrotor.Quadrotor.applied_input],
    [``allocation_matrix``][ambient.quadrotor.allocation_matrix]). ``J^-1`` and ``A^-1``
    (the fields ``inertia_inverse`` and ``allocation_inverse``) are derived from ``inertia``
    and the rotor geometry when the model is built, and again by
    [``prepare``][ambient.quadrotor.Quadrotor.prepare] at the start of every run and design,
    so a parameter replaced with ``eqx.tree_at`` (or drawn per row of a batch) is never
    integrated with the inverse of the old one.

    **Arguments** (defaults are Lee 2010's):

    - ``mass``: ``m > 0`` in kg (4.34); ``inertia``: ``J``, symmetric positive definite,
      shape ``(3, 3)`` (``diag(0.0820, 0.0845, 0.1377)`` kg m^2); ``gravity``: ``g >= 0``
      (9.81).
    - ``arm``: ``d > 0`` in m (0.315), Lee's "+" layout: rotors at ``d e1, d e2, -d e1,
      -d e2``; ``c_tau_f``: ``c > 0`` in m (8.004e-4), the rotor's torque-to-thrust ratio.
    - ``rotor_positions``: instead of ``arm``, any four rotor positions in the body frame
      (``e3`` down), shape ``(4, 3)``, each rotor's thrust along ``-e3``; ``arm`` is then
      their mean distance from the ``e3`` axis. ``rotor_directions``: shape ``(4,)``, each
      ``+1`` or ``-1``, the sign of rotor ``i``'s reaction torque ``c f_i`` about ``e3``
      (default Lee's ``(-1, 1, -1, 1)``). The allocation is then
      ``A = [[1, ...], [-r_y,i], [r_x,i], [c s_i]]``.
    - ``k_e``: the constraint gain, ``>= 0``.
    - ``f_max``: ``None`` (default) for no rotor limits, so any ``(f, M)`` is applied, negative
      thrust included; or a positive per-rotor limit, so each rotor gives
      ``f_min <= f_i <= f_max``; ``f_min``: ``0 <= f_min < f_max`` (0), used only with
      ``f_max``.
    - ``saturation``: with rotor limits, ``"clip"`` (default) clips each rotor thrust to
      ``[f_min, f_max]``; ``"yaw_first"`` keeps the collective thrust and roll/pitch torque and
      gives up yaw torque first: it scales the yaw torque by the largest ``s`` in ``[0, 1]``
      that keeps every rotor in ``[f_min, f_max]``, and clips only what is still out of range.
    - ``position_bound``: ``> 0`` in m (100), how far from its reference the vehicle may be
      before a run counts as lost: past it the run ends ``diverged``
      ([``state_margin``][ambient.quadrotor.Quadrotor.state_margin]), never ``success``.

    **Raises:** [``ArgumentError``][ambient.ArgumentError] naming a bad parameter
    ([``ArgumentTypeError``][ambient.ArgumentTypeError] for a boolean or a non-number);
    [``GainConditionError``][ambient.GainConditionError] for an inertia that is not symmetric
    positive definite; [``ShapeError``][ambient.ShapeError] for rotor positions or directions of
    another shape.
    """

    mass: jax.Array
    inertia: jax.Array
    gravity: jax.Array
    arm: jax.Array
    c_tau_f: jax.Array
    rotor_positions: jax.Array
    rotor_directions: jax.Array
    k_e: jax.Array
    # Arrays, not static flags, so runs with and without limits share one compilation:
    # [f_min, f_max] = [-inf, inf] without limits, [f_min, f_max] (f_min 0 by default) with them.
    rotor_limits: jax.Array
    f_min: jax.Array
    f_max: jax.Array
    position_bound: jax.Array
    yaw_first: jax.Array
    # Derived from the parameters above (prepare), once a run: an unrolled solve in every
    # stage of every step was most of a quadrotor loop's compilation (the hover LQR's RK4
    # chunk: 6.6 s against 2.4 s).
    allocation_inverse: jax.Array
    inertia_inverse: jax.Array
    state_dim: int = eqx.field(static=True)
    input_dim: int = eqx.field(static=True)

    def __init__(
        self,
        mass: float = LEE_MASS,
        inertia=None,
        *,
        gravity: float = GRAVITY,
        arm: float | None = None,
        c_tau_f: float = LEE_C_TAU_F,
        rotor_positions=None,
        rotor_directions=None,
        k_e: float = 1.0,
        f_max: float | None = None,
        f_min: float = 0.0,
        position_bound: float = 100.0,
        saturation: str = "clip",
    ):
        inertia = LEE_INERTIA if inertia is None else inertia
        inertia = concrete_matrix("inertia", inertia, (3, 3))
        check_symmetric_positive_definite("inertia", inertia)
        g = positive_number("gravity", gravity, allow_zero=True, what="a finite number >= 0")
        self.mass = jnp.asarray(positive_number("mass", mass))
        self.inertia = jnp.asarray(inertia)
        self.gravity = jnp.asarray(g)
        c = positive_number("c_tau_f", c_tau_f)
        positions, directions, d, A = _rotor_geometry(arm, rotor_positions, rotor_directions, c)
        self.arm = jnp.asarray(d)
        self.c_tau_f = jnp.asarray(c)
        self.rotor_positions = jnp.asarray(positions)
        self.rotor_directions = jnp.asarray(directions)
        self.k_e = check_gain(k_e)
        self.rotor_limits, self.f_min, self.f_max = _rotor_limits(f_min, f_max)
        self.position_bound = jnp.asarray(positive_number("position_bound", position_bound))
        if saturation not in ("clip", "yaw_first"):
            raise ArgumentError(f"saturation must be 'clip' or 'yaw_first', got {saturation!r}.")
        self.yaw_first = jnp.asarray(saturation == "yaw_first")
        self.allocation_inverse, self.inertia_inverse = _inverses(A, self.inertia)
        self.state_dim, self.input_dim = 18, 4

    def prepare(self) -> Quadrotor:
        """This vehicle with ``allocation_inverse`` and ``inertia_inverse`` derived anew from
        [``allocation``][ambient.quadrotor.Quadrotor.allocation] and ``inertia`` (the contract's
        [``prepare``][ambient.AbstractSystem.prepare]): a traced or replaced parameter
        reaches the dynamics, and its derivative reaches ``jax.grad``."""
        inverses = _inverses(self.allocation(), self.inertia)
        return eqx.tree_at(lambda q: (q.allocation_inverse, q.inertia_inverse), self, inverses)

    # -- the manifold: the rigid body's SO(3) part ---------------------------------------
    @property
    def layout(self) -> StateLayout:
        return LAYOUT

    @property
    def manifold(self) -> SO3Constraint:
        """The rigid body's SO(3) part on ``R``
        ([``SO3Constraint``][ambient.SO3Constraint]): ``f = R^T R - I``, ``S = k_e/2 I``, so
        ``-grad V = -k_e R (R^T R - I)`` in the ``R`` block."""
        return SO3Constraint(self.k_e, _R_START)

    def metrics(self, x, x_ref) -> dict[str, jax.Array]:
        """Errors of ``x`` against ``x_ref``: ``err_x = |x - x_ref|``, ``err_v``,
        ``err_R = |e_R|`` with Lee's ``e_R = vee(R_ref^T R - R^T R_ref) / 2`` (``= sin`` of the
        attitude angle, so 0 at 180 degrees too), ``angle_R`` (the geodesic angle, rad),
        ``err_Omega`` and the drift ``||R^T R - I||``.

        ``angle_R`` is the formula's value ``atan2(|vee(A)|, (tr A - 1) / 2)``, ``A = R_ref^T R``
        ([``so3.geodesic_distance``][ambient.so3.geodesic_distance] with ``tol=None``), defined
        for every ``R``, not only rotations: a state that has drifted off SO(3) (``k_e = 0``,
        fixed steps) is measured, not NaN. For ``R`` at drift ``d = ||R^T R - I||`` (with
        ``det R > 0``) it is within ``arcsin(min(1, sqrt(5) d / 2))`` of the angle to the
        nearest rotation (the polar factor of ``R``): with ``R = Q P``, ``||P - I|| <= d``, and
        the trace and ``vee`` move the point ``(sin, cos)`` of that angle by at most
        ``sqrt(3/4 + 1/2) d``."""
        p, v, R, Omega = unpack_state(x)
        p0, v0, R0, Omega0 = unpack_state(x_ref)
        return {
            "err_x": safe_norm(p - p0),
            "err_v": safe_norm(v - v0),
            "err_R": safe_norm(attitude_error(R, R0)),
            "angle_R": so3.geodesic_distance(R0, R, tol=None),
            "err_Omega": safe_norm(Omega - Omega0),
            "drift": so3.orthogonality_error(R),
        }

    def input_metrics(self, x, u) -> dict[str, jax.Array]:
        """Of the commanded rotor thrusts ``A^-1 u`` (before any limits): ``rotor_max``, the
        largest, and ``rotor_below_zero = max(0, -min_i f_i)``, how far the smallest goes
        below zero; and ``thrust``, the total thrust applied. A batch keeps the peak of each
        over time."""
        f = self.rotor_thrusts(u)
        return {
            "rotor_max": jnp.max(f),
            "rotor_below_zero": jnp.maximum(0.0, -jnp.min(f)),
            "thrust": self.applied_input(u)[0],
        }

    def input_excess(self, x, u) -> jax.Array:
        """How far the commanded rotor thrusts ``A^-1 u`` go beyond ``[f_min, f_max]``, in
        units of ``f_max - f_min`` (``(7.5 f_max - f_max) / f_max = 6.5`` for a command of
        ``7.5 f_max`` with ``f_min = 0``): ``0`` within them, and without rotor limits."""
        f = self.rotor_thrusts(check_shape("u", u, (4,)))
        over = jnp.maximum(jnp.max(f - self.f_max), jnp.max(self.f_min - f))
        span = jnp.where(self.rotor_limits, self.f_max - self.f_min, 1.0)
        return jnp.where(self.rotor_limits, jnp.maximum(over, 0.0) / span, 0.0)

    def state_margin(self, x, x_ref) -> jax.Array:
        """``position_bound - |x - x_ref|`` (m): a vehicle farther than ``position_bound``
        from its reference (fallen, flown off) has left the declared bounds."""
        return self.position_bound - safe_norm(unpack_state(x)[0] - unpack_state(x_ref)[0])

    # -- rotors ---------------------------------------------------------------------------
    def allocation(self) -> jax.Array:
        """``A`` with ``(f, M) = A (f_1, ..., f_4)``, shape ``(4, 4)``: rows ``1``, ``-r_y,i``,
        ``r_x,i`` and ``c s_i`` (rotor ``i`` at ``r_i``, thrust ``f_i`` along ``-e3``, reaction
        torque sign ``s_i``); [``allocation_matrix``][ambient.quadrotor.allocation_matrix] for
        Lee's layout."""
        r = self.rotor_positions
        # 0 - r_y, not -r_y: Lee's layout gives +0.0 where allocation_matrix has 0.
        return jnp.stack(
            [jnp.ones(4), 0.0 - r[:, 1], r[:, 0], self.c_tau_f * self.rotor_directions]
        )

    def rotor_thrusts(self, u) -> jax.Array:
        """The rotor thrusts ``A^-1 (f, M)`` that produce the input ``u``, shape ``(4,)``
        (``A^-1``: ``allocation_inverse``, computed when the model is built)."""
        return self.allocation_inverse @ check_shape("u", u, (4,))

    def applied_rotor_thrusts(self, u) -> jax.Array:
        """The rotor thrusts delivered for input ``u``:
        [``rotor_thrusts``][ambient.quadrotor.Quadrotor.rotor_thrusts], clipped to ``[f_min, f_max]``
        with rotor limits, after giving up yaw torque first with ``saturation="yaw_first"``.
        Shape ``(4,)``."""
        u = check_shape("u", u, (4,))
        full = self.rotor_thrusts(u)
        base = self.rotor_thrusts(u.at[3].set(0.0))  # (f, M1, M2) alone
        yaw = full - base  # what the yaw torque adds to each rotor
        # Largest s in [0, 1] with f_min <= base + s yaw <= f_max on every rotor.
        room = jnp.where(yaw > 0, self.f_max - base, self.f_min - base)
        # An infinite room (no limit on that side) is an infinite ratio; dividing it would
        # give the same value but a nan derivative (-room / yaw^2 = inf times a zero
        # cotangent), which reaches every gradient through the where on rotor_limits.
        bounded = (yaw != 0) & jnp.isfinite(room)
        ratio = jnp.where(
            bounded, jnp.where(bounded, room, 0.0) / jnp.where(bounded, yaw, 1.0), jnp.inf
        )
        s = jnp.clip(jnp.min(ratio), 0.0, 1.0)
        kept = jnp.where(self.yaw_first, base + s * yaw, full)
        return jnp.clip(kept, self.f_min, self.f_max)

    def applied_input(self, u) -> jax.Array:
        """``(f, M)`` that acts on the body, shape ``(4,)``: ``u`` itself without rotor limits,
        ``A clip(A^-1 u, f_min, f_max)`` with them."""
        u = check_shape("u", u, (4,))
        # Without limits u itself, not A A^-1 u, so the model is Lee's to the last bit.
        return jnp.where(self.rotor_limits, self.allocation() @ self.applied_rotor_thrusts(u), u)

    def hover_input(self) -> jax.Array:
        """``(m g, 0, 0, 0)``: the input that holds a hover at ``R = I``."""
        return jnp.concatenate([(self.mass * self.gravity)[None], jnp.zeros(3)])

    def specific_force(self, x, u) -> jax.Array:
        """What an accelerometer on the body reads: ``R^T (dv/dt - g e3) = -(f / m) e3`` with
        ``f`` the thrust applied for input ``u`` (shape ``(4,)``), shape ``(3,)`` (body frame).
        It is along the thrust axis whatever the attitude, so it says nothing of the gravity
        direction; ``x`` (shape ``(18,)``) does not enter it."""
        f = self.applied_input(u)[0]
        return -(f / self.mass) * jnp.asarray(E3)

    # -- dynamics -------------------------------------------------------------------------
    def dynamics(self, x, u) -> jax.Array:
        """Lee's equations of motion without the constraint term, shape ``(18,)``."""
        p, v, R, Omega = unpack_state(x)
        u = self.applied_input(u)
        f, M = u[0], u[1:]
        J = self.inertia
        e3 = jnp.asarray(E3)
        dv = self.gravity * e3 - (f / self.mass) * (R @ e3)
        dOmega = self.inertia_inverse @ (M - jnp.cross(Omega, J @ Omega))
        return jnp.concatenate([v, dv, (R @ so3.hat(Omega)).reshape(9), dOmega])


@jax.jit
def _inverses(A, J) -> tuple[jax.Array, jax.Array]:
    """``(A^-1, J^-1)`` of the allocation (``(4, 4)``) and the inertia (``(3, 3)``, SPD),
    written out in JAX operations (``_linalg``): no LAPACK call, so a batch of drawn vehicles
    cannot reach XLA:CPU's batched-solve hang."""
    eye = jnp.eye(4, dtype=A.dtype)
    A_inv = jax.vmap(lambda e: _linalg.solve(A, e), out_axes=1)(eye)
    return A_inv, _linalg.spd_solve(J, jnp.eye(3, dtype=J.dtype))


def _rotor_geometry(arm, rotor_positions, rotor_directions, c_tau_f: float = LEE_C_TAU_F):
    """Checked rotor positions (shape ``(4, 3)``), reaction-torque signs (``(4,)``), the
    arm (their mean distance from the ``e3`` axis) and the allocation ``A`` (``(4, 4)``) for
    [``Quadrotor``][ambient.quadrotor.Quadrotor]'s ``arm``, ``rotor_positions`` and
    ``rotor_directions``; Lee's layout when both ``arm`` and ``rotor_positions`` are ``None``.

    **Raises:** [``ArgumentError``][ambient.ArgumentError] for both ``arm`` and
    ``rotor_positions``, a direction other than ``+-1``, or a layout whose allocation is
    singular (rotors on one line, say); [``ShapeError``][ambient.ShapeError] for other shapes.
    """
    if rotor_positions is None:
        d = positive_number("arm", LEE_ARM if arm is None else arm)
        positions = d * LEE_ROTOR_UNITS
    else:
        if arm is not None:
            raise ArgumentError(
                f"give arm (Lee's '+' layout) or rotor_positions, not both; got arm={arm!r}."
            )
        positions = concrete_matrix("rotor_positions", rotor_positions, (4, 3))
        d = float(np.mean(np.hypot(positions[:, 0], positions[:, 1])))
    if rotor_directions is None:
        directions = LEE_ROTOR_DIRECTIONS.copy()
    else:
        directions = concrete_matrix("rotor_directions", rotor_directions, (4,))
        if not np.all(np.abs(directions) == 1.0):
            raise ArgumentError(
                f"rotor_directions must be +1 or -1 each (the sign of each rotor's reaction "
                f"torque about e3), got {directions.tolist()}."
            )
    A = np.stack([np.ones(4), -positions[:, 1], positions[:, 0], c_tau_f * directions])
    sv = np.linalg.svd(A, compute_uv=False)
    if not sv[-1] > 1e-9 * sv[0]:
        raise ArgumentError(
            f"the rotor layout {positions.tolist()} with directions {directions.tolist()} "
            f"gives a singular allocation (singular values {sv.tolist()}): four rotors must "
            "reach the thrust and all three torques; place them around the centre of mass "
            "with alternating directions."
        )
    return positions, directions, d, A


def _rotor_limits(f_min, f_max) -> tuple[jax.Array, jax.Array, jax.Array]:
    # Arrays, not static flags: [-inf, inf] without limits, [f_min, f_max] with them.
    if f_max is None:
        return jnp.asarray(False), jnp.asarray(-np.inf), jnp.asarray(np.inf)
    hi = positive_number("f_max", f_max)
    lo = positive_number("f_min", f_min, allow_zero=True, what="a number >= 0")
    if not lo < hi:
        raise ArgumentError(f"f_min must be below f_max, got f_min={f_min!r}, f_max={f_max!r}.")
    return jnp.asarray(True), jnp.asarray(lo), jnp.asarray(hi)


def attitude_error(R, R_c) -> jax.Array:
    """Lee's attitude error ``e_R = vee(R_c^T R - R^T R_c) / 2``, shape ``(3,)``."""
    return 0.5 * so3.vee(R_c.T @ R - R.T @ R_c)


def hover_state(position=(0.0, 0.0, 0.0), yaw: float = 0.0) -> jax.Array:
    """The hover state ``(position, 0, R_z(yaw), 0)``, shape ``(18,)``; ``R_z(yaw)`` turns
    ``e1`` by ``yaw`` radians about ``e3``.

    **Raises:** [``ShapeError``][ambient.ShapeError] for ``position`` not ``(3,)`` or ``yaw``
    not a scalar; [``ArgumentTypeError``][ambient.ArgumentTypeError] for non-numbers."""
    check_shape("position", position, (3,))
    check_shape("yaw", yaw, ())
    c, s = (
        jnp.cos(jnp.asarray(yaw, dtype=jnp.float64)),
        jnp.sin(jnp.asarray(yaw, dtype=jnp.float64)),
    )
    R = jnp.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return pack_state(jnp.asarray(position, dtype=jnp.float64), jnp.zeros(3), R, jnp.zeros(3))
