"""A control system on R^n given by two user functions: ``X(x, u)`` and ``f(x)``.

The user writes the ambient dynamics ``X(x, u)`` and the constraint ``f`` as JAX functions of
one state; [``AbstractSystem``][ambient.AbstractSystem] builds ``X~ = X - grad V`` with
``V = 1/2 f^T S f`` ``(Sigma:tilde)``, the gradient ``grad V = J_f^T S f`` coming from autodiff.
"""

from __future__ import annotations

from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._errors import ArgumentError, ArgumentTypeError, GainConditionError, ShapeError
from .._validate import (
    check_symmetric_positive_definite,
    concrete_matrix,
    describe,
    positive_int,
    real_scalar,
    shape_str,
)
from .layout import StateLayout
from .manifold import LevelSet
from .system import AbstractUnboundedSystem


def _output_shape(name: str, fn, *args) -> tuple[int, ...]:
    try:
        out = jax.eval_shape(fn, *args)
    except Exception as e:  # the user's function fails on the declared shapes
        shapes = ", ".join(shape_str(a.shape) for a in args)
        raise ShapeError(
            f"{name} failed on inputs of shape {shapes}: {type(e).__name__}: {e}"
        ) from e
    if not hasattr(out, "shape"):
        raise ShapeError(f"{name} must return one array, got {type(out).__name__}.")
    return tuple(out.shape)


def _constraint_weight(S, q: int) -> np.ndarray:
    try:
        scalar = np.ndim(S) == 0
    except ValueError:  # ragged: concrete_matrix names it
        scalar = False
    if scalar:
        gain = real_scalar("S", S, what="a gain >= 0 or a (q, q) matrix")
        if not np.isfinite(gain) or gain < 0:
            raise GainConditionError(
                f"S given as a scalar gain must be finite and >= 0 (it means gain * I), "
                f"got {gain!r}."
            )
        return gain * np.eye(q)
    arr = concrete_matrix("S", S, (q, q))
    check_symmetric_positive_definite("S", arr)
    return arr


class ConstrainedSystem(AbstractUnboundedSystem):
    """The modified ambient system ``dx/dt = X(x, u) - grad V(x)``, ``V = 1/2 f^T S f``.

    **Arguments:**

    - ``dynamics``: ``X(x, u)``, a JAX function of one state (shape ``(n,)``) and one input
      (shape ``(m,)``) returning shape ``(n,)``. ``M = f^-1(0)`` should be invariant under it.
    - ``state_dim``, ``input_dim``: ``n`` and ``m``.
    - ``constraint``: ``f(x)``, shape ``(n,)`` to ``(q,)``, with ``M = f^-1(0)``.
    - ``S``: the weight, a symmetric positive-definite ``(q, q)`` matrix, or a scalar gain
      ``>= 0`` meaning ``gain * I`` (``0`` keeps ``X`` unmodified, but keeps ``f`` for
      diagnostics and metrics).
    - ``manifold_dim``: ``dim M`` if known; it fixes the rank that ``J_f`` must have on M
      (default ``n - q``, i.e. independent constraints).
    - ``layout``: a [``StateLayout``][ambient.StateLayout] naming the state's components (default
      one Euclidean component ``x``).
    - ``regular_point``: a point of M, shape ``(n,)``; if given, ``J_f`` must have rank
      ``n - manifold_dim`` there.

    **Raises:** [``ShapeError``][ambient.ShapeError] when the functions do not map the declared
    shapes; [``GainConditionError``][ambient.GainConditionError] for an ``S`` that is not positive
    definite; [``NotRegularError``][ambient.NotRegularError] when ``J_f`` lacks rank at
    ``regular_point``.
    """

    user_dynamics: Callable
    user_constraint: Callable
    S: jax.Array
    state_dim: int = eqx.field(static=True)
    input_dim: int = eqx.field(static=True)
    manifold_dim: int = eqx.field(static=True)
    state_layout: StateLayout = eqx.field(static=True)

    def __init__(
        self,
        dynamics: Callable,
        state_dim: int,
        input_dim: int,
        constraint: Callable,
        S=1.0,
        *,
        manifold_dim: int | None = None,
        layout: StateLayout | None = None,
        regular_point=None,
    ):
        for name, fn in (("dynamics", dynamics), ("constraint", constraint)):
            if not callable(fn):
                raise ArgumentTypeError(
                    f"{name} must be a JAX function of one state"
                    f"{' and one input' if name == 'dynamics' else ''}, got {describe(fn)}."
                )
        n = positive_int("state_dim", state_dim)
        m = positive_int("input_dim", input_dim, least=0)
        xs = jax.ShapeDtypeStruct((n,), jnp.float64)
        us = jax.ShapeDtypeStruct((m,), jnp.float64)
        out = _output_shape("dynamics X(x, u)", dynamics, xs, us)
        if out != (n,):
            raise ShapeError(
                f"dynamics X(x, u) must return shape ({n},) for x of shape ({n},) and u of "
                f"shape ({m},), got shape {shape_str(out)}."
            )
        fshape = _output_shape("constraint f(x)", constraint, xs)
        if len(fshape) != 1 or fshape[0] < 1:
            raise ShapeError(
                f"constraint f(x) must return shape (q,) with q >= 1 for x of shape ({n},), "
                f"got shape {shape_str(fshape)}."
            )
        q = fshape[0]
        S_arr = _constraint_weight(S, q)
        manifold_dim = _manifold_dim(manifold_dim, n, q)
        layout = _layout(layout, n)
        self.user_dynamics = dynamics
        self.user_constraint = constraint
        self.S = jnp.asarray(S_arr)
        self.state_dim = n
        self.input_dim = m
        self.manifold_dim = int(manifold_dim)
        self.state_layout = layout
        if regular_point is not None:
            self.check_regular(self.check_state(regular_point), where="regular_point")

    @property
    def layout(self) -> StateLayout:
        return self.state_layout

    def dynamics(self, x, u) -> jax.Array:
        return self.user_dynamics(self._x(x), self._u(u))

    @property
    def manifold(self) -> LevelSet:
        """``f^-1(0)`` of the user's ``f`` with weight ``S``
        ([``LevelSet``][ambient.LevelSet])."""
        return LevelSet(self.user_constraint, self.S, self.state_dim - self.manifold_dim)

    def metrics(self, x, x_ref) -> dict[str, jax.Array]:
        """[``standard_metrics``][ambient.AbstractSystem.standard_metrics]: ``err`` and
        ``drift``."""
        return self.standard_metrics(x, x_ref)


def _manifold_dim(manifold_dim, n: int, q: int) -> int:
    """``dim M``, default ``n - q``; ``max(0, n - q) <= dim M < n``."""
    if manifold_dim is None:
        manifold_dim = n - q
    manifold_dim = positive_int("manifold_dim", manifold_dim, least=0)
    if not 0 <= manifold_dim < n or n - manifold_dim > q:
        raise ArgumentError(
            f"manifold_dim must satisfy max(0, n - q) <= manifold_dim < n = {n} with "
            f"q = {q} constraints, got {manifold_dim}."
        )
    return int(manifold_dim)


def _layout(layout, n: int) -> StateLayout:
    """The user's layout (default: one flat component), of size ``n``."""
    layout = StateLayout.flat(n) if layout is None else layout
    if not isinstance(layout, StateLayout):
        raise ArgumentTypeError(f"layout must be an ambient.StateLayout, got {describe(layout)}.")
    if layout.size != n:
        raise ShapeError(f"layout describes states of size {layout.size}, but state_dim is {n}.")
    return layout
