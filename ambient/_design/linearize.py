"""Jacobian linearization of an ambient system, by autodiff, at a point or along a reference.

At an equilibrium ``(x0, u0)`` this is ``Sigma~^ell_0`` of section "Stabilization via
Linearization in Ambient Euclidean Space"; along a reference it is ``(Sigma:tilde:ell:t)``.
"""

from __future__ import annotations

from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._core.system import AbstractSystem
from .._errors import NotEquilibriumError, ReferenceTrajectoryError, ShapeError
from .._validate import (
    check_finite,
    check_shape,
    positive_number,
    shape_str,
    time_grid,
    tolerance,
    worst_violation,
)
from .continuity import check_continuity
from .linear_system import LinearSystem


def _frozen(system: AbstractSystem, A, B, x0, u0, J) -> LinearSystem:
    n, m = system.state_dim, system.input_dim
    J = np.asarray(J)
    return LinearSystem(
        np.asarray(A).reshape(n, n),
        np.asarray(B).reshape(n, m),
        np.asarray(x0),
        np.asarray(u0),
        constraint_jacobian=J if J.shape[0] else None,
        gain_name=system.constraint_gain_name,
    )


def jacobians(system: AbstractSystem, x, u) -> tuple[jax.Array, jax.Array]:
    """``(dX~/dx, dX~/du)`` at one point, shapes ``(n, n)`` and ``(n, m)`` (forward mode)."""
    return jax.jacfwd(system.vector_field, argnums=(0, 1))(x, u)


def linearize(
    system: AbstractSystem,
    x0,
    u0=None,
    *,
    allow_non_equilibrium: bool = False,
    equilibrium_tol: float = 1e-9,
    manifold_tol: float | None = 1e-6,
) -> LinearSystem:
    """Linearize ``dx/dt = system.vector_field(x, u)`` at ``(x0, u0)`` by autodiff.

    **Arguments:**

    - ``system``: any [``AbstractSystem``][ambient.AbstractSystem].
    - ``x0``: shape ``(n,)``, on the state manifold within ``manifold_tol`` (``None``: skip).
    - ``u0``: shape ``(m,)`` (default zero).
    - ``allow_non_equilibrium``: linearize even where ``X~(x0, u0) != 0``.
    - ``equilibrium_tol``: the largest ``||X~(x0, u0)||`` accepted as an equilibrium.

    **Returns:** a [``LinearSystem``][ambient.LinearSystem] with ``A`` (``(n, n)``), ``B``
    (``(n, m)``) and, when the system has a constraint ``f``, ``J_f(x0)``.

    **Raises:** [``NotEquilibriumError``][ambient.NotEquilibriumError] naming ``||X~(x0, u0)||``;
    [``ShapeError``][ambient.ShapeError]; [``NotOnManifoldError``][ambient.NotOnManifoldError];
    [``NotRegularError``][ambient.NotRegularError] when ``J_f(x0)`` lacks the rank M needs there.
    """
    m = system.input_dim
    equilibrium_tol = positive_number("equilibrium_tol", equilibrium_tol, allow_zero=True)
    x0 = system.check_state(x0, manifold_tol)
    if manifold_tol is not None:
        system.check_regular(x0, where="x0")
    u0 = jnp.zeros(m) if u0 is None else check_shape("u0", u0, (m,))
    check_finite("u0", u0)
    X, A, B, J = _at_point(system, x0, u0)
    if not allow_non_equilibrium:
        rate = float(jnp.linalg.norm(X))
        if not rate <= equilibrium_tol:
            raise NotEquilibriumError(
                f"(x0, u0) is not an equilibrium: ||X~(x0, u0)|| = {rate:.3g} > "
                f"{equilibrium_tol:.3g}. Pass allow_non_equilibrium=True to linearize there "
                f"anyway, or linearize along a trajectory."
            )
    return _frozen(system, A, B, x0, u0, J)


# One compilation for the point's rate, Jacobians and J_f: evaluated op by op, the rate
# alone (the equilibrium check) took 2.5 s of the quadrotor's 6.9 s hover design.
@eqx.filter_jit
def _at_point(system: AbstractSystem, x0, u0):
    system = system.prepare()
    A, B = jacobians(system, x0, u0)
    return system.vector_field(x0, u0), A, B, system.constraint_jacobian(x0)


