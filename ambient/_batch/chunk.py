"""One chunk of a batched simulation: ``jax.vmap`` over the single-trajectory core.

``solve_chunk`` runs the solve core (``_simulation/solve.py``) on every initial state of a chunk
and reduces each trajectory to its summary (final state, final errors, status and times).
The orchestration (chunks, files, resume, Dask) is [``ambient.simulate_batch``][] in
``sweep.py``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._core.controller import AbstractController
from .._core.system import AbstractSystem
from .._errors import ArgumentError
from .._simulation.compile import LEAN_COMPILER_OPTIONS, filter_jit
from .._simulation.scalarize import FAST_COMPILER_OPTIONS
from .._simulation.solve import Integrator, route, solve
from .._simulation.status import CONVERGED, Bounds, judge, names
from .chunks import pad_rows


class BatchSpec(eqx.Module):
    """Everything a chunk needs besides its initial states (picklable, so it can travel to a
    Dask worker).

    ``converge_on`` names the metrics of ``system.metrics`` whose maximum is the error that
    must stay at or below ``threshold``; ``history`` keeps every metric at every save time.
    """

    system: AbstractSystem
    controller: AbstractController
    ts: jax.Array
    integrator: Integrator  # its dt0 traced, so sweeps that differ only in dt share a compilation
    threshold: jax.Array  # traced too
    bounds: Bounds  # drift_tol and saturation_tol, inf for none; traced
    converge_on: tuple[str, ...] = eqx.field(static=True)
    history: bool = eqx.field(static=True)
    # With these, the array fields of system / controller carry one row per trajectory.
    system_batched: bool = eqx.field(static=True, default=False)
    controller_batched: bool = eqx.field(static=True, default=False)
    # The fast path (_simulation/scalarize.py): the scalarized closed loop, compiled with FAST_COMPILER_OPTIONS.
    fast: bool = eqx.field(static=True, default=False)

    def rows(self, lo: int, hi: int, size: int) -> BatchSpec:
        """The spec of trajectories ``lo:hi``, padded to ``size`` rows by repeating the last
        (the spec itself when nothing is batched)."""
        if not (self.system_batched or self.controller_batched):
            return self

        def take(a):
            return pad_rows(a[lo:hi], size, jnp)

        out = self
        for name in ("system", "controller"):
            if getattr(self, f"{name}_batched"):
                dyn, static = eqx.partition(getattr(self, name), eqx.is_array)
                part = eqx.combine(jax.tree_util.tree_map(take, dyn), static)
                out = eqx.tree_at(_field(name), out, part)
        return out


def _field(name: str):
    def where(spec):
        return getattr(spec, name)

    return where


def stack_modules(objs: Sequence, name: str):
    """Stack ``N`` modules of one kind into one whose array fields have a leading axis ``N``.

    Only array fields may differ; everything else (floats, functions, static fields) must be
    the same in every module, else ``ValueError`` naming the first one that differs.
    """
    objs = list(objs)
    if not objs:
        raise ArgumentError(f"{name} must not be empty.")
    dyn0, static0 = eqx.partition(objs[0], eqx.is_array)
    leaves0 = jax.tree_util.tree_leaves(static0)
    shapes0 = [a.shape for a in jax.tree_util.tree_leaves(dyn0)]
    dyns = []
    for i, obj in enumerate(objs):
        dyn, static = eqx.partition(obj, eqx.is_array)
        leaves = jax.tree_util.tree_leaves(static)
        same = (
            type(obj) is type(objs[0])
            and _equal(jax.tree_util.tree_structure(static), jax.tree_util.tree_structure(static0))
            and len(leaves) == len(leaves0)
            and all(a is b or _equal(a, b) for a, b in zip(leaves, leaves0, strict=True))
            and [a.shape for a in jax.tree_util.tree_leaves(dyn)] == shapes0
        )
        if not same:
            raise ArgumentError(
                f"{name}[{i}] differs from {name}[0] in more than the values of its array "
                f"fields ({type(obj).__name__} vs {type(objs[0]).__name__}); a batch of "
                "modules may differ only in arrays of equal shapes."
            )
        dyns.append(dyn)
    stacked = jax.tree_util.tree_map(lambda *a: jnp.stack(a), *dyns)
    return eqx.combine(stacked, static0)


def _equal(a: Any, b: Any) -> bool:
    try:
        return bool(a == b)
    except Exception:
        return False


def _summarize(spec: BatchSpec, system, controller, x0):
    """Run one trajectory and reduce it; written for one ``x0`` of shape ``(n,)``."""
    ts = spec.ts
    system = system.prepare()
    sol = solve(system, controller, x0, ts, spec.integrator, scalarized=spec.fast)
    xs, us, code = sol.xs, sol.us, sol.code
    x_refs, _ = jax.vmap(controller.reference)(ts)
    metrics = jax.vmap(system.metrics)(xs, x_refs)
    err = jnp.max(jnp.stack([metrics[k] for k in spec.converge_on]), axis=0)  # (T,)
    # NaN compares False, so a non-finite error never counts as below the threshold.
    below = err <= spec.threshold
    # stays[k]: the error is below the threshold at every save time from ts[k] to the end.
    stays = jnp.flip(jnp.cumprod(jnp.flip(below).astype(jnp.int32)) > 0)
    verdict = judge(system, ts, xs, us, x_refs, code, spec.bounds, converged=below[-1])
    status, t_failed, max_drift = verdict.status, verdict.t_failure, verdict.max_drift
    t_converged = jnp.where(status == CONVERGED, ts[jnp.argmax(stays)], jnp.nan)
    out = {
        "x0": x0,
        "x_final": xs[-1],
        "status": status.astype(jnp.int8),
        "t_converged": t_converged,
        "t_failure": t_failed,
        "max_drift": max_drift,
        "initial_distance": system.distance(x0, x_refs[0]),
        "final_error": err[-1],
        "saturated_fraction": verdict.saturated_fraction,
        "peak_input_excess": verdict.peak_input_excess,
    }
    for k, v in system.layout.distances(x0, x_refs[0]).items():
        out[f"initial_distance_{k}"] = v
    for k, v in metrics.items():
        out[f"initial_metric_{k}"] = v[0]
        out[f"final_metric_{k}"] = v[-1]
        if spec.history:
            out[f"history_{k}"] = v
    for k, v in jax.vmap(system.input_metrics)(xs, us).items():
        out[f"peak_input_metric_{k}"] = jnp.max(v)
    return out


def _solve_chunk(spec: BatchSpec, x0s):
    def one(system, controller, x0):
        return _summarize(spec, system, controller, x0)

    axes = (
        eqx.if_array(0) if spec.system_batched else None,
        eqx.if_array(0) if spec.controller_batched else None,
        0,
    )
    return eqx.filter_vmap(one, in_axes=axes)(spec.system, spec.controller, x0s)


# One compilation of a chunk per compiler of solve.route. Not the lean options on the fast
# path: it is chosen for long runs, where XLA's fusion emitters pay for their compilation
# (benchmarks/README.md, "Fusion emitters on the fast path").
_SOLVE_CHUNK = {
    "standard": eqx.filter_jit(_solve_chunk),
    "lean": filter_jit(_solve_chunk, LEAN_COMPILER_OPTIONS),
    "fast": filter_jit(_solve_chunk, FAST_COMPILER_OPTIONS),
}


def solve_chunk(spec: BatchSpec, x0s) -> dict[str, np.ndarray]:
    """Summaries of the trajectories from ``x0s`` (shape ``(B, n)``), as NumPy arrays with
    leading axis ``B``. Compiles once per chunk size ``B``."""
    x0s = jnp.asarray(x0s, dtype=jnp.float64)
    run = _SOLVE_CHUNK[route(spec.controller, spec.integrator, spec.fast).compiler]
    out = run(spec, x0s)
    out = {k: np.asarray(v) for k, v in out.items()}
    out["status"] = names(out["status"])  # names as they leave the computation
    return out
