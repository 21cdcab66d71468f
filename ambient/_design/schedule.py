"""Gain scheduling over several equilibria (Remark 2).

One ambient linearization formula serves every operating point:
[``schedule_lqr``][ambient.schedule_lqr] calls [``ambient.linearize``][] at each ``x_i`` and
[``ambient.lqr``][] on the result, with no change of chart. The controller picks, or blends, the
local laws ``u_i - K_i (x - x_i)`` by the distance on M from the state to each ``x_i``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._core.controller import AbstractStaticController
from .._core.system import AbstractSystem
from .._errors import ArgumentError, ShapeError
from .._validate import as_real_array, check_instance, positive_int, positive_number, shape_str
from .linearize import linearize
from .lqr import lqr


def euclidean_distance(x, y) -> jax.Array:
    """``||x - y||`` in the ambient space (the chordal distance on M)."""
    return jnp.linalg.norm(x - y)


class GainSchedule(AbstractStaticController):
    """``u = sum_i w_i(x) (u_i - K_i (x - x_i))`` over operating points ``(x_i, u_i, K_i)``.

    With ``mode="nearest"``, ``w`` is one-hot on the point nearest to ``x``; with
    ``mode="blend"``, ``w_i ∝ exp(-(d(x, x_i) / width)^2)``, normalised.

    **Arguments:** ``xs`` ``(p, n)``, ``us`` ``(p, m)``, ``Ks`` ``(p, m, n)``; ``distance``:
    a JAX function ``d(x, y)`` of two states returning a scalar (the distance on M);
    ``mode``; ``width`` (> 0, blend only); ``target``: the index whose point
    [``reference``][ambient.GainSchedule.reference] reports (for the simulator's error metrics).
    """

    xs: jax.Array
    us: jax.Array
    Ks: jax.Array
    distance: Callable
    mode: str = eqx.field(static=True)
    width: float
    target: int = eqx.field(static=True)

    def __init__(
        self,
        xs,
        us,
        Ks,
        distance: Callable = euclidean_distance,
        *,
        mode="nearest",
        width: float = 0.5,
        target: int = 0,
    ):
        xs, us, Ks = (np.asarray(a, dtype=np.float64) for a in (xs, us, Ks))
        if xs.ndim != 2 or us.ndim != 2 or Ks.ndim != 3:
            raise ShapeError(
                f"xs, us, Ks must have shapes (p, n), (p, m), (p, m, n); got "
                f"{shape_str(xs.shape)}, {shape_str(us.shape)}, {shape_str(Ks.shape)}."
            )
        p, n = xs.shape
        m = us.shape[1]
        if us.shape[0] != p or Ks.shape != (p, m, n):
            raise ShapeError(
                f"xs, us, Ks must have shapes (p, n), (p, m), (p, m, n) with p = {p}, "
                f"n = {n}, m = {m}; got {shape_str(us.shape)} and {shape_str(Ks.shape)}."
            )
        if mode not in ("nearest", "blend"):
            raise ArgumentError(f"mode must be 'nearest' or 'blend', got {mode!r}.")
        width = positive_number("width", width)
        target = positive_int("target", target, least=0)
        if not target < p:
            raise ArgumentError(f"target must be an index in [0, {p}), got {target!r}.")
        self.xs, self.us, self.Ks = jnp.asarray(xs), jnp.asarray(us), jnp.asarray(Ks)
        self.distance = distance
        self.mode = mode
        self.width = width
        self.target = target

    def distances(self, x) -> jax.Array:
        """``d(x, x_i)`` for every operating point, shape ``(p,)``."""
        return jax.vmap(self.distance, in_axes=(None, 0))(x, self.xs)

    def weights(self, x) -> jax.Array:
        """The weights ``w_i(x)``, shape ``(p,)``, summing to one."""
        d = self.distances(x)
        if self.mode == "nearest":
            return jax.nn.one_hot(jnp.argmin(d), d.shape[0], dtype=d.dtype)
        return jax.nn.softmax(-((d / self.width) ** 2))

    def control(self, t, x):
        local = self.us - jnp.einsum("imn,in->im", self.Ks, x[None, :] - self.xs)
        return self.weights(x) @ local

    def reference(self, t):
        return self.xs[self.target], self.us[self.target]


def schedule_lqr(
    system: AbstractSystem,
    xs: Sequence | np.ndarray,
    Q,
    R,
    us=None,
    *,
    distance: Callable | None = None,
    mode: str = "nearest",
    width: float = 0.5,
    target: int = 0,
) -> GainSchedule:
    """LQR gains at each equilibrium ``(x_i, u_i)`` of ``system``, from one linearization
    formula, gathered into a [``GainSchedule``][ambient.GainSchedule].

    **Arguments:** ``xs``, shape ``(p, n)``, equilibria on M; ``Q``, ``R`` as for
    [``ambient.lqr``][]; ``us`` ``(p, m)`` (default zero); ``distance``: the distance on M
    (default the system's own, [``distance``][ambient.AbstractSystem.distance]: for the rigid body
    ``sqrt(theta^2 + ||Omega_x - Omega_y||^2)`` with ``theta`` the geodesic angle on SO(3));
    ``mode``, ``width``, ``target`` as for [``GainSchedule``][ambient.GainSchedule].

    **Raises:** what [``ambient.linearize``][] and [``ambient.lqr``][] raise, for the first
    failing point.
    """
    check_instance("system", system, AbstractSystem)
    xs = np.asarray(as_real_array("xs", xs), dtype=np.float64)
    n, m = system.state_dim, system.input_dim
    if xs.ndim != 2 or xs.shape[1] != n:
        raise ShapeError(f"xs must have shape (p, {n}), got shape {shape_str(xs.shape)}.")
    us = (
        np.zeros((xs.shape[0], m))
        if us is None
        else np.asarray(as_real_array("us", us), dtype=np.float64)
    )
    if us.shape != (xs.shape[0], m):
        raise ShapeError(
            f"us must have shape ({xs.shape[0]}, {m}), got shape {shape_str(us.shape)}."
        )
    Ks = np.stack([lqr(linearize(system, x, u), Q, R) for x, u in zip(xs, us, strict=True)])
    if distance is None:
        distance = system.distance
    return GainSchedule(xs, us, Ks, distance, mode=mode, width=width, target=target)
