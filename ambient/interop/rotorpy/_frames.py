"""Frames, vehicles, states and commands: ``rotorpy``'s z-up conventions to Lee's z-down
ones and back (the conversions of [``ambient.interop.rotorpy``][ambient.interop.rotorpy])."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import jax.numpy as jnp
import numpy as np

from ..._errors import ArgumentError, ArgumentTypeError
from ..._validate import concrete_matrix, positive_number, require
from ...quadrotor._model import GRAVITY, Quadrotor, pack_state, unpack_state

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


def require_rotorpy() -> Any:
    """The ``rotorpy`` module; [``MissingDependencyError``][ambient.MissingDependencyError]
    naming the extra when it is not installed."""
    return require("rotorpy", "rotorpy", by="ambient.interop.rotorpy", name="the rotorpy package")


# -- vehicles -----------------------------------------------------------------------------
def quad_param(quad_params: Mapping, key: str):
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
    I = {k: positive_number(k, quad_param(quad_params, k), allow_zero=True, what="a finite number")
         if k in ("Ixx", "Iyy", "Izz") else float(quad_param(quad_params, k))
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
    n = quad_param(quad_params, "num_rotors")
    pos = quad_param(quad_params, "rotor_pos")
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
    mass = positive_number("quad_params['mass']", quad_param(quad_params, "mass"))
    J = P @ rotorpy_inertia(quad_params) @ P
    positions = rotorpy_rotor_positions(quad_params) @ P
    directions = -concrete_matrix(
        "quad_params['rotor_directions']", quad_param(quad_params, "rotor_directions"), (4,)
    )
    k_eta = positive_number("quad_params['k_eta']", quad_param(quad_params, "k_eta"))
    k_m = positive_number("quad_params['k_m']", quad_param(quad_params, "k_m"))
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
        quad_param(quad_params, "rotor_speed_min"),
        allow_zero=True,
        what="a number >= 0",
    )
    hi = positive_number(
        "quad_params['rotor_speed_max']", quad_param(quad_params, "rotor_speed_max")
    )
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
