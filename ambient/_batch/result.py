"""The per-trajectory summaries of a batched simulation. Reports live in ``report.py``,
plots in [``ambient.plot``][]."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from .._simulation.status import FAILURES, Status
from .report import VerificationReport, verification_report


@dataclasses.dataclass(frozen=True)
class BatchResult:
    """Per-trajectory summaries of a batched simulation (NumPy arrays, leading axis ``N``).

    **Attributes:**

    - ``ts``: the save times, shape ``(T,)``; convergence is judged on this grid.
    - ``x0``, ``x_final``: initial and final states, shape ``(N, n)`` (non-finite rows where
      a trajectory diverged).
    - ``status``: shape ``(N,)``, the [``Status``][ambient.Status] names (a string array):
      ``"converged"``, ``"not_converged"``, and the failures ``"diverged"`` (the solver stopped
      for another reason), ``"non_finite"`` (NaN or infinity), ``"max_steps"`` (step limit
      reached before ``ts[-1]``), ``"left_manifold"`` (finite, but the manifold error rose more
      than ``drift_tol`` above its start); masks
      [``converged``][ambient.BatchResult.converged], [``failed``][ambient.BatchResult.failed], ...
    - ``t_converged``: the first save time from which the error stays at or below
      ``threshold`` up to the end (``nan`` unless converged).
    - ``t_failure``: the first save time at which a failed trajectory failed (not reached,
      not finite, or beyond the drift bound; ``nan`` if it did not fail).
    - ``final_error``: the error (max of the ``converge_on`` metrics) at the final time.
    - ``initial_metrics``, ``final_metrics``: each metric of ``system.metrics`` at the first
      and last save time, shape ``(N,)`` each.
    - ``initial_distance``: ``system.distance(x0, x_ref(t0))``, shape ``(N,)``.
    - ``initial_distances``: the distance of each component of the system's state layout
      between ``x0`` and ``x_ref(t0)`` (for the rigid body, ``"R"`` is the angle of
      ``R_ref(t0)^T R(0)`` in ``[0, pi]``), each shape ``(N,)``.
    - ``primary``: the layout component that reports plot against (the first with a
      manifold distance, e.g. ``"R"``), or ``None`` to use ``initial_distance``.
    - ``history``: each metric at every save time, shape ``(N, T)``, or ``None``.
    - ``threshold``, ``converge_on``: the convergence criterion.
    - ``max_drift``: the largest finite manifold error over the save times, shape ``(N,)``
      (``None`` for results built without it).
    - ``peak_input_metrics``: the largest value over the save times of each of
      ``system.input_metrics`` (e.g. the peak rotor thrust), shape ``(N,)`` each; empty for a
      system that declares none.
    - ``saturated_fraction``: the fraction of each run's save times at which its commanded
      input was beyond the system's limits
      ([``input_excess``][ambient.AbstractSystem.input_excess] positive), and
      ``peak_input_excess``: how far beyond at most, in units of the limits' range; shape
      ``(N,)`` each (``None`` for a sweep stored before they were recorded).
    """

    ts: np.ndarray
    x0: np.ndarray
    x_final: np.ndarray
    status: np.ndarray
    t_converged: np.ndarray
    t_failure: np.ndarray
    final_error: np.ndarray
    initial_distance: np.ndarray
    initial_distances: dict[str, np.ndarray]
    initial_metrics: dict[str, np.ndarray]
    final_metrics: dict[str, np.ndarray]
    history: dict[str, np.ndarray] | None
    threshold: float
    converge_on: tuple[str, ...]
    primary: tuple[str, str] | None = None  # (component name, unit)
    max_drift: np.ndarray | None = None
    peak_input_metrics: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)
    saturated_fraction: np.ndarray | None = None
    peak_input_excess: np.ndarray | None = None

    @classmethod
    def from_chunks(
        cls,
        chunks: Sequence[dict[str, np.ndarray]],
        ts,
        threshold: float,
        converge_on: Sequence[str],
        primary: tuple[str, str] | None = None,
    ) -> BatchResult:
        """Concatenate chunk summaries (as from ``solve_chunk``) in order."""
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
            t_failure=cat["t_failure"],
            final_error=cat["final_error"],
            initial_distance=cat["initial_distance"],
            initial_distances=prefixed("initial_distance_"),
            initial_metrics=prefixed("initial_metric_"),
            final_metrics=prefixed("final_metric_"),
            history=history or None,
            threshold=float(threshold),
            converge_on=tuple(converge_on),
            primary=None if primary is None else (str(primary[0]), str(primary[1])),
            max_drift=cat.get("max_drift"),
            peak_input_metrics=prefixed("peak_input_metric_"),
            saturated_fraction=cat.get("saturated_fraction"),
            peak_input_excess=cat.get("peak_input_excess"),
        )

    def __len__(self) -> int:
        return int(self.status.shape[0])

    @property
    def converged(self) -> np.ndarray:
        """Boolean mask, shape ``(N,)``."""
        return self.status == Status.CONVERGED.value

    @property
    def not_converged(self) -> np.ndarray:
        return self.status == Status.NOT_CONVERGED.value

    @property
    def diverged(self) -> np.ndarray:
        """The solver stopped early for a reason other than the step limit."""
        return self.status == Status.DIVERGED.value

    @property
    def non_finite(self) -> np.ndarray:
        return self.status == Status.NON_FINITE.value

    @property
    def max_steps(self) -> np.ndarray:
        return self.status == Status.MAX_STEPS.value

    @property
    def left_manifold(self) -> np.ndarray:
        return self.status == Status.LEFT_MANIFOLD.value

    @property
    def saturated(self) -> np.ndarray:
        """Judged ``"saturated"`` (with ``saturation_tol``)."""
        return self.status == Status.SATURATED.value

    @property
    def failed(self) -> np.ndarray:
        """Any failure (diverged, non_finite, max_steps, left_manifold or saturated)."""
        return np.isin(self.status, [s.value for s in FAILURES])

    def report(self, confidence: float = 0.95, method: str = "wilson") -> VerificationReport:
        """The [``VerificationReport``][ambient.VerificationReport] of this sweep."""
        return verification_report(self, confidence=confidence, method=method)
