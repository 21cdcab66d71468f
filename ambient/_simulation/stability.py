"""Linear stability of a fixed-step solver on the negative real axis, and the checks made on
the initial states of a run before it starts (manifold, regular value, stable step)."""

from __future__ import annotations

from collections.abc import Callable

import diffrax
import equinox as eqx
import jax.numpy as jnp
import numpy as np

from .._errors import NotOnManifoldError, UnstableStepError
from .options import SolveOptions

_LIMITS: dict[type, float] = {}
_REACH = 100.0  # stable up to h l = 100 on the real axis counts as unconditionally stable


@eqx.filter_jit
def _amplification(solver, z):
    # One step of size 1 of dy/dt = z y from y = 1: the stability function R(z), elementwise.
    term = diffrax.ODETerm(lambda t, y, args: args * y)
    y0 = jnp.ones_like(z)
    state = solver.init(term, 0.0, 1.0, y0, z)
    y1 = solver.step(term, 0.0, 1.0, y0, z, state, made_jump=False)[0]
    return jnp.abs(y1)


def stable_step_limit(solver: diffrax.AbstractSolver) -> float:
    """The largest ``x`` such that ``solver`` is stable, ``|R(-h l)| <= 1``, for every
    ``h l`` in ``[0, x]``: how far a fixed step ``h`` may resolve a mode ``exp(-l t)``.

    Measured by applying one step of the solver to ``dy/dt = -l y`` on a grid of ``h l`` and
    refining at the first exit (to ``1e-4``); ``inf`` when it stays stable up to
    ``h l = 100`` (A-stable implicit methods). Classical RK4: ``2.7852``
    (``|1 + z + z^2/2 + z^3/6 + z^4/24| <= 1``); Euler and Heun: ``2``. Cached per solver
    type.
    """
    key = type(solver)
    if key not in _LIMITS:
        coarse = np.linspace(0.0, _REACH, 10_001)
        amp = np.asarray(_amplification(solver, jnp.asarray(-coarse)))
        out = np.flatnonzero(~(amp <= 1.0 + 1e-12))
        if out.size == 0:
            _LIMITS[key] = float("inf")
        else:
            k = int(out[0])
            fine = np.linspace(coarse[max(k - 1, 0)], coarse[k], 1_001)
            amp = np.asarray(_amplification(solver, jnp.asarray(-fine)))
            j = int(np.flatnonzero(~(amp <= 1.0 + 1e-12))[0])
            _LIMITS[key] = float(fine[max(j - 1, 0)])
    return _LIMITS[key]


@eqx.filter_jit
def _diagnostics(systems, batched: bool, x0s):
    """Per row: manifold error, rank of ``J_f`` (screened from the eigenvalues of ``J_f J_f^T``)
    and the largest normal-mode rate
    ([``normal_mode_rates``][ambient.AbstractSystem.normal_mode_rates])."""

    def one(system, x):
        err = system.manifold_error(x)
        if system.constraint_dim == 0:
            return err, jnp.zeros((), jnp.int32), jnp.zeros(())
        J = system.constraint_jacobian(x)
        ev = jnp.linalg.eigvalsh(J @ J.T)  # (q, q): cheaper than an SVD of J
        rank = jnp.sum(ev > _RANK_RTOL * jnp.maximum(1.0, ev[-1]))
        S = system.constraint_weight()
        if S.ndim == 0:  # s I: the rates are s times the eigenvalues of J J^T
            rate = S * ev[-1]
        else:
            rate = system.normal_mode_rates(x)[-1]
        return err, rank, rate

    axes = (eqx.if_array(0) if batched else None, 0)
    return eqx.filter_vmap(one, in_axes=axes)(systems, x0s)


# Singular values of J_f below 1e-5 of the largest count as zero in the screen; a row it flags
# is judged again by check_regular (an SVD at relative 1e-9), which decides.
_RANK_RTOL = 1e-10


def check_initial_states(
    systems,
    batched: bool,
    x0s,
    opts: SolveOptions,
    *,
    name: Callable[[int], str],
    row: Callable[[int], object],
) -> None:
    """Check every initial state before a run, in one vmapped computation.

    Raises, naming the first offending row (``name(i)``):
    [``NotOnManifoldError``][ambient.NotOnManifoldError] when a row is farther than
    ``opts.manifold_tol`` from M; [``NotRegularError``][ambient.NotRegularError] when ``J_f`` lacks
    rank ``codimension`` at a row on M (a constraint built from ``jnp.round`` or casts has a zero
    Jacobian, which silently disables the constraint term);
    [``UnstableStepError``][ambient.UnstableStepError] when a fixed ``dt`` times the largest
    normal-mode rate at a row on M lies beyond the solver's
    [``stable_step_limit``][ambient.stable_step_limit]. ``row(i)`` returns the system of row ``i``.
    """
    x0s = jnp.asarray(x0s)
    err, rank, rate = (np.asarray(a) for a in _diagnostics(systems, batched, x0s))
    tol = opts.manifold_tol
    if tol is not None:
        bad = np.flatnonzero(~(err <= tol))
        if bad.size:
            i = int(bad[0])
            system = row(i)
            many = f"; {bad.size} of {err.size} rows are off it" if err.size > 1 else ""
            raise NotOnManifoldError(
                f"{name(i)} is {err[i]:.3g} from the state manifold (tolerance {tol:g}){many}. "
                f"{system.explain_manifold_error(np.asarray(x0s[i]), tol)} "  # type: ignore[attr-defined]
                "Pass manifold_tol=None to start off the manifold deliberately."
            )
    # The regular-value and step checks are about M; rows started off M deliberately
    # (manifold_tol=None) are judged by drift_tol instead.
    on_m = err <= (1e-6 if tol is None else max(tol, 1e-6))
    codim = row(0).codimension()  # type: ignore[attr-defined]
    if tol is not None:
        for k in np.flatnonzero(on_m & (rank != codim)).tolist():
            row(k).check_regular(np.asarray(x0s[k]), where=name(k))  # type: ignore[attr-defined]
    if opts.dt is None or not opts.check_step:
        return
    limit = stable_step_limit(opts.solver)
    reach = np.where(on_m, opts.dt * rate, 0.0)
    bad = np.flatnonzero(reach > limit)
    if bad.size:
        i = int(bad[0])
        system = row(i)
        gain = system.constraint_gain_name  # type: ignore[attr-defined]
        solver = type(opts.solver).__name__
        raise UnstableStepError(
            f"The fixed step dt = {opts.dt:g} is unstable for the constraint term at "
            f"{name(i)}: its modes normal to M decay at rate {rate[i]:.6g} (eigenvalue "
            f"-{rate[i]:.6g} of -J_f^T S J_f, set by the constraint gain {gain}), and {solver} is "
            f"stable on the negative real axis only for dt * rate <= {limit:.4g}, while "
            f"here dt * rate = {reach[i]:.4g}: the run would leave the manifold. Take "
            f"dt <= {limit / rate[i]:.4g}, a smaller constraint gain {gain}, or an adaptive "
            "solver (dt=None); check_step=False runs it anyway."
        )
