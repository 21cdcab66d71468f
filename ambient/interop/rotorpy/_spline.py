"""Piecewise polynomials in Bernstein form, and the Hermite interpolant through sampled
derivatives: how a ``rotorpy`` trajectory becomes a JAX function that autodiff can
differentiate four times."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..._errors import ArgumentError, ShapeError


class PiecewisePolynomial(eqx.Module):
    """``y(t) = sum_a c[a, i] binom(k-1, a) u^a (1 - u)^(k-1-a)`` with
    ``u = (t - t_i) / (t_{i+1} - t_i)`` on ``[t_i, t_{i+1}]``: Bernstein pieces (SciPy's
    ``BPoly`` layout), evaluated by de Casteljau's algorithm, which stays accurate under
    repeated autodiff where a power basis in ``t - t_i`` loses everything to cancellation.
    Outside ``[t_0, t_m]`` the end pieces extend. A JAX function of a scalar ``t`` returning
    shape ``(d,)``.

    **Arguments:** ``breaks``, shape ``(m + 1,)``, increasing; ``coefficients``, shape
    ``(k, m, d)``.
    """

    breaks: jax.Array
    coefficients: jax.Array

    def __init__(self, breaks, coefficients):
        breaks = np.asarray(breaks, dtype=np.float64)
        c = np.asarray(coefficients, dtype=np.float64)
        if breaks.ndim != 1 or c.ndim != 3 or c.shape[1] != breaks.size - 1 or breaks.size < 2:
            raise ShapeError(
                f"breaks must have shape (m + 1,) and coefficients (k, m, d), got "
                f"{breaks.shape} and {c.shape}."
            )
        if not np.all(np.diff(breaks) > 0):
            raise ArgumentError("breaks must increase strictly.")
        self.breaks = jnp.asarray(breaks)
        self.coefficients = jnp.asarray(c)

    def __call__(self, t) -> jax.Array:
        m = self.breaks.shape[0] - 1
        i = jnp.clip(jnp.searchsorted(self.breaks, t, side="right") - 1, 0, m - 1)
        u = (t - self.breaks[i]) / (self.breaks[i + 1] - self.breaks[i])
        b = self.coefficients[:, i, :]
        while b.shape[0] > 1:  # de Casteljau
            b = (1.0 - u) * b[:-1] + u * b[1:]
        return b[0]


def hermite(ts, derivatives) -> PiecewisePolynomial:
    """The piecewise polynomial through samples of a function and its derivatives: on each
    ``[t_i, t_{i+1}]`` the polynomial of degree ``2 r - 1`` that matches the ``r`` given
    values ``y, y', ..., y^(r-1)`` at both ends (SciPy's ``BPoly.from_derivatives``), so it
    is ``C^(r-1)``.

    **Arguments:** ``ts``, shape ``(N,)``, increasing; ``derivatives``, shape ``(N, r, d)``.
    """
    from scipy.interpolate import BPoly

    ts = np.asarray(ts, dtype=np.float64)
    D = np.asarray(derivatives, dtype=np.float64)
    if D.ndim != 3 or D.shape[0] != ts.size:
        raise ShapeError(
            f"derivatives must have shape (N, r, d) with N = {ts.size}, got {D.shape}."
        )
    pieces = [BPoly.from_derivatives(ts, D[:, :, j]).c for j in range(D.shape[2])]
    return PiecewisePolynomial(ts, np.stack(pieces, axis=-1))
