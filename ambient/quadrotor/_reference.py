"""The quadrotor's flat reference: ``(x, v, R, Omega)_d(t)`` and ``(f, M)_d(t)`` from a
desired position ``x_d(t)`` and heading direction ``b1_d(t)``, every derivative by autodiff.

The quadrotor is differentially flat in ``(x, b1)``. With ``a_d = d^2 x_d / dt^2``, the thrust
direction and magnitude follow from ``m a_d = m g e3 - f R e3``:

    b3_d = (g e3 - a_d) / |g e3 - a_d|,   f_d = m |g e3 - a_d|,
    b2_d = b3_d x b1_d / |b3_d x b1_d|,   R_d = [b2_d x b3_d, b2_d, b3_d],
    Omega_d = vee(R_d^T dR_d/dt),         M_d = J dOmega_d/dt + Omega_d x J Omega_d,

so ``x_d`` must be four times differentiable and ``b1_d`` twice, and ``b1_d`` must never be
parallel to ``b3_d``. The result satisfies the dynamics exactly (to rounding):
[``ambient.linearize_along``][] checks it.
"""

from __future__ import annotations

from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._design.linearize import TrajectoryLinearization, linearize_along
from .._errors import ArgumentTypeError, ShapeError
from .._manifolds import so3
from .._validate import as_real_array, concrete_matrix, finite_number, shape_str
from ._model import E3, Quadrotor, pack_state


def _time(t) -> jax.Array:
    return jnp.asarray(t, dtype=jnp.float64)


def frame_from_thrust_axis(b3, b1) -> jax.Array:
    """``[b2 x b3, b2, b3]`` with ``b2 = b3 x b1 / |b3 x b1|``: the rotation whose third axis
    is the unit vector ``b3`` and whose first axis is ``b1`` projected onto the plane normal
    to ``b3`` (Lee 2010). Shape ``(3, 3)``."""
    b2 = jnp.cross(b3, b1)
    b2 = b2 / jnp.linalg.norm(b2)
    return jnp.stack([jnp.cross(b2, b3), b2, b3], axis=1)


class FlatReference(eqx.Module):
    """A reference for [``Quadrotor``][ambient.quadrotor.Quadrotor] built from its flat outputs.

    **Arguments:**

    - ``position``: ``x_d(t)``, a JAX function of a scalar time returning shape ``(3,)``,
      four times differentiable.
    - ``heading``: ``b1_d(t)``, returning shape ``(3,)``, twice differentiable, never parallel
      to the thrust axis.
    - ``quadrotor``: the model whose mass, inertia and gravity the reference obeys.

    **Raises:** [``ShapeError``][ambient.ShapeError] when ``position`` or ``heading`` returns
    another shape.
    """

    position: Callable
    heading: Callable
    mass: jax.Array
    inertia: jax.Array
    gravity: jax.Array

    def __init__(self, position: Callable, heading: Callable, quadrotor: Quadrotor):
        if not isinstance(quadrotor, Quadrotor):
            raise ArgumentTypeError(
                f"quadrotor must be an ambient.quadrotor.Quadrotor, got {type(quadrotor).__name__}."
            )
        for name, fn in (("position", position), ("heading", heading)):
            if not callable(fn):
                raise ArgumentTypeError(
                    f"{name} must be a JAX function of the time t returning shape (3,), got "
                    f"{type(fn).__name__}."
                )
        t = jnp.zeros(())
        for name, fn in (("position", position), ("heading", heading)):
            shape = tuple(jax.eval_shape(fn, t).shape)
            if shape != (3,):
                raise ShapeError(
                    f"{name}(t) must return shape (3,) for a scalar t, got shape "
                    f"{shape_str(shape)}."
                )
        self.position = position
        self.heading = heading
        self.mass = quadrotor.mass
        self.inertia = quadrotor.inertia
        self.gravity = quadrotor.gravity

    # Each derivative comes with its primal from one jax.jvp (jacfwd would drop the primal
    # and compute it again): this halves the traced expression and the compile time.
    def _x_v(self, t):
        return jax.jvp(self.position, (t,), (jnp.ones_like(t),))

    def _x_v_a(self, t):
        (x, v), (_, a) = jax.jvp(self._x_v, (t,), (jnp.ones_like(t),))
        return x, v, a

    def velocity(self, t) -> jax.Array:
        """``v_d = dx_d/dt``, shape ``(3,)``."""
        return self._x_v(_time(t))[1]

    def acceleration(self, t) -> jax.Array:
        """``a_d = d^2 x_d/dt^2``, shape ``(3,)``."""
        return self._x_v_a(_time(t))[2]

    def _thrust_vector(self, a) -> jax.Array:
        # f_d R_d e3 = m (g e3 - a_d)
        return self.mass * (self.gravity * jnp.asarray(E3) - a)

    def thrust(self, t) -> jax.Array:
        """``f_d = m |g e3 - a_d|``, a scalar."""
        return jnp.linalg.norm(self._thrust_vector(self.acceleration(t)))

    def attitude(self, t) -> jax.Array:
        """``R_d(t)``, shape ``(3, 3)``."""
        fv = self._thrust_vector(self.acceleration(t))
        return frame_from_thrust_axis(fv / jnp.linalg.norm(fv), self.heading(t))

    def _R_W(self, t):
        R, dR = jax.jvp(self.attitude, (t,), (jnp.ones_like(t),))
        return R, so3.vee(R.T @ dR)

    def _R_W_dW(self, t):
        (R, W), (_, dW) = jax.jvp(self._R_W, (t,), (jnp.ones_like(t),))
        return R, W, dW

    def angular_velocity(self, t) -> jax.Array:
        """``Omega_d = vee(R_d^T dR_d/dt)``, shape ``(3,)``."""
        return self._R_W(_time(t))[1]

    def angular_acceleration(self, t) -> jax.Array:
        """``dOmega_d/dt``, shape ``(3,)``."""
        return self._R_W_dW(_time(t))[2]

    def torque(self, t) -> jax.Array:
        """``M_d = J dOmega_d/dt + Omega_d x J Omega_d``, shape ``(3,)``."""
        _, W, dW = self._R_W_dW(_time(t))
        J = self.inertia
        return J @ dW + jnp.cross(W, J @ W)

    def state(self, t) -> jax.Array:
        """``(x_d, v_d, R_d, Omega_d)``, shape ``(18,)``."""
        t = _time(t)
        x, v = self._x_v(t)
        R, W = self._R_W(t)
        return pack_state(x, v, R, W)

    def u(self, t) -> jax.Array:
        """``(f_d, M_d)``, shape ``(4,)``."""
        t = _time(t)
        _, W, dW = self._R_W_dW(t)
        J = self.inertia
        M = J @ dW + jnp.cross(W, J @ W)
        return jnp.concatenate([self.thrust(t)[None], M])

    def linearize(
        self, quadrotor: Quadrotor, ts, *, tol: float = 1e-10
    ) -> TrajectoryLinearization:
        """[``ambient.linearize_along``][] this reference for ``quadrotor``: it checks at the
        times ``ts`` (shape ``(T,)``) that ``x_d(t)`` stays on M and that
        ``dx_d/dt = X~(x_d, u_d)`` to ``tol``, raising
        [``ReferenceTrajectoryError``][ambient.ReferenceTrajectoryError] otherwise."""
        return linearize_along(quadrotor, self.state, self.u, ts, tol=tol)


