"""Parametrizations of the quadrotor designs for [``ambient.tune``][].

- [``HoverLQRWeights``][ambient.quadrotor.HoverLQRWeights]: the weights of
  [``hover_lqr``][ambient.quadrotor.hover_lqr] as log-scales around the starting ``(Q0, R0)``
  (default [``default_weights``][ambient.quadrotor.default_weights]); the gain is recomputed by
  the differentiable Riccati solve [``ambient.lqr_gain``][], so every ``theta`` gives an LQR
  gain of positive definite weights, a stabilizing one.
- [``LeeGains``][ambient.quadrotor.LeeGains]: Lee's ``k_x``, ``k_v``, ``k_R``, ``k_Omega`` as
  log-scales of the starting controller's, so every ``theta`` gives positive gains (the
  condition [``LeeController``][ambient.quadrotor.LeeController] checks).

Both start at ``theta = 0``, which gives back the starting weights or gains exactly.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._design.checks import weight_matrix
from .._errors import ArgumentTypeError, GainConditionError, ShapeError
from .._tune.tune import Parametrization, check_hurwitz, state_feedback, with_lqr_gain
from ._design import default_weights, hover_linearization
from ._lee import LeeController
from ._model import Quadrotor

_LEE_GAINS = ("k_x", "k_v", "k_R", "k_Omega")


class HoverLQRWeights(Parametrization):
    """``Q = diag(q0 exp(theta_q))``, ``R = R0 + S (diag(exp(theta_r)) - I) S^T`` (``S`` the
    Cholesky factor of ``R0``, so ``R = S diag(exp(theta_r)) S^T``) -> ``K = lqr(lin, Q, R)``
    in the [``StateFeedback``][ambient.StateFeedback] of
    [``hover_lqr``][ambient.quadrotor.hover_lqr].

    ``theta = {"q": (18,), "r": (4,)}``, log-scales of the diagonal ``q0`` of ``Q0`` in the
    state layout's order and of ``R0`` along its Cholesky factor (the default ``R0`` is not
    diagonal: it charges rotor thrusts). At ``theta = 0``, ``Q = Q0`` and ``R = R0``
    exactly; both stay positive definite for every ``theta``, so the gain stabilizes
    (the six directions normal to SO(3) at ``-2 k_e`` are not controllable but stable).
    Scaling ``Q`` and ``R`` together leaves ``K`` unchanged, so one direction of ``theta``
    does nothing.

    **Arguments:** ``quadrotor``; ``Q`` diagonal ``(18, 18)`` and ``R`` ``(4, 4)``, the
    starting weights (default [``default_weights``][ambient.quadrotor.default_weights]);
    ``position`` and ``yaw``, the hover of [``hover_lqr``][ambient.quadrotor.hover_lqr]. Give
    the controller that ``hover_lqr(quadrotor, Q, R, position=..., yaw=...)`` returned.

    **Raises:** [``ArgumentTypeError``][ambient.ArgumentTypeError] for a ``quadrotor`` that is
    not an [``ambient.quadrotor.Quadrotor``][];
    [``ShapeError``][ambient.ShapeError] for a ``Q`` that is not diagonal; what
    [``ambient.lqr``][] raises for the weights.
    """

    A: jax.Array
    B: jax.Array
    q0: jax.Array
    R0: jax.Array
    S: jax.Array

    def __init__(self, quadrotor: Quadrotor, Q=None, R=None, *, position=(0.0, 0.0, 0.0),
                 yaw: float = 0.0):  # fmt: skip
        if not isinstance(quadrotor, Quadrotor):
            raise ArgumentTypeError(
                f"quadrotor must be an ambient.quadrotor.Quadrotor, got {type(quadrotor).__name__}."
            )
        lin = hover_linearization(quadrotor, position, yaw)
        Q_default, R_default = default_weights(quadrotor)
        Q = weight_matrix("Q", Q_default if Q is None else Q, 18, definite=True)
        R = weight_matrix("R", R_default if R is None else R, 4, definite=True)
        if np.any(Q != np.diag(np.diag(Q))):
            raise ShapeError(
                "HoverLQRWeights scales a diagonal Q; the Q given has off-diagonal entries."
            )
        self.A, self.B = jnp.asarray(lin.A), jnp.asarray(lin.B)
        self.q0 = jnp.asarray(np.diag(Q))
        self.R0 = jnp.asarray(R)
        self.S = jnp.asarray(np.linalg.cholesky(R))

    def weights(self, theta) -> tuple[jax.Array, jax.Array]:
        """``(Q, R)`` of ``theta``, shapes ``(18, 18)`` and ``(4, 4)``."""
        Q = jnp.diag(self.q0 * jnp.exp(theta["q"]))
        # R0 + S (D - I) S^T rather than S D S^T: exactly R0 at theta = 0.
        dR = self.S @ jnp.diag(jnp.expm1(theta["r"])) @ self.S.T
        return Q, self.R0 + 0.5 * (dR + dR.T)

    def init(self, system, controller):
        state_feedback(controller, "HoverLQRWeights")
        return {"q": jnp.zeros(self.q0.shape), "r": jnp.zeros(self.R0.shape[0])}

    def apply(self, theta, system, controller):
        Q, R = self.weights(theta)
        return system, with_lqr_gain(self.A, self.B, Q, R, controller, "HoverLQRWeights")

    def check(self, system, controller):
        check_hurwitz(self.A, self.B, controller, "HoverLQRWeights")


class LeeGains(Parametrization):
    """``k = k_start exp(theta_k)`` for each of Lee's gains ``k_x``, ``k_v``, ``k_R``,
    ``k_Omega`` of a [``LeeController``][ambient.quadrotor.LeeController]: positive for every
    ``theta``, and the starting controller's gains exactly at ``theta = 0``.

    ``theta = {"k_x", "k_v", "k_R", "k_Omega"}``, scalars: log-ratios to the gains of the
    controller passed to ``apply`` (the starting one, as [``ambient.tune``][] passes it).
    """

    def init(self, system, controller):
        _lee(controller)
        return {k: jnp.zeros(()) for k in _LEE_GAINS}

    def apply(self, theta, system, controller):
        c = _lee(controller)
        new = tuple(getattr(c, k) * jnp.exp(theta[k]) for k in _LEE_GAINS)
        return system, eqx.tree_at(lambda c: tuple(getattr(c, k) for k in _LEE_GAINS), c, new)

    def check(self, system, controller):
        c = _lee(controller)
        for k in _LEE_GAINS:
            v = float(getattr(c, k))
            if not (np.isfinite(v) and v > 0):
                raise GainConditionError(f"Lee's gain {k} must be positive, got {v!r}.")


def _lee(controller) -> LeeController:
    if not isinstance(controller, LeeController):
        raise ArgumentTypeError(
            f"LeeGains tunes an ambient.quadrotor.LeeController, got {type(controller).__name__}."
        )
    return controller
