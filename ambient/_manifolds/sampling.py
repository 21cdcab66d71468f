"""Reproducible samplers on manifolds (SO(3), balls), for Monte-Carlo sweeps.

Every sampler takes a ``jax.random`` key or an ``int`` seed first and returns NumPy arrays
with a leading axis ``n``; the same key always gives the same draws.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from .._validate import concrete_matrix, positive_int, positive_number, random_key
from . import so3


@functools.partial(jax.jit, static_argnums=1)
def _rotations(key, n):
    return jax.vmap(so3.random)(jax.random.split(key, n))


def sample_rotations(key, n: int) -> np.ndarray:
    """``n`` rotations drawn uniformly (Haar measure) on SO(3), shape ``(n, 3, 3)``.

    The angle of a uniform rotation has density ``(1 - cos t) / pi`` on ``[0, pi]``.
    """
    n = positive_int("n", n)
    return np.asarray(_rotations(random_key(key), n))


@functools.partial(jax.jit, static_argnums=(1, 2))
def _ball(key, n, dim):
    k_dir, k_rad = jax.random.split(key)
    g = jax.random.normal(k_dir, (n, dim), dtype=jnp.float64)
    # A normalised Gaussian is uniform on the sphere; radius U^(1/dim) makes the volume uniform.
    u = jax.random.uniform(k_rad, (n, 1), dtype=jnp.float64)
    return g / jnp.linalg.norm(g, axis=1, keepdims=True) * u ** (1.0 / dim)


def sample_ball(key, n: int, radius: float, dim: int = 3, center=None) -> np.ndarray:
    """``n`` points uniform in the ball ``||v - center|| <= radius`` of R^``dim``, shape
    ``(n, dim)``. ``center`` has shape ``(dim,)`` (default the origin)."""
    n = positive_int("n", n)
    radius = positive_number("radius", radius, what="a finite number > 0")
    dim = positive_int("dim", dim)
    c = np.zeros(dim) if center is None else concrete_matrix("center", center, (dim,))
    return radius * np.asarray(_ball(random_key(key), n, dim)) + c
