"""The fully actuated rigid body on SO(3) x R^3, inside R^{3x3} x R^3 (section "The Setup").

State convention
----------------
A state is a flat array ``x`` of shape ``(12,)``: ``x[:9]`` is ``R`` in row-major order
(``R.reshape(9)``) and ``x[9:]`` is the body angular velocity ``Omega``. Use
:func:`pack_state` and :func:`unpack_state` rather than slicing by hand.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._errors import NotOnManifoldError
from .._system import AbstractSystem
from .._validate import (
    check_finite,
    check_shape,
    check_symmetric_positive_definite,
    concrete_matrix,
    is_concrete,
)
from ..manifolds import so3


def pack_state(R, Omega) -> jax.Array:
    """Flatten ``(R, Omega)``, shapes ``(3, 3)`` and ``(3,)``, into a state of shape ``(12,)``."""
    R = check_shape("R", R, (3, 3))
    Omega = check_shape("Omega", Omega, (3,))
    return jnp.concatenate([R.reshape(9), Omega])


def unpack_state(x) -> tuple[jax.Array, jax.Array]:
    """Split a state of shape ``(12,)`` into ``R`` (shape ``(3, 3)``) and ``Omega`` (``(3,)``)."""
    x = check_shape("x", x, (12,), hint="A rigid-body state is (R.reshape(9), Omega).")
    return x[:9].reshape(3, 3), x[9:]


def _norm(v) -> jax.Array:
    # jnp.linalg.norm has a NaN gradient at 0, i.e. exactly on the reference; this has 0.
    n2 = jnp.dot(v, v)
    zero = n2 == 0
    return jnp.where(zero, 0.0, jnp.sqrt(jnp.where(zero, 1.0, n2)))


class RigidBody(AbstractSystem):
    """The rigid body with computed-torque input and the constraint-attracting term.

    ``vector_field`` is the modified ambient system ``(rigid:tilde:eq)``::

        dR/dt     = R hat(Omega) - k_e R (R^T R - I)
        dOmega/dt = u

    where ``u`` is the new input of ``(rigid:eq)``; the physical torque that produces it is
    :meth:`computed_torque`. On SO(3) x R^3 the constraint term vanishes, so any ``k_e >= 0``
    gives the same dynamics there; ``k_e > 0`` makes SO(3) x R^3 attractive.

    **Arguments:**

    - ``inertia``: the moment of inertia, symmetric positive definite, shape ``(3, 3)``
      (default identity). It enters only :meth:`euler_vector_field` and
      :meth:`computed_torque`.
    - ``k_e``: the constraint gain, ``>= 0`` (the paper uses 1).
    """

    inertia: jax.Array
    k_e: jax.Array  # a 0-d array, not a float, so a new k_e reuses the compilation
    state_dim: int = eqx.field(static=True)
    input_dim: int = eqx.field(static=True)

    def __init__(self, inertia=None, k_e: float = 1.0):
        inertia = np.eye(3) if inertia is None else inertia
        inertia = concrete_matrix("inertia", inertia, (3, 3))
        check_symmetric_positive_definite("inertia", inertia)
        k_e = float(k_e)
        if not np.isfinite(k_e) or k_e < 0:
            raise ValueError(f"k_e must be a finite number >= 0, got {k_e!r}.")
        self.inertia = jnp.asarray(inertia)
        self.k_e = jnp.asarray(k_e)
        self.state_dim, self.input_dim = 12, 3

    # -- the constraint  f(R, Omega) = R^T R - I  and  V = k_e/4 ||f||^2 ------------------
    def constraint(self, x) -> jax.Array:
        """``f(x) = R^T R - I`` flattened row-major, shape ``(9,)``; ``M = f^-1(0)``."""
        R, _ = unpack_state(x)
        return (R.T @ R - jnp.eye(3)).reshape(9)

    def potential(self, x) -> jax.Array:
        """``V(x) = k_e/4 ||R^T R - I||^2``, whose zero set is SO(3) x R^3 (near SO(3))."""
        f = self.constraint(x)
        return 0.25 * self.k_e * jnp.dot(f, f)

    def potential_gradient(self, x) -> jax.Array:
        """``grad V = (k_e R (R^T R - I), 0)`` packed as a state, shape ``(12,)``.

        The paper prints ``-k_e R (R^T R - I)``; that sign is a typo. Its modified dynamics
        ``(rigid:tilde:eq)`` subtract ``+k_e R (R^T R - I)``, as here.
        """
        R, _ = unpack_state(x)
        return pack_state(self.k_e * R @ (R.T @ R - jnp.eye(3)), jnp.zeros(3))

    # -- dynamics ----------------------------------------------------------------------
    def vector_field(self, x, u) -> jax.Array:
        """``(rigid:tilde:eq)``: state shape ``(12,)``, input ``u`` shape ``(3,)``."""
        R, Omega = unpack_state(x)
        u = check_shape("u", u, (3,))
        dR = R @ so3.hat(Omega) - self.k_e * R @ (R.T @ R - jnp.eye(3))
        return pack_state(dR, u)

    def euler_vector_field(self, x, tau) -> jax.Array:
        """``(rigid:original)``, the unmodified Euler equations driven by torque ``tau``."""
        R, Omega = unpack_state(x)
        tau = check_shape("tau", tau, (3,))
        dOmega = jnp.linalg.solve(self.inertia, jnp.cross(self.inertia @ Omega, Omega) + tau)
        return pack_state(R @ so3.hat(Omega), dOmega)

    def computed_torque(self, x, u) -> jax.Array:
        """Torque ``tau = I (u - I^-1 (I Omega x Omega))`` that turns Euler's equations into
        ``dOmega/dt = u`` ``(rigid:eq)``. Shape ``(3,)``."""
        _, Omega = unpack_state(x)
        u = check_shape("u", u, (3,))
        return self.inertia @ u - jnp.cross(self.inertia @ Omega, Omega)

    def torque_free_input(self, x) -> jax.Array:
        """The input ``u`` that corresponds to zero torque: ``I^-1 (I Omega x Omega)``."""
        _, Omega = unpack_state(x)
        return jnp.linalg.solve(self.inertia, jnp.cross(self.inertia @ Omega, Omega))

    # -- simulator contract ------------------------------------------------------------
    def check_state(self, x, tol: float | None = 1e-6) -> jax.Array:
        x = check_shape("x", x, (12,), hint="A rigid-body state is (R.reshape(9), Omega).")
        check_finite("x", x)
        if tol is not None and is_concrete(x):
            R, _ = unpack_state(x)
            try:
                so3.check(R, tol, name="R")
            except NotOnManifoldError as e:
                raise NotOnManifoldError(
                    f"{e} Pass tol=None to start off SO(3) deliberately."
                ) from None
        return x

    def attitude_angle(self, x, x_ref) -> jax.Array:
        """Geodesic angle between the attitudes of ``x`` and ``x_ref``, in ``[0, pi]``."""
        R, _ = unpack_state(x)
        R_ref, _ = unpack_state(x_ref)
        return so3.geodesic_distance(R_ref, R)

    def metrics(self, x, x_ref) -> dict[str, jax.Array]:
        """``err_R = ||R - R_ref||``, ``err_Omega = ||Omega - Omega_ref||`` and the drift
        ``||R^T R - I||`` (all Frobenius; their gradients at zero error are 0, not NaN)."""
        R, Omega = unpack_state(x)
        R_ref, Omega_ref = unpack_state(x_ref)
        return {
            "err_R": so3.frobenius_distance(R, R_ref),
            "err_Omega": _norm(Omega - Omega_ref),
            "drift": so3.orthogonality_error(R),
        }
