"""Verification report of a Monte-Carlo sweep: the converged fraction with a confidence
interval, the worst final error and the slowest convergence. Plots live in [``ambient.plot``][].
"""

from __future__ import annotations

import dataclasses
from typing import Protocol

import numpy as np

from .._errors import ArgumentError
from .._validate import check_choice, real_scalar


class Summaries(Protocol):
    """What a report reads of a sweep ([``BatchResult``][ambient.BatchResult] has it), so the
    report does not import the result and the two modules form no circle. The masks are
    boolean arrays of shape ``(N,)``, one per status."""

    def __len__(self) -> int: ...

    @property
    def threshold(self) -> float: ...

    @property
    def max_drift(self) -> np.ndarray | None: ...

    @property
    def final_error(self) -> np.ndarray: ...

    @property
    def t_converged(self) -> np.ndarray: ...

    @property
    def converged(self) -> np.ndarray: ...

    @property
    def not_converged(self) -> np.ndarray: ...

    @property
    def diverged(self) -> np.ndarray: ...

    @property
    def non_finite(self) -> np.ndarray: ...

    @property
    def max_steps(self) -> np.ndarray: ...

    @property
    def left_manifold(self) -> np.ndarray: ...

    @property
    def saturated(self) -> np.ndarray: ...

    @property
    def failed(self) -> np.ndarray: ...

    @property
    def saturated_fraction(self) -> np.ndarray | None: ...

    @property
    def peak_input_excess(self) -> np.ndarray | None: ...


_METHODS = ("wilson", "clopper-pearson")


def binomial_interval(
    k: int, n: int, confidence: float = 0.95, method: str = "wilson"
) -> tuple[float, float]:
    """A two-sided confidence interval for a binomial proportion ``p`` from ``k`` successes
    in ``n`` trials.

    ``method="wilson"`` is the Wilson score interval (no continuity correction);
    ``"clopper-pearson"`` is the exact interval from Beta quantiles, which never undercovers.

    **Returns:** ``(low, high)`` in ``[0, 1]``.
    """
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
        raise ArgumentError(f"n must be a positive integer, got {n!r}.")
    if isinstance(k, bool) or not isinstance(k, int | np.integer) or not 0 <= k <= n:
        raise ArgumentError(f"k must be an integer in [0, n] = [0, {n}], got {k!r}.")
    c = real_scalar("confidence", confidence, what="a number strictly between 0 and 1")
    if not (0.0 < c < 1.0):
        raise ArgumentError(f"confidence must lie strictly between 0 and 1, got {confidence!r}.")
    check_choice("method", method, _METHODS)
    from scipy import stats  # lazy: scipy.stats costs ~0.5 s of every `import ambient`

    ci = stats.binomtest(int(k), int(n)).proportion_ci(
        confidence_level=confidence, method="wilson" if method == "wilson" else "exact"
    )
    return float(ci.low), float(ci.high)


