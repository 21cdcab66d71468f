"""The paper's controllers for the rigid body ``(rigid:eq)``.

Each checks the gain condition of its theorem when it is built and raises
[``GainConditionError``][ambient.GainConditionError] naming the offending eigenvalues or bound.
Gains given as a scalar ``k`` mean ``k * I``. All inputs ``u`` are the computed-torque input of
``(rigid:eq)`` (angular acceleration);
[``RigidBody.computed_torque``][ambient.rigid_body.RigidBody.computed_torque] gives the torque.

Throughout, ``Z_k^vee = vee(Skew(R0(t)^T R))`` and ``dOmega = Omega - Omega0(t)``, as in the
paper's theorem that collects the tracking laws ``(THE:tracking:control:rigid)``.

The tracking laws check their reference when they are built:
[``RigidBodyReference.check``][ambient.rigid_body.RigidBodyReference.check] at the keyword
``check_ts`` (default ``t = 0, 0.1, ..., 10``; ``None`` skips it) with tolerance ``check_tol``
(default ``1e-8``). A reference whose ``Omega`` is inconsistent with ``dR/dt``, whose ``u`` is not
``dOmega/dt`` or whose ``R`` is no rotation then raises
[``ReferenceTrajectoryError``][ambient.ReferenceTrajectoryError] naming the residual and the time,
instead of being tracked as if it were right.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._core.controller import AbstractController, AbstractStaticController
from .._errors import ArgumentTypeError, GainConditionError
from .._linalg import solve3
from .._manifolds import so3
from .._validate import (
    check_hurwitz,
    check_symmetric_positive_definite,
    describe,
    format_values,
    gain_matrix,
    real_scalar,
)
from ._model import gyroscopic, pack_state, unpack_state
from ._reference import DEFAULT_CHECK_TS, RigidBodyReference, constant_reference


def pd_matrix(K_P, K_D) -> np.ndarray:
    """The 6x6 matrix ``[[0, I], [-K_P, -K_D]]`` of ``(point:stab:Hurwitz)``."""
    K_P = gain_matrix("K_P", K_P)
    K_D = gain_matrix("K_D", K_D)
    return np.block([[np.zeros((3, 3)), np.eye(3)], [-K_P, -K_D]])


def pid_matrix(K_P, K_I, K_D) -> np.ndarray:
    """The 9x9 block companion matrix of ``det(l^3 I + l^2 K_D + l K_P + K_I)`` ``(PID:poly)``.

    Its eigenvalues are the roots of that polynomial; it is the closed loop of
    ``(PID:rigid)`` on the state ``(int Z_k^vee, Z_k^vee, Omega)``.
    """
    K_P = gain_matrix("K_P", K_P)
    K_I = gain_matrix("K_I", K_I)
    K_D = gain_matrix("K_D", K_D)
    z, i = np.zeros((3, 3)), np.eye(3)
    return np.block([[z, i, z], [z, z, i], [-K_I, -K_P, -K_D]])


def tracking_epsilon_bound(k_P: float, K_D) -> float:
    """Theorem ``delta:4``'s bound: ``min{sqrt(k_P), 4 k_P l_min(K_D) / (4 k_P + l_max(K_D)^2)}``."""
    k_P, K_D = check_kp_kd(k_P, K_D)
    eig = np.linalg.eigvalsh(K_D)
    return float(min(np.sqrt(k_P), 4 * k_P * eig[0] / (4 * k_P + eig[-1] ** 2)))


def pd_gains(K_P, K_D) -> tuple[jax.Array, jax.Array]:
    """``(K_P, K_D)`` as ``(3, 3)`` arrays, after the test of ``(point:stab:Hurwitz)``."""
    check_hurwitz("[[0, I], [-K_P, -K_D]]", pd_matrix(K_P, K_D), what="(point:stab:Hurwitz)")
    return jnp.asarray(gain_matrix("K_P", K_P)), jnp.asarray(gain_matrix("K_D", K_D))


