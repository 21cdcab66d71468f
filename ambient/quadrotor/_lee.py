"""Lee, Leok and McClamroch's geometric tracking controller on SE(3) (CDC 2010), as a
controller of the library, with ``Omega_c`` and ``dOmega_c/dt`` by autodiff along the closed
loop.

With ``e_x = x - x_d``, ``e_v = v - v_d`` and ``F = -k_x e_x - k_v e_v - m g e3 + m a_d``:

    b3_c = -F / |F|,  b2_c = b3_c x b1_d / |b3_c x b1_d|,  R_c = [b2_c x b3_c, b2_c, b3_c],
    f = -F . R e3,
    e_R = vee(R_c^T R - R^T R_c) / 2,   e_Omega = Omega - R^T R_c Omega_c,
    M = -k_R e_R - k_Omega e_Omega + Omega x J Omega
        - J (hat(Omega) R^T R_c Omega_c - R^T R_c dOmega_c).

``R_c`` depends on ``t`` and on ``(x, v)``; along the closed loop ``dv/dt`` depends on ``f``,
hence on ``R``. So ``Omega_c = vee(R_c^T dR_c/dt)`` is a function of ``(t, x, v, R)`` and
``dOmega_c/dt`` of ``(t, x, v, R, Omega)``: both come here from nested forward-mode
derivatives of ``R_c`` along the controller's own model of the translational dynamics, never
from finite differences. ``M`` enters neither, so there is no algebraic loop.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from .._core.controller import AbstractExplainingController, AbstractStaticController
from .._design.continuity import check_continuity
from .._errors import ArgumentTypeError, GainConditionError
from .._manifolds import so3
from .._validate import positive_number
from ._model import E3, LAYOUT, Quadrotor, attitude_error, unpack_state
from ._reference import FlatReference, frame_from_thrust_axis

#: Where the reference is checked for jumps by default: ``t = 0, 0.1, ..., 10``.
_CHECK_TS = np.linspace(0.0, 10.0, 101)


#: |F| (relative to the weight m g) or sin(b3_c, b1_d) below this counts as singular.
_SINGULAR = 1e-9


def _gain(name: str, value) -> jax.Array:
    # Lee's theorem needs every gain positive: its condition, so GainConditionError.
    return jnp.asarray(positive_number(name, value, error=GainConditionError))


class LeeController(AbstractStaticController, AbstractExplainingController):
    """Lee's geometric tracking controller, ``u = (f, M)``.

    **Arguments:**

    - ``reference``: a [``FlatReference``][ambient.quadrotor.FlatReference] giving ``x_d(t)`` (and
      its derivatives) and ``b1_d(t)``; its state and input are what
      [``reference``][ambient.quadrotor.LeeController.reference] returns, so metrics measure the
      error against the flat reference (``R_d``, not ``R_c``).
    - ``quadrotor``: the model the controller believes in (its ``m``, ``J`` and ``g``); the
      plant simulated may differ.
    - ``k_x``, ``k_v``, ``k_R``, ``k_Omega``: positive gains. The defaults are Lee 2010's:
      ``k_x = 16 m``, ``k_v = 5.6 m``, ``k_R = 8.81``, ``k_Omega = 2.54``.
    - ``check_ts``: times between which the reference's state ``(x_d, v_d, R_d, Omega_d)`` must
      not jump (default ``t = 0, 0.1, ..., 10``; ``None`` skips the check).

    **Raises:** [``GainConditionError``][ambient.GainConditionError] for a gain that is not
    positive.
    """

    flat: FlatReference
    mass: jax.Array
    inertia: jax.Array
    gravity: jax.Array
    k_x: jax.Array
    k_v: jax.Array
    k_R: jax.Array
    k_Omega: jax.Array

    def __init__(
        self,
        reference: FlatReference,
        quadrotor: Quadrotor,
        *,
        k_x: float | None = None,
        k_v: float | None = None,
        k_R: float = 8.81,
        k_Omega: float = 2.54,
        check_ts=_CHECK_TS,
    ):
        if not isinstance(reference, FlatReference):
            raise ArgumentTypeError(
                f"reference must be an ambient.quadrotor.FlatReference, got "
                f"{type(reference).__name__}; a reference of another model (a rigid body's "
                "RigidBodyReference, say) does not give the flat outputs Lee's law tracks."
            )
        if not isinstance(quadrotor, Quadrotor):
            raise ArgumentTypeError(
                f"quadrotor must be an ambient.quadrotor.Quadrotor, got {type(quadrotor).__name__}."
            )
        if check_ts is not None:  # the flat state (x, v, R, Omega) must not jump
            columns = LAYOUT.columns()
            check_continuity(
                reference.state, check_ts, name="the flat reference's state",
                describe=lambda i: columns[i],
            )  # fmt: skip
        m = float(quadrotor.mass)
        self.flat = reference
        self.mass = quadrotor.mass
        self.inertia = quadrotor.inertia
        self.gravity = quadrotor.gravity
        self.k_x = _gain("k_x", 16.0 * m if k_x is None else k_x)
        self.k_v = _gain("k_v", 5.6 * m if k_v is None else k_v)
        self.k_R = _gain("k_R", k_R)
        self.k_Omega = _gain("k_Omega", k_Omega)

    # -- translational loop -----------------------------------------------------------------
    def force_command(self, t, p, v) -> jax.Array:
        """``F = -k_x e_x - k_v e_v - m g e3 + m a_d``, shape ``(3,)``; Lee asks for
        ``f R e3 = -F``."""
        e_x = p - self.flat.position(t)
        e_v = v - self.flat.velocity(t)
        e3 = jnp.asarray(E3)
        return (
            -self.k_x * e_x
            - self.k_v * e_v
            - self.mass * self.gravity * e3
            + self.mass * self.flat.acceleration(t)
        )

    def commanded_attitude(self, t, p, v) -> jax.Array:
        """``R_c`` from ``b3_c = -F / |F|`` and ``b1_d(t)``, shape ``(3, 3)``."""
        F = self.force_command(t, p, v)
        return frame_from_thrust_axis(-F / jnp.linalg.norm(F), self.flat.heading(t))

    def thrust(self, t, x) -> jax.Array:
        """``f = -F . R e3``, a scalar (negative when the body points the wrong way)."""
        p, v, R, _ = unpack_state(x)
        return -self.force_command(t, p, v) @ (R @ jnp.asarray(E3))

    def _acceleration(self, t, p, v, R) -> jax.Array:
        # The controller's model of dv/dt = g e3 - f/m R e3 under its own thrust.
        e3 = jnp.asarray(E3)
        f = -self.force_command(t, p, v) @ (R @ e3)
        return self.gravity * e3 - (f / self.mass) * (R @ e3)

    # -- R_c, Omega_c and dOmega_c along the closed loop -------------------------------------
    def _attitude_and_rate(self, t, p, v, R) -> tuple[jax.Array, jax.Array]:
        a = self._acceleration(t, p, v, R)
        R_c, dR_c = jax.jvp(self.commanded_attitude, (t, p, v), (jnp.ones_like(t), v, a))
        return R_c, so3.vee(R_c.T @ dR_c)

    def commanded(self, t, x) -> tuple[jax.Array, jax.Array, jax.Array]:
        """``(R_c, Omega_c, dOmega_c/dt)`` at time ``t`` and state ``x``, from one nested
        forward-mode pass (``dR/dt = R hat(Omega)`` on SO(3))."""
        p, v, R, Omega = unpack_state(x)
        t = jnp.asarray(t, dtype=jnp.float64)
        a = self._acceleration(t, p, v, R)
        (R_c, W_c), (_, dW_c) = jax.jvp(
            self._attitude_and_rate,
            (t, p, v, R),
            (jnp.ones_like(t), v, a, R @ so3.hat(Omega)),
        )
        return R_c, W_c, dW_c

    def attitude_error(self, t, x) -> jax.Array:
        """``e_R = vee(R_c^T R - R^T R_c) / 2``, shape ``(3,)``."""
        p, v, R, _ = unpack_state(x)
        return attitude_error(R, self.commanded_attitude(jnp.asarray(t, dtype=jnp.float64), p, v))

    # -- the law ------------------------------------------------------------------------------
    def control(self, t, x) -> jax.Array:
        """``(f, M)``, shape ``(4,)``."""
        _, _, R, Omega = unpack_state(x)
        R_c, W_c, dW_c = self.commanded(t, x)
        J = self.inertia
        Rt_Rc = R.T @ R_c
        e_R = attitude_error(R, R_c)
        e_W = Omega - Rt_Rc @ W_c
        M = (
            -self.k_R * e_R
            - self.k_Omega * e_W
            + jnp.cross(Omega, J @ Omega)
            - J @ (so3.hat(Omega) @ Rt_Rc @ W_c - Rt_Rc @ dW_c)
        )
        return jnp.concatenate([self.thrust(t, x)[None], M])

    def reference(self, t):
        return self.flat.state(t), self.flat.u(t)

    # -- singular points ------------------------------------------------------------------
    def explain_failure(self, t, x, z=None) -> str:
        """Which of the law's two singular points ``(t, x)`` is at (or ``""``): the commanded
        force ``F`` vanishes, so the thrust axis ``b3_c = -F / |F|`` is undefined; or the
        desired heading ``b1_d(t)`` is parallel to ``b3_c``, so ``b2_c = b3_c x b1_d / |...|``
        is undefined. Concrete values only (it runs after a run, for its message)."""
        p, v, _, _ = (np.asarray(a) for a in unpack_state(x))
        t = float(t)
        F = np.asarray(self.force_command(jnp.asarray(t), p, v))
        b1 = np.asarray(self.flat.heading(jnp.asarray(t)))
        nF, nb1 = float(np.linalg.norm(F)), float(np.linalg.norm(b1))
        weight = float(self.mass * self.gravity)
        if not np.isfinite(nF) or nF <= _SINGULAR * max(1.0, weight):
            return (
                f"Lee's controller is singular at t = {t:.6g}: the commanded force "
                f"F = -k_x e_x - k_v e_v - m g e3 + m a_d = {np.round(F, 6).tolist()} vanishes "
                f"(|F| = {nF:.3g}), so the thrust axis b3_c = -F/|F| is undefined. The position "
                "error cancels gravity there (or the reference asks for free fall); start "
                "elsewhere or lower the gains."
            )
        b3 = -F / nF
        sine = float(np.linalg.norm(np.cross(b3, b1))) / nb1 if nb1 > 0 else 0.0
        if not np.isfinite(sine) or sine <= _SINGULAR:
            return (
                f"Lee's controller is singular at t = {t:.6g}: the desired heading b1_d(t) = "
                f"{np.round(b1, 6).tolist()} is parallel to the commanded thrust axis b3_c = "
                f"{np.round(b3, 6).tolist()} (|b3_c x b1_d| / |b1_d| = {sine:.3g}), so "
                "b2_c = b3_c x b1_d / |b3_c x b1_d| and R_c are undefined. Choose a heading "
                "that stays away from the thrust axis."
            )
        return ""
