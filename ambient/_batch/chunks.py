"""How ``N`` rows split into chunks: the one chunker of the package.

Chunk ``i`` holds rows ``lo:hi = i * size : min((i + 1) * size, N)``; there are
``ceil(N / size)`` chunks and only the last may be short. Where every chunk must have one shape
(one compilation serves them all), the short one is padded to ``size`` rows by repeating its
last row (``pad_rows``), and in a mean a padding row weighs 0 (``Chunks.weights``).

A sweep's plan, the differentiable Monte-Carlo cost and the studies that loop over runs all
take their chunks from here ("One of each": one home for a job).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator

import numpy as np

from .._validate import positive_int


@dataclasses.dataclass(frozen=True)
class Chunks:
    """``n`` rows in chunks of ``size`` rows (``n >= 1``, ``size >= 1``; not checked here:
    ``at_most`` and ``dividing`` check what a user gives)."""

    n: int
    size: int

    @classmethod
    def at_most(cls, n: int, size, *, name: str = "chunk_size") -> Chunks:
        """Chunks of ``size`` rows, or one of all ``n`` when ``size > n``.

        **Raises:** [``ArgumentError``][ambient.ArgumentError] or
        [``ArgumentTypeError``][ambient.ArgumentTypeError] naming ``name`` for a ``size`` that
        is not a positive integer."""
        return cls(n, int(min(positive_int(name, size), n)))

    @classmethod
    def dividing(cls, n: int, size, *, name: str = "chunk") -> Chunks:
        """Chunks of the largest size ``<= size`` (and ``<= n``) that divides ``n``: every
        chunk full, none padded, one shape for all.

        **Raises:** as ``at_most``."""
        top = min(positive_int(name, size), n)
        return cls(n, max(d for d in range(1, top + 1) if n % d == 0))

    @property
    def count(self) -> int:
        """The number of chunks, ``ceil(n / size)``."""
        return -(-self.n // self.size)

    @property
    def padded(self) -> int:
        """The rows of all chunks with the last one padded, ``count * size``."""
        return self.count * self.size

    def bounds(self, i: int) -> tuple[int, int]:
        """Rows ``lo:hi`` of chunk ``i``."""
        return i * self.size, min((i + 1) * self.size, self.n)

    def __iter__(self) -> Iterator[tuple[int, int]]:
        """The bounds of every chunk, in order."""
        return (self.bounds(i) for i in range(self.count))

    def pad(self, rows: np.ndarray) -> np.ndarray:
        """All ``n`` rows (leading axis) padded to ``padded`` rows by repeating the last; a new
        array even when nothing is padded (the caller's array is never aliased)."""
        return pad_rows(np.array(rows, copy=True), self.padded)

    def weights(self) -> np.ndarray:
        """The weight of each of the ``padded`` rows in a mean: ``1 / n`` for a real row,
        ``0`` for a padding row; shape ``(padded,)``."""
        return np.r_[np.full(self.n, 1.0 / self.n), np.zeros(self.padded - self.n)]


def pad_rows(block, size: int, xp=np):
    """``block`` (its leading axis the rows of one chunk) padded to ``size`` rows by repeating its
    last row with ``xp`` (``numpy`` or ``jax.numpy``); ``block`` itself when it is not short."""
    short = size - block.shape[0]
    if short <= 0:
        return block
    return xp.concatenate([block, xp.repeat(block[-1:], short, axis=0)])
