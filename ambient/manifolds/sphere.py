"""The unit sphere S^2 inside R^3.

Every function takes one point (shape ``(3,)``); batch with ``jax.vmap``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from .._errors import NotOnManifoldError
from .._validate import check_shape, is_concrete

_HINT = "Functions in ambient.sphere take one point; batch with jax.vmap."


def _vec(name, v):
    return check_shape(name, v, (3,), hint=_HINT)


def project(v) -> jax.Array:
    """The nearest point of S^2 to ``v != 0``: ``v / |v|``, shape ``(3,)``."""
    v = _vec("v", v)
    return v / jnp.linalg.norm(v)


def tangent_projection(q, v) -> jax.Array:
    """The part of ``v`` tangent at ``q``: ``v - (q . v) q / |q|^2``, shape ``(3,)``.

    For ``q`` on S^2 this is ``(I - q q^T) v``.
    """
    q, v = _vec("q", q), _vec("v", v)
    return v - (q @ v) / (q @ q) * q


def distance(q1, q2) -> jax.Array:
    """Geodesic (great-circle) distance in ``[0, pi]`` between two unit vectors."""
    q1, q2 = _vec("q1", q1), _vec("q2", q2)
    # atan2 keeps full accuracy near 0 and pi, where arccos(q1 . q2) does not.
    return jnp.arctan2(jnp.linalg.norm(jnp.cross(q1, q2)), q1 @ q2)


def random(key) -> jax.Array:
    """A point drawn uniformly on S^2 from a ``jax.random`` key or an ``int`` seed."""
    if isinstance(key, int | np.integer):
        key = jax.random.PRNGKey(int(key))
    return project(jax.random.normal(key, (3,), dtype=jnp.float64))


def check(q, tol: float = 1e-9, *, name: str = "q") -> jax.Array:
    """Return ``q`` if ``| |q| - 1 | <= tol``; raise :class:`NotOnManifoldError` if not."""
    q = _vec(name, q)
    if is_concrete(q):
        err = abs(float(jnp.linalg.norm(q)) - 1.0)
        if not np.isfinite(err) or err > tol:
            raise NotOnManifoldError(
                f"{name} is not on the unit sphere: | |{name}| - 1 | = {err:.3g} "
                f"(tolerance {tol:.3g})."
            )
    return q
