"""The fully actuated rigid body on SO(3) x R^3, inside R^{3x3} x R^3 (section "The Setup").

**State convention:** A state is a flat array ``x`` of shape ``(12,)``: ``x[:9]`` is ``R`` in
row-major order (``R.reshape(9)``) and ``x[9:]`` is the body angular velocity ``Omega``
([``LAYOUT``][ambient.rigid_body.LAYOUT]). Use [``pack_state``][ambient.rigid_body.pack_state] and
[``unpack_state``][ambient.rigid_body.unpack_state] rather than slicing by hand.

The manifold is ``M = {R^T R = I, det R > 0} x R^3``: the constraint ``f = R^T R - I`` (nine
entries, six independent, so ``codimension = 6``) on the domain ``W = {det R > 0}``, and
``V = k_e/4 ||R^T R - I||^2``, i.e. ``S = k_e/2 I``.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._core.layout import Component, StateLayout, safe_norm
from .._core.system import AbstractUnboundedSystem
from .._linalg import solve3
from .._manifolds import so3
from .._manifolds.so3_constraint import SO3Constraint, check_gain
from .._validate import (
    check_shape,
    check_symmetric_positive_definite,
    concrete_matrix,
)

#: ``(R (3, 3), Omega (3,))``: the rigid body's state layout.
LAYOUT = StateLayout((so3.component("R"), Component.euclidean("Omega", 3)))
_HINT = "A rigid-body state is (R.reshape(9), Omega)."


def pack_state(R, Omega) -> jax.Array:
    """Flatten ``(R, Omega)``, shapes ``(3, 3)`` and ``(3,)``, into a state of shape ``(12,)``."""
    R = check_shape("R", R, (3, 3))
    Omega = check_shape("Omega", Omega, (3,))
    return jnp.concatenate([R.reshape(9), Omega])


def unpack_state(x) -> tuple[jax.Array, jax.Array]:
    """Split a state of shape ``(12,)`` into ``R`` (shape ``(3, 3)``) and ``Omega`` (``(3,)``)."""
    x = check_shape("x", x, (12,), hint=_HINT)
    return x[:9].reshape(3, 3), x[9:]


def gyroscopic(J, Omega) -> jax.Array:
    """``(J Omega) x Omega``, the gyroscopic term of Euler's equations, shape ``(3,)``."""
    return jnp.cross(J @ Omega, Omega)


def _attitude_metrics(x, x_ref) -> dict[str, jax.Array]:
    R, Omega = unpack_state(x)
    R_ref, Omega_ref = unpack_state(x_ref)
    return {
        "err_R": so3.frobenius_distance(R, R_ref),
        "err_Omega": safe_norm(Omega - Omega_ref),
        "drift": so3.orthogonality_error(R),
    }


