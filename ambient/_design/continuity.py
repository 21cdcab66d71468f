"""References checked as functions, not only at points: jumps between the sample times.

A reference ``x(t)`` checked only at sample times can jump between them (a piecewise
definition, a ``jnp.where``) while every pointwise residual vanishes: autodiff differentiates
each piece, so ``dx/dt`` never sees the jump. Between two sample times ``a < b`` a continuous
``x`` satisfies ``x(b) - x(a) = int_a^b dx/dt dt``; a jump of size ``J`` leaves that residual at
``|J|`` however finely the integral is taken. The check computes the residual with composite
Simpson rules on 4, 8 and 16 sub-intervals: for a smooth ``x`` it falls about 16-fold per
halving (or is at rounding), for a jump it stays put. An interval counts as a jump when the
finest residual exceeds ``tol (1 + max |x|)`` and did not fall by a quarter at either
refinement. One vmapped, jitted program per reference structure (the function's pytree
structure), so the check costs little at construction.
"""

from __future__ import annotations

from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._errors import ReferenceTrajectoryError
from .._validate import time_grid, tolerance

#: Simpson sub-intervals per sample interval at the finest level (the levels are 4, 8, 16).
_FINEST = 16
#: A residual that falls by less than this factor at a refinement is not converging.
_STALL = 0.75


def _simpson_residuals(fn, a, b):
    """``|fn(b) - fn(a) - int_a^b fn'|`` (max over entries) for 4, 8, 16 sub-intervals, and the
    entry where the finest is largest."""
    s = jnp.linspace(0.0, 1.0, 2 * _FINEST + 1)
    nodes = a + (b - a) * s
    d = jax.vmap(jax.jacfwd(fn))(nodes)  # (2 * 16 + 1, k)
    delta = fn(b) - fn(a)
    out = []
    for level in (4, 8, 16):
        step = _FINEST // level
        sub = d[::step]  # 2 * level + 1 nodes
        w = jnp.ones(2 * level + 1).at[1:-1:2].set(4.0).at[2:-1:2].set(2.0)
        integral = (b - a) / (6.0 * level) * (w @ sub)
        out.append(jnp.abs(delta - integral))
    scale = jnp.max(jnp.abs(fn(a)))
    fine = out[2]
    return jnp.max(out[0]), jnp.max(out[1]), jnp.max(fine), jnp.argmax(fine), scale


@eqx.filter_jit  # compiled once per function structure (a Partial's arrays are traced)
def _interval_residuals(fn, ts):
    return jax.vmap(lambda a, b: _simpson_residuals(fn, a, b))(ts[:-1], ts[1:])


def first_jump(fn: Callable, ts, tol: float) -> tuple[float, float, float, int] | None:
    """The first sample interval ``[a, b]`` of ``ts`` over which ``fn`` (a JAX function of a
    scalar time returning shape ``(k,)``) jumps, as ``(a, b, residual, entry)``; ``None`` when
    it is continuous between every pair of sample times (to ``tol``)."""
    ts = jnp.asarray(ts, dtype=jnp.float64)
    e4, e8, e16, entry, scale = (np.asarray(v) for v in _interval_residuals(fn, ts))
    limit = tol * (1.0 + np.max(scale))
    bad = (e16 > limit) & (e8 > _STALL * e4) & (e16 > _STALL * e8)
    bad |= ~np.isfinite(e16)
    if not bad.any():
        return None
    i = int(np.argmax(bad))
    t = np.asarray(ts)
    return float(t[i]), float(t[i + 1]), float(e16[i]), int(entry[i])


def check_continuity(fn: Callable, ts, *, tol: float = 1e-8, name: str = "x_ref", describe=None):
    """Raise [``ReferenceTrajectoryError``][ambient.ReferenceTrajectoryError] at the first sample
    interval of ``ts`` (shape ``(T,)``, ``T >= 2``, increasing) over which ``fn`` jumps, naming
    the interval, the entry (``describe(entry)`` if given) and the size of the jump."""
    ts = time_grid("ts", ts)
    tol = tolerance("tol", tol)
    found = first_jump(fn, ts, tol)
    if found is None:
        return
    a, b, r, entry = found
    what = describe(entry) if describe is not None else f"entry {entry}"
    if not np.isfinite(r):
        raise ReferenceTrajectoryError(
            f"{name} is not finite (NaN or inf) between t = {a:.6g} and t = {b:.6g} (the first "
            f"violation), in {what}: the reference is singular there (a norm that vanishes, "
            "two vectors that align)."
        )
    raise ReferenceTrajectoryError(
        f"{name} jumps between t = {a:.6g} and t = {b:.6g} (the first violation): in {what}, "
        f"its change over the interval differs from the integral of its autodiff derivative by "
        f"{r:.3g}, so it is not continuous there (or not differentiable as autodiff sees it). "
        "A reference must be one smooth function of t; check its pieces (jnp.where, "
        "piecewise definitions)."
    )