def pid_gains(K_P, K_I, K_D) -> tuple[jax.Array, jax.Array, jax.Array]:
    """``(K_P, K_I, K_D)`` as ``(3, 3)`` arrays, after the test of ``(PID:poly)``."""
    m = pid_matrix(K_P, K_I, K_D)
    check_hurwitz("The PID companion matrix", m, what="roots of (PID:poly)")
    g = [jnp.asarray(gain_matrix(n, k)) for n, k in (("K_P", K_P), ("K_I", K_I), ("K_D", K_D))]
    return g[0], g[1], g[2]


def check_kp_kd(k_P, K_D) -> tuple[float, np.ndarray]:
    """``k_P > 0`` and ``K_D`` of Theorem delta:3 as a float and a ``(3, 3)`` array."""
    k_P = real_scalar("k_P", k_P, what="a positive number (Theorem delta:3: k_P I)")
    if not np.isfinite(k_P) or k_P <= 0:
        raise GainConditionError(f"k_P must be a positive number (Theorem delta:3), got {k_P!r}.")
    K_D = gain_matrix("K_D", K_D)
    check_symmetric_positive_definite("K_D", K_D)
    return k_P, K_D


def _zk(R0, R):
    return so3.vee(so3.skew(R0.T @ R))


class AbstractRestController(AbstractController):
    """A controller of ``(rigid:eq)`` that stabilizes the rest point ``(R0, 0)``."""

    R0: eqx.AbstractVar[jax.Array]

    def reference(self, t):
        return pack_state(self.R0, jnp.zeros(3)), jnp.zeros(3)


class AbstractTrackingController(AbstractController):
    """A controller of ``(rigid:eq)`` that tracks a
    [``RigidBodyReference``][ambient.rigid_body.RigidBodyReference]."""

    ref: eqx.AbstractVar[RigidBodyReference]

    def reference(self, t):
        return self.ref.state(t), self.ref.u(t)

    def errors(self, t, x):
        """``(Z_k^vee, dOmega, Omega0(t), u0(t))`` of ``(THE:tracking:control:rigid)``."""
        R, Omega = unpack_state(x)
        R0, Om0, u0 = self.ref.R(t), self.ref.Omega(t), self.ref.u(t)
        return _zk(R0, R), Omega - Om0, Om0, u0


class PDStabilizer(AbstractRestController, AbstractStaticController):
    """PD stabilization of ``(R0, 0)``: ``u = -K_P vee(Skew(R0^T R)) - K_D Omega``
    ``(linear:control:rigid)``.

    **Arguments:** ``R0`` (rotation, shape ``(3, 3)``), ``K_P`` and ``K_D`` (scalars or
    ``(3, 3)``) such that ``[[0, I], [-K_P, -K_D]]`` is Hurwitz ``(point:stab:Hurwitz)``.

    **Raises:** [``GainConditionError``][ambient.GainConditionError] listing the eigenvalues with
    non-negative real part; [``NotOnManifoldError``][ambient.NotOnManifoldError] if ``R0`` is no
    rotation.
    """

    R0: jax.Array
    K_P: jax.Array
    K_D: jax.Array

    def __init__(self, R0, K_P, K_D):
        self.R0 = so3.check(R0, 1e-9, name="R0")
        self.K_P, self.K_D = pd_gains(K_P, K_D)

    def control(self, t, x):
        R, Omega = unpack_state(x)
        return -self.K_P @ _zk(self.R0, R) - self.K_D @ Omega


class PIDStabilizer(AbstractRestController):
    """PID stabilization of ``(R0, 0)`` ``(PID:rigid)``:

        u = -K_P Z_k^vee - K_D Omega - K_I int_0^t Z_k^vee,   Z_k = Skew(R0^T R)

    The integral is the controller state ``z`` (shape ``(3,)``, zero at the start).
    The gains must make ``det(l^3 I + l^2 K_D + l K_P + K_I)`` Hurwitz ``(PID:poly)``,
    tested through the 9x9 companion matrix [``pid_matrix``][ambient.rigid_body.pid_matrix].
    """

    R0: jax.Array
    K_P: jax.Array
    K_I: jax.Array
    K_D: jax.Array

    def __init__(self, R0, K_P, K_I, K_D):
        self.R0 = so3.check(R0, 1e-9, name="R0")
        self.K_P, self.K_I, self.K_D = pid_gains(K_P, K_I, K_D)

    def init_state(self):
        return jnp.zeros(3)

    def __call__(self, t, x, z):
        R, Omega = unpack_state(x)
        return -self.K_P @ _zk(self.R0, R) - self.K_D @ Omega - self.K_I @ z

    def state_rate(self, t, x, z):
        R, _ = unpack_state(x)
        return _zk(self.R0, R)


