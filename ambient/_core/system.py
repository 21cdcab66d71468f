"""The system contract: everything generic code may ask of a model.

A system is an ambient control system on R^n with inputs in R^m, written for one state ``x``
of shape ``(n,)`` and one input ``u`` of shape ``(m,)``. Its state manifold is
``M = {x in W : f(x) = 0}`` for a constraint ``f: R^n -> R^q`` and an open domain ``W``
(all of R^n unless the model says otherwise; ``det R > 0`` for SO(3)).

A model writes [``AbstractSystem.dynamics``][ambient.AbstractSystem.dynamics], the unmodified field
``X(x, u)``, and composes its manifold ([``AbstractManifold``][ambient.AbstractManifold]). The modified field ``X~ = X - grad V``, ``V = 1/2 f^T S f``
``(Sigma:tilde)``, is built here, once, for every model. Generic code (design, simulation, batch,
reports, plots) calls only the methods below and never inspects a model's type or attributes.
"""

from __future__ import annotations

import abc

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._errors import NotOnManifoldError, NotRegularError, ShapeError
from .._validate import check_finite, check_shape, is_concrete, shape_str
from .layout import StateLayout, safe_norm
from .manifold import AbstractManifold


class AbstractSystem(eqx.Module):
    """A control system ``dx/dt = X(x, u) - grad V(x)`` on R^``state_dim``.

    Every member is either abstract, for the model to give, or final: a model never overrides
    a concrete method, so what runs is always the code below.

    **What a model gives:** ``state_dim`` and ``input_dim`` (static ints), its
    [``layout``][ambient.AbstractSystem.layout] and
    [``manifold``][ambient.AbstractSystem.manifold] (properties),
    [``dynamics``][ambient.AbstractSystem.dynamics],
    [``metrics``][ambient.AbstractSystem.metrics] (often just
    [``standard_metrics``][ambient.AbstractSystem.standard_metrics]),
    [``input_metrics``][ambient.AbstractSystem.input_metrics],
    [``state_margin``][ambient.AbstractSystem.state_margin],
    [``input_excess``][ambient.AbstractSystem.input_excess] and
    [``prepare``][ambient.AbstractSystem.prepare].

    **What every system then has**, from the manifold it composes:
    [``constraint``][ambient.AbstractSystem.constraint],
    [``constraint_weight``][ambient.AbstractSystem.constraint_weight],
    [``constraint_gain_name``][ambient.AbstractSystem.constraint_gain_name],
    [``codimension``][ambient.AbstractSystem.codimension],
    [``domain_margin``][ambient.AbstractSystem.domain_margin] and
    [``explain_manifold_error``][ambient.AbstractSystem.explain_manifold_error]; from its
    layout, [``distance``][ambient.AbstractSystem.distance]; and, derived,
    [``vector_field``][ambient.AbstractSystem.vector_field],
    [``potential``][ambient.AbstractSystem.potential],
    [``potential_gradient``][ambient.AbstractSystem.potential_gradient],
    [``constraint_jacobian``][ambient.AbstractSystem.constraint_jacobian],
    [``manifold_error``][ambient.AbstractSystem.manifold_error],
    [``check_state``][ambient.AbstractSystem.check_state],
    [``constraint_rank``][ambient.AbstractSystem.constraint_rank],
    [``check_regular``][ambient.AbstractSystem.check_regular],
    [``normal_mode_rates``][ambient.AbstractSystem.normal_mode_rates] and
    [``invariance_residual``][ambient.AbstractSystem.invariance_residual].

    The method needs ``0`` to be a regular value of ``f`` on M: ``J_f(x)`` has rank
    [``codimension``][ambient.AbstractSystem.codimension] at every ``x`` in M.
    [``ambient.linearize``][] checks this at its point, and
    [``ConstrainedSystem``][ambient.ConstrainedSystem] at a sample point when given one.
    """

    state_dim: eqx.AbstractVar[int]
    input_dim: eqx.AbstractVar[int]

    # -- what a model writes -------------------------------------------------------------
    @property
    @abc.abstractmethod
    def layout(self) -> StateLayout:
        """The named components of a state ([``StateLayout``][ambient.StateLayout])."""

    @property
    @abc.abstractmethod
    def manifold(self) -> AbstractManifold:
        """The state manifold and its weight: [``Unconstrained``][ambient.Unconstrained],
        [``LevelSet``][ambient.LevelSet], [``SO3Constraint``][ambient.SO3Constraint] or another
        [``AbstractManifold``][ambient.AbstractManifold]. Built from the model's fields (a
        property), so it follows them under ``jit``, ``vmap`` and ``eqx.tree_at``."""

    @abc.abstractmethod
    def dynamics(self, x: jax.Array, u: jax.Array) -> jax.Array:
        """``X(x, u)``, the ambient dynamics without the constraint term, shape ``(n,)``.

        ``M`` must be invariant under it (section "The Setup").
        """

    @abc.abstractmethod
    def metrics(self, x: jax.Array, x_ref: jax.Array) -> dict[str, jax.Array]:
        """Named scalar errors of ``x`` against ``x_ref`` (both shape ``(n,)``); a model
        without its own returns [``standard_metrics``][ambient.AbstractSystem.standard_metrics].
        """

    @abc.abstractmethod
    def input_metrics(self, x: jax.Array, u: jax.Array) -> dict[str, jax.Array]:
        """Named scalars of the input ``u`` (shape ``(m,)``) at state ``x`` (``{}`` for none),
        e.g. a vehicle's largest rotor thrust. A batch records the peak of each over the save
        times ([``peak_input_metrics``][ambient.BatchResult.peak_input_metrics])."""

    @abc.abstractmethod
    def state_margin(self, x: jax.Array, x_ref: jax.Array) -> jax.Array:
        """A scalar, positive while ``x`` (shape ``(n,)``) is within the bounds the model
        declares around the reference ``x_ref`` (``inf`` for none). A run whose margin is not
        positive at a save time ends ``diverged``, never ``success``."""

    @abc.abstractmethod
    def input_excess(self, x: jax.Array, u: jax.Array) -> jax.Array:
        """How far the commanded input ``u`` (shape ``(m,)``) at state ``x`` goes beyond the
        limits the model declares, as a scalar in units of the limits' range: ``0`` within
        them (and always for a model without limits), positive where the model saturates it.
        Every run records the fraction of save times at which it is positive and its peak;
        with ``saturation_tol`` a run saturated too often is ``"saturated"``."""

    @abc.abstractmethod
    def prepare(self) -> AbstractSystem:
        """This system with every quantity it derives from its own fields computed anew from
        them (``self`` for a model that keeps none): an inverse a model keeps rather than
        solve at every step, say. The library calls it at the start of every run and design,
        inside the compiled graph (the solve core, a batch row's and a cost trajectory's
        summary, ``linearize``), so a field replaced with ``eqx.tree_at``, drawn per row of a
        batch or traced by ``jax.grad`` never meets a stale derived value there."""

    # -- from the manifold and the layout ------------------------------------------------
    def constraint(self, x) -> jax.Array:
        """``f(x)``, shape ``(q,)``, with ``M = f^-1(0)`` inside the domain (``q = 0`` when
        unconstrained)."""
        return self.manifold.constraint(self._x(x))

    def constraint_weight(self) -> jax.Array:
        """``S``: a symmetric positive semi-definite matrix of shape ``(q, q)``, or a 0-d array
        ``s`` meaning ``s I``.

        ``S = 0`` keeps ``X`` unmodified but keeps ``f`` for checks and metrics.
        """
        return self.manifold.weight()

    @property
    def constraint_gain_name(self) -> str:
        """How messages name the constraint gain (``"S"``, or ``"k_e"`` for SO(3))."""
        return self.manifold.gain_name

    def codimension(self) -> int:
        """``n - dim M``: the rank ``J_f`` must have on M."""
        return self.manifold.codimension()

    def domain_margin(self, x) -> jax.Array:
        """A scalar that is positive exactly on the open domain ``W`` in which
        ``f^-1(0)`` is M (1 for ``W = R^n``; ``det R`` for SO(3))."""
        return self.manifold.domain_margin(self._x(x))

    def explain_manifold_error(self, x, tol: float) -> str:
        """Why the concrete state ``x`` is farther than ``tol`` from M, in words."""
        return self.manifold.explain(self._x(x), tol)

    def distance(self, x, y) -> jax.Array:
        """A distance between two states on M: the layout's, component-wise geodesic,
        combined as a root sum of squares. Used by gain scheduling."""
        return self.layout.distance(x, y)

    def standard_metrics(self, x, x_ref) -> dict[str, jax.Array]:
        """``err``, the [``distance``][ambient.AbstractSystem.distance], and, for a
        constrained system, ``drift``, ``||f(x)||``."""
        out = {"err": self.distance(x, x_ref)}
        if self.constraint_dim:
            out["drift"] = safe_norm(self.constraint(x))
        return out

    # -- derived, for every system -------------------------------------------------------
    @property
    def constraint_dim(self) -> int:
        """``q``, the number of constraint components."""
        x = jax.ShapeDtypeStruct((self.state_dim,), jnp.result_type(float))
        shape = jax.eval_shape(self.constraint, x).shape
        if len(shape) != 1:
            raise ShapeError(
                f"constraint f(x) must return shape (q,), got shape {shape_str(shape)}."
            )
        return int(shape[0])

    def constraint_jacobian(self, x) -> jax.Array:
        """``J_f(x)``, shape ``(q, n)``, by forward-mode autodiff."""
        return jax.jacfwd(self.constraint)(self._x(x))

    def potential(self, x) -> jax.Array:
        """``V(x) = 1/2 f(x)^T S f(x)``, a scalar that vanishes exactly on M."""
        f = self.constraint(self._x(x))
        return 0.5 * f @ self._weighted(f)

    def potential_gradient(self, x) -> jax.Array:
        """``grad V(x) = J_f(x)^T S f(x)``, shape ``(n,)``, as a vector-Jacobian product."""
        x = self._x(x)
        f, pullback = jax.vjp(self.constraint, x)
        if f.shape[0] == 0:
            return jnp.zeros_like(x)
        (g,) = pullback(self._weighted(f))
        return g

    def vector_field(self, x, u) -> jax.Array:
        """``X~(x, u) = X(x, u) - grad V(x)`` ``(Sigma:tilde)``, shape ``(n,)``: what is
        linearized and integrated."""
        x = self._x(x)
        return self.dynamics(x, self._u(u)) - self.potential_gradient(x)

    def manifold_error(self, x) -> jax.Array:
        """``||f(x)||`` inside the domain, ``inf`` outside it: zero exactly on M.

        Traceable, so it runs inside ``jit``/``vmap`` (every row of a batch is checked with
        it). NaN in ``x`` gives NaN.
        """
        x = self._x(x)
        err = safe_norm(self.constraint(x))
        return jnp.where(self.domain_margin(x) > 0, err, jnp.inf)

    def check_state(self, x, tol: float | None = 1e-6) -> jax.Array:
        """Return ``x`` as a float array of shape ``(n,)``; raise if it is malformed.

        With a float ``tol``, also raise [``NotOnManifoldError``][ambient.NotOnManifoldError] when
        [``manifold_error``][ambient.AbstractSystem.manifold_error] exceeds ``tol`` (concrete ``x``
        only). ``tol=None`` skips it.
        """
        x = check_shape("x", x, (self.state_dim,), hint=self.layout.describe())
        check_finite("x", x)
        if tol is not None and is_concrete(x):
            err = float(self.manifold_error(x))
            if not err <= tol:
                raise NotOnManifoldError(
                    f"{self.explain_manifold_error(x, tol)} Pass tol=None to start off the "
                    "manifold deliberately."
                )
        return x

    def constraint_rank(self, x, *, rtol: float = 1e-9) -> int:
        """Numerical rank of ``J_f(x)`` (concrete ``x``)."""
        J = np.asarray(_constraint_jacobian(self, x))
        if J.size == 0:
            return 0
        s = np.linalg.svd(J, compute_uv=False)
        return int(np.sum(s > rtol * max(1.0, float(s[0]))))

    def is_regular_at(self, x, *, rtol: float = 1e-9) -> bool:
        """Whether ``J_f(x)`` has rank [``codimension``][ambient.AbstractSystem.codimension], as a
        regular M needs."""
        return self.constraint_rank(x, rtol=rtol) == self.codimension()

    def check_regular(self, x, *, where: str = "x", rtol: float = 1e-9) -> None:
        """Raise [``NotRegularError``][ambient.NotRegularError] unless ``J_f(x)`` has full rank
        [``codimension``][ambient.AbstractSystem.codimension] at the concrete point ``x``."""
        r, c = self.constraint_rank(x, rtol=rtol), self.codimension()
        if r != c:
            raise NotRegularError(
                f"0 is not a regular value of the constraint f at {where}: rank J_f = {r}, "
                f"but M has codimension {c}. The term -grad V = -J_f^T S f then misses "
                f"{max(c - r, 0)} normal direction(s); a constraint built from jnp.round, "
                "comparisons or casts has a zero Jacobian. Write f with differentiable "
                "operations, or state the right codimension."
            )

    def normal_mode_rates(self, x) -> jax.Array:
        """The eigenvalues ``l_1 <= ... <= l_n`` of ``J_f(x)^T S J_f(x)``, shape ``(n,)``.

        On M, ``f = 0``, so the constraint term contributes ``-J_f^T S J_f`` to the
        Jacobian of ``X~``: its modes normal to M decay at the rates ``l_i > 0`` (``2 k_e``,
        six times, for an SO(3) constraint) and its tangent modes have ``l_i = 0``. A fixed-step
        solver must resolve the largest rate; [``ambient.simulate``][] checks ``dt * l_n``
        against the solver's stability limit. Traceable (batch with ``jax.vmap``).
        """
        x = self._x(x)
        if self.constraint_dim == 0:
            return jnp.zeros((self.state_dim,), dtype=x.dtype)
        J = jax.jacfwd(self.constraint)(x)
        S = self.constraint_weight()
        H = S * (J.T @ J) if S.ndim == 0 else J.T @ (0.5 * (S + S.T)) @ J
        return jnp.linalg.eigvalsh(0.5 * (H + H.T))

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

    def _weighted(self, f):
        S = self.constraint_weight()
        return S * f if S.ndim == 0 else S @ f

    def _x(self, x):
        return check_shape("x", x, (self.state_dim,), hint=self.layout.describe())

    def _u(self, u):
        return check_shape("u", u, (self.input_dim,))


