"""The PyPI package ``rotorpy`` (a multirotor simulator with motor dynamics, rotor drag and
aerodynamics, none of which ambient's quadrotor model has), as a plant for ambient's
quadrotor designs and as a source of vehicles and trajectories.

``rotorpy`` is optional (``pip install "ambient-control[rotorpy]"``); it is imported only
when a function here that needs it is called. Its single-vehicle path is NumPy and SciPy, one
step at a time, so a flight here is one Python loop on NumPy arrays.

**The conversions** (read from ``rotorpy`` 3.0's source):

- **Frames.** ``rotorpy``'s world and body frames both have ``z`` up, thrust along ``+b3``
  and gravity along ``-z``; Lee's (ambient's quadrotor) have ``e3`` down, thrust along
  ``-R e3`` and gravity along ``+e3``. The conversion is the rotation by pi about ``x``,
  ``P = diag(1, -1, -1)`` (``P = P^T = P^-1``, ``det P = 1``), applied to world and body
  alike: ``x = P x_r``, ``v = P v_r``, ``R = P R_r P``, ``Omega = P omega_r``, torque
  ``M = P M_r``, inertia ``J = P J_r P`` (``Ixy`` and ``Ixz`` change sign), rotor positions
  ``r_i = P r_i,r``. The thrust ``f >= 0`` is the same number in both. Because ``P`` is a
  rotation, ``P (a x b) = P a x P b`` and the equations of motion map onto each other term
  by term. A heading ``(cos psi, sin psi, 0)`` in ``rotorpy``'s world is
  ``(cos psi, -sin psi, 0)`` in Lee's.
- **Quaternions.** ``rotorpy``'s ``q`` is ``[x, y, z, w]`` (scalar last, SciPy's
  ``Rotation.from_quat`` order), mapping body to world as ``R_r``.
- **Rotors.** Rotor ``i`` gives thrust ``k_eta w_i^2`` along ``+b3`` and reaction torque
  ``d_i k_m w_i^2`` about ``+b3`` (``d_i = rotor_directions[i]``), so about Lee's ``e3`` it
  is ``c s_i f_i`` with ``c = k_m / k_eta`` and ``s_i = -d_i``. Motor speeds clip to
  ``[rotor_speed_min, rotor_speed_max]``: thrusts to ``[k_eta w_min^2, k_eta w_max^2]``.
  A thrust becomes a speed as ``rotorpy``'s own controller does it:
  ``sign(f_i) sqrt(|f_i| / k_eta)``.
- **Trajectories.** A ``rotorpy`` trajectory's ``update(t)`` gives the flat outputs ``x``
  and its first four derivatives, ``yaw``, ``yaw_dot`` (and ``yaw_ddot`` in 3.0). Ambient's
  [``FlatReference``][ambient.quadrotor.FlatReference] differentiates its position and
  heading functions by autodiff, so they are rebuilt as piecewise polynomials that match
  every sampled derivative at knots every 0.1 s: degree 9 for the position (``C^4``),
  degree 5 (or 3 without ``yaw_ddot``) for the yaw. Sampled derivatives that are not each
  other's derivatives are refused: ``rotorpy`` 3.0's ``ThreeDCircularTraj`` gives the jerk
  of its ``z = r sin(w t)`` with the wrong sign, so only its level circles pass.
- **The loop.** [``fly``][] runs ``rotorpy``'s own simulation loop (``rotorpy.simulate``):
  at ``t_k = t_{k-1} + 1/sim_rate`` the wind is updated, the vehicle steps with the
  previous command held, the trajectory and then the controller are evaluated at the new
  state; it stops at ``t_final`` or on ``rotorpy``'s safety exits (a speed component above
  20 m/s, a rate above 100 rad/s). It leaves out the motion-capture, IMU and estimator
  models, which feed nothing back unless a controller reads them.
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Mapping, Sequence
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._core.controller import AbstractController, sample_period
from .._errors import (
    ArgumentError,
    ArgumentTypeError,
    NonFiniteError,
    ReferenceTrajectoryError,
    ShapeError,
)
from .._simulation.status import Status
from .._validate import concrete_matrix, positive_number, require
from ..quadrotor._model import GRAVITY, Quadrotor, pack_state, unpack_state
from ..quadrotor._reference import FlatReference

#: ``diag(1, -1, -1)``: ``rotorpy``'s z-up world and body frames to Lee's z-down ones (and
#: back: ``P`` is its own inverse).
P = np.diag([1.0, -1.0, -1.0])

#: The ``quad_params`` keys [``quadrotor_from_rotorpy``][] reads.
PARAM_KEYS = (
    "mass",
    "Ixx",
    "Iyy",
    "Izz",
    "Ixy",
    "Ixz",
    "Iyz",
    "num_rotors",
    "rotor_pos",
    "rotor_directions",
    "k_eta",
    "k_m",
    "rotor_speed_min",
    "rotor_speed_max",
)
_STATE_KEYS = ("x", "v", "q", "w")
_FLAT_KEYS = ("x", "x_dot", "x_ddot", "x_dddot", "x_ddddot", "yaw", "yaw_dot")


def require_rotorpy() -> Any:
    """The ``rotorpy`` module; [``MissingDependencyError``][ambient.MissingDependencyError]
    naming the extra when it is not installed."""
    return require("rotorpy", "rotorpy", by="ambient.interop.rotorpy", name="the rotorpy package")


# -- vehicles -----------------------------------------------------------------------------
def _param(quad_params: Mapping, key: str):
    if not isinstance(quad_params, Mapping):
        raise ArgumentTypeError(
            f"quad_params must be a rotorpy parameter dict (rotorpy.vehicles.*_params."
            f"quad_params), got {type(quad_params).__name__}."
        )
    if key not in quad_params:
        raise ArgumentError(
            f"quad_params has no {key!r}; a rotorpy vehicle's dict has {list(PARAM_KEYS)}."
        )
    return quad_params[key]


def rotorpy_inertia(quad_params: Mapping) -> np.ndarray:
    """The full inertia ``J_r`` in ``rotorpy``'s body frame from ``Ixx ... Iyz``, shape
    ``(3, 3)``."""
    I = {k: positive_number(k, _param(quad_params, k), allow_zero=True, what="a finite number")
         if k in ("Ixx", "Iyy", "Izz") else float(_param(quad_params, k))
         for k in ("Ixx", "Iyy", "Izz", "Ixy", "Ixz", "Iyz")}  # fmt: skip
    J = np.array(
        [
            [I["Ixx"], I["Ixy"], I["Ixz"]],
            [I["Ixy"], I["Iyy"], I["Iyz"]],
            [I["Ixz"], I["Iyz"], I["Izz"]],
        ]
    )
    return concrete_matrix("the inertia Ixx..Iyz", J, (3, 3))


def rotorpy_rotor_positions(quad_params: Mapping) -> np.ndarray:
    """The rotor positions in ``rotorpy``'s body frame, in the order of ``rotor_pos``, shape
    ``(4, 3)``.

    **Raises:** [``ArgumentError``][ambient.ArgumentError] unless there are four rotors
    (ambient's input ``(f, M)`` has four entries, so its allocation is square);
    [``ShapeError``][ambient.ShapeError] for a position that is not shape ``(3,)``."""
    n = _param(quad_params, "num_rotors")
    pos = _param(quad_params, "rotor_pos")
    if not isinstance(pos, Mapping):
        raise ArgumentTypeError(
            f"quad_params['rotor_pos'] must be a dict of rotor positions, got {type(pos).__name__}."
        )
    if n != 4 or len(pos) != 4:
        raise ArgumentError(
            f"ambient's quadrotor has four rotors; quad_params has num_rotors={n!r} and "
            f"{len(pos)} rotor positions."
        )
    return np.stack([concrete_matrix(f"rotor_pos[{k!r}]", r, (3,)) for k, r in pos.items()])


def quadrotor_from_rotorpy(
    quad_params: Mapping,
    *,
    rotor_limits: bool = True,
    k_e: float = 1.0,
    saturation: str = "clip",
    position_bound: float = 100.0,
) -> Quadrotor:
    """An ambient [``Quadrotor``][ambient.quadrotor.Quadrotor] (Lee's frame) for a
    ``rotorpy`` vehicle (module docstring for the conversions).

    **Arguments:** ``quad_params``, a ``rotorpy`` parameter dict (e.g.
    ``rotorpy.vehicles.crazyflie_params.quad_params``); ``rotor_limits``: with them (default)
    each rotor thrust lies in ``[k_eta w_min^2, k_eta w_max^2]``; ``k_e``, ``saturation``,
    ``position_bound``: as for [``Quadrotor``][ambient.quadrotor.Quadrotor].

    **Returns:** a ``Quadrotor`` with ``rotorpy``'s mass, ``J = P J_r P``, rotor positions
    ``P r_i``, reaction-torque signs ``-rotor_directions``, ``c_tau_f = k_m / k_eta``, gravity
    9.81 (``rotorpy``'s) and the rotor limits. Frame drag, rotor drag, motor lag and the
    rest of ``rotorpy``'s aerodynamics have no counterpart in it.

    **Raises:** [``ArgumentError``][ambient.ArgumentError] naming a missing key or a bad
    value (not four rotors, ``rotor_speed_max <= rotor_speed_min``, a singular layout);
    [``ArgumentTypeError``][ambient.ArgumentTypeError] for a ``quad_params`` that is no dict;
    [``GainConditionError``][ambient.GainConditionError] for an inertia that is not positive
    definite.
    """
    mass = positive_number("quad_params['mass']", _param(quad_params, "mass"))
    J = P @ rotorpy_inertia(quad_params) @ P
    positions = rotorpy_rotor_positions(quad_params) @ P
    directions = -concrete_matrix(
        "quad_params['rotor_directions']", _param(quad_params, "rotor_directions"), (4,)
    )
    k_eta = positive_number("quad_params['k_eta']", _param(quad_params, "k_eta"))
    k_m = positive_number("quad_params['k_m']", _param(quad_params, "k_m"))
    w_min, w_max = _speed_limits(quad_params)
    return Quadrotor(
        mass,
        J,
        gravity=GRAVITY,
        c_tau_f=k_m / k_eta,
        rotor_positions=positions,
        rotor_directions=directions,
        k_e=k_e,
        f_max=k_eta * w_max**2 if rotor_limits else None,
        f_min=k_eta * w_min**2,
        saturation=saturation,
        position_bound=position_bound,
    )


def _speed_limits(quad_params: Mapping) -> tuple[float, float]:
    lo = positive_number(
        "quad_params['rotor_speed_min']",
        _param(quad_params, "rotor_speed_min"),
        allow_zero=True,
        what="a number >= 0",
    )
    hi = positive_number("quad_params['rotor_speed_max']", _param(quad_params, "rotor_speed_max"))
    if not lo < hi:
        raise ArgumentError(
            f"quad_params['rotor_speed_min'] = {lo!r} must be below rotor_speed_max = {hi!r}."
        )
    return lo, hi


# -- states and commands ------------------------------------------------------------------
def _vec(name: str, value, n: int) -> np.ndarray:
    return concrete_matrix(name, np.asarray(value, dtype=np.float64), (n,))


def state_from_rotorpy(state: Mapping) -> np.ndarray:
    """A ``rotorpy`` state dict (``x``, ``v``, ``q`` as ``[x, y, z, w]``, ``w``) as an ambient
    quadrotor state in Lee's frame, shape ``(18,)``: ``(P x, P v, P R_r P, P omega)``.

    **Raises:** [``ArgumentError``][ambient.ArgumentError] for a missing key or a quaternion
    of zero norm; [``ShapeError``][ambient.ShapeError] for a wrong shape."""
    from scipy.spatial.transform import Rotation

    if not isinstance(state, Mapping) or not all(k in state for k in _STATE_KEYS):
        have = list(state) if isinstance(state, Mapping) else type(state).__name__
        raise ArgumentError(
            f"a rotorpy state is a dict with keys {list(_STATE_KEYS)}, got {have}."
        )
    x, v, w = (_vec(f"state[{k!r}]", state[k], 3) for k in ("x", "v", "w"))
    q = _vec("state['q']", state["q"], 4)
    if not np.linalg.norm(q) > 0:
        raise ArgumentError("state['q'] must be a nonzero quaternion [x, y, z, w], got zeros.")
    R = Rotation.from_quat(q).as_matrix()
    return np.asarray(pack_state(P @ x, P @ v, P @ R @ P, P @ w))


def state_to_rotorpy(x, rotor_speeds=None, wind=None) -> dict[str, np.ndarray]:
    """An ambient quadrotor state (Lee's frame, shape ``(18,)``) as a ``rotorpy`` state dict:
    ``x``, ``v``, ``q`` (``[x, y, z, w]``), ``w``, ``wind`` (default zero) and
    ``rotor_speeds`` (default zero), the inverse of [``state_from_rotorpy``][]."""
    from scipy.spatial.transform import Rotation

    p, v, R, Omega = (np.asarray(a) for a in unpack_state(jnp.asarray(x)))
    return {
        "x": P @ p,
        "v": P @ v,
        "q": Rotation.from_matrix(P @ R @ P).as_quat(),
        "w": P @ Omega,
        "wind": np.zeros(3) if wind is None else _vec("wind", wind, 3),
        "rotor_speeds": np.zeros(4)
        if rotor_speeds is None
        else _vec("rotor_speeds", rotor_speeds, 4),
    }


def input_from_rotorpy(command: Mapping) -> np.ndarray:
    """A ``rotorpy`` command dict's ``cmd_thrust`` and ``cmd_moment`` (body ``z`` up) as
    ambient's input ``u = (f, P M_r)`` in Lee's frame, shape ``(4,)``."""
    if not isinstance(command, Mapping) or not {"cmd_thrust", "cmd_moment"} <= set(command):
        raise ArgumentError(
            "a rotorpy command must be a dict with 'cmd_thrust' and 'cmd_moment', got "
            f"{list(command) if isinstance(command, Mapping) else type(command).__name__}."
        )
    f = float(np.asarray(command["cmd_thrust"]).reshape(()))
    M = _vec("command['cmd_moment']", command["cmd_moment"], 3)
    return np.concatenate([[f], P @ M])


@eqx.filter_jit
def _law(controller: AbstractController, t, x, z):
    # One compilation per controller structure (its arrays are arguments, not constants).
    u = controller(t, x, z)
    x_ref, _ = controller.reference(t)
    return u, x_ref, controller.state_rate(t, x, z)


class RotorpyController:
    """An ambient controller (designed in Lee's frame) as a ``rotorpy`` controller: its
    ``update(t, state, flat_output)`` returns the dict ``rotorpy``'s ``SE3Control.update``
    returns, so ``rotorpy.environments.Environment`` and [``fly``][] can fly it.

    **Arguments:** ``controller``, an ambient controller of a
    [``Quadrotor``][ambient.quadrotor.Quadrotor] state (``u = (f, M)``, shape ``(4,)``);
    ``quad_params``, the ``rotorpy`` vehicle it commands (for the allocation and ``k_eta``).
    The flat output ``rotorpy`` passes is not read: the controller tracks its own reference
    (build it with [``reference_from_rotorpy``][] from the same trajectory). A controller
    with internal state ``z`` has ``dz/dt = state_rate`` integrated by forward Euler between
    calls (exact for piecewise-constant rates).

    **Returns** (of ``update``): ``cmd_thrust`` (N) and ``cmd_moment`` (``P M``, N m, body
    ``z`` up), ``cmd_motor_thrusts`` (``A_r^-1 (f, M_r)``, N) and ``cmd_motor_speeds``
    (``sign(f_i) sqrt(|f_i| / k_eta)``, rad/s, before ``rotorpy`` clips them), and from the
    controller's reference state ``cmd_q`` (``[x, y, z, w]`` of ``P R_ref P``), ``cmd_w``
    (``P Omega_ref``), ``cmd_v`` (``P v_ref``), for ``rotorpy``'s higher control
    abstractions (whose own low-level loops then replace the ambient law's attitude loop).

    **Raises:** [``ArgumentTypeError``][ambient.ArgumentTypeError] for a controller that is
    not an ambient controller, or a sampled-data one (its discrete updates would need the
    sample clock, which ``rotorpy`` does not give).
    """

    def __init__(self, controller: AbstractController, quad_params: Mapping):
        if not isinstance(controller, AbstractController):
            raise ArgumentTypeError(
                f"controller must be an ambient.AbstractController, got {type(controller).__name__}."
            )
        if sample_period(controller) is not None:
            raise ArgumentTypeError(
                "a sampled-data controller cannot be wrapped for rotorpy: its discrete "
                "updates need the sample clock; wrap a continuous-time controller."
            )
        self.controller = controller
        self.quadrotor = quadrotor_from_rotorpy(quad_params)
        self.k_eta = float(_param(quad_params, "k_eta"))
        A = np.asarray(self.quadrotor.allocation())
        self._thrusts_of = np.linalg.inv(A)  # (f, M) in Lee's frame -> rotor thrusts
        self._z = np.asarray(controller.init_state())
        self._last: tuple[float, np.ndarray] | None = None

    def reset(self) -> None:
        """Forget the controller state: the next ``update`` starts from ``init_state()``."""
        self._z = np.asarray(self.controller.init_state())
        self._last = None

    def input(self, t: float, x) -> np.ndarray:
        """The ambient input ``u = (f, M)`` (Lee's frame, shape ``(4,)``) at time ``t`` and
        ambient state ``x`` (shape ``(18,)``), advancing the controller state."""
        return self._step(float(t), np.asarray(x, dtype=np.float64))[0]

    def _step(self, t: float, x: np.ndarray):
        # Times as arrays: filter_jit would compile again for every Python float.
        if self._last is not None and self._z.size:
            t0, x0 = self._last
            rate = np.asarray(_law(self.controller, jnp.asarray(t0), x0, self._z)[2])
            self._z = self._z + (t - t0) * rate
        u, x_ref, _ = _law(self.controller, jnp.asarray(t), x, self._z)
        self._last = (t, x)
        return np.asarray(u), np.asarray(x_ref)

    def update(self, t, state: Mapping, flat_output: Mapping | None = None) -> dict[str, Any]:
        """The command dict at time ``t`` (s) for the ``rotorpy`` state dict ``state``
        (class docstring)."""
        from scipy.spatial.transform import Rotation

        u, x_ref = self._step(float(t), state_from_rotorpy(state))
        thrusts = self._thrusts_of @ u
        _, v_ref, R_ref, W_ref = (np.asarray(a) for a in unpack_state(jnp.asarray(x_ref)))
        return {
            "cmd_motor_speeds": np.sign(thrusts) * np.sqrt(np.abs(thrusts) / self.k_eta),
            "cmd_motor_thrusts": thrusts,
            "cmd_thrust": float(u[0]),
            "cmd_moment": P @ u[1:],
            "cmd_q": Rotation.from_matrix(P @ R_ref @ P).as_quat(),
            "cmd_w": P @ W_ref,
            "cmd_v": P @ v_ref,
        }


# -- trajectories -------------------------------------------------------------------------
class PiecewisePolynomial(eqx.Module):
    """``y(t) = sum_a c[a, i] binom(k-1, a) u^a (1 - u)^(k-1-a)`` with
    ``u = (t - t_i) / (t_{i+1} - t_i)`` on ``[t_i, t_{i+1}]``: Bernstein pieces (SciPy's
    ``BPoly`` layout), evaluated by de Casteljau's algorithm, which stays accurate under
    repeated autodiff where a power basis in ``t - t_i`` loses everything to cancellation.
    Outside ``[t_0, t_m]`` the end pieces extend. A JAX function of a scalar ``t`` returning
    shape ``(d,)``.

    **Arguments:** ``breaks``, shape ``(m + 1,)``, increasing; ``coefficients``, shape
    ``(k, m, d)``.
    """

    breaks: jax.Array
    coefficients: jax.Array

    def __init__(self, breaks, coefficients):
        breaks = np.asarray(breaks, dtype=np.float64)
        c = np.asarray(coefficients, dtype=np.float64)
        if breaks.ndim != 1 or c.ndim != 3 or c.shape[1] != breaks.size - 1 or breaks.size < 2:
            raise ShapeError(
                f"breaks must have shape (m + 1,) and coefficients (k, m, d), got "
                f"{breaks.shape} and {c.shape}."
            )
        if not np.all(np.diff(breaks) > 0):
            raise ArgumentError("breaks must increase strictly.")
        self.breaks = jnp.asarray(breaks)
        self.coefficients = jnp.asarray(c)

    def __call__(self, t) -> jax.Array:
        m = self.breaks.shape[0] - 1
        i = jnp.clip(jnp.searchsorted(self.breaks, t, side="right") - 1, 0, m - 1)
        u = (t - self.breaks[i]) / (self.breaks[i + 1] - self.breaks[i])
        b = self.coefficients[:, i, :]
        while b.shape[0] > 1:  # de Casteljau
            b = (1.0 - u) * b[:-1] + u * b[1:]
        return b[0]


def hermite(ts, derivatives) -> PiecewisePolynomial:
    """The piecewise polynomial through samples of a function and its derivatives: on each
    ``[t_i, t_{i+1}]`` the polynomial of degree ``2 r - 1`` that matches the ``r`` given
    values ``y, y', ..., y^(r-1)`` at both ends (SciPy's ``BPoly.from_derivatives``), so it
    is ``C^(r-1)``.

    **Arguments:** ``ts``, shape ``(N,)``, increasing; ``derivatives``, shape ``(N, r, d)``.
    """
    from scipy.interpolate import BPoly

    ts = np.asarray(ts, dtype=np.float64)
    D = np.asarray(derivatives, dtype=np.float64)
    if D.ndim != 3 or D.shape[0] != ts.size:
        raise ShapeError(
            f"derivatives must have shape (N, r, d) with N = {ts.size}, got {D.shape}."
        )
    pieces = [BPoly.from_derivatives(ts, D[:, :, j]).c for j in range(D.shape[2])]
    return PiecewisePolynomial(ts, np.stack(pieces, axis=-1))


class _LeeHeading(eqx.Module):
    yaw: PiecewisePolynomial

    def __call__(self, t) -> jax.Array:
        psi = self.yaw(t)[0]  # rotorpy's yaw about its z up, so -psi about Lee's e3
        return jnp.stack([jnp.cos(psi), -jnp.sin(psi), jnp.zeros_like(psi)])


def sample_flat_outputs(trajectory, ts) -> dict[str, np.ndarray]:
    """``trajectory.update(t)`` at each of ``ts`` (shape ``(N,)``), stacked: ``x`` ...
    ``x_ddddot`` shape ``(N, 3)``, ``yaw``, ``yaw_dot`` (and ``yaw_ddot`` when given) shape
    ``(N,)``, in ``rotorpy``'s frame.

    **Raises:** [``ArgumentTypeError``][ambient.ArgumentTypeError] for an object without
    ``update``; [``ArgumentError``][ambient.ArgumentError] for flat outputs that lack a key;
    [``NonFiniteError``][ambient.NonFiniteError] naming the output and the time of the first
    NaN or infinity."""
    if not callable(getattr(trajectory, "update", None)):
        raise ArgumentTypeError(
            f"trajectory must be a rotorpy trajectory with update(t), got {type(trajectory).__name__}."
        )
    outs = [trajectory.update(float(t)) for t in ts]
    missing = [k for k in _FLAT_KEYS if k not in outs[0]]
    if missing:
        raise ArgumentError(f"the trajectory's flat outputs lack {missing}; got {list(outs[0])}.")
    keys = [*_FLAT_KEYS, *(["yaw_ddot"] if "yaw_ddot" in outs[0] else [])]
    flat = {k: np.array([np.asarray(o[k], dtype=np.float64) for o in outs]) for k in keys}
    for k, v in flat.items():  # NaN passes the derivative check (it compares False)
        bad = np.flatnonzero(~np.all(np.isfinite(v.reshape(len(v), -1)), axis=1))
        if bad.size:
            i = int(bad[0])
            raise NonFiniteError(
                f"the trajectory's flat output {k!r} is not finite at t = {float(ts[i]):.6g} s "
                f"({v[i].tolist()!r}; {bad.size} of {len(v)} samples); a reference needs "
                "finite flat outputs: fix the trajectory, or end t_final before it fails."
            )
    return flat


#: How far (relative) a sampled derivative may be from the increment of the one below it
#: ([``check_derivatives``][]).
DERIVATIVE_TOL = 1e-2


def check_derivatives(ts, derivatives, names, *, tol: float = DERIVATIVE_TOL) -> None:
    """Check that sampled derivatives are each other's derivatives: for each order ``k`` with
    two more above it, the corrected trapezoid rule
    ``y_k(t_+) - y_k(t) = h/2 (y_{k+1}(t) + y_{k+1}(t_+)) - h^2/12 (y_{k+2}(t_+) - y_{k+2}(t))``
    (exact to ``O(h^5)``) must hold on every sample interval to ``tol`` times
    ``h max |y_{k+1}|``.

    **Arguments:** ``ts``, shape ``(N,)``; ``derivatives``, shape ``(N, r, d)``; ``names``,
    the ``r`` names of the orders (for the message).

    **Raises:** [``ReferenceTrajectoryError``][ambient.ReferenceTrajectoryError] naming the
    order, the component and the first time where the samples disagree.
    """
    h = np.diff(ts)[:, None]
    D = np.asarray(derivatives)
    for k in reversed(range(D.shape[1] - 2)):  # from the top: a wrong y_j fails at j - 1 first
        y, dy, ddy = D[:, k], D[:, k + 1], D[:, k + 2]
        res = np.diff(y, axis=0) - 0.5 * h * (dy[1:] + dy[:-1]) + h**2 / 12 * np.diff(ddy, axis=0)
        scale = h * (np.max(np.abs(dy), axis=0) + 1e-12)
        bad = np.argwhere(np.abs(res) > tol * scale)
        if bad.size:
            i, j = (int(v) for v in bad[0])
            raise ReferenceTrajectoryError(
                f"the trajectory's {names[k + 1]!r} and {names[k]!r} disagree (one is not the "
                "other's derivative): "
                f"component {j}, on [{ts[i]:.6g}, {ts[i + 1]:.6g}] s, "
                f"{names[k]} changes by {float(np.diff(y, axis=0)[i, j]):.6g} where "
                f"{names[k + 1]} (and {names[k + 2]}) integrate to "
                f"{float(np.diff(y, axis=0)[i, j] - res[i, j]):.6g}. An ambient flat reference "
                "differentiates the position itself, so it needs flat outputs that agree."
            )


def reference_from_rotorpy(
    trajectory, quadrotor: Quadrotor, t_final: float, *, dt: float = 0.1
) -> FlatReference:
    """A ``rotorpy`` trajectory as an ambient [``FlatReference``][ambient.quadrotor.FlatReference]
    in Lee's frame, for ``quadrotor`` (e.g. from [``quadrotor_from_rotorpy``][]).

    The flat outputs are sampled at the knots ``t = 0, dt, ..., >= t_final`` and rebuilt as
    piecewise polynomials ([``hermite``][]) that match them at every knot: position ``P x_r``
    with its four derivatives (degree 9), yaw with ``yaw_dot`` and ``yaw_ddot`` (degree 5;
    degree 3 without ``yaw_ddot``), heading ``b1_d = (cos psi, -sin psi, 0)``. At the knots
    the reference is ``rotorpy``'s to rounding; between them it is the interpolant (on
    ``rotorpy``'s circle with ``dt = 0.1``: position to 1e-15 m, acceleration to 1e-13 m/s^2,
    snap to 2e-9 m/s^4). The knots are not the simulator's 100 Hz steps: four derivatives of a
    piece of length ``h`` magnify the rounding of the samples by about ``1 / h^4``, which at
    ``h = 0.01`` leaves 1e-5 in the snap and a torque reference that jumps.

    **Raises:** [``ArgumentError``][ambient.ArgumentError] for a bad ``t_final`` or ``dt``,
    what [``sample_flat_outputs``][] raises ([``NonFiniteError``][ambient.NonFiniteError] for
    NaN or infinite flat outputs, before they become a NaN reference), and
    [``ReferenceTrajectoryError``][ambient.ReferenceTrajectoryError] when the sampled
    derivatives disagree with each other ([``check_derivatives``][]).
    """
    t_final = positive_number("t_final", t_final)
    dt = positive_number("dt", dt)
    n = int(np.ceil(t_final / dt - 1e-9))
    ts = dt * np.arange(n + 1)
    flat = sample_flat_outputs(trajectory, ts)
    position = np.stack([flat[k] @ P for k in _FLAT_KEYS[:5]], axis=1)  # (N, 5, 3)
    yaw_keys = ["yaw", "yaw_dot", *(["yaw_ddot"] if "yaw_ddot" in flat else [])]
    yaw = np.stack([flat[k] for k in yaw_keys], axis=1)[:, :, None]
    check_derivatives(ts, position, _FLAT_KEYS[:5])
    check_derivatives(ts, yaw, yaw_keys)
    return FlatReference(hermite(ts, position), _LeeHeading(hermite(ts, yaw)), quadrotor)


# -- the loop -----------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Flight:
    """One flight of [``fly``][]: ``time`` (shape ``(N,)``), ``state``, ``control`` and
    ``flat`` (dicts of arrays with a leading axis of ``N``, as ``rotorpy.simulate`` returns
    them), ``status``, a [``Status``][ambient.Status] of the library's one vocabulary:
    ``"success"`` (ran to ``t_final``), ``"diverged"`` (the vehicle left its bounds: farther
    than ``position_bound`` from the trajectory, or one of ``rotorpy``'s safety exits) or
    ``"non_finite"`` (a command was NaN or infinite), and ``reason``, which exit ended it in
    words (``""`` on success): ``rotorpy``'s ``over_speed`` (a velocity component above
    20 m/s) and ``over_spin`` (a rate above 100 rad/s) are both ``diverged``, told apart here."""

    time: np.ndarray
    state: dict[str, np.ndarray]
    control: dict[str, np.ndarray]
    flat: dict[str, np.ndarray]
    status: Status
    reason: str = ""


def _merge(dicts: Sequence[Mapping]) -> dict[str, np.ndarray]:
    return {k: np.array([d[k] for d in dicts]) for k in dicts[0]}


def _exit(
    state: Mapping, control: Mapping, flat: Mapping, bound: float | None
) -> tuple[Status, str] | None:
    """``(status, reason)`` of the exit a flight takes at this step, ``None`` for none."""
    if not all(np.all(np.isfinite(np.asarray(v, dtype=np.float64))) for v in control.values()):
        return Status.NON_FINITE, "a command was NaN or infinite"
    if bound is not None and not np.linalg.norm(state["x"] - flat["x"]) <= bound:
        return Status.DIVERGED, f"farther than position_bound = {bound:g} m from the trajectory"
    if np.any(np.abs(state["v"]) > 20):  # rotorpy.simulate.safety_exit's thresholds
        return Status.DIVERGED, "over_speed: a velocity component above 20 m/s"
    if np.any(np.abs(state["w"]) > 100):
        return Status.DIVERGED, "over_spin: a body rate above 100 rad/s"
    return None


def fly(
    vehicle,
    controller,
    trajectory,
    t_final: float,
    *,
    wind=None,
    sim_rate: float = 100.0,
    position_bound: float | None = None,
) -> Flight:
    """Fly ``controller`` on ``rotorpy``'s ``vehicle`` along ``trajectory`` with ``rotorpy``'s
    own loop (module docstring): the harness ambient's comparisons use.

    **Arguments:** ``vehicle``, a ``rotorpy.vehicles.multirotor.Multirotor`` (its
    ``initial_state`` is the start); ``controller``, anything with ``rotorpy``'s
    ``update(t, state, flat_output)`` (``SE3Control``, a [``RotorpyController``][]);
    ``trajectory``, a ``rotorpy`` trajectory; ``t_final`` (s); ``wind``, a ``rotorpy`` wind
    profile (default none); ``sim_rate`` (Hz, default 100, as ``Environment``'s);
    ``position_bound`` (m): stop ``"diverged"`` once ``|x - x_d|`` exceeds it (default
    ``None``: only ``rotorpy``'s own exits, so the loop is ``Environment.run``'s).

    **Returns:** a [``Flight``][].
    """
    t_final = positive_number("t_final", t_final)
    dt = 1.0 / positive_number("sim_rate", sim_rate)
    bound = positive_number("position_bound", position_bound, allow_none=True)
    if wind is None:
        require_rotorpy()  # names the extra to install when rotorpy is missing
        from rotorpy.wind.default_winds import NoWind

        wind = NoWind()
    time = [0]
    state = [copy.deepcopy({k: np.array(v) for k, v in vehicle.initial_state.items()})]
    state[0]["wind"] = wind.update(0, state[0]["x"])
    flat = [trajectory.update(time[-1])]
    control = [controller.update(time[-1], state[-1], flat[-1])]
    exit_ = None
    while True:
        exit_ = exit_ or _exit(state[-1], control[-1], flat[-1], bound)
        if exit_ or time[-1] >= t_final:
            break
        time.append(time[-1] + dt)
        state[-1]["wind"] = wind.update(time[-1], state[-1]["x"])
        state.append(vehicle.step(state[-1], control[-1], dt))
        flat.append(trajectory.update(time[-1]))
        control.append(controller.update(time[-1], state[-1], flat[-1]))
    return Flight(
        np.array(time, dtype=float),
        _merge(state),
        _merge(control),
        _merge(flat),
        *((Status.SUCCESS, "") if exit_ is None else exit_),
    )