def _as_reference(reference, check_ts, check_tol) -> RigidBodyReference:
    """The reference of a tracking law, checked against ``(ref:traj:rigid)`` at ``check_ts``
    (``None`` skips the check)."""
    if reference is None or isinstance(reference, str | dict):
        raise ArgumentTypeError(
            "reference must be a RigidBodyReference (e.g. ambient.rigid_body.paper_reference()) "
            f"or a rotation matrix for a reference at rest, got {describe(reference)}."
        )
    if isinstance(reference, eqx.Module) and not isinstance(reference, RigidBodyReference):
        raise ArgumentTypeError(
            f"reference must be a RigidBodyReference or a rotation matrix, got a "
            f"{type(reference).__name__}: a reference of another model (a quadrotor's "
            "FlatReference, say) does not describe the rigid body's attitude and rate."
        )
    if not isinstance(reference, RigidBodyReference):
        reference = constant_reference(reference)
    if check_ts is not None:
        reference.check(check_ts, check_tol)
    return reference


class TrackingCompensatedPD(AbstractTrackingController, AbstractStaticController):
    """Tracking law of Theorem ``delta:1``, ``u = u0 + Delta u`` with ``(Delta:u:rigid)``:

        Delta u = -K_P zk - K_D (zk x Omega0 + dOmega) - (zk x Omega0 + dOmega) x Omega0
                  - zk x u0

    ``K_P``, ``K_D`` must make ``[[0, I], [-K_P, -K_D]]`` Hurwitz. ``reference`` is a
    [``RigidBodyReference``][ambient.rigid_body.RigidBodyReference] (a rotation matrix means a
    reference at rest). ``check_ts``, ``check_tol``: the reference check (module docstring).
    """

    ref: RigidBodyReference
    K_P: jax.Array
    K_D: jax.Array

    def __init__(self, reference, K_P, K_D, *, check_ts=DEFAULT_CHECK_TS, check_tol=1e-8):
        self.ref = _as_reference(reference, check_ts, check_tol)
        self.K_P, self.K_D = pd_gains(K_P, K_D)

    def control(self, t, x):
        zk, dOm, Om0, u0 = self.errors(t, x)
        dzk = jnp.cross(zk, Om0) + dOm  # d/dt Z_k^vee, (Zs:Zk:Om:tv:b)
        du = -self.K_P @ zk - self.K_D @ dzk - jnp.cross(dzk, Om0) - jnp.cross(zk, u0)
        return u0 + du


class TrackingCompensatedPID(AbstractTrackingController):
    """Tracking law of Theorem ``delta:2``, ``u = u0 + Delta u`` with ``(Delta:u:rigid:PID)``:
    [``TrackingCompensatedPD``][ambient.rigid_body.TrackingCompensatedPD] plus ``-K_I int_0^t zk``.
    The integral is the controller state (shape ``(3,)``). The gains must make ``(PID:poly)``
    Hurwitz. ``check_ts``, ``check_tol``: the reference check (module docstring).
    """

    ref: RigidBodyReference
    K_P: jax.Array
    K_I: jax.Array
    K_D: jax.Array

    def __init__(self, reference, K_P, K_I, K_D, *, check_ts=DEFAULT_CHECK_TS, check_tol=1e-8):
        self.ref = _as_reference(reference, check_ts, check_tol)
        self.K_P, self.K_I, self.K_D = pid_gains(K_P, K_I, K_D)

    def init_state(self):
        return jnp.zeros(3)

    def __call__(self, t, x, z):
        zk, dOm, Om0, u0 = self.errors(t, x)
        dzk = jnp.cross(zk, Om0) + dOm
        du = (
            -self.K_P @ zk
            - self.K_D @ dzk
            - self.K_I @ z
            - jnp.cross(dzk, Om0)
            - jnp.cross(zk, u0)
        )
        return u0 + du

    def state_rate(self, t, x, z):
        zk, _, _, _ = self.errors(t, x)
        return zk


