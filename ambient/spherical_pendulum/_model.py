"""The spherical pendulum on TS^2, inside R^6, built through
[``ConstrainedSystem``][ambient.ConstrainedSystem].

Public through the namespace [``ambient.spherical_pendulum``][].

State ``x = (q, dq)``, shape ``(6,)``: ``q`` (shape ``(3,)``) is the unit vector from the
pivot to the bob, ``dq`` its velocity. ``M = TS^2 = {|q| = 1, q . dq = 0}``. ``q = e3`` is the
upright (inverted) position; gravity pulls along ``-e3``. The input is a torque ``tau`` about
the pivot (shape ``(3,)``); its component along ``q`` does nothing.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from .._core.constrained import ConstrainedSystem
from .._core.layout import Component, StateLayout
from .._validate import check_shape, positive_number

#: ``(q (3,), dq (3,))``; distances are ambient (Euclidean), as for any ConstrainedSystem.
LAYOUT = StateLayout((Component.euclidean("q", 3), Component.euclidean("dq", 3)))


def pack_state(q, dq) -> jax.Array:
    """Pack ``q`` and ``dq`` (shapes ``(3,)``) into a state of shape ``(6,)``."""
    return jnp.concatenate([check_shape("q", q, (3,)), check_shape("dq", dq, (3,))])


def upright_state() -> jax.Array:
    """The upright equilibrium ``(e3, 0)``, shape ``(6,)`` (with zero torque)."""
    return jnp.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0])


def constraint(x) -> jax.Array:
    """``f(q, dq) = (|q|^2 - 1, q . dq)``, shape ``(2,)``; ``TS^2 = f^-1(0)``."""
    q, dq = x[:3], x[3:]
    return jnp.array([q @ q - 1.0, q @ dq])


class _PendulumDynamics(eqx.Module):
    # A module, not a closure, so that pendulums with other parameters or gains reuse the
    # compiled simulation (its parameters are traced arrays).
    g: jax.Array
    l: jax.Array
    m: jax.Array

    def __call__(self, x, tau):
        q, dq = x[:3], x[3:]
        qq = q @ q
        gravity_acc = -(self.g / self.l) * jnp.array([0.0, 0.0, 1.0])
        tangential = gravity_acc - (q @ gravity_acc) / qq * q
        ddq = -(dq @ dq) / qq * q + tangential + jnp.cross(tau, q) / (self.m * self.l**2)
        return jnp.concatenate([dq, ddq])


def system(
    gravity: float = 9.81, length: float = 1.0, mass: float = 1.0, gain=1.0
) -> ConstrainedSystem:
    """The spherical pendulum, a point mass on a massless rod, as a modified ambient system.

    The ambient dynamics on R^6 (``q != 0``) are:

        dq/dt  = dq
        ddq/dt = -(|dq|^2 / |q|^2) q + P(q) (-(g / l) e3) + (tau x q) / (m l^2),
        P(q)   = I - q q^T / |q|^2

    Every set ``{|q| = r, q . dq = 0}`` is invariant under them (``q . dq`` is conserved and
    ``d|q|^2/dt = 2 q . dq``), so TS^2 is a leaf of an invariant foliation, as section "The
    Setup" requires. The library then subtracts ``grad V``, ``V = 1/2 f^T S f`` with
    [``constraint``][ambient.spherical_pendulum.constraint].

    **Arguments:** ``gravity``, ``length``, ``mass`` (positive); ``gain``: ``S`` as for
    [``ConstrainedSystem``][ambient.ConstrainedSystem] (a scalar ``>= 0`` or a 2x2
    positive-definite matrix).
    """
    # Physical parameters, not gains: ArgumentError (NaN and booleans refused too).
    g = positive_number("gravity", gravity, allow_zero=True, what="a finite number >= 0")
    l = positive_number("length", length, what="a finite number > 0")
    m = positive_number("mass", mass, what="a finite number > 0")
    dynamics = _PendulumDynamics(jnp.asarray(g), jnp.asarray(l), jnp.asarray(m))
    return ConstrainedSystem(dynamics, 6, 3, constraint, gain, manifold_dim=4, layout=LAYOUT)
