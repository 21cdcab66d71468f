"""Gain tuning by gradient descent on a Monte-Carlo cost ([``tune``][ambient.tune]).

The cost is a [``MonteCarloCost``][ambient.MonteCarloCost], the mean running cost of the closed
loop over sampled initial states, differentiated through the fixed-step solve. Gains are not
optimized directly: a [``Parametrization``][ambient.Parametrization] maps unconstrained parameters
``theta`` (a pytree of arrays) onto gains that satisfy the gain condition of their theorem for
*every* ``theta``, so no optimizer step can leave the set where the theorem applies. The building
blocks here are generic (``spd``, ``positive``, ``open_interval``,
[``LQRWeights``][ambient.LQRWeights]); the rigid body's controllers have theirs in
[``ambient.rigid_body``][].
"""

from __future__ import annotations

import abc
import dataclasses
from collections.abc import Callable
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax

from .._core.controller import AbstractController
from .._core.system import AbstractSystem
from .._design.checks import weight_matrix
from .._design.feedback import StateFeedback
from .._design.linear_system import LinearSystem
from .._design.lqr import lqr
from .._design.lqr_grad import lqr_gain
from .._errors import ArgumentTypeError, GainConditionError, ShapeError, TuningError
from .._validate import (
    check_bool,
    check_choice,
    check_symmetric_positive_definite,
    describe,
    format_values,
    positive_int,
    positive_number,
)
from .cost import MonteCarloCost

# -- maps from unconstrained parameters onto constrained sets ---------------------------------


def spd(raw, eps: float) -> jax.Array:
    """``L L^T + eps I`` with ``L`` the lower triangle of ``raw`` (shape ``(n, n)``): symmetric
    positive definite, eigenvalues ``>= eps``, for every ``raw``."""
    L = jnp.tril(raw)
    M = L @ L.T
    return 0.5 * (M + M.T) + eps * jnp.eye(raw.shape[0])


def spd_inverse(name: str, M, eps: float) -> np.ndarray:
    """A ``raw`` with ``spd(raw, eps) == M`` (the Cholesky factor of ``M - eps I``).

    **Raises:** [``GainConditionError``][ambient.GainConditionError] unless ``M`` is symmetric with
    every eigenvalue above ``eps``.
    """
    M = np.asarray(M, dtype=np.float64)
    check_symmetric_positive_definite(
        name, M, above=eps, context="(to start the SPD parametrization L L^T + eps I)"
    )
    return np.linalg.cholesky(0.5 * (M + M.T) - eps * np.eye(M.shape[0]))


def positive(raw, eps: float) -> jax.Array:
    """``eps + softplus(raw) > eps`` (elementwise)."""
    return eps + jax.nn.softplus(raw)


def positive_inverse(name: str, v, eps: float) -> np.ndarray:
    """``raw`` with ``positive(raw, eps) == v``; every ``v`` must exceed ``eps``."""
    v = np.asarray(v, dtype=np.float64)
    if not np.all(v > eps):
        raise GainConditionError(f"{name} must be > eps = {eps:g} everywhere, got {v.tolist()}.")
    d = v - eps
    # log(expm1(d)) = d + log1p(-exp(-d)): expm1 overflows beyond d ~ 709.
    return np.where(
        d > 30.0,
        d + np.log1p(-np.exp(-np.minimum(d, 700.0))),
        np.log(np.expm1(np.minimum(d, 30.0))),
    )


# An open interval needs a margin: in float64, sigmoid(40) is exactly 1.
_MARGIN = 1e-6


def open_interval(raw, lo, hi) -> jax.Array:
    """A value strictly inside ``(lo, hi)``: ``lo + (hi - lo) s``, ``s = m + (1 - 2m)
    sigmoid(raw)`` in ``[m, 1 - m]`` with ``m = 1e-6`` (so the endpoints are never reached,
    even where the sigmoid rounds to 0 or 1)."""
    s = _MARGIN + (1 - 2 * _MARGIN) * jax.nn.sigmoid(raw)
    return lo + (hi - lo) * s


