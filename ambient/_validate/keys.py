"""Random keys and seeds."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from .._errors import ArgumentError, ArgumentTypeError
from .arrays import describe


def random_key(key, name: str = "key") -> jax.Array:
    """A ``jax.random`` key from a key (raw ``uint32`` of shape ``(2,)`` or typed) or an ``int``
    seed; [``ArgumentTypeError``][ambient.ArgumentTypeError] for anything else (booleans
    included), [``ArgumentError``][ambient.ArgumentError] for a seed outside int64."""
    if isinstance(key, bool | np.bool_):
        raise ArgumentTypeError(f"{name} must be a jax.random key or an int seed, got {key!r}.")
    if isinstance(key, int | np.integer):
        if not -(2**63) <= int(key) < 2**63:
            raise ArgumentError(f"{name} must be an int seed in [-2^63, 2^63), got {key}.")
        return jax.random.PRNGKey(int(key))
    if isinstance(key, jax.Array) and jnp.issubdtype(key.dtype, jax.dtypes.prng_key):
        return key
    try:
        arr = jnp.asarray(key)
    except (TypeError, ValueError):
        arr = None
    if arr is None or arr.shape != (2,) or arr.dtype != jnp.uint32:
        raise ArgumentTypeError(
            f"{name} must be a jax.random key (jax.random.PRNGKey(seed)) or an int seed, got "
            f"{describe(key)}."
        )
    return arr
