"""Reproducible samplers of initial conditions and parameters for Monte-Carlo sweeps.

Every sampler takes a ``jax.random`` key or an ``int`` seed first and returns NumPy arrays
with a leading axis ``n``; the same key always gives the same draws.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from ._validate import check_symmetric_positive_definite, concrete_matrix
from .manifolds import so3


def _key(key) -> jax.Array:
    if isinstance(key, bool):
        raise TypeError(f"key must be a jax.random key or an int seed, got {key!r}.")
    if isinstance(key, int | np.integer):
        return jax.random.PRNGKey(int(key))
    key = jnp.asarray(key)
    if key.shape != (2,) or key.dtype != jnp.uint32:
        raise TypeError(
            "key must be a jax.random key (jax.random.PRNGKey(seed)) or an int seed, got an "
            f"array of shape {key.shape} and dtype {key.dtype}."
        )
    return key


def _count(n) -> int:
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
        raise ValueError(f"n must be a positive integer, got {n!r}.")
    return int(n)


def _positive(name: str, value, *, allow_zero: bool = False) -> float:
    value = float(value)
    ok = np.isfinite(value) and (value >= 0 if allow_zero else value > 0)
    if not ok:
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} must be a finite number {bound}, got {value!r}.")
    return value


@functools.partial(jax.jit, static_argnums=1)
def _rotations(key, n):
    return jax.vmap(so3.random)(jax.random.split(key, n))


@functools.partial(jax.jit, static_argnums=1)
def _normal(key, shape):
    return jax.random.normal(key, shape, dtype=jnp.float64)


def sample_rotations(key, n: int) -> np.ndarray:
    """``n`` rotations drawn uniformly (Haar measure) on SO(3), shape ``(n, 3, 3)``.

    The angle of a uniform rotation has density ``(1 - cos t) / pi`` on ``[0, pi]``.
    """
    return np.asarray(_rotations(_key(key), _count(n)))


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
    n = _count(n)
    radius = _positive("radius", radius)
    if isinstance(dim, bool) or not isinstance(dim, int | np.integer) or dim < 1:
        raise ValueError(f"dim must be a positive integer, got {dim!r}.")
    c = np.zeros(dim) if center is None else concrete_matrix("center", center, (dim,))
    return radius * np.asarray(_ball(_key(key), n, int(dim))) + c


def _bounds(name: str, value) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 0:
        arr = np.full(3, float(arr))
    if arr.shape != (3,):
        raise ValueError(f"{name} must be a number or have shape (3,), got shape {arr.shape}.")
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise ValueError(f"{name} must hold finite positive moments, got {arr.tolist()}.")
    return arr


def sample_principal_moments(key, n: int, low, high) -> np.ndarray:
    """``n`` principal moments of inertia ``(J1, J2, J3)``, shape ``(n, 3)``, uniform on the
    box ``low <= J <= high`` conditioned on the triangle inequality ``J_i <= J_j + J_k``
    that every physical rigid body satisfies (rejection sampling).

    ``low`` and ``high`` are numbers or shape ``(3,)``, with ``0 < low <= high``.
    """
    n = _count(n)
    low, high = _bounds("low", low), _bounds("high", high)
    if np.any(low > high):
        raise ValueError(f"low must be <= high, got low = {low.tolist()}, high = {high.tolist()}.")
    for i in range(3):
        j, k = [a for a in range(3) if a != i]
        if low[i] > high[j] + high[k]:
            raise ValueError(
                f"No inertia in the box satisfies the triangle inequality: low[{i}] = "
                f"{low[i]:g} > high[{j}] + high[{k}] = {high[j] + high[k]:g}."
            )
    key = _key(key)
    found: list[np.ndarray] = []
    have = 0
    for attempt in range(1000):
        draw = np.asarray(
            jax.random.uniform(
                jax.random.fold_in(key, attempt),
                (max(2 * (n - have), 64), 3),
                dtype=jnp.float64,
                minval=low,
                maxval=high,
            )
        )
        total = draw.sum(axis=1, keepdims=True)
        ok = np.all(draw <= total - draw, axis=1)
        found.append(draw[ok])
        have += int(ok.sum())
        if have >= n:
            return np.concatenate(found)[:n]
    raise ValueError(
        f"The box low = {low.tolist()}, high = {high.tolist()} has almost no inertias that "
        "satisfy the triangle inequality; widen it."
    )


def sample_inertia(key, n: int, low, high, *, rotate: bool = True) -> np.ndarray:
    """``n`` inertia matrices ``Q diag(J) Q^T``, shape ``(n, 3, 3)``: principal moments ``J``
    from :func:`sample_principal_moments` and, with ``rotate``, principal axes ``Q``
    uniform on SO(3) (else ``Q = I``)."""
    k_moments, k_axes = jax.random.split(_key(key))
    J = sample_principal_moments(k_moments, n, low, high)
    if not rotate:
        return np.stack([np.diag(j) for j in J])
    Q = sample_rotations(k_axes, n)
    return np.einsum("nij,nj,nkj->nik", Q, J, Q)


def sample_inertia_near(key, n: int, nominal, spread: float) -> np.ndarray:
    """``n`` symmetric positive-definite matrices around ``nominal`` (shape ``(3, 3)``, SPD):
    ``N^(1/2) expm(spread S) N^(1/2)`` with ``S = (G + G^T) / sqrt(2)`` for a standard normal
    ``G`` (off-diagonal variance 1, diagonal 2). Always SPD; ``spread = 0`` returns
    ``nominal``. Shape ``(n, 3, 3)``."""
    n = _count(n)
    nominal = concrete_matrix("nominal", nominal, (3, 3))
    check_symmetric_positive_definite("nominal", nominal)
    spread = _positive("spread", spread, allow_zero=True)
    w, V = np.linalg.eigh(nominal)
    root = V @ np.diag(np.sqrt(w)) @ V.T
    g = np.asarray(_normal(_key(key), (n, 3, 3)))
    S = spread * (g + np.swapaxes(g, 1, 2)) / np.sqrt(2.0)
    ws, Vs = np.linalg.eigh(S)
    E = np.einsum("nij,nj,nkj->nik", Vs, np.exp(ws), Vs)
    out = root @ E @ root
    return 0.5 * (out + np.swapaxes(out, 1, 2))


def sample_rigid_body_states(key, n: int, *, rate_radius: float = 0.0) -> np.ndarray:
    """``n`` rigid-body states, shape ``(n, 12)`` in the convention of
    :func:`ambient.pack_state`: ``R`` uniform on SO(3) and ``Omega`` uniform in the ball of
    radius ``rate_radius`` (zero rates when ``rate_radius = 0``)."""
    n = _count(n)
    rate_radius = _positive("rate_radius", rate_radius, allow_zero=True)
    k_rot, k_rate = jax.random.split(_key(key))
    R = sample_rotations(k_rot, n).reshape(n, 9)
    rates = sample_ball(k_rate, n, rate_radius) if rate_radius > 0 else np.zeros((n, 3))
    return np.concatenate([R, rates], axis=1)
