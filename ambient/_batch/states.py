"""Initial states of a sweep drawn row by row, so that memory is bounded by the chunk size."""

from __future__ import annotations

from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._errors import ArgumentTypeError, ShapeError
from .._validate import describe, positive_int, random_key, shape_str
from .chunks import pad_rows
from .fingerprint import digest, fingerprint

#: Rows are drawn in blocks of this many (a multiple of every SIMD width).
BLOCK = 64


@eqx.filter_jit
def _draw(sample, key, lo, count: int):
    rows = lo + jnp.arange(count)
    keys = jax.vmap(lambda i: jax.random.fold_in(key, i))(rows)
    return jax.vmap(sample)(keys)


class SampledStates:
    """``n`` initial states for [``ambient.simulate_batch``][], drawn one row at a time: row
    ``i`` is ``sample(jax.random.fold_in(key, i))``.

    A sweep then draws each chunk's rows when it runs that chunk, so memory is bounded by
    the chunk size whatever ``n`` is, and row ``i`` is the same for every ``chunk_size``.

    **Arguments:**

    - ``sample``: a JAX function of one ``jax.random`` key returning one state, shape
      ``(state_dim,)`` (e.g. ``ambient.rigid_body.sample_initial_state``).
    - ``key``: a ``jax.random`` key or an ``int`` seed.
    - ``n``: the number of states, a positive integer.

    **Raises:** [``ArgumentTypeError``][ambient.ArgumentTypeError] for a ``sample`` that is not
    callable or a bad key; [``ArgumentError``][ambient.ArgumentError] for ``n < 1``.
    """

    def __init__(self, sample: Callable[[jax.Array], jax.Array], key, n: int):
        if not callable(sample):
            raise ArgumentTypeError(
                f"sample must be a function of a jax.random key, got {describe(sample)}."
            )
        self.sample = sample
        self.key = random_key(key)
        self.n = positive_int("n", n)

    def __len__(self) -> int:
        return self.n

    def state_shape(self) -> tuple[int, ...]:
        """The shape of one state, by tracing ``sample`` once."""
        try:
            out = jax.eval_shape(self.sample, self.key)
        except Exception as e:
            raise ShapeError(f"sample(key) failed: {type(e).__name__}: {e}") from e
        return tuple(getattr(out, "shape", ()))

    def rows(self, lo: int, hi: int, pad_to: int | None = None) -> np.ndarray:
        """Rows ``lo:hi``, shape ``(hi - lo, state_dim)``, or ``(pad_to, state_dim)`` with the
        last row repeated when ``pad_to > hi - lo`` (a sweep's last chunk, so that every chunk
        has one shape and one compilation).

        They are drawn in blocks of ``BLOCK`` rows aligned on multiples of ``BLOCK``, by one
        compiled program: XLA's results can differ in the last bit between batch sizes, so
        a row is always computed in the same block at the same place, whatever the chunks.
        """
        first, last = lo // BLOCK, -(-hi // BLOCK)
        blocks = [
            np.asarray(_draw(self.sample, self.key, jnp.asarray(b * BLOCK, jnp.int64), BLOCK))
            for b in range(first, last)
        ]
        out = np.concatenate(blocks) if blocks else np.zeros((0, 0))
        if out.ndim != 2:
            raise ShapeError(
                f"sample(key) must return one state of shape (n,), got rows of shape "
                f"{shape_str(out.shape[1:])}."
            )
        start = lo - first * BLOCK
        out = out[start : start + hi - lo]
        return out if pad_to is None else pad_rows(out, pad_to)

    def fingerprint(self, notes: list[str]) -> dict:
        """What identifies these states in a sweep's manifest."""
        key = self.key
        if jnp.issubdtype(key.dtype, jax.dtypes.prng_key):
            key = jax.random.key_data(key)
        return {
            "sampler": fingerprint(self.sample, notes, "x0s.sample"),
            "key": digest(key),
            "n": self.n,
        }
