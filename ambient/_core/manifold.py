"""The state manifold a system declares, as one composed value.

A system's manifold is ``M = {x in W : f(x) = 0}`` for a constraint ``f: R^n -> R^q`` and an
open domain ``W``, with the weight ``S`` of ``V = 1/2 f^T S f`` ``(Sigma:tilde)``. A system
holds one [``AbstractManifold``][ambient.AbstractManifold] as its
[``manifold``][ambient.AbstractSystem.manifold] and the contract's ``constraint``,
``constraint_weight``, ``codimension``, ``domain_margin`` and ``explain_manifold_error`` ask it.
Pieces are final classes: [``Unconstrained``][ambient.Unconstrained] (all of R^n),
[``LevelSet``][ambient.LevelSet] (a user's ``f`` and ``S``) and
[``SO3Constraint``][ambient.SO3Constraint] (a rotation matrix inside the state).
"""

from __future__ import annotations

import abc
from collections.abc import Callable
from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp

from .layout import safe_norm


class AbstractManifold(eqx.Module):
    """What the contract asks of a state manifold ``M = {x in W : f(x) = 0}``.

    Each method takes one state ``x`` of shape ``(n,)``. ``gain_name`` is how messages name
    the weight (``"S"``, or ``"k_e"`` for an SO(3) constraint).
    """

    gain_name: eqx.AbstractClassVar[str]

    @abc.abstractmethod
    def constraint(self, x: jax.Array) -> jax.Array:
        """``f(x)``, shape ``(q,)``; ``M = f^-1(0)`` inside the domain."""

    @abc.abstractmethod
    def weight(self) -> jax.Array:
        """``S``: symmetric positive semi-definite, shape ``(q, q)``, or a 0-d ``s`` meaning
        ``s I`` (which saves a ``(q, q)`` matrix-vector product per evaluation)."""

    @abc.abstractmethod
    def codimension(self) -> int:
        """``n - dim M``: the rank ``J_f`` must have on M."""

    @abc.abstractmethod
    def domain_margin(self, x: jax.Array) -> jax.Array:
        """A scalar that is positive exactly on the open domain ``W``."""

    @abc.abstractmethod
    def explain(self, x: jax.Array, tol: float) -> str:
        """Why the concrete ``x`` is farther than ``tol`` from M, in words."""


def explain_level_set(manifold: AbstractManifold, x, tol: float) -> str:
    """The message for a state off ``f^-1(0)``: ``||f(x)||`` and, outside ``W``, the margin."""
    f = float(safe_norm(manifold.constraint(x)))
    msg = f"x is not on the state manifold M = f^-1(0): ||f(x)|| = {f:.3g} (tolerance {tol:.3g})"
    margin = float(manifold.domain_margin(x))
    if not margin > 0:
        msg += f", and it lies outside the domain of f (domain margin {margin:.3g} <= 0)"
    return msg + "."


class Unconstrained(AbstractManifold):
    """All of R^n: no constraint (``q = 0``), ``W = R^n``."""

    gain_name: ClassVar[str] = "S"

    def constraint(self, x) -> jax.Array:
        return jnp.zeros((0,), dtype=jnp.result_type(float))

    def weight(self) -> jax.Array:
        return jnp.ones((), dtype=jnp.result_type(float))

    def codimension(self) -> int:
        return 0

    def domain_margin(self, x) -> jax.Array:
        return jnp.ones((), dtype=jnp.result_type(float))

    def explain(self, x, tol: float) -> str:
        return explain_level_set(self, x, tol)


class LevelSet(AbstractManifold):
    """``M = f^-1(0)`` in all of R^n, for a JAX function ``f`` of one state.

    **Arguments:** ``fn``, ``f(x)``, shape ``(n,)`` to ``(q,)``; ``S``, the weight (see
    [``weight``][ambient.AbstractManifold.weight]); ``codim``, ``n - dim M``. Nothing is
    checked here, so a system can build its manifold inside traced code from checked fields
    ([``ConstrainedSystem``][ambient.ConstrainedSystem] checks them).
    """

    fn: Callable
    S: jax.Array
    codim: int = eqx.field(static=True)
    gain_name: ClassVar[str] = "S"

    def constraint(self, x) -> jax.Array:
        return self.fn(x)

    def weight(self) -> jax.Array:
        return self.S

    def codimension(self) -> int:
        return self.codim

    def domain_margin(self, x) -> jax.Array:
        return jnp.ones((), dtype=jnp.result_type(float))

    def explain(self, x, tol: float) -> str:
        return explain_level_set(self, x, tol)
