"""The estimators' process models, as systems of the contract.

[``AttitudeKinematics``][ambient.estimation.AttitudeKinematics] is the gyro-driven attitude
``dR/dt = R hat(omega_m - b)``, ``db/dt = 0`` in R^{3x3} (x R^3), with the SO(3) constraint
``f = R^T R - I`` and ``S = k_e/2 I``, so that its
[``vector_field``][ambient.AbstractSystem.vector_field] is the modified ambient dynamics
``R hat(omega_m - b) - k_e R (R^T R - I)`` ``(rigid:tilde:eq)``.
[``AttitudeErrorSystem``][ambient.estimation.AttitudeErrorSystem] is the estimation error
``E = R_hat R^T`` (world frame) with the observer's correction as its input: the system whose
ambient linearization the observer gain is designed on.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from .._core.layout import Component, StateLayout
from .._core.system import AbstractUnboundedSystem
from .._manifolds import so3
from .._manifolds.so3_constraint import SO3Constraint, check_gain
from .._validate import check_bool, check_shape


def _layout(bias: bool) -> StateLayout:
    comps = [so3.component("R")] + ([Component.euclidean("b", 3)] if bias else [])
    return StateLayout(tuple(comps))


class AbstractProcess(AbstractUnboundedSystem):
    """What the estimators' process models share (here and ``navigation.py``): the standard
    metrics, no input metrics, no state bounds."""

    def metrics(self, x, x_ref) -> dict[str, jax.Array]:
        return self.standard_metrics(x, x_ref)


class _SO3Part(AbstractProcess):
    """The SO(3) constraint on the component ``R`` (first in the layout), composed."""

    k_e: eqx.AbstractVar[jax.Array]

    @property
    def manifold(self) -> SO3Constraint:
        return SO3Constraint(self.k_e)


class AttitudeKinematics(_SO3Part):
    """Gyro-driven attitude kinematics in R^{3x3} (``estimate_bias``: x R^3 for the bias).

    State ``(R.reshape(9)[, b])``, shape ``(9,)`` or ``(12,)``; input the gyro sample
    ``omega_m``, shape ``(3,)``. ``dynamics`` is ``(R hat(omega_m - b), 0)``.

    **Arguments:** ``k_e`` (``>= 0``, default 1); ``estimate_bias`` (default ``False``).
    """

    k_e: jax.Array
    estimate_bias: bool = eqx.field(static=True)
    state_dim: int = eqx.field(static=True)
    input_dim: int = eqx.field(static=True)

    def __init__(self, k_e: float = 1.0, estimate_bias: bool = False):
        self.k_e = check_gain(k_e)
        self.estimate_bias = check_bool("estimate_bias", estimate_bias)
        self.state_dim, self.input_dim = (12 if estimate_bias else 9), 3

    @property
    def layout(self) -> StateLayout:
        return _layout(self.estimate_bias)

    def dynamics(self, x, u) -> jax.Array:
        parts = self.layout.unpack(x)
        R, w = parts["R"], check_shape("u", u, (3,))
        b = parts["b"] if self.estimate_bias else jnp.zeros(3)
        dR = R @ so3.hat(w - b)
        return jnp.concatenate([dR.reshape(9)] + ([jnp.zeros(3)] if self.estimate_bias else []))


class AttitudeErrorSystem(_SO3Part):
    """The estimation error of an observer, at rest (``Omega = 0``), in the world frame.

    State ``(E.reshape(9)[, beta])`` with ``E = R_hat R^T`` and ``beta = R (b - b_hat)``;
    input ``(Gamma.reshape(9)[, gamma])``, the observer's corrections
    ``dR_hat/dt = ... + Gamma R_hat``, ``db_hat/dt = -R_hat^T gamma``. Then

        dE/dt = E hat(beta) + Gamma E - k_e E (E^T E - I),    dbeta/dt = E^T gamma,

    and the world-frame residuals ``r_i = a_i - R_hat y_i = a_i - E a_i`` are its outputs
    ([``residual``][ambient.estimation.AttitudeErrorSystem.residual]). ``(I, 0)`` is an
    equilibrium for zero input.
    """

    k_e: jax.Array
    references: jax.Array
    estimate_bias: bool = eqx.field(static=True)
    state_dim: int = eqx.field(static=True)
    input_dim: int = eqx.field(static=True)

    def __init__(self, references, k_e: float = 1.0, estimate_bias: bool = False):
        self.k_e = check_gain(k_e)
        self.references = jnp.asarray(references, dtype=jnp.float64)
        self.estimate_bias = check_bool("estimate_bias", estimate_bias)
        self.state_dim = self.input_dim = 12 if estimate_bias else 9

    @property
    def layout(self) -> StateLayout:
        return _layout(self.estimate_bias)

    def dynamics(self, x, u) -> jax.Array:
        E = self.layout.unpack(x)["R"]
        u = check_shape("u", u, (self.input_dim,))
        dE = u[:9].reshape(3, 3) @ E
        if not self.estimate_bias:
            return dE.reshape(9)
        beta = self.layout.unpack(x)["b"]
        return jnp.concatenate([(dE + E @ so3.hat(beta)).reshape(9), E.T @ u[9:]])

    def residual(self, x) -> jax.Array:
        """``r = (a_i - E a_i)_i``, shape ``(3p,)``."""
        E = self.layout.unpack(x)["R"]
        return (self.references - self.references @ E.T).reshape(-1)
