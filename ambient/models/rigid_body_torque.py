"""The rigid body driven by physical torque, for studying inertia uncertainty.

:class:`~ambient.RigidBody` takes the computed-torque input ``u`` of ``(rigid:eq)``, in which the
inertia has cancelled. Here the plant keeps Euler's equations ``(rigid:original)`` with its true
inertia, and :class:`ComputedTorque` turns any ``u``-controller into torque through a *nominal*
inertia. When the two inertias agree the closed loop is exactly the ``u``-closed loop.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._controller import AbstractController
from .._system import AbstractSystem
from .._validate import check_shape, check_symmetric_positive_definite, concrete_matrix
from .rigid_body import RigidBody, unpack_state


class TorqueRigidBody(AbstractSystem):
    """Euler's equations with torque input, plus the constraint term of ``(rigid:tilde:eq)``::

        dR/dt     = R hat(Omega) - k_e R (R^T R - I)
        dOmega/dt = J^-1 (J Omega x Omega + tau)

    **Arguments:** ``inertia`` ``J`` (symmetric positive definite, shape ``(3, 3)``, default
    identity) and ``k_e >= 0``. State convention, constraint and metrics are those of
    :class:`~ambient.RigidBody`.
    """

    body: RigidBody
    state_dim: int = eqx.field(static=True)
    input_dim: int = eqx.field(static=True)

    def __init__(self, inertia=None, k_e: float = 1.0):
        self.body = RigidBody(inertia, k_e)
        self.state_dim, self.input_dim = 12, 3

    @property
    def inertia(self) -> jax.Array:
        return self.body.inertia

    def vector_field(self, x, tau) -> jax.Array:
        """State shape ``(12,)``, torque ``tau`` shape ``(3,)``."""
        _, Omega = unpack_state(x)
        tau = check_shape("tau", tau, (3,))
        J = self.body.inertia
        return self.body.vector_field(x, jnp.linalg.solve(J, jnp.cross(J @ Omega, Omega) + tau))

    def constraint(self, x) -> jax.Array:
        return self.body.constraint(x)

    def check_state(self, x, tol: float | None = 1e-6) -> jax.Array:
        return self.body.check_state(x, tol)

    def attitude_angle(self, x, x_ref) -> jax.Array:
        return self.body.attitude_angle(x, x_ref)

    def metrics(self, x, x_ref) -> dict[str, jax.Array]:
        return self.body.metrics(x, x_ref)


class ComputedTorque(AbstractController):
    """Torque ``tau = I_nom u - (I_nom Omega) x Omega`` from a controller of ``(rigid:eq)``.

    **Arguments:** ``controller``, any controller whose output is the input ``u`` of
    :class:`~ambient.RigidBody` (e.g. :class:`~ambient.PDStabilizer`), and
    ``nominal_inertia``, the inertia the controller believes in (shape ``(3, 3)``, SPD).
    Its state and reference are the wrapped controller's.
    """

    controller: AbstractController
    nominal_inertia: jax.Array

    def __init__(self, controller: AbstractController, nominal_inertia=None):
        if not isinstance(controller, AbstractController):
            raise TypeError(f"controller must be an AbstractController, got {type(controller)}.")
        inertia = np.eye(3) if nominal_inertia is None else nominal_inertia
        inertia = concrete_matrix("nominal_inertia", inertia, (3, 3))
        check_symmetric_positive_definite("nominal_inertia", inertia)
        self.controller = controller
        self.nominal_inertia = jnp.asarray(inertia)

    def init_state(self):
        return self.controller.init_state()

    def __call__(self, t, x, z):
        _, Omega = unpack_state(x)
        u = self.controller(t, x, z)
        J = self.nominal_inertia
        return J @ u - jnp.cross(J @ Omega, Omega)

    def state_rate(self, t, x, z):
        return self.controller.state_rate(t, x, z)

    def reference(self, t):
        x_ref, u_ref = self.controller.reference(t)
        _, Omega_ref = unpack_state(x_ref)
        J = self.nominal_inertia
        return x_ref, J @ u_ref - jnp.cross(J @ Omega_ref, Omega_ref)
