"""One chunk of a batched simulation: ``jax.vmap`` over the single-trajectory core.

:func:`solve_chunk` runs :func:`ambient.solve_closed_loop` on every initial state of a chunk
and reduces each trajectory to its summary (final state, final errors, status and times).
:class:`BatchResult` collects the summaries of a whole sweep. The orchestration (chunks,
files, resume, Dask) is :func:`ambient.simulate_batch` in ``_sweep.py``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._controller import AbstractController
from ._simulate import solve_closed_loop
from ._system import AbstractSystem
from .manifolds import so3
from .models.rigid_body import RigidBody

CONVERGED = 0
NOT_CONVERGED = 1
DIVERGED = 2
STATUS_NAMES = ("converged", "not converged", "diverged")


class BatchSpec(eqx.Module):
    """Everything a chunk needs besides its initial states (picklable, so it can travel to a
    Dask worker).

    ``converge_on`` names the metrics of ``system.metrics`` whose maximum is the error that
    must stay at or below ``threshold``; ``history`` keeps every metric at every save time.
    """

    system: AbstractSystem
    controller: AbstractController
    ts: jax.Array
    solver: diffrax.AbstractSolver
    stepsize_controller: diffrax.AbstractStepSizeController
    dt0: jax.Array | None  # traced, so sweeps that differ only in dt share a compilation
    max_steps: int = eqx.field(static=True)
    threshold: jax.Array  # traced too
    converge_on: tuple[str, ...] = eqx.field(static=True)
    history: bool = eqx.field(static=True)


def _summarize(spec: BatchSpec, x0):
    """Run one trajectory and reduce it; written for one ``x0`` of shape ``(n,)``."""
    ts = spec.ts
    xs, _, _, ok = solve_closed_loop(
        spec.system,
        spec.controller,
        x0,
        ts,
        spec.solver,
        spec.stepsize_controller,
        spec.dt0,
        spec.max_steps,
    )
    x_refs, _ = jax.vmap(spec.controller.reference)(ts)
    metrics = jax.vmap(spec.system.metrics)(xs, x_refs)
    err = jnp.max(jnp.stack([metrics[k] for k in spec.converge_on]), axis=0)  # (T,)
    # NaN compares False, so a non-finite error never counts as below the threshold.
    below = err <= spec.threshold
    # stays[k]: the error is below the threshold at every save time from ts[k] to the end.
    stays = jnp.flip(jnp.cumprod(jnp.flip(below).astype(jnp.int32)) > 0)
    finite = jnp.all(jnp.isfinite(xs), axis=1)
    status = jnp.where(~ok, DIVERGED, jnp.where(below[-1], CONVERGED, NOT_CONVERGED))
    t_converged = jnp.where(status == CONVERGED, ts[jnp.argmax(stays)], jnp.nan)
    t_diverged = jnp.where(jnp.all(finite), jnp.nan, ts[jnp.argmin(finite)])
    if isinstance(spec.system, RigidBody):
        R_ref0 = x_refs[0, :9].reshape(3, 3)
        R_init = x0[:9].reshape(3, 3)
        initial_angle = so3.angle(R_ref0.T @ R_init)
    else:
        initial_angle = jnp.asarray(jnp.nan)
    out = {
        "x0": x0,
        "x_final": xs[-1],
        "status": status.astype(jnp.int8),
        "t_converged": t_converged,
        "t_diverged": t_diverged,
        "initial_angle": initial_angle,
        "final_error": err[-1],
    }
    for k, v in metrics.items():
        out[f"initial_metric_{k}"] = v[0]
        out[f"final_metric_{k}"] = v[-1]
        if spec.history:
            out[f"history_{k}"] = v
    return out


@eqx.filter_jit
def _solve_chunk_jit(spec: BatchSpec, x0s):
    return jax.vmap(_summarize, in_axes=(None, 0))(spec, x0s)


def solve_chunk(spec: BatchSpec, x0s) -> dict[str, np.ndarray]:
    """Summaries of the trajectories from ``x0s`` (shape ``(B, n)``), as NumPy arrays with
    leading axis ``B``. Compiles once per chunk size ``B``."""
    out = _solve_chunk_jit(spec, jnp.asarray(x0s, dtype=jnp.float64))
    return {k: np.asarray(v) for k, v in out.items()}


@dataclasses.dataclass(frozen=True)
class BatchResult:
    """Per-trajectory summaries of a batched simulation (NumPy arrays, leading axis ``N``).

    **Attributes:**

    - ``ts``: the save times, shape ``(T,)``; convergence is judged on this grid.
    - ``x0``, ``x_final``: initial and final states, shape ``(N, n)`` (non-finite rows where
      a trajectory diverged).
    - ``status``: shape ``(N,)``, codes ``CONVERGED = 0``, ``NOT_CONVERGED = 1``,
      ``DIVERGED = 2`` (NaN, infinity or solver failure); names in :attr:`status_names`.
    - ``t_converged``: the first save time from which the error stays at or below
      ``threshold`` up to the end (``nan`` unless converged).
    - ``t_diverged``: the first save time with a non-finite state (``nan`` if none).
    - ``final_error``: the error (max of the ``converge_on`` metrics) at the final time.
    - ``initial_metrics``, ``final_metrics``: each metric of ``system.metrics`` at the first
      and last save time, shape ``(N,)`` each.
    - ``initial_angle``: for the rigid body, the angle of ``R_ref(t0)^T R(0)`` in
      ``[0, pi]``; ``nan`` for other systems.
    - ``history``: each metric at every save time, shape ``(N, T)``, or ``None``.
    - ``threshold``, ``converge_on``: the convergence criterion.
    """

    ts: np.ndarray
    x0: np.ndarray
    x_final: np.ndarray
    status: np.ndarray
    t_converged: np.ndarray
    t_diverged: np.ndarray
    final_error: np.ndarray
    initial_angle: np.ndarray
    initial_metrics: dict[str, np.ndarray]
    final_metrics: dict[str, np.ndarray]
    history: dict[str, np.ndarray] | None
    threshold: float
    converge_on: tuple[str, ...]

    status_names = STATUS_NAMES

    @classmethod
    def from_chunks(
        cls,
        chunks: Sequence[dict[str, np.ndarray]],
        ts,
        threshold: float,
        converge_on: Sequence[str],
    ) -> BatchResult:
        """Concatenate chunk summaries (as from :func:`solve_chunk`) in order."""
        cat = {k: np.concatenate([c[k] for c in chunks]) for k in chunks[0]}

        def prefixed(p):
            return {k[len(p) :]: v for k, v in cat.items() if k.startswith(p)}

        history = prefixed("history_")
        return cls(
            ts=np.asarray(ts),
            x0=cat["x0"],
            x_final=cat["x_final"],
            status=cat["status"],
            t_converged=cat["t_converged"],
            t_diverged=cat["t_diverged"],
            final_error=cat["final_error"],
            initial_angle=cat["initial_angle"],
            initial_metrics=prefixed("initial_metric_"),
            final_metrics=prefixed("final_metric_"),
            history=history or None,
            threshold=float(threshold),
            converge_on=tuple(converge_on),
        )

    def __len__(self) -> int:
        return int(self.status.shape[0])

    @property
    def converged(self) -> np.ndarray:
        """Boolean mask, shape ``(N,)``."""
        return self.status == CONVERGED

    @property
    def not_converged(self) -> np.ndarray:
        return self.status == NOT_CONVERGED

    @property
    def diverged(self) -> np.ndarray:
        return self.status == DIVERGED

    def report(self, confidence: float = 0.95, method: str = "wilson"):
        """The :class:`~ambient.VerificationReport` of this sweep."""
        from ._report import verification_report

        return verification_report(self, confidence=confidence, method=method)