class TrackingPD(AbstractTrackingController, AbstractStaticController):
    """Tracking law of Theorem ``delta:3``, ``u = u0 - k_P zk - K_D dOmega`` ``(delta:u:kpd)``.

    Needs a scalar ``k_P > 0`` and a symmetric positive-definite ``K_D``.
    ``check_ts``, ``check_tol``: the reference check (module docstring).
    """

    ref: RigidBodyReference
    k_P: jax.Array  # 0-d arrays, not floats, so a new gain value reuses the compilation
    K_D: jax.Array

    def __init__(self, reference, k_P, K_D, *, check_ts=DEFAULT_CHECK_TS, check_tol=1e-8):
        self.ref = _as_reference(reference, check_ts, check_tol)
        k_P, K_D = check_kp_kd(k_P, K_D)
        self.k_P = jnp.asarray(k_P)
        self.K_D = jnp.asarray(K_D)

    def control(self, t, x):
        zk, dOm, _, u0 = self.errors(t, x)
        return u0 - self.k_P * zk - self.K_D @ dOm


class TrackingPDCrossTerm(AbstractTrackingController, AbstractStaticController):
    """Tracking law of Theorem ``delta:4`` ``(delta:u:kpd:Omega0)``:

        u = u0 - k_P zk - K_D dOmega - eps (zk x Omega0)

    Needs ``k_P > 0``, ``K_D`` symmetric positive definite and
    ``0 < eps < min{sqrt(k_P), 4 k_P l_min(K_D) / (4 k_P + l_max(K_D)^2)}``
    ([``tracking_epsilon_bound``][ambient.rigid_body.tracking_epsilon_bound]). The paper's
    simulation uses ``k_P = 4``, ``K_D = 2I``, ``eps = 1`` (bound 1.6). ``check_ts``,
    ``check_tol``: the reference check (module docstring).
    """

    ref: RigidBodyReference
    k_P: jax.Array  # 0-d arrays, not floats, so a new gain value reuses the compilation
    K_D: jax.Array
    eps: jax.Array

    def __init__(self, reference, k_P, K_D, eps, *, check_ts=DEFAULT_CHECK_TS, check_tol=1e-8):
        self.ref = _as_reference(reference, check_ts, check_tol)
        k_P, K_D = check_kp_kd(k_P, K_D)
        eps = real_scalar("eps", eps, what="a positive number (Theorem delta:4)")
        bound = tracking_epsilon_bound(k_P, K_D)
        if not (0 < eps < bound):
            raise GainConditionError(
                f"eps must satisfy 0 < eps < {bound:.6g} (Theorem delta:4 with k_P = "
                f"{k_P:.6g}, eigenvalues of K_D {format_values(np.linalg.eigvalsh(K_D))}), "
                f"got eps = {eps!r}."
            )
        self.k_P = jnp.asarray(k_P)
        self.K_D = jnp.asarray(K_D)
        self.eps = jnp.asarray(eps)

    def control(self, t, x):
        zk, dOm, Om0, u0 = self.errors(t, x)
        return u0 - self.k_P * zk - self.K_D @ dOm - self.eps * jnp.cross(zk, Om0)


class TorqueFree(AbstractRestController, AbstractStaticController):
    """Zero torque, expressed as the input ``u = I^-1 (I Omega x Omega)`` of ``(rigid:eq)``.

    ``inertia``: the moment of inertia, shape ``(3, 3)`` (default the identity); ``R_ref``:
    the rest attitude, shape ``(3, 3)``, used only for the error metrics (default the
    identity).
    """

    inertia: jax.Array
    R0: jax.Array

    def __init__(self, inertia=None, R_ref=None):
        inertia = np.eye(3) if inertia is None else gain_matrix("inertia", inertia)
        check_symmetric_positive_definite("inertia", inertia)
        self.inertia = jnp.asarray(inertia)
        self.R0 = so3.check(jnp.eye(3) if R_ref is None else R_ref, 1e-9, name="R_ref")

    def control(self, t, x):
        _, Omega = unpack_state(x)
        return solve3(self.inertia, gyroscopic(self.inertia, Omega))  # no LAPACK: _linalg.py
