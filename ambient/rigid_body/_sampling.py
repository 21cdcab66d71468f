"""Samplers of rigid-body states and inertias for Monte-Carlo sweeps.

Each takes a ``jax.random`` key or an ``int`` seed first and returns NumPy arrays with a
leading axis ``n``; the same key always gives the same draws.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from .._errors import ArgumentError
from .._manifolds import so3
from .._manifolds.sampling import sample_ball, sample_rotations
from .._validate import (
    as_real_array,
    check_bool,
    check_symmetric_positive_definite,
    concrete_matrix,
    positive_int,
    positive_number,
    random_key,
)


@functools.partial(jax.jit, static_argnums=1)
def _normal(key, shape):
    return jax.random.normal(key, shape, dtype=jnp.float64)


def _bounds(name: str, value) -> np.ndarray:
    arr = np.asarray(as_real_array(name, value), dtype=np.float64)
    if arr.ndim == 0:
        arr = np.full(3, float(arr))
    if arr.shape != (3,):
        raise ArgumentError(f"{name} must be a number or have shape (3,), got shape {arr.shape}.")
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise ArgumentError(f"{name} must hold finite positive moments, got {arr.tolist()}.")
    return arr


def sample_principal_moments(key, n: int, low, high) -> np.ndarray:
    """``n`` principal moments of inertia ``(J1, J2, J3)``, shape ``(n, 3)``, uniform on the
    box ``low <= J <= high`` conditioned on the triangle inequality ``J_i <= J_j + J_k``
    that every physical rigid body satisfies (rejection sampling).

    ``low`` and ``high`` are numbers or shape ``(3,)``, with ``0 < low <= high``.
    """
    n = positive_int("n", n)
    low, high = _bounds("low", low), _bounds("high", high)
    if np.any(low > high):
        raise ArgumentError(
            f"low must be <= high, got low = {low.tolist()}, high = {high.tolist()}."
        )
    for i in range(3):
        j, k = [a for a in range(3) if a != i]
        if low[i] > high[j] + high[k]:
            raise ArgumentError(
                f"No inertia in the box satisfies the triangle inequality: low[{i}] = "
                f"{low[i]:g} > high[{j}] + high[{k}] = {high[j] + high[k]:g}."
            )
    key = random_key(key)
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
    raise ArgumentError(
        f"The box low = {low.tolist()}, high = {high.tolist()} has almost no inertias that "
        "satisfy the triangle inequality; widen it."
    )


def sample_inertia(key, n: int, low, high, *, rotate: bool = True) -> np.ndarray:
    """``n`` inertia matrices ``Q diag(J) Q^T``, shape ``(n, 3, 3)``: principal moments ``J`` from
    [``sample_principal_moments``][ambient.rigid_body.sample_principal_moments] and, with
    ``rotate``, principal axes ``Q`` uniform on SO(3) (else ``Q = I``)."""
    n = positive_int("n", n)
    rotate = check_bool("rotate", rotate)
    k_moments, k_axes = jax.random.split(random_key(key))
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
    n = positive_int("n", n)
    nominal = concrete_matrix("nominal", nominal, (3, 3))
    check_symmetric_positive_definite("nominal", nominal)
    spread = positive_number("spread", spread, allow_zero=True, what="a finite number >= 0")
    w, V = np.linalg.eigh(nominal)
    root = V @ np.diag(np.sqrt(w)) @ V.T
    g = np.asarray(_normal(random_key(key), (n, 3, 3)))
    S = spread * (g + np.swapaxes(g, 1, 2)) / np.sqrt(2.0)
    ws, Vs = np.linalg.eigh(S)
    E = np.einsum("nij,nj,nkj->nik", Vs, np.exp(ws), Vs)
    out = root @ E @ root
    return 0.5 * (out + np.swapaxes(out, 1, 2))


def sample_states(key, n: int, *, rate_radius: float = 0.0) -> np.ndarray:
    """``n`` rigid-body states, shape ``(n, 12)`` in the convention of
    [``pack_state``][ambient.rigid_body.pack_state]: ``R`` uniform on SO(3) and ``Omega`` uniform
    in the ball of radius ``rate_radius`` (zero rates when ``rate_radius = 0``)."""
    n = positive_int("n", n)
    rate_radius = positive_number(
        "rate_radius", rate_radius, allow_zero=True, what="a finite number >= 0"
    )
    k_rot, k_rate = jax.random.split(random_key(key))
    R = sample_rotations(k_rot, n).reshape(n, 9)
    rates = sample_ball(k_rate, n, rate_radius) if rate_radius > 0 else np.zeros((n, 3))
    return np.concatenate([R, rates], axis=1)


def sample_initial_state(key, rate_radius: float) -> jax.Array:
    """One rigid-body state, shape ``(12,)``, from one ``jax.random`` key: ``R`` uniform
    (Haar) on SO(3) and ``Omega`` uniform in the ball of radius ``rate_radius``.

    Traceable, for [``SampledStates``][ambient.SampledStates], which draws row ``i`` from
    ``fold_in(key, i)``: ``SampledStates(partial(sample_initial_state, rate_radius=r), seed, n)``
    is what ``ambient sweep`` runs."""
    k_rot, k_dir, k_rad = jax.random.split(key, 3)
    g = jax.random.normal(k_dir, (3,), dtype=jnp.float64)
    u = jax.random.uniform(k_rad, (), dtype=jnp.float64)
    # A normalised Gaussian is uniform on the sphere; radius u^(1/3) makes the volume uniform.
    omega = rate_radius * g / jnp.linalg.norm(g) * jnp.cbrt(u)
    return jnp.concatenate([so3.random(k_rot).reshape(9), omega])
