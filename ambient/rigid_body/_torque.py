"""The rigid body driven by physical torque, for studying inertia uncertainty.

[``RigidBody``][ambient.rigid_body.RigidBody] takes the computed-torque input ``u`` of
``(rigid:eq)``, in which the inertia has cancelled. Here the plant keeps Euler's equations
``(rigid:original)`` with its true inertia, and
[``ComputedTorque``][ambient.rigid_body.ComputedTorque] turns any ``u``-controller into torque
through a *nominal* inertia. When the two inertias agree the closed loop is exactly the
``u``-closed loop.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._core.controller import AbstractController
from .._errors import ArgumentTypeError
from .._validate import check_symmetric_positive_definite, concrete_matrix
from ._model import AbstractRigidBody, gyroscopic, inertia_and_gain, unpack_state


class TorqueRigidBody(AbstractRigidBody):
    """Euler's equations with torque input, plus the constraint term of ``(rigid:tilde:eq)``:

        dR/dt     = R hat(Omega) - k_e R (R^T R - I)
        dOmega/dt = J^-1 (J Omega x Omega + tau)

    **Arguments:** ``inertia`` ``J`` (symmetric positive definite, shape ``(3, 3)``, default
    identity) and ``k_e >= 0``. State convention, constraint, distance and metrics are those
    of [``RigidBody``][ambient.rigid_body.RigidBody].
    """

    inertia: jax.Array
    k_e: jax.Array
    state_dim: int = eqx.field(static=True)
    input_dim: int = eqx.field(static=True)

    def __init__(self, inertia=None, k_e: float = 1.0):
        self.inertia, self.k_e = inertia_and_gain(inertia, k_e)
        self.state_dim, self.input_dim = 12, 3

    def dynamics(self, x, tau) -> jax.Array:
        """``(rigid:original)``: state shape ``(12,)``, torque ``tau`` shape ``(3,)``."""
        return self.euler_vector_field(x, tau)


class ComputedTorque(AbstractController):
    """Torque ``tau = I_nom u - (I_nom Omega) x Omega`` from a controller of ``(rigid:eq)``.

    **Arguments:** ``controller``, any controller whose output is the input ``u`` of
    [``RigidBody``][ambient.rigid_body.RigidBody] (e.g.
    [``PDStabilizer``][ambient.rigid_body.PDStabilizer]), and ``nominal_inertia``, the inertia the
    controller believes in (shape ``(3, 3)``, SPD). Its state and reference are the wrapped
    controller's.
    """

    controller: AbstractController
    nominal_inertia: jax.Array

    def __init__(self, controller: AbstractController, nominal_inertia=None):
        if not isinstance(controller, AbstractController):
            raise ArgumentTypeError(
                f"controller must be an AbstractController, got {type(controller).__name__}."
            )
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
        return self.nominal_inertia @ u - gyroscopic(self.nominal_inertia, Omega)

    def state_rate(self, t, x, z):
        return self.controller.state_rate(t, x, z)

    def reference(self, t):
        x_ref, u_ref = self.controller.reference(t)
        _, Omega_ref = unpack_state(x_ref)
        J = self.nominal_inertia
        return x_ref, J @ u_ref - gyroscopic(J, Omega_ref)