def open_interval_inverse(name: str, v, lo, hi) -> np.ndarray:
    """``raw`` with ``open_interval(raw, lo, hi) == v``, for ``v`` inside the interval."""
    v, lo, hi = (np.asarray(a, dtype=np.float64) for a in (v, lo, hi))
    s = (v - lo) / (hi - lo)
    s = (s - _MARGIN) / (1 - 2 * _MARGIN)
    if not np.all((s > 0) & (s < 1)):
        raise GainConditionError(
            f"{name} = {v.tolist()} must lie inside ({lo.tolist()}, {hi.tolist()}) to start "
            "its parametrization."
        )
    return np.log(s) - np.log1p(-s)


# -- parametrizations ---------------------------------------------------------------------


class Parametrization(eqx.Module):
    """Unconstrained parameters ``theta`` -> a system and controller whose gains satisfy their
    theorem's condition for every ``theta``.

    Subclasses give [``init``][ambient.Parametrization.init] (``theta`` reproducing the given
    gains), [``apply``][ambient.Parametrization.apply] (the modules with the gains of ``theta``,
    traceable: only array fields are replaced, so the constructors' concrete checks are not run
    inside the trace) and may give [``check``][ambient.Parametrization.check] (the constructors'
    checks on concrete modules, run on the result of [``tune``][ambient.tune]).
    """

    @abc.abstractmethod
    def init(self, system: AbstractSystem, controller: AbstractController) -> Any:
        """``theta`` (a pytree of arrays) at which [``apply``][ambient.Parametrization.apply] gives
        these gains."""

    @abc.abstractmethod
    def apply(
        self, theta, system: AbstractSystem, controller: AbstractController
    ) -> tuple[AbstractSystem, AbstractController]:
        """The modules with the gains of ``theta``."""

    def check(self, system: AbstractSystem, controller: AbstractController) -> None:
        """Raise [``GainConditionError``][ambient.GainConditionError] if the concrete gains fail
        their theorem's condition (default: no check)."""


class LQRWeights(Parametrization):
    """LQR weights ``Q``, ``R`` on a linearization -> ``K = lqr(lin, Q, R)`` in a
    [``StateFeedback``][ambient.StateFeedback].

    ``Q`` and ``R`` are diagonal with entries ``> eps`` (``diagonal=True``), or full
    ``L L^T + eps I``; both are then positive definite, so every ``theta`` meets the LQR
    conditions (``Q >= 0`` observing every mode, ``R > 0``) once ``(A, B)`` is stabilizable,
    which is checked here by one [``ambient.lqr``][] call with the starting weights.
    ``K`` is differentiable in the weights ([``ambient.lqr_gain``][]). Scaling ``Q`` and ``R``
    together leaves ``K`` unchanged, so one direction of ``theta`` does nothing.

    **Arguments:** ``linear_system`` (e.g. [``ambient.linearize``][] of the system at the
    equilibrium that the [``StateFeedback``][ambient.StateFeedback] holds); ``Q`` ``(n, n)`` and
    ``R`` ``(m, m)``, the starting weights; ``diagonal``; ``eps``.

    **Raises:** [``NotStabilizableError``][ambient.NotStabilizableError],
    [``GainConditionError``][ambient.GainConditionError], [``ShapeError``][ambient.ShapeError] as
    [``ambient.lqr``][] does.
    """

    A: jax.Array
    B: jax.Array
    Q0: jax.Array
    R0: jax.Array
    diagonal: bool = eqx.field(static=True)
    eps: float = eqx.field(static=True)

    def __init__(self, linear_system: LinearSystem, Q, R, *, diagonal: bool = True, eps=1e-6):
        # eps is the smallest eigenvalue Q and R keep: at eps <= 0 the map leaves the SPD set.
        eps = positive_number(
            "eps", eps, what="a finite margin > 0 (the least eigenvalue of Q, R)"
        )
        diagonal = check_bool("diagonal", diagonal)
        lqr(linear_system, Q, R)  # the design's own checks, with their messages
        n, m = linear_system.state_dim, linear_system.input_dim
        Q = weight_matrix("Q", Q, n, definite=True)
        R = weight_matrix("R", R, m, definite=True)
        if diagonal and (np.any(Q != np.diag(np.diag(Q))) or np.any(R != np.diag(np.diag(R)))):
            raise ShapeError("Q and R must be diagonal with diagonal=True; pass diagonal=False.")
        self.A = jnp.asarray(linear_system.A)
        self.B = jnp.asarray(linear_system.B)
        self.Q0, self.R0 = jnp.asarray(Q), jnp.asarray(R)
        self.eps = eps
        self.diagonal = diagonal

    def weights(self, theta) -> tuple[jax.Array, jax.Array]:
        """``(Q, R)`` of ``theta``."""
        if self.diagonal:
            return jnp.diag(positive(theta["q"], self.eps)), jnp.diag(
                positive(theta["r"], self.eps)
            )
        return spd(theta["q"], self.eps), spd(theta["r"], self.eps)

    def init(self, system, controller):
        state_feedback(controller, "LQRWeights")
        if self.diagonal:
            return {
                "q": jnp.asarray(positive_inverse("Q", np.diag(self.Q0), self.eps)),
                "r": jnp.asarray(positive_inverse("R", np.diag(self.R0), self.eps)),
            }
        return {
            "q": jnp.asarray(spd_inverse("Q", self.Q0, self.eps)),
            "r": jnp.asarray(spd_inverse("R", self.R0, self.eps)),
        }

    def apply(self, theta, system, controller):
        return system, with_lqr_gain(
            self.A, self.B, *self.weights(theta), controller, "LQRWeights"
        )

    def check(self, system, controller):
        check_hurwitz(self.A, self.B, controller, "LQRWeights")


