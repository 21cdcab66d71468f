"""Parametrizations of the rigid-body controllers' gains for [``ambient.tune``][].

Each maps unconstrained parameters onto gains that satisfy its theorem's condition for every
parameter value, so gradient descent never leaves the set where the theorem holds:

- [``PDGains``][ambient.rigid_body.PDGains] (``PDStabilizer``, ``TrackingCompensatedPD``): ``K_P``,
  ``K_D`` symmetric positive definite, ``L L^T + eps I``. Then ``[[0, I], [-K_P, -K_D]]`` is
  Hurwitz ``(point:stab:Hurwitz)`` (for ``K_P, K_D > 0`` the energy ``x^T K_P x + v^T v`` decreases
  along ``x' = v, v' = -K_P x - K_D v`` with LaSalle), a sub-set of the Hurwitz gains.
- [``PIDGains``][ambient.rigid_body.PIDGains] (``PIDStabilizer``, ``TrackingCompensatedPID``):
  diagonal gains, per axis ``d, p > 0`` and ``0 < i < d p``: the Routh-Hurwitz conditions of
  ``l^3 + d l^2 + p l + i``, so ``(PID:poly)`` is Hurwitz.
- [``TrackingPDGains``][ambient.rigid_body.TrackingPDGains] (``TrackingPD``, Theorem ``delta:3``):
  ``k_P > 0``, ``K_D`` SPD.
- [``CrossTermGains``][ambient.rigid_body.CrossTermGains] (``TrackingPDCrossTerm``, Theorem
  ``delta:4``): also ``eps`` strictly inside
  ``(0, min{sqrt(k_P), 4 k_P l_min(K_D) / (4 k_P + l_max(K_D)^2)})``, a sigmoid of that bound
  ([``epsilon_bound``][ambient.rigid_body.epsilon_bound], the traceable twin of
  [``tracking_epsilon_bound``][ambient.rigid_body.tracking_epsilon_bound]).

The smallest eigenvalue of every SPD gain is ``eps_gain`` (default ``1e-3``), a margin that
keeps the strict conditions strict in floating point.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._errors import ArgumentTypeError, GainConditionError
from .._tune.tune import (
    Parametrization,
    open_interval,
    open_interval_inverse,
    positive,
    positive_inverse,
    spd,
    spd_inverse,
)
from .._validate import positive_number
from ._control import check_kp_kd, pd_gains, pid_gains, tracking_epsilon_bound


def epsilon_bound(k_P, K_D) -> jax.Array:
    """Theorem ``delta:4``'s bound ``min{sqrt(k_P), 4 k_P l_min(K_D) / (4 k_P + l_max(K_D)^2)}``
    as a JAX function (traceable, differentiable where the extreme eigenvalues are)."""
    eig = jnp.linalg.eigvalsh(K_D)
    return jnp.minimum(jnp.sqrt(k_P), 4 * k_P * eig[0] / (4 * k_P + eig[-1] ** 2))


def _check_margin(eps) -> None:
    # eps is the smallest eigenvalue every gain keeps: at eps <= 0 (or NaN) the map leaves the
    # SPD set (L L^T + eps I can be singular), so no theta would be safe.
    positive_number(
        "eps", eps, what="a finite margin > 0 (the smallest eigenvalue every gain keeps)"
    )


def _fields(controller, names: tuple[str, ...]) -> None:
    missing = [n for n in names if not hasattr(controller, n)]
    if missing:
        raise ArgumentTypeError(
            f"{type(controller).__name__} has no gain field(s) {missing}; this parametrization "
            f"tunes controllers with the fields {list(names)}."
        )


class PDGains(Parametrization):
    """``K_P = L_P L_P^T + eps I``, ``K_D = L_D L_D^T + eps I`` (both SPD, so
    ``(point:stab:Hurwitz)`` holds) for [``PDStabilizer``][ambient.rigid_body.PDStabilizer] and
    [``TrackingCompensatedPD``][ambient.rigid_body.TrackingCompensatedPD].
    ``theta = {"K_P": L_P, "K_D": L_D}``, ``(3, 3)`` each. The starting gains must be SPD with
    eigenvalues above ``eps``."""

    eps: float = eqx.field(static=True, default=1e-3)

    def __check_init__(self):
        _check_margin(self.eps)

    def init(self, system, controller):
        _fields(controller, ("K_P", "K_D"))
        return {
            k: jnp.asarray(spd_inverse(k, getattr(controller, k), self.eps))
            for k in ("K_P", "K_D")
        }

    def apply(self, theta, system, controller):
        K_P, K_D = spd(theta["K_P"], self.eps), spd(theta["K_D"], self.eps)
        return system, eqx.tree_at(lambda c: (c.K_P, c.K_D), controller, (K_P, K_D))

    def check(self, system, controller):
        pd_gains(np.asarray(controller.K_P), np.asarray(controller.K_D))


class PIDGains(Parametrization):
    """Diagonal ``K_P = diag(p)``, ``K_D = diag(d)``, ``K_I = diag(i)`` with ``d, p > eps`` and
    ``i = d p s``, ``s`` in ``(0, 1)``: per axis the Routh-Hurwitz conditions of
    ``l^3 + d l^2 + p l + i``, so ``(PID:poly)`` is Hurwitz. For
    [``PIDStabilizer``][ambient.rigid_body.PIDStabilizer] and
    [``TrackingCompensatedPID``][ambient.rigid_body.TrackingCompensatedPID]; the starting gains
    must be diagonal and satisfy them."""

    eps: float = eqx.field(static=True, default=1e-3)

    def __check_init__(self):
        _check_margin(self.eps)

    def init(self, system, controller):
        _fields(controller, ("K_P", "K_I", "K_D"))
        g = {k: np.asarray(getattr(controller, k)) for k in ("K_P", "K_I", "K_D")}
        for k, v in g.items():
            if np.any(v != np.diag(np.diag(v))):
                raise GainConditionError(
                    f"PIDGains tunes diagonal gains; {k} has off-diagonal entries:\n{v}"
                )
        p, i, d = (np.diag(g[k]) for k in ("K_P", "K_I", "K_D"))
        return {
            "K_P": jnp.asarray(positive_inverse("diag K_P", p, self.eps)),
            "K_D": jnp.asarray(positive_inverse("diag K_D", d, self.eps)),
            "K_I": jnp.asarray(open_interval_inverse("diag K_I / (K_D K_P)", i / (d * p), 0, 1)),
        }

    def apply(self, theta, system, controller):
        p = positive(theta["K_P"], self.eps)
        d = positive(theta["K_D"], self.eps)
        i = d * p * open_interval(theta["K_I"], 0.0, 1.0)
        new = (jnp.diag(p), jnp.diag(i), jnp.diag(d))
        return system, eqx.tree_at(lambda c: (c.K_P, c.K_I, c.K_D), controller, new)

    def check(self, system, controller):
        pid_gains(*(np.asarray(getattr(controller, k)) for k in ("K_P", "K_I", "K_D")))


def _kp_kd_init(controller, eps: float) -> dict[str, jax.Array]:
    _fields(controller, ("k_P", "K_D"))
    return {
        "k_P": jnp.asarray(positive_inverse("k_P", controller.k_P, eps)),
        "K_D": jnp.asarray(spd_inverse("K_D", controller.K_D, eps)),
    }


def _kp_kd(theta, eps: float) -> tuple[jax.Array, jax.Array]:
    return positive(theta["k_P"], eps), spd(theta["K_D"], eps)


class TrackingPDGains(Parametrization):
    """``k_P = eps + softplus(.) > 0`` and ``K_D = L L^T + eps I`` (Theorem ``delta:3``) for
    [``TrackingPD``][ambient.rigid_body.TrackingPD]. ``theta = {"k_P": scalar, "K_D": (3, 3)}``."""

    eps: float = eqx.field(static=True, default=1e-3)

    def __check_init__(self):
        _check_margin(self.eps)

    def init(self, system, controller):
        return _kp_kd_init(controller, self.eps)

    def apply(self, theta, system, controller):
        k_P, K_D = _kp_kd(theta, self.eps)
        return system, eqx.tree_at(lambda c: (c.k_P, c.K_D), controller, (k_P, K_D))

    def check(self, system, controller):
        check_kp_kd(float(controller.k_P), np.asarray(controller.K_D))


class CrossTermGains(Parametrization):
    """As [``TrackingPDGains``][ambient.rigid_body.TrackingPDGains], plus ``eps = b s``, ``s``
    strictly inside ``(0, 1)`` (a sigmoid), ``b`` =
    [``epsilon_bound``][ambient.rigid_body.epsilon_bound] ``(k_P, K_D)`` (Theorem ``delta:4``), for
    [``TrackingPDCrossTerm``][ambient.rigid_body.TrackingPDCrossTerm].
    ``theta = {"k_P", "K_D", "eps"}``."""

    eps: float = eqx.field(static=True, default=1e-3)

    def __check_init__(self):
        _check_margin(self.eps)

    def init(self, system, controller):
        theta = _kp_kd_init(controller, self.eps)
        _fields(controller, ("eps",))
        bound = tracking_epsilon_bound(float(controller.k_P), np.asarray(controller.K_D))
        theta["eps"] = jnp.asarray(open_interval_inverse("eps", controller.eps, 0.0, bound))
        return theta

    def apply(self, theta, system, controller):
        k_P, K_D = _kp_kd(theta, self.eps)
        eps = open_interval(theta["eps"], 0.0, epsilon_bound(k_P, K_D))
        return system, eqx.tree_at(lambda c: (c.k_P, c.K_D, c.eps), controller, (k_P, K_D, eps))

    def check(self, system, controller):
        check_kp_kd(float(controller.k_P), np.asarray(controller.K_D))
        bound = tracking_epsilon_bound(float(controller.k_P), np.asarray(controller.K_D))
        eps = float(controller.eps)
        if not 0 < eps < bound:
            raise GainConditionError(
                f"eps = {eps!r} is outside (0, {bound:.6g}) of Theorem delta:4."
            )