class AbstractUnboundedSystem(AbstractSystem):
    """A system with no input metrics, no state bounds, no input limits and nothing derived
    from its fields: it gives [``input_metrics``][ambient.AbstractSystem.input_metrics]
    (``{}``), [``state_margin``][ambient.AbstractSystem.state_margin] (``inf``),
    [``input_excess``][ambient.AbstractSystem.input_excess] (``0``) and
    [``prepare``][ambient.AbstractSystem.prepare] (``self``), so a model built on it writes
    only its layout, manifold, dynamics and metrics."""

    def input_metrics(self, x, u) -> dict[str, jax.Array]:
        """No input metrics: ``{}``."""
        return {}

    def state_margin(self, x, x_ref) -> jax.Array:
        """No state bounds: ``inf``."""
        return jnp.asarray(jnp.inf)

    def input_excess(self, x, u) -> jax.Array:
        """No input limits: ``0``."""
        return jnp.zeros(())

    def prepare(self):
        """Nothing derived: ``self``."""
        return self


# Compiled, not op by op: the check that x0 is a regular point of M comes before every
# linearization (0.8 s of a quadrotor hover design op by op).
@eqx.filter_jit
def _constraint_jacobian(system: AbstractSystem, x) -> jax.Array:
    return system.constraint_jacobian(x)
