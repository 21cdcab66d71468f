"""The SO(3) part of a model's manifold: one definition, composed by every model whose state
holds an attitude ``R`` (the rigid body, the quadrotor).

The constraint on ``R`` is ``f = R^T R - I`` flattened row-major (nine entries, six
independent, so codimension 6), on the domain ``W = {det R > 0}``, with ``S = k_e/2 I`` so
that ``V = k_e/4 ||R^T R - I||^2`` and ``-grad_R V = -k_e R (R^T R - I)``
``(rigid:tilde:eq)``. The geodesic distance on the same component is the layout's
(``so3.component``).
"""

from __future__ import annotations

from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp

from .._core.layout import StateLayout
from .._core.manifold import AbstractManifold
from .._validate import positive_number
from . import so3


class SO3Constraint(AbstractManifold):
    """``M = {x : R^T R = I, det R > 0}`` for the rotation ``R`` stored row-major at
    ``x[start : start + 9]``; every other entry of the state is free.

    **Arguments:** ``k_e``, the constraint gain (a 0-d array, so a new value reuses a
    compilation; the model checks it once, at construction);
    ``start``, the index of ``R_11`` in the state (build it from a layout with
    [``of``][ambient.SO3Constraint.of]).
    """

    k_e: jax.Array
    start: int = eqx.field(static=True, default=0)
    gain_name: ClassVar[str] = "k_e"

    @classmethod
    def of(cls, layout: StateLayout, name: str, k_e) -> SO3Constraint:
        """The constraint on the rotation component ``name`` of ``layout``."""
        return cls(k_e, layout.slice(name).start)

    def rotation(self, x) -> jax.Array:
        """``R``, shape ``(3, 3)``, from a state."""
        return x[self.start : self.start + 9].reshape(3, 3)

    def constraint(self, x) -> jax.Array:
        """``R^T R - I`` flattened row-major, shape ``(9,)``; zero exactly on O(3)."""
        R = self.rotation(x)
        return (R.T @ R - jnp.eye(3)).reshape(9)

    def weight(self) -> jax.Array:
        """``S = k_e/2 I`` as the 0-d ``k_e/2`` (no 9x9 matvec per evaluation), so
        ``grad_R V = k_e R (R^T R - I)``.

        The paper prints ``grad_R V = -k_e R (R^T R - I)``; that sign is a typo. Its modified
        dynamics ``(rigid:tilde:eq)`` subtract ``+k_e R (R^T R - I)``, as the library does.
        """
        return 0.5 * self.k_e

    def codimension(self) -> int:
        """6: ``R^T R - I`` is symmetric, so six of its nine entries are independent."""
        return 6

    def domain_margin(self, x) -> jax.Array:
        """``det R``: ``f^-1(0)`` is O(3), and ``det R > 0`` keeps the SO(3) half."""
        return jnp.linalg.det(self.rotation(x))

    def explain(self, x, tol: float) -> str:
        """Why the concrete ``R`` is not a rotation, with ``||R^T R - I||`` and ``det R``."""
        err, det = (float(v) for v in so3.distance_from_so3(self.rotation(x)))
        return (
            f"R is not a rotation matrix: ||R^T R - I|| = {err:.3g} (tolerance {tol:.3g}), "
            f"det R = {det:.6g}."
        )


def check_gain(k_e) -> jax.Array:
    """``k_e`` as a 0-d array (so a new value reuses a compilation); an
    [``ArgumentError``][ambient.ArgumentError] unless it is a finite real number ``>= 0``."""
    return jnp.asarray(positive_number("k_e", k_e, allow_zero=True, what="a finite number >= 0"))