def state_feedback(controller, who: str) -> StateFeedback:
    """``controller`` if it is an [``ambient.StateFeedback``][ambient.StateFeedback] (what the LQR
    parametrizations tune), else an ``ArgumentTypeError`` naming ``who``."""
    if not isinstance(controller, StateFeedback):
        raise ArgumentTypeError(
            f"{who} tunes the gain of an ambient.StateFeedback, got {type(controller).__name__}."
        )
    return controller


def with_lqr_gain(A, B, Q, R, controller, who: str) -> StateFeedback:
    """``controller`` (a ``StateFeedback``) with its gain replaced by the differentiable LQR
    gain of ``(A, B, Q, R)``."""
    K = lqr_gain(A, B, Q, R)
    return eqx.tree_at(lambda c: c.K, state_feedback(controller, who), K)


def check_hurwitz(A, B, controller, who: str) -> None:
    """``GainConditionError`` unless ``A - B K`` (``K`` the controller's gain) is Hurwitz."""
    c = state_feedback(controller, who)
    closed = np.linalg.eigvals(np.asarray(A - B @ c.K))
    if np.any(closed.real >= 0):
        raise GainConditionError(
            f"The {who} closed loop is not Hurwitz: eigenvalues {format_values(closed)}."
        )


# -- the optimizer loop -------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class TuneResult:
    """What [``tune``][ambient.tune] returns.

    **Attributes:** ``theta`` (the best parameters seen), ``system``, ``controller`` (built from
    ``theta`` and checked with [``Parametrization.check``][ambient.Parametrization.check]),
    ``losses`` (shape ``(steps + 1,)``: the cost at the start and after each step; ``nan`` where
    the closed loop failed), ``grad_norms`` (shape ``(steps + 1,)``), ``best_step`` (the index into
    ``losses`` of ``theta``), ``initial_loss``, ``best_loss``, ``failures`` (shape
    ``(steps + 1,)``: how many trajectories of the cost did not end in ``"success"`` at each
    step; with the cost's ``failure_cost`` they cost that penalty).
    """

    theta: Any
    system: AbstractSystem
    controller: AbstractController
    losses: np.ndarray
    grad_norms: np.ndarray
    best_step: int
    failures: np.ndarray | None = None

    @property
    def initial_loss(self) -> float:
        return float(self.losses[0])

    @property
    def best_loss(self) -> float:
        return float(self.losses[self.best_step])

    def plot(self, **kwargs):
        """The cost during optimization; see [``ambient.plot.plot_tuning``][]."""
        from .. import plot

        return plot.plot_tuning(self, **kwargs)