class HarmonicPosition(eqx.Module):
    """``x_d(t) = offset + velocity t + sin_amplitude sin(w t) + cos_amplitude cos(w t)``.

    Its parameters are arrays (shape ``(3,)`` each, ``w`` a scalar), so references that
    differ only in them share one compilation. A JAX function of a scalar ``t`` returning
    shape ``(3,)``.
    """

    offset: jax.Array
    velocity: jax.Array
    sin_amplitude: jax.Array
    cos_amplitude: jax.Array
    frequency: jax.Array

    def __init__(
        self, offset=0.0, velocity=0.0, sin_amplitude=0.0, cos_amplitude=0.0, frequency=0.0
    ):
        def vec(name, v):
            if isinstance(v, bool):
                finite_number(name, v)  # refuses a flag with the one message
            arr = np.asarray(as_real_array(name, v), dtype=np.float64)
            if arr.shape not in ((), (1,), (3,)):
                raise ShapeError(
                    f"{name} must be a number or have shape (3,), got shape {shape_str(arr.shape)}."
                )
            arr = np.broadcast_to(arr, (3,))
            return jnp.asarray(concrete_matrix(name, arr, (3,)))

        self.offset = vec("offset", offset)
        self.velocity = vec("velocity", velocity)
        self.sin_amplitude = vec("sin_amplitude", sin_amplitude)
        self.cos_amplitude = vec("cos_amplitude", cos_amplitude)
        self.frequency = jnp.asarray(finite_number("frequency", frequency))

    def __call__(self, t) -> jax.Array:
        wt = self.frequency * t
        return (
            self.offset
            + self.velocity * t
            + self.sin_amplitude * jnp.sin(wt)
            + self.cos_amplitude * jnp.cos(wt)
        )


class PlanarHeading(eqx.Module):
    """``b1_d(t) = (cos(w t + yaw), sin(w t + yaw), 0)``: a heading turning at rate ``w``
    (rad/s) from ``yaw`` (rad). A JAX function of a scalar ``t`` returning shape ``(3,)``."""

    rate: jax.Array
    yaw: jax.Array

    def __init__(self, rate=0.0, yaw=0.0):
        self.rate = jnp.asarray(finite_number("rate", rate))
        self.yaw = jnp.asarray(finite_number("yaw", yaw))

    def __call__(self, t) -> jax.Array:
        a = self.rate * t + self.yaw
        return jnp.stack([jnp.cos(a), jnp.sin(a), jnp.zeros_like(a)])


def hover_reference(quadrotor: Quadrotor, position=(0.0, 0.0, 0.0), yaw: float = 0.0):
    """The flat reference of a hover at ``position`` (shape ``(3,)``) with heading
    ``b1_d = (cos yaw, sin yaw, 0)``; Lee's case 2 with the defaults."""
    return FlatReference(HarmonicPosition(offset=position), PlanarHeading(0.0, yaw), quadrotor)


def lee_case1_reference(quadrotor: Quadrotor) -> FlatReference:
    """Lee 2010's case 1: ``x_d = (0.4 t, 0.4 sin(pi t), 0.6 cos(pi t))``,
    ``b1_d = (cos(pi t), sin(pi t), 0)``."""
    position = HarmonicPosition(
        velocity=(0.4, 0.0, 0.0),
        sin_amplitude=(0.0, 0.4, 0.0),
        cos_amplitude=(0.0, 0.0, 0.6),
        frequency=np.pi,
    )
    return FlatReference(position, PlanarHeading(np.pi), quadrotor)
