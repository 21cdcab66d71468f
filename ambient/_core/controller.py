"""The contract between a controller and the simulator.

A controller may carry an internal state ``z`` (an integrator, say) of shape ``(p,)``,
integrated alongside the plant: ``u = controller(t, x, z)``, ``dz/dt = state_rate(t, x, z)``.
Static controllers have ``p = 0``.

A sampled-data controller ([``AbstractSampledController``][ambient.AbstractSampledController]:
a digital loop, sensors sampled at a fixed rate, an estimator updated at the samples, a
zero-order hold) also states its sample period and a discrete update of ``z``, which the solve
core applies at ``ts[0] + k * period`` (``k = 0, 1, ...``) on a fixed step that divides the
period.
"""

from __future__ import annotations

import abc

import equinox as eqx
import jax
import jax.numpy as jnp


class AbstractController(eqx.Module):
    """A feedback law ``u = k(t, x, z)`` with internal state ``z`` and a reference."""

    @abc.abstractmethod
    def init_state(self) -> jax.Array:
        """The controller's state at the initial time, shape ``(p,)``."""

    @abc.abstractmethod
    def __call__(self, t, x: jax.Array, z: jax.Array) -> jax.Array:
        """The input ``u`` at time ``t``, plant state ``x`` and controller state ``z``."""

    @abc.abstractmethod
    def state_rate(self, t, x: jax.Array, z: jax.Array) -> jax.Array:
        """``dz/dt``, shape ``(p,)``."""

    @abc.abstractmethod
    def reference(self, t) -> tuple[jax.Array, jax.Array]:
        """The reference ``(x_ref(t), u_ref(t))`` that the controller stabilizes or tracks."""


class AbstractStaticController(AbstractController):
    """A controller without internal state: subclasses implement
    [``control``][ambient.AbstractStaticController.control]."""

    @abc.abstractmethod
    def control(self, t, x: jax.Array) -> jax.Array:
        """The input ``u`` at time ``t`` and state ``x``."""

    def init_state(self) -> jax.Array:
        return jnp.zeros(0)

    def __call__(self, t, x, z):
        return self.control(t, x)

    def state_rate(self, t, x, z):
        return jnp.zeros(0)


class AbstractSampledController(AbstractController):
    """A controller whose state ``z`` also jumps at sample times ``ts[0] + k * period``
    (``k = 0, 1, ...``): ``z <- discrete_update(t_k, x, z)``, between them ``dz/dt =
    state_rate``. The solve core integrates it on a fixed step that divides the period."""

    @abc.abstractmethod
    def sample_period(self) -> float:
        """The period of the discrete updates, s (a static Python float)."""

    @abc.abstractmethod
    def discrete_update(self, t, x: jax.Array, z: jax.Array) -> jax.Array:
        """The controller state just after the sample at time ``t`` (plant state ``x``,
        state ``z`` just before), shape ``(p,)``."""


class AbstractExplainingController(eqx.Module):
    """A controller with singular points of its own (a division by a norm that can vanish, a
    frame built from two vectors that can align) that it can name: mix it in and implement
    [``explain_failure``][ambient.AbstractExplainingController.explain_failure]."""

    @abc.abstractmethod
    def explain_failure(self, t, x: jax.Array, z: jax.Array) -> str:
        """Why the law is singular at the concrete ``(t, x, z)`` (its control is NaN there),
        in words for a run's message; ``""`` when it is not singular there."""


def explain_failure(controller: AbstractController, t, x, z) -> str:
    """The controller's own account of a non-finite control at ``(t, x, z)`` (concrete), or
    ``""`` for a controller that gives none."""
    if isinstance(controller, AbstractExplainingController):
        return controller.explain_failure(t, x, z)
    return ""


def sample_period(controller: AbstractController) -> float | None:
    """The sample period of a sampled-data controller, ``None`` for a continuous-time one."""
    if isinstance(controller, AbstractSampledController):
        return controller.sample_period()
    return None