@dataclasses.dataclass(frozen=True)
class VerificationReport:
    """Summary of a [``BatchResult``][ambient.BatchResult].

    **Attributes:**

    - ``n``; ``n_converged``, ``n_not_converged`` and the failures ``n_diverged``,
      ``n_non_finite``, ``n_max_steps``, ``n_left_manifold``, ``n_saturated`` (the seven sum
      to ``n``; see [``Status``][ambient.Status] for what each means).
    - ``n_input_saturated``: the runs whose commanded input was beyond the system's limits at
      some save time, judged ``"saturated"`` or not; ``max_saturated_fraction``, the largest
      fraction of a run's save times spent there, and ``max_peak_input_excess``, the furthest
      beyond (in units of the limits' range; ``nan`` when unknown).
    - ``fraction_converged`` and its ``interval`` ``(low, high)`` at level ``confidence``
      by ``method`` (see [``binomial_interval``][ambient.binomial_interval]).
    - ``worst_final_error`` over the trajectories that did not fail, at index
      ``worst_index`` (``nan`` and ``-1`` if all failed).
    - ``max_drift``: the largest manifold error seen in any trajectory that did not fail
      (``nan`` if unknown).
    - ``slowest_convergence_time`` over the converged trajectories, at index
      ``slowest_index`` (``nan`` and ``-1`` if none converged).
    - ``threshold``: the convergence threshold of the sweep; ``result``: the sweep itself.
    """

    n: int
    n_converged: int
    n_not_converged: int
    n_diverged: int
    n_non_finite: int
    n_max_steps: int
    n_left_manifold: int
    n_saturated: int
    n_input_saturated: int
    max_saturated_fraction: float
    max_peak_input_excess: float
    fraction_converged: float
    interval: tuple[float, float]
    confidence: float
    method: str
    worst_final_error: float
    worst_index: int
    slowest_convergence_time: float
    slowest_index: int
    threshold: float
    max_drift: float
    result: Summaries = dataclasses.field(repr=False, compare=False)

    def to_dict(self) -> dict:
        """The numbers of the report, JSON-serializable (``nan`` becomes ``None``)."""

        def clean(v):
            return None if isinstance(v, float) and not np.isfinite(v) else v

        out = {
            f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "result"
        }
        out["interval"] = list(self.interval)
        return {k: clean(v) for k, v in out.items()}

    def summary(self) -> str:
        """A few lines of text for a terminal."""
        lo, hi = self.interval
        level = f"{100 * self.confidence:g}%"
        failures = ", ".join(
            f"{name} {count}"
            for name, count in (
                ("diverged", self.n_diverged),
                ("non_finite", self.n_non_finite),
                ("max_steps", self.n_max_steps),
                ("left_manifold", self.n_left_manifold),
                ("saturated", self.n_saturated),
            )
        )
        lines = [
            f"trajectories:  {self.n}  (converged {self.n_converged}, not_converged "
            f"{self.n_not_converged}, {failures})",
            f"converged:     {self.fraction_converged:.4f}  ({level} {self.method} interval "
            f"[{lo:.4f}, {hi:.4f}]; error <= {self.threshold:g})",
        ]
        if self.worst_index >= 0:
            lines.append(
                f"worst final error:  {self.worst_final_error:.3g}  (trajectory "
                f"{self.worst_index})"
            )
        if self.slowest_index >= 0:
            lines.append(
                f"slowest convergence: t = {self.slowest_convergence_time:g}  (trajectory "
                f"{self.slowest_index})"
            )
        if self.n_input_saturated:
            lines.append(
                f"input beyond its limits: in {self.n_input_saturated} of {self.n} runs (at "
                f"most {100 * self.max_saturated_fraction:.3g}% of a run's save times, peak "
                f"{self.max_peak_input_excess:.3g} of the limits' range beyond them)"
            )
        if np.isfinite(self.max_drift):
            lines.append(
                f"largest manifold error of a run that did not fail: {self.max_drift:.3g}"
            )
        return "\n".join(lines)

    def plot(self, **kwargs):
        """Final error against initial angle, and the convergence-time histogram; see
        [``ambient.plot.plot_verification``][]."""
        from .. import plot

        return plot.plot_verification(self, **kwargs)


def _saturation(result: Summaries) -> dict:
    """How much of the sweep ran with its input beyond the limits (``nan`` when unknown)."""
    fraction, peak = result.saturated_fraction, result.peak_input_excess
    if fraction is None or peak is None:
        return {"n_input_saturated": 0, "max_saturated_fraction": float("nan"),
                "max_peak_input_excess": float("nan")}  # fmt: skip
    fraction, peak = np.asarray(fraction), np.asarray(peak)
    return {
        "n_input_saturated": int(np.count_nonzero(fraction > 0)),
        "max_saturated_fraction": float(np.max(fraction)) if fraction.size else float("nan"),
        "max_peak_input_excess": float(np.nanmax(peak))
        if np.any(np.isfinite(peak))
        else float("nan"),
    }


def verification_report(
    result: Summaries, *, confidence: float = 0.95, method: str = "wilson"
) -> VerificationReport:
    """Summarize a sweep: the converged fraction with a ``confidence`` interval (``method``
    ``"wilson"`` or ``"clopper-pearson"``), the worst final error and the slowest
    convergence time."""
    n = len(result)
    k = int(result.converged.sum())
    interval = binomial_interval(k, n, confidence, method)
    alive = np.flatnonzero(~result.failed)
    if alive.size:
        worst = int(alive[np.argmax(result.final_error[alive])])
        worst_error = float(result.final_error[worst])
    else:
        worst, worst_error = -1, float("nan")
    drifts = None if result.max_drift is None else np.asarray(result.max_drift)[alive]
    max_drift = float(np.max(drifts)) if drifts is not None and drifts.size else float("nan")
    conv = np.flatnonzero(result.converged)
    if conv.size:
        slowest = int(conv[np.argmax(result.t_converged[conv])])
        slowest_time = float(result.t_converged[slowest])
    else:
        slowest, slowest_time = -1, float("nan")
    return VerificationReport(
        n=n,
        n_converged=k,
        n_not_converged=int(result.not_converged.sum()),
        n_diverged=int(result.diverged.sum()),
        n_non_finite=int(result.non_finite.sum()),
        n_max_steps=int(result.max_steps.sum()),
        n_left_manifold=int(result.left_manifold.sum()),
        n_saturated=int(result.saturated.sum()),
        **_saturation(result),
        fraction_converged=k / n,
        interval=interval,
        confidence=float(confidence),
        method=method,
        worst_final_error=worst_error,
        worst_index=worst,
        slowest_convergence_time=slowest_time,
        slowest_index=slowest,
        threshold=result.threshold,
        max_drift=max_drift,
        result=result,
    )
