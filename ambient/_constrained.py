"""A control system on R^n with a constraint ``f(x) = 0`` and the term ``-grad V`` (section
"The Setup").

The user writes the ambient dynamics ``X(x, u)`` and the constraint ``f`` as JAX functions of
one state; the library builds ``X~ = X - grad V`` with ``V = 1/2 f^T S f`` ``(Sigma:tilde)``,
the gradient ``grad V = J_f^T S f`` coming from autodiff.
"""

from __future__ import annotations

from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._errors import GainConditionError, NotOnManifoldError, ShapeError
from ._system import AbstractSystem
from ._validate import (
    check_finite,
    check_shape,
    check_symmetric_positive_definite,
    concrete_matrix,
    is_concrete,
    shape_str,
)


def _output_shape(name: str, fn, *args) -> tuple[int, ...]:
    try:
        out = jax.eval_shape(fn, *args)
    except Exception as e:  # the user's function fails on the declared shapes
        shapes = ", ".join(shape_str(a.shape) for a in args)
        raise ShapeError(
            f"{name} failed on inputs of shape {shapes}: {type(e).__name__}: {e}"
        ) from e
    return tuple(out.shape)


def _constraint_weight(S, q: int) -> np.ndarray:
    arr = np.asarray(S, dtype=np.float64)
    if arr.ndim == 0:
        gain = float(arr)
        if not np.isfinite(gain) or gain < 0:
            raise GainConditionError(
                f"S given as a scalar gain must be finite and >= 0 (it means gain * I), "
                f"got {gain!r}."
            )
        return gain * np.eye(q)
    arr = concrete_matrix("S", arr, (q, q))
    check_symmetric_positive_definite("S", arr)
    return arr


class ConstrainedSystem(AbstractSystem):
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
      (default ``q``, i.e. independent constraints).

    **Raises:** :class:`~ambient.ShapeError` when the functions do not map the declared
    shapes; :class:`~ambient.GainConditionError` for an ``S`` that is not positive definite.
    """

    dynamics: Callable
    constraint: Callable
    S: jax.Array
    state_dim: int = eqx.field(static=True)
    input_dim: int = eqx.field(static=True)
    constraint_dim: int = eqx.field(static=True)
    manifold_dim: int = eqx.field(static=True)

    def __init__(
        self,
        dynamics: Callable,
        state_dim: int,
        input_dim: int,
        constraint: Callable,
        S=1.0,
        *,
        manifold_dim: int | None = None,
    ):
        n, m = int(state_dim), int(input_dim)
        if n < 1 or m < 0:
            raise ShapeError(f"state_dim must be >= 1 and input_dim >= 0, got {n} and {m}.")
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
        if manifold_dim is None:
            manifold_dim = n - q
        if not 0 <= manifold_dim < n or n - manifold_dim > q:
            raise ValueError(
                f"manifold_dim must satisfy max(0, n - q) <= manifold_dim < n = {n} with "
                f"q = {q} constraints, got {manifold_dim}."
            )
        self.dynamics = dynamics
        self.constraint = constraint
        self.S = jnp.asarray(S_arr)
        self.state_dim = n
        self.input_dim = m
        self.constraint_dim = q
        self.manifold_dim = int(manifold_dim)

    # -- the constraint and its potential ------------------------------------------------
    def constraint_value(self, x) -> jax.Array:
        """``f(x)``, shape ``(q,)``."""
        return self.constraint(self._x(x))

    def constraint_jacobian(self, x) -> jax.Array:
        """``J_f(x)``, shape ``(q, n)``, by forward-mode autodiff."""
        return jax.jacfwd(self.constraint)(self._x(x))

    def potential(self, x) -> jax.Array:
        """``V(x) = 1/2 f(x)^T S f(x)``, a scalar that vanishes exactly on M."""
        f = self.constraint(self._x(x))
        return 0.5 * f @ (self.S @ f)

    def potential_gradient(self, x) -> jax.Array:
        """``grad V(x) = J_f(x)^T S f(x)``, shape ``(n,)`` (a vector-Jacobian product)."""
        f, pullback = jax.vjp(self.constraint, self._x(x))
        (g,) = pullback(self.S @ f)
        return g

    # -- dynamics ------------------------------------------------------------------------
    def unmodified_vector_field(self, x, u) -> jax.Array:
        """``X(x, u)``, the user's dynamics without the constraint term, shape ``(n,)``."""
        return self.dynamics(self._x(x), self._u(u))

    def vector_field(self, x, u) -> jax.Array:
        """``X~(x, u) = X(x, u) - grad V(x)`` ``(Sigma:tilde)``, shape ``(n,)``."""
        x = self._x(x)
        return self.dynamics(x, self._u(u)) - self.potential_gradient(x)

    # -- diagnostics ---------------------------------------------------------------------
    def constraint_rank(self, x, *, rtol: float = 1e-9) -> int:
        """Numerical rank of ``J_f(x)``; on M it should equal ``n - manifold_dim``."""
        s = np.linalg.svd(np.asarray(self.constraint_jacobian(x)), compute_uv=False)
        return int(np.sum(s > rtol * max(1.0, float(s[0]) if s.size else 0.0)))

    def is_regular_at(self, x, *, rtol: float = 1e-9) -> bool:
        """Whether ``J_f(x)`` has the rank ``n - manifold_dim`` that a regular M needs."""
        return self.constraint_rank(x, rtol=rtol) == self.state_dim - self.manifold_dim

    def invariance_residual(self, xs, us) -> np.ndarray:
        """``||J_f(x) X(x, u)||`` (``= ||d/dt f||`` under ``X``) at sample points.

        It vanishes on M exactly when M is invariant under the unmodified dynamics ``X``.

        **Arguments:** ``xs``, shape ``(N, n)``, points on M; ``us``, shape ``(N, m)``.
        **Returns:** shape ``(N,)``.
        """
        xs = jnp.asarray(xs, dtype=jnp.float64)
        us = jnp.asarray(us, dtype=jnp.float64)
        n, m = self.state_dim, self.input_dim
        if xs.ndim != 2 or xs.shape[1] != n or us.shape != (xs.shape[0], m):
            raise ShapeError(
                f"xs and us must have shapes (N, {n}) and (N, {m}), got {shape_str(xs.shape)} "
                f"and {shape_str(us.shape)}."
            )

        def one(x, u):
            _, df = jax.jvp(self.constraint, (x,), (self.dynamics(x, u),))
            return jnp.linalg.norm(df)

        return np.asarray(jax.vmap(one)(xs, us))

    # -- simulator contract --------------------------------------------------------------
    def check_state(self, x, tol: float | None = 1e-6) -> jax.Array:
        x = check_shape("x", x, (self.state_dim,))
        check_finite("x", x)
        if tol is not None and is_concrete(x):
            drift = float(jnp.linalg.norm(self.constraint(x)))
            if not np.isfinite(drift) or drift > tol:
                raise NotOnManifoldError(
                    f"x is not on the constraint manifold: ||f(x)|| = {drift:.3g} > tolerance "
                    f"{tol:.3g}. Pass tol=None to start off M deliberately."
                )
        return x

    def metrics(self, x, x_ref) -> dict[str, jax.Array]:
        """``err = ||x - x_ref||`` (ambient Euclidean) and ``drift = ||f(x)||``."""
        return {
            "err": jnp.linalg.norm(x - x_ref),
            "drift": jnp.linalg.norm(self.constraint(x)),
        }

    def _x(self, x):
        return check_shape("x", x, (self.state_dim,))

    def _u(self, u):
        return check_shape("u", u, (self.input_dim,))
