"""An ambient controller (Lee's frame) as a ``rotorpy`` controller."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from ..._core.controller import AbstractController, sample_period
from ..._errors import ArgumentTypeError
from ...quadrotor._model import unpack_state
from ._frames import P, quad_param, quadrotor_from_rotorpy, state_from_rotorpy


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
        self.k_eta = float(quad_param(quad_params, "k_eta"))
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
