"""The unit sphere S^2 inside R^3.

Every function takes one point (shape ``(3,)``); batch with ``jax.vmap``.

Inputs off the sphere: ``project`` projects (``v / |v|``); ``tangent_projection`` and
``distance`` are defined for any non-zero vectors (``distance`` is the angle between their
directions). A zero vector names no direction: concrete, it raises
[``ArgumentError``][ambient.ArgumentError]; traced, it gives NaN.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from .._core.layout import Component
from .._errors import ArgumentError, NotOnManifoldError
from .._validate import check_finite, check_shape, is_concrete, positive_number, random_key

_HINT = "Functions in ambient.sphere take one point; batch with jax.vmap."


def _vec(name, v):
    return check_shape(name, v, (3,), hint=_HINT)


def _nonzero(name, v):
    v = _vec(name, v)
    check_finite(name, v)
    if is_concrete(v) and not float(jnp.linalg.norm(v)) > 0:
        raise ArgumentError(f"{name} must be a non-zero vector; zero names no direction.")
    return v


def project(v) -> jax.Array:
    """The nearest point of S^2 to ``v != 0``: ``v / |v|``, shape ``(3,)``."""
    v = _nonzero("v", v)
    return v / jnp.linalg.norm(v)


def tangent_projection(q, v) -> jax.Array:
    """The part of ``v`` tangent at ``q``: ``v - (q . v) q / |q|^2``, shape ``(3,)``.

    For ``q`` on S^2 this is ``(I - q q^T) v``.
    """
    q, v = _nonzero("q", q), _vec("v", v)
    return v - (q @ v) / (q @ q) * q


def distance(q1, q2) -> jax.Array:
    """Geodesic (great-circle) distance in ``[0, pi]`` between two unit vectors."""
    q1, q2 = _nonzero("q1", q1), _nonzero("q2", q2)
    zero = (q1 @ q1 == 0) | (q2 @ q2 == 0)  # traced zero vectors: NaN, not 0
    # atan2 keeps full accuracy near 0 and pi, where arccos(q1 . q2) does not.
    d = jnp.arctan2(jnp.linalg.norm(jnp.cross(q1, q2)), q1 @ q2)
    return jnp.where(zero, jnp.nan, d)


def component(name: str) -> Component:
    """A state [``Component``][ambient.Component] holding a unit vector, shape ``(3,)``,
    measured by the great-circle angle on S^2 ([``distance``][ambient.sphere.distance], in
    ``"rad"``)."""
    return Component(name, (3,), distance, "rad")


def random(key) -> jax.Array:
    """A point drawn uniformly on S^2 from a ``jax.random`` key or an ``int`` seed."""
    key = random_key(key)  # an int seed too; booleans and seeds past int64 refused
    return project(jax.random.normal(key, (3,), dtype=jnp.float64))


def check(q, tol: float = 1e-9, *, name: str = "q") -> jax.Array:
    """Return ``q`` if ``| |q| - 1 | <= tol``; raise
    [``NotOnManifoldError``][ambient.NotOnManifoldError] if not."""
    q = _vec(name, q)
    tol = positive_number("tol", tol, allow_zero=True)
    if is_concrete(q):
        err = abs(float(jnp.linalg.norm(q)) - 1.0)
        if not np.isfinite(err) or err > tol:
            raise NotOnManifoldError(
                f"{name} is not on the unit sphere: | |{name}| - 1 | = {err:.3g} "
                f"(tolerance {tol:.3g})."
            )
    return q
