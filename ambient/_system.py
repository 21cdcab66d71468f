"""The contract between a model and the simulator.

A system is an ambient control system ``dx/dt = vector_field(x, u)`` on R^n with inputs in
R^m, written for one state ``x`` of shape ``(n,)`` and one input ``u`` of shape ``(m,)``.
"""

from __future__ import annotations

import abc

import equinox as eqx
import jax


class AbstractSystem(eqx.Module):
    """A control system on R^``state_dim`` with inputs in R^``input_dim``."""

    # Concrete systems set these as static fields (RigidBody: 12 and 3).
    state_dim: eqx.AbstractVar[int]
    input_dim: eqx.AbstractVar[int]

    @abc.abstractmethod
    def vector_field(self, x: jax.Array, u: jax.Array) -> jax.Array:
        """``dx/dt`` at state ``x`` (shape ``(n,)``) and input ``u`` (shape ``(m,)``)."""

    @abc.abstractmethod
    def check_state(self, x, tol: float | None = 1e-6) -> jax.Array:
        """Return ``x`` as an array of shape ``(n,)``; raise if it is malformed.

        With a float ``tol``, also raise :class:`~ambient.NotOnManifoldError` when ``x`` is
        farther than ``tol`` from the state manifold. ``tol=None`` skips that check.
        """

    @abc.abstractmethod
    def metrics(self, x: jax.Array, x_ref: jax.Array) -> dict[str, jax.Array]:
        """Scalar errors of state ``x`` against reference ``x_ref`` (both shape ``(n,)``)."""