class AbstractRigidBody(AbstractUnboundedSystem):
    """What every rigid-body model shares: the state, SO(3) x R^3 and its constraint term.

    Subclasses give [``dynamics``][ambient.AbstractSystem.dynamics] and the fields ``inertia`` and
    ``k_e``.
    """

    inertia: eqx.AbstractVar[jax.Array]
    k_e: eqx.AbstractVar[jax.Array]

    @property
    def layout(self) -> StateLayout:
        return LAYOUT

    @property
    def manifold(self) -> SO3Constraint:
        """``f = R^T R - I`` on ``det R > 0`` with ``S = k_e/2 I``, so
        ``V = k_e/4 ||R^T R - I||^2`` and ``grad V = (k_e R (R^T R - I), 0)``: the
        [``SO3Constraint``][ambient.SO3Constraint] on ``R``."""
        return SO3Constraint(self.k_e)

    def metrics(self, x, x_ref) -> dict[str, jax.Array]:
        """``err_R = ||R - R_ref||``, ``err_Omega = ||Omega - Omega_ref||`` and the drift
        ``||R^T R - I||`` (all Frobenius; their gradients at zero error are 0, not NaN)."""
        return _attitude_metrics(x, x_ref)

    # -- physics shared by the models ----------------------------------------------------
    def torque_free_input(self, x) -> jax.Array:
        """The input ``u`` that corresponds to zero torque: ``I^-1 (I Omega x Omega)``."""
        _, Omega = unpack_state(x)
        return solve3(self.inertia, gyroscopic(self.inertia, Omega))

    def euler_vector_field(self, x, tau) -> jax.Array:
        """``(rigid:original)``, the unmodified Euler equations driven by torque ``tau``."""
        R, Omega = unpack_state(x)
        tau = check_shape("tau", tau, (3,))
        # Cofactors, not jnp.linalg.solve: a sweep over drawn inertias vmaps this over systems,
        # and XLA:CPU's batched LU can hang with two chunks in flight (_linalg.py). From the
        # field itself at each call (not an inverse kept at construction), so eqx.tree_at and
        # vmap over inertias see the inertia they set.
        dOmega = solve3(self.inertia, gyroscopic(self.inertia, Omega) + tau)
        return pack_state(R @ so3.hat(Omega), dOmega)


def inertia_and_gain(inertia, k_e) -> tuple[jax.Array, jax.Array]:
    """The checked ``(inertia, k_e)`` of a rigid-body model (identity inertia by default)."""
    inertia = np.eye(3) if inertia is None else inertia
    inertia = concrete_matrix("inertia", inertia, (3, 3))
    check_symmetric_positive_definite("inertia", inertia)
    return jnp.asarray(inertia), check_gain(k_e)


class RigidBody(AbstractRigidBody):
    """The rigid body with computed-torque input and the constraint-attracting term.

    ``vector_field`` is the modified ambient system ``(rigid:tilde:eq)``:

        dR/dt     = R hat(Omega) - k_e R (R^T R - I)
        dOmega/dt = u

    where ``u`` is the new input of ``(rigid:eq)``; the physical torque that produces it is
    [``computed_torque``][ambient.rigid_body.RigidBody.computed_torque]. On SO(3) x R^3 the
    constraint term vanishes, so any ``k_e >= 0`` gives the same dynamics there; ``k_e > 0`` makes
    SO(3) x R^3 attractive.

    **Arguments:**

    - ``inertia``: the moment of inertia, symmetric positive definite, shape ``(3, 3)`` (default
      identity). It enters only
      [``euler_vector_field``][ambient.rigid_body.AbstractRigidBody.euler_vector_field] and
      [``computed_torque``][ambient.rigid_body.RigidBody.computed_torque].
    - ``k_e``: the constraint gain, ``>= 0`` (the paper uses 1).
    """

    inertia: jax.Array
    k_e: jax.Array  # a 0-d array, not a float, so a new k_e reuses the compilation
    state_dim: int = eqx.field(static=True)
    input_dim: int = eqx.field(static=True)

    def __init__(self, inertia=None, k_e: float = 1.0):
        self.inertia, self.k_e = inertia_and_gain(inertia, k_e)
        self.state_dim, self.input_dim = 12, 3

    def dynamics(self, x, u) -> jax.Array:
        """``(rigid:eq)``: ``dR/dt = R hat(Omega)``, ``dOmega/dt = u`` (``u`` shape ``(3,)``)."""
        R, Omega = unpack_state(x)
        u = check_shape("u", u, (3,))
        return pack_state(R @ so3.hat(Omega), u)

    def computed_torque(self, x, u) -> jax.Array:
        """Torque ``tau = I (u - I^-1 (I Omega x Omega))`` that turns Euler's equations into
        ``dOmega/dt = u`` ``(rigid:eq)``. Shape ``(3,)``."""
        _, Omega = unpack_state(x)
        u = check_shape("u", u, (3,))
        return self.inertia @ u - gyroscopic(self.inertia, Omega)