def tune(
    parametrization: Parametrization,
    system: AbstractSystem,
    controller: AbstractController,
    cost: MonteCarloCost,
    *,
    steps: int = 100,
    learning_rate: float = 0.05,
    optimizer: optax.GradientTransformation | None = None,
    callback: Callable[[int, float], None] | None = None,
    on_non_finite: str = "raise",
) -> TuneResult:
    """Minimize the Monte-Carlo cost ``cost(*parametrization.apply(theta, system, controller))``
    over ``theta`` with optax, starting from the given gains.

    Every iterate satisfies the gain condition built into the parametrization. The cost checks
    its modules as a sweep does ([``MonteCarloCost.check``][ambient.MonteCarloCost.check]) at
    every step.

    **Arguments:**

    - ``parametrization``: a [``Parametrization``][ambient.Parametrization] (e.g.
      ``ambient.rigid_body.PDGains()`` or [``LQRWeights``][ambient.LQRWeights]).
    - ``system``, ``controller``: the starting modules (their gains give ``theta_0``).
    - ``cost``: a [``MonteCarloCost``][ambient.MonteCarloCost] (the training sample of initial
      states).
    - ``steps``: optimizer steps, a positive integer.
    - ``learning_rate``: for the default optimizer, Adam; a positive finite number.
    - ``optimizer``: any ``optax.GradientTransformation`` instead.
    - ``callback``: called as ``callback(step, loss)`` after each step.
    - ``on_non_finite``: what a step whose cost or gradient is not finite (a closed loop that
      failed) does: ``"raise"`` (default) stops with a
      [``TuningError``][ambient.TuningError] naming the step and the trajectories' statuses;
      ``"skip"`` leaves ``theta`` unchanged there (``optax.apply_if_finite``) and records
      ``nan``. With the cost's ``failure_cost``, a step at which every trajectory fails
      (a finite cost, the penalty) stops with a [``TuningError``][ambient.TuningError] in
      either mode: no trajectory is left to give a gradient.

    **Returns:** a [``TuneResult``][ambient.TuneResult] holding the parameters with the lowest cost
    seen.

    **Raises:** what the parametrization raises for starting gains outside its set;
    [``ArgumentError``][ambient.ArgumentError], [``ArgumentTypeError``][ambient.ArgumentTypeError]
    for bad arguments; [``TuningError``][ambient.TuningError]; what
    [``MonteCarloCost.check``][ambient.MonteCarloCost.check] raises.
    """
    steps = _check_arguments(parametrization, system, controller, cost, steps, learning_rate,
                             optimizer, callback, on_non_finite)  # fmt: skip
    opt = optax.adam(learning_rate) if optimizer is None else optimizer
    opt = optax.apply_if_finite(opt, max_consecutive_errors=10**9)
    theta = parametrization.init(system, controller)
    state = opt.init(theta)

    losses, norms, thetas, failures = [], [], [], []
    for k in range(steps + 1):
        loss, grads, status = loss_grad_and_status(
            parametrization, system, controller, cost, theta
        )
        loss = float(loss)
        norm = _norm(grads)
        if on_non_finite == "raise" and not (np.isfinite(loss) and np.isfinite(norm)):
            raise TuningError(_non_finite_message(k, loss, norm, status))
        if np.isfinite(loss) and np.all(status != "success"):  # all at failure_cost
            raise TuningError(_all_failed_message(k, loss, status))
        losses.append(loss if np.isfinite(loss) else np.nan)
        norms.append(norm)
        thetas.append(theta)
        failures.append(int(np.count_nonzero(status != "success")))
        if k == steps:
            break
        theta, state = _update(opt, grads, state, theta)
        if callback is not None:
            callback(k, loss)
    losses_np = np.asarray(losses)
    if not np.any(np.isfinite(losses_np)):
        best = 0
    else:
        best = int(np.nanargmin(losses_np))
    theta = thetas[best]
    sys_best, ctrl_best = parametrization.apply(theta, system, controller)
    parametrization.check(sys_best, ctrl_best)
    return TuneResult(
        theta, sys_best, ctrl_best, losses_np, np.asarray(norms), best, np.asarray(failures)
    )