class TrajectoryLinearization(eqx.Module):
    """``A(t)``, ``B(t)`` of ``(Sigma:tilde:ell:t)`` along a reference ``(x0(t), u0(t))``.

    Build it with [``linearize_along``][ambient.linearize_along], which checks the reference. ``A``
    and ``B`` are JAX-traceable in ``t`` (they run inside diffrax).
    """

    system: AbstractSystem
    x_ref: Callable
    u_ref: Callable

    def A(self, t) -> jax.Array:
        """``dX~/dx (x0(t), u0(t))``, shape ``(n, n)``."""
        return jax.jacfwd(self.system.vector_field, argnums=0)(self.x_ref(t), self.u_ref(t))

    def B(self, t) -> jax.Array:
        """``dX~/du (x0(t), u0(t))``, shape ``(n, m)``."""
        return jax.jacfwd(self.system.vector_field, argnums=1)(self.x_ref(t), self.u_ref(t))

    def jacobians(self, t) -> tuple[jax.Array, jax.Array]:
        """``(A(t), B(t))`` from one evaluation of the reference (which, for a flat
        reference, is most of the cost), shapes ``(n, n)`` and ``(n, m)``."""
        return jacobians(self.system, self.x_ref(t), self.u_ref(t))

    def at(self, t) -> LinearSystem:
        """The frozen-time linear system at time ``t`` (concrete)."""
        return _frozen(self.system, *_at(self, jnp.asarray(t, dtype=jnp.float64)))

    def residuals(self, ts) -> dict[str, np.ndarray]:
        """At times ``ts`` (shape ``(T,)``): ``"dynamics"`` is ``||dx0/dt - X~(x0, u0)||``
        (``dx0/dt`` by autodiff) and ``"manifold"`` is the system's
        [``manifold_error``][ambient.AbstractSystem.manifold_error] of ``x0(t)`` (zero without a
        constraint). Both shape ``(T,)``."""
        ts = jnp.asarray(ts, dtype=jnp.float64).reshape(-1)
        dyn, man = _residuals(self, ts)
        return {"dynamics": np.asarray(dyn), "manifold": np.asarray(man)}


# One compilation, not the op-by-op dispatch of nested derivatives (8.8 s against about 2 s
# for the quadrotor's flat reference).
@eqx.filter_jit
def _at(lin: TrajectoryLinearization, t):
    x0, u0 = lin.x_ref(t), lin.u_ref(t)
    A, B = jacobians(lin.system, x0, u0)
    return A, B, x0, u0, lin.system.constraint_jacobian(x0)


# Module level, so the compilation is cached by the linearization's structure (a closure
# built inside ``residuals`` would be traced and compiled again on every call).
@eqx.filter_jit
def _residuals(lin: TrajectoryLinearization, ts):
    def one(t):
        x0 = lin.x_ref(t)
        dx0 = jax.jacfwd(lin.x_ref)(t)
        dyn = jnp.linalg.norm(dx0 - lin.system.vector_field(x0, lin.u_ref(t)))
        return dyn, lin.system.manifold_error(x0)

    return jax.vmap(one)(ts)


def linearize_along(
    system: AbstractSystem,
    x_ref: Callable,
    u_ref: Callable,
    ts,
    *,
    tol: float = 1e-8,
) -> TrajectoryLinearization:
    """Linearize ``system`` along a reference and check the reference at times ``ts``.

    **Arguments:**

    - ``x_ref``, ``u_ref``: JAX-traceable functions of a scalar time, returning shapes
      ``(n,)`` and ``(m,)`` (for the rigid body, ``ref.state`` and ``ref.u`` of a
      [``RigidBodyReference``][ambient.rigid_body.RigidBodyReference]).
    - ``ts``: sample times at which the reference is checked, shape ``(T,)``, ``T >= 2``,
      strictly increasing.
    - ``tol``: the largest residual accepted, finite and ``> 0``.

    Between consecutive sample times, ``x0`` must also be continuous: ``x0(b) - x0(a)`` must
    equal the integral of its autodiff derivative (see ``ambient/_design/continuity.py``), so
    a reference that jumps between samples (in the attitude, the velocity, the rate...) is
    refused, not only one that is wrong at a sample.

    **Raises:** [``ReferenceTrajectoryError``][ambient.ReferenceTrajectoryError] when ``x0(t)``
    leaves M, does not satisfy ``dx0/dt = X~(x0, u0)`` or jumps, stating the residual and the
    (first) time; [``ShapeError``][ambient.ShapeError] when the reference or ``ts`` has the
    wrong shape; [``ArgumentError``][ambient.ArgumentError] for an unsorted ``ts`` or a ``tol``
    that is not finite and positive.
    """
    tol = tolerance("tol", tol)
    ts_np = time_grid("ts", ts)
    n, m = system.state_dim, system.input_dim
    t_probe = jnp.zeros(())
    for name, fn, dim in (("x_ref(t)", x_ref, n), ("u_ref(t)", u_ref, m)):
        shape = tuple(jax.eval_shape(fn, t_probe).shape)
        if shape != (dim,):
            raise ShapeError(
                f"{name} must return shape ({dim},) for a scalar t, got shape {shape_str(shape)}."
            )
    lin = TrajectoryLinearization(system.prepare(), x_ref, u_ref)
    res = lin.residuals(ts_np)
    what = {
        "manifold": "leaves the manifold: manifold error of x0(t)",
        "dynamics": "does not satisfy the dynamics: ||dx0/dt - X~(x0, u0)||",
    }
    for name in ("manifold", "dynamics"):
        r = res[name]
        i = worst_violation(r, tol)
        if i is not None:
            raise ReferenceTrajectoryError(
                f"The reference {what[name]} = {r[i]:.3g} at t = {ts_np[i]:.6g} "
                f"(tolerance {tol:.3g}; largest over {ts_np.size} sample times)."
            )
    columns = system.layout.columns()
    check_continuity(
        x_ref, ts_np, tol=tol, name="x_ref", describe=lambda i: f"{columns[i]} (entry {i})"
    )
    return lin
