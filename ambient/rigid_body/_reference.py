"""Reference trajectories ``(R0(t), Omega0(t), u0(t))`` for the rigid body ``(ref:traj:rigid)``."""

from __future__ import annotations

from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._design.continuity import check_continuity
from .._errors import ArgumentTypeError, ReferenceTrajectoryError, ShapeError
from .._manifolds import so3
from .._validate import (
    as_real_array,
    check_finite,
    check_shape,
    describe,
    shape_str,
    tolerance,
    worst_violation,
)
from ._model import LAYOUT, pack_state

#: The times at which tracking controllers check their reference by default.
DEFAULT_CHECK_TS = np.linspace(0.0, 10.0, 101)
_SHAPES = {"R": (3, 3), "Omega": (3,), "u": (3,)}


class RigidBodyReference(eqx.Module):
    """A reference ``(R0(t), Omega0(t), u0(t))`` for ``(rigid:eq)``.

    It should satisfy ``(ref:traj:rigid)``: ``dR0/dt = R0 hat(Omega0)`` and ``dOmega0/dt = u0``,
    with ``R0(t)`` in SO(3); [``check``][ambient.rigid_body.RigidBodyReference.check] verifies this
    numerically.

    **Arguments:** three JAX-traceable functions of a scalar time ``t``: ``R`` returning shape
    ``(3, 3)``, ``Omega`` returning ``(3,)``, ``u`` returning ``(3,)``.

    **Raises:** [``ArgumentTypeError``][ambient.ArgumentTypeError] when one is not a function (an
    array is not: use [``constant_reference``][ambient.rigid_body.constant_reference] for a
    constant attitude); [``ShapeError``][ambient.ShapeError] when one fails on a scalar ``t`` or
    returns another shape.
    """

    R: Callable[[jax.Array], jax.Array]
    Omega: Callable[[jax.Array], jax.Array]
    u: Callable[[jax.Array], jax.Array]

    def __check_init__(self):
        t = jax.ShapeDtypeStruct((), jnp.float64)
        for name, shape in _SHAPES.items():
            fn = getattr(self, name)
            if not callable(fn):
                raise ArgumentTypeError(
                    f"RigidBodyReference: {name} must be a JAX function of the time t "
                    f"returning shape {shape_str(shape)}, got {describe(fn)}. For a reference "
                    "at rest or in steady spin use constant_reference(R0, Omega0)."
                )
            try:
                out = jax.eval_shape(fn, t)
            except Exception as e:
                raise ShapeError(
                    f"RigidBodyReference: {name}(t) fails on a scalar time t: "
                    f"{type(e).__name__}: {e}"
                ) from None
            got = tuple(getattr(out, "shape", ()))
            if got != shape:
                raise ShapeError(
                    f"RigidBodyReference: {name}(t) must return shape {shape_str(shape)}, got "
                    f"{shape_str(got)}."
                )

    def state(self, t) -> jax.Array:
        """The reference state ``pack_state(R0(t), Omega0(t))``, shape ``(12,)``."""
        return pack_state(self.R(t), self.Omega(t))

    def residuals(self, ts) -> dict[str, np.ndarray]:
        """Residuals of ``(ref:traj:rigid)`` at times ``ts`` (shape ``(T,)``), by autodiff.

        Returns arrays of shape ``(T,)``: ``"kinematics"`` is ``||dR0/dt - R0 hat(Omega0)||``,
        ``"dynamics"`` is ``||dOmega0/dt - u0||`` and ``"orthogonality"`` is
        ``||R0^T R0 - I||``.
        """
        ts = jnp.asarray(ts, dtype=jnp.float64).reshape(-1)
        kin, dyn, orth = _residuals(self, ts)
        return {
            "kinematics": np.asarray(kin),
            "dynamics": np.asarray(dyn),
            "orthogonality": np.asarray(orth),
        }

    def check(self, ts, tol: float = 1e-8) -> RigidBodyReference:
        """Raise [``ReferenceTrajectoryError``][ambient.ReferenceTrajectoryError] if any residual
        at ``ts`` exceeds ``tol``, naming the residual, its size and the time, or if the state
        ``(R0, Omega0)`` jumps between two consecutive times of ``ts`` (naming the first such
        interval); return ``self`` otherwise. ``tol`` must be finite and ``> 0``."""
        ts_np = np.asarray(as_real_array("ts", ts), dtype=np.float64).reshape(-1)
        check_finite("ts", ts_np)
        tol = tolerance("tol", tol)
        for name, r in self.residuals(ts_np).items():
            i = worst_violation(r, tol)
            if i is not None:
                raise ReferenceTrajectoryError(
                    f"The reference violates {name} at t = {ts_np[i]:.6g}: residual "
                    f"{r[i]:.3g} > tolerance {tol:.3g} (see (ref:traj:rigid))."
                )
        if ts_np.size >= 2:
            columns = LAYOUT.columns()
            check_continuity(
                self.state, ts_np, tol=tol, name="the reference state",
                describe=lambda i: columns[i],
            )  # fmt: skip
        return self


@eqx.filter_jit  # one compiled program per reference functions, shared by every instance
def _residuals(ref: RigidBodyReference, ts):
    def one(t):
        R = ref.R(t)
        dR = jax.jacfwd(ref.R)(t)
        dOm = jax.jacfwd(ref.Omega)(t)
        return (
            jnp.linalg.norm(dR - R @ so3.hat(ref.Omega(t))),
            jnp.linalg.norm(dOm - ref.u(t)),
            so3.orthogonality_error(R),
        )

    return jax.vmap(one)(ts)


def _paper_R0(t):
    c, s = jnp.cos(t), jnp.sin(t)
    return jnp.array(
        [
            [c**2, -s, c * s],
            [s**2 + c**2 * s, c**2, c * s**2 - c * s],
            [c * s**2 - c * s, c * s, c**2 + s**3],
        ]
    )


def _paper_Omega0(t):
    c, s = jnp.cos(t), jnp.sin(t)
    return jnp.array([c**2 - s, 1.0 - s, c * (1.0 + s)])


def _paper_u0(t):
    c, s = jnp.cos(t), jnp.sin(t)
    return jnp.array([-2.0 * c * s - c, -c, -s * (1.0 + s) + c**2])


def paper_reference() -> RigidBodyReference:
    """The reference of the paper's tracking simulation (section "Tracking via Linearization")."""
    return RigidBodyReference(_paper_R0, _paper_Omega0, _paper_u0)


def constant_reference(R0, Omega0=None) -> RigidBodyReference:
    """A reference at rest or in steady spin: ``R0(t) = R0 exp(t hat(Omega0))``, ``u0 = 0``."""
    R0 = so3.check(R0, 1e-9, name="R0")
    Omega0 = jnp.zeros(3) if Omega0 is None else check_vector("Omega0", Omega0)
    # Partials of module functions with array arguments: every constant reference shares
    # one compilation, and a batch of them stacks like any array field.
    return RigidBodyReference(
        jax.tree_util.Partial(_spin_R, R0, Omega0),
        jax.tree_util.Partial(_spin_Omega, Omega0),
        jax.tree_util.Partial(_spin_u, Omega0),
    )


def check_vector(name: str, v) -> jax.Array:
    v = check_shape(name, v, (3,))
    check_finite(name, v)
    return v


def _spin_R(R0, Omega0, t):
    return R0 @ so3.exp(t * Omega0)


def _spin_Omega(Omega0, t):
    return Omega0 + 0.0 * t


def _spin_u(Omega0, t):
    return jnp.zeros(3) + 0.0 * t
