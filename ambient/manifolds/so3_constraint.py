"""The SO(3) part of a model's manifold, shared by every model with an attitude ``R``.

A model whose state holds a rotation matrix ``R`` (the rigid body, the quadrotor) declares
the same constraint on it: ``f = R^T R - I`` flattened row-major (nine entries, six
independent, so codimension 6), on the domain ``W = {det R > 0}``, with ``S = k_e/2 I`` so
that ``V = k_e/4 ||R^T R - I||^2`` and ``-grad_R V = -k_e R (R^T R - I)``
``(rigid:tilde:eq)``. The functions here take ``R`` (shape ``(3, 3)``); each model slices it
from its own state through its layout.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from .._errors import ArgumentError
from .._validate import real_scalar
from . import so3

#: ``R^T R - I`` is symmetric: six independent entries.
CODIMENSION = 6


def constraint(R) -> jax.Array:
    """``R^T R - I`` flattened row-major, shape ``(9,)``; zero exactly on O(3)."""
    return (R.T @ R - jnp.eye(3)).reshape(9)


def constraint_weight(k_e) -> jax.Array:
    """``S = k_e/2 I`` as the 0-d ``k_e/2`` (no 9x9 matvec per evaluation), so
    ``grad_R V = k_e R (R^T R - I)``.

    The paper prints ``grad_R V = -k_e R (R^T R - I)``; that sign is a typo. Its modified
    dynamics ``(rigid:tilde:eq)`` subtract ``+k_e R (R^T R - I)``, as the library does.
    """
    return 0.5 * k_e


def domain_margin(R) -> jax.Array:
    """``det R``: ``f^-1(0)`` is O(3), and ``det R > 0`` keeps the SO(3) half."""
    return jnp.linalg.det(R)


def explain(R, tol: float) -> str:
    """Why the concrete ``R`` is not a rotation, with ``||R^T R - I||`` and ``det R``."""
    err, det = (float(v) for v in so3.distance_from_so3(R))
    return (
        f"R is not a rotation matrix: ||R^T R - I|| = {err:.3g} (tolerance {tol:.3g}), "
        f"det R = {det:.6g}."
    )


def check_gain(k_e) -> jax.Array:
    """``k_e`` as a 0-d array (so a new value reuses a compilation); an
    [``ArgumentError``][ambient.ArgumentError] unless it is a finite real number ``>= 0``."""
    value = real_scalar("k_e", k_e, what="a finite number >= 0")
    if not np.isfinite(value) or value < 0:
        raise ArgumentError(f"k_e must be a finite number >= 0, got {k_e!r}.")
    return jnp.asarray(value)
