"""LQR with integral action (LQI) on an ambient linearization: the integral of an output error
``y = C (x - x0)`` joins the state, so a constant disturbance or a model error (a wrong mass, a
wrong inertia) leaves no steady-state offset in ``y``."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from .._core.controller import AbstractController
from .._errors import ShapeError
from .._validate import concrete_matrix, shape_str
from .checks import weight_matrix
from .linear_system import LinearSystem, linear_system_argument
from .lqr import lqr


def lqi(linear_system: LinearSystem, C, Q, R, Q_i) -> tuple[np.ndarray, np.ndarray]:
    """Gains ``(K, K_i)`` of ``du = -K dx - K_i z`` with ``dz/dt = C dx``, minimising
    ``int dx^T Q dx + z^T Q_i z + du^T R du``: [``ambient.lqr``][] on the augmented system
    ``A_a = [[A, 0], [C, 0]]``, ``B_a = [[B], [0]]``.

    The augmented system keeps the constraint's normal modes (``J_a = [J, 0]``), so a system
    that has them uncontrollable at 0 (``k_e = 0``) is refused as by ``lqr``. ``(A, B)`` must be
    stabilizable and ``[[A, B], [C, 0]]`` of full row rank on the controllable part, which
    ``lqr`` checks on the augmented pair.

    **Arguments:** ``linear_system`` (from [``ambient.linearize``][]); ``C``, shape ``(p, n)``,
    the integrated outputs; ``Q`` ``(n, n)`` and ``Q_i`` ``(p, p)`` positive semi-definite, ``R``
    ``(m, m)`` positive definite.

    **Returns:** ``K``, shape ``(m, n)``, and ``K_i``, shape ``(m, p)``.

    **Raises:** as [``ambient.lqr``][] on the augmented system
    ([``NotStabilizableError``][ambient.NotStabilizableError] when the integrators cannot be
    stabilized, e.g. an output no input reaches); [``ShapeError``][ambient.ShapeError] for ``C``.
    """
    lin = linear_system_argument(linear_system)
    n, m = lin.state_dim, lin.input_dim
    C = np.asarray(C, dtype=np.float64)
    if C.ndim != 2 or C.shape[1] != n or C.shape[0] < 1:
        raise ShapeError(
            f"C must have shape (p, {n}) with p >= 1 (the outputs whose integral is fed back), "
            f"got shape {shape_str(C.shape)}."
        )
    C = concrete_matrix("C", C, C.shape)
    p = C.shape[0]
    Q = weight_matrix("Q", Q, n, definite=False)
    Q_i = weight_matrix("Q_i", Q_i, p, definite=False)
    A_a = np.block([[lin.A, np.zeros((n, p))], [C, np.zeros((p, p))]])
    B_a = np.vstack([lin.B, np.zeros((p, m))])
    J = lin.constraint_jacobian
    J_a = None if J is None else np.hstack([J, np.zeros((J.shape[0], p))])
    augmented = LinearSystem(A_a, B_a, constraint_jacobian=J_a, gain_name=lin.gain_name)
    Q_a = np.block([[Q, np.zeros((n, p))], [np.zeros((p, n)), Q_i]])
    K_a = lqr(augmented, Q_a, R)
    return K_a[:, :n], K_a[:, n:]


class IntegralStateFeedback(AbstractController):
    """``u = u0 - K (x - x0) - K_i z`` with ``dz/dt = C (x - x0)``, ``z(0) = 0``: the LQI law
    of [``ambient.lqi``][]. The controller state ``z`` has shape ``(p,)``.

    **Arguments:** ``K`` ``(m, n)``, ``K_i`` ``(m, p)``, ``C`` ``(p, n)``, ``x0`` ``(n,)``, ``u0``
    ``(m,)`` (default zero).
    """

    K: jax.Array
    K_i: jax.Array
    C: jax.Array
    x0: jax.Array
    u0: jax.Array

    def __init__(self, K, K_i, C, x0, u0=None):
        K, K_i, C = (np.asarray(a, dtype=np.float64) for a in (K, K_i, C))
        if K.ndim != 2 or K_i.ndim != 2 or C.ndim != 2:
            raise ShapeError(
                f"K, K_i and C must be matrices, got shapes {shape_str(K.shape)}, "
                f"{shape_str(K_i.shape)} and {shape_str(C.shape)}."
            )
        m, n = K.shape
        p = C.shape[0]
        self.K = jnp.asarray(concrete_matrix("K", K, (m, n)))
        self.K_i = jnp.asarray(concrete_matrix("K_i", K_i, (m, p)))
        self.C = jnp.asarray(concrete_matrix("C", C, (p, n)))
        self.x0 = jnp.asarray(concrete_matrix("x0", x0, (n,)))
        self.u0 = jnp.zeros(m) if u0 is None else jnp.asarray(concrete_matrix("u0", u0, (m,)))

    def init_state(self) -> jax.Array:
        return jnp.zeros(self.C.shape[0])

    def __call__(self, t, x, z):
        return self.u0 - self.K @ (x - self.x0) - self.K_i @ z

    def state_rate(self, t, x, z):
        return self.C @ (x - self.x0)

    def reference(self, t):
        return self.x0, self.u0