def _check_arguments(
    parametrization, system, controller, cost, steps, learning_rate, optimizer, callback, mode
):
    for name, value, kind in (
        ("parametrization", parametrization, Parametrization),
        ("system", system, AbstractSystem),
        ("controller", controller, AbstractController),
        ("cost", cost, MonteCarloCost),
    ):
        if not isinstance(value, kind):
            raise ArgumentTypeError(
                f"{name} must be an ambient.{kind.__name__}, got {describe(value)}."
            )
    steps = positive_int("steps", steps)
    if not callable(learning_rate):  # a number, or an optax schedule
        positive_number("learning_rate", learning_rate)
    if optimizer is not None and not isinstance(optimizer, optax.GradientTransformation):
        raise ArgumentTypeError(
            f"optimizer must be an optax.GradientTransformation (optax.adam(1e-2), ...) or "
            f"None, got {describe(optimizer)}."
        )
    if callback is not None and not callable(callback):
        raise ArgumentTypeError(f"callback must be callable or None, got {describe(callback)}.")
    check_choice("on_non_finite", mode, ("raise", "skip"))
    return steps


def _where(k: int) -> str:
    return "at the starting gains (step 0)" if k == 0 else f"at step {k} (after {k} updates)"


def _count_statuses(status: np.ndarray) -> str:
    names, counts = np.unique(status, return_counts=True)
    return ", ".join(f"{n} {c}" for n, c in zip(names.tolist(), counts.tolist(), strict=True))


def _all_failed_message(k: int, loss: float, status: np.ndarray) -> str:
    return (
        f"tune stopped {_where(k)}: all {status.size} trajectories of the cost failed "
        f"({_count_statuses(status)}), so the cost is the cost's failure_cost ({loss!r}) with "
        "no gradient to follow. Start from gains whose closed loop works on some of the sample (check "
        "them with ambient.simulate), or a sample of initial states they can handle."
    )


def _non_finite_message(k: int, loss: float, norm: float, status: np.ndarray) -> str:
    what = f"the cost is {loss!r}" if not np.isfinite(loss) else f"the gradient norm is {norm!r}"
    return (
        f"tune stopped {_where(k)}: {what}. The {status.size} trajectories of the cost ended "
        f"as: {_count_statuses(status)}. A closed loop that fails (a gain that destabilizes it, a step too long "
        "for it) does this; lower learning_rate, or pass on_non_finite='skip' to step over "
        "such points."
    )


def _norm(tree) -> float:
    return float(np.sqrt(sum(np.sum(np.square(a)) for a in jax.tree_util.tree_leaves(tree))))


def loss_and_grad(parametrization, system, controller, cost, theta):
    """``(J(theta), dJ/dtheta)``: the modules' gradient from the compiled
    [``MonteCarloCost.value_and_grad``][ambient.MonteCarloCost.value_and_grad] (shared with every
    other call on modules of this kind), pulled back through the parametrization, which runs
    eagerly (a few small ops)."""
    loss, g_theta, _ = loss_grad_and_status(parametrization, system, controller, cost, theta)
    return loss, g_theta


def loss_grad_and_status(parametrization, system, controller, cost, theta):
    """``loss_and_grad`` and the status of every trajectory of the cost (one run)."""
    modules, pullback = eqx.filter_vjp(
        lambda th: parametrization.apply(th, system, controller), theta
    )
    loss, grads, status = cost.value_grad_and_status(*modules)
    if not (np.isfinite(float(loss)) and np.isfinite(_norm(grads))):
        # A failed closed loop: NaN for theta too, without the pullback (a Riccati solve in
        # SciPy for LQRWeights) that would only give NaN.
        return loss, jax.tree_util.tree_map(lambda a: jnp.full_like(a, jnp.nan), theta), status
    (g_theta,) = pullback(grads)
    return loss, g_theta, status


@eqx.filter_jit
def _update(opt, grads, state, theta):
    updates, state = opt.update(grads, state, theta)
    return optax.apply_updates(theta, updates), state
