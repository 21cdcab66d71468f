"""The result of a simulation. Plotting lives in [``ambient.plot``][]."""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._core.controller import explain_failure
from .._core.layout import StateLayout
from .._errors import UnknownKeyError
from .._files import writing
from .options import SolveOptions
from .status import Status, judge, status_of


@eqx.filter_jit
def _references_and_metrics(system, controller, ts, xs, us, code, bounds):
    system = system.prepare()
    x_refs, _ = jax.vmap(controller.reference)(ts)
    verdict = judge(system, ts, xs, us, x_refs, code, bounds)
    return x_refs, jax.vmap(system.metrics)(xs, x_refs), verdict


def _metric_order(system, x, x_ref) -> list[str]:
    order: list[str] = []

    def names(x, x_ref):
        order.extend(system.metrics(x, x_ref))
        return 0

    jax.eval_shape(names, x, x_ref)
    return order


@dataclasses.dataclass(frozen=True)
class Trajectory:
    """A simulated closed-loop trajectory, as NumPy arrays.

    **Attributes:**

    - ``ts``: save times, shape ``(T,)``.
    - ``xs``: states, shape ``(T, n)``; ``us``: inputs, shape ``(T, m)``; ``zs``: controller
      states, shape ``(T, p)`` (``p = 0`` for static controllers).
    - ``x_refs``: the controller's reference states, shape ``(T, n)``.
    - ``metrics``: named errors against the reference, each shape ``(T,)``; for the rigid body
      ``err_R``, ``err_Omega`` and ``drift`` (see
      [``RigidBody.metrics``][ambient.rigid_body.AbstractRigidBody.metrics]).
    - ``status``: a [``Status``][ambient.Status] (a ``str``): ``"success"``, or how the run
      failed: ``"max_steps"`` (the solver's step
      limit was reached before ``ts[-1]``), ``"non_finite"`` (the state became NaN or
      infinite), ``"left_manifold"`` (finite, but the manifold error rose more than
      ``drift_tol`` above its initial value) or ``"diverged"`` (the solver stopped for
      another reason, or the state left the bounds its system declares); the table of
      names is [``Status``][ambient.Status]'s. [``message``][ambient.Trajectory.message] says it in words.
    - ``t_failure``: the first save time at which the run failed (not reached, not finite,
      or beyond the drift bound); ``nan`` on success.
    - ``layout``: the system's [``StateLayout``][ambient.StateLayout];
      [``state``][ambient.Trajectory.state] unpacks ``xs`` with it.
    - ``manifold_errors``: [``manifold_error``][ambient.AbstractSystem.manifold_error] at every
      save time, shape ``(T,)``; ``max_drift``: its largest finite value.
    - ``n_steps``, ``max_steps``: the solver steps taken and allowed; ``drift_tol``: the
      drift bound the run was judged by (``None``: none).
    - ``input_excess``: the system's
      [``input_excess``][ambient.AbstractSystem.input_excess] at every save time (how far the
      commanded input was beyond its limits, in units of their range; 0 within them), shape
      ``(T,)``; ``saturated_fraction``: the fraction of save times at which it is positive;
      ``peak_input_excess``: its largest value; ``saturation_tol``: the fraction beyond which
      the run counts as ``"saturated"`` (``None``: never, only recorded).
    - ``t_stalled``: for a ``"non_finite"`` adaptive run that stalled between saves, rejecting
      every step into NaN or infinite states that no save shows, the time it stalled at
      (``t_failure`` is the first save time it did not reach); ``nan`` otherwise.
    """

    ts: np.ndarray
    xs: np.ndarray
    us: np.ndarray
    zs: np.ndarray
    x_refs: np.ndarray
    metrics: dict[str, np.ndarray]
    status: Status
    t_failure: float
    layout: StateLayout
    manifold_errors: np.ndarray | None = None
    max_drift: float = float("nan")
    n_steps: int | None = None
    max_steps: int | None = None
    drift_tol: float | None = None
    explanation: str = ""
    t_stalled: float = float("nan")
    input_excess: np.ndarray | None = None
    saturated_fraction: float = float("nan")
    peak_input_excess: float = float("nan")
    saturation_tol: float | None = None

    @classmethod
    def from_arrays(
        cls,
        system,
        controller,
        ts,
        xs,
        zs,
        us,
        code: int,
        *,
        n_steps: int | None = None,
        options=None,
        x0=None,
        t_stalled: float = float("nan"),
    ) -> Trajectory:
        """Wrap a solve's arrays. ``code`` is the solver's verdict
        (``ambient._simulation.status.solver_code``); ``options`` the
        [``SolveOptions``][ambient.SolveOptions] of the run; ``x0`` the initial state, where a
        run that failed before any finite save asks its controller why; ``t_stalled`` the
        solve's (``nan``: none)."""
        # Without options nothing bounds the drift or the saturation.
        judged = SolveOptions(drift_tol=None) if options is None else options
        drift_tol = judged.drift_tol
        x_refs, batched, verdict = _references_and_metrics(
            system, controller, ts, xs, us, jnp.asarray(code), judged.bounds
        )
        status = status_of(verdict.status)
        # jax returns dicts with sorted keys; keep the system's order for CSV columns/plots.
        # The order is read from a trace, not a concrete call: a failed run's states are not
        # finite (nor rotations), and a concrete metric would raise on them.
        order = _metric_order(system, xs[0], x_refs[0])
        metrics = {k: batched[k] for k in order}
        ts, xs = np.asarray(ts), np.asarray(xs)
        return cls(
            ts=ts,
            xs=xs,
            us=np.asarray(us),
            zs=np.asarray(zs),
            x_refs=np.asarray(x_refs),
            metrics={k: np.asarray(v) for k, v in metrics.items()},
            status=status,
            t_failure=float(verdict.t_failure),
            layout=system.layout,
            manifold_errors=np.asarray(verdict.manifold_errors),
            max_drift=float(verdict.max_drift),
            n_steps=n_steps,
            max_steps=None if options is None else options.max_steps,
            drift_tol=drift_tol,
            input_excess=np.asarray(verdict.input_excess),
            saturated_fraction=float(verdict.saturated_fraction),
            peak_input_excess=float(verdict.peak_input_excess),
            saturation_tol=judged.saturation_tol,
            explanation=_explain(controller, status, ts, xs, np.asarray(zs), us, x0),
            t_stalled=float(t_stalled),
        )

    @property
    def message(self) -> str:
        """What happened, in one sentence or two."""
        span = f"[{self.ts[0]:g}, {self.ts[-1]:g}]"
        if self.status == "success":
            return f"Simulation succeeded on {span}.{self._saturation_note()}"
        head = f"Simulation on {span} failed"
        last = self._last_saved()
        if self.status == "saturated":
            return (
                f"{head}: the commanded input was beyond the system's limits at "
                f"{100 * self.saturated_fraction:.3g}% of the save times (from t = "
                f"{self.t_failure:g}), more than saturation_tol = {self.saturation_tol:g} allows; "
                f"at its peak {self.peak_input_excess:.3g} of the limits' range beyond them. "
                "The system applied what its limits allow, so the loop ran, but not as designed."
            )
        if self.status == "max_steps":
            steps = "" if self.n_steps is None else f"; {self.n_steps} steps were taken"
            limit = "" if self.max_steps is None else f" (max_steps = {self.max_steps}{steps})"
            return (
                f"{head}: the solver reached its step limit{limit} before t = "
                f"{self.t_failure:g}{last}. Raise max_steps=, or look for a blow-up there: "
                "an adaptive solver's steps shrink as the state grows without bound."
            )
        if self.status == "non_finite":
            why = f" {self.explanation}" if self.explanation else ""
            stalled = (
                f"; the solver stalled at t = {self.t_stalled:.6g}, rejecting every step into "
                "NaN or infinite states"
                if np.isfinite(self.t_stalled)
                else ""
            )
            return (
                f"{head}: the state is non-finite from t = {self.t_failure:g}{last}{stalled} "
                "(a controller whose output is NaN or infinite there, at a singular point of "
                f"its law, does this too).{why}"
            )
        if self.status == "left_manifold":
            errs = self.manifold_errors
            e0 = float(errs[0]) if errs is not None else float("nan")
            return (
                f"{head}: the state left the manifold. Its manifold error reached "
                f"{self.max_drift:.3g} (first beyond the bound at t = {self.t_failure:g}), more "
                f"than drift_tol = {self.drift_tol:g} above its initial {e0:.3g}. A fixed step "
                "too long for the constraint gain, or too weak a constraint term for the "
                "time span, does this; shorten dt, or raise drift_tol= if the drift is "
                "acceptable."
            )
        at = np.nonzero(self.ts == self.t_failure)[0]
        if at.size and np.all(np.isfinite(self.xs[at[0]])):  # reached, finite: out of bounds
            return (
                f"{head}: at t = {self.t_failure:g} the state left the bounds its system "
                "declares (state_margin <= 0: too far from the reference, e.g. a vehicle that "
                "fell or flew off)."
            )
        return (
            f"{head}: the solver stopped early (diffrax reported a failure other than the "
            f"step limit) before t = {self.t_failure:g}{last}."
        )

    def _saturation_note(self) -> str:
        if not self.saturated_fraction > 0:  # nan (no record) compares False
            return ""
        return (
            f" The commanded input was beyond the system's limits at "
            f"{100 * self.saturated_fraction:.3g}% of the save times (peak "
            f"{self.peak_input_excess:.3g} of the limits' range beyond them), which the "
            "system clipped; saturation_tol= makes that a status."
        )

    def _last_saved(self) -> str:
        finite = np.all(np.isfinite(self.xs), axis=1)
        if not finite[0]:
            return ""
        k = int(np.argmin(finite)) - 1 if not finite.all() else finite.size - 1
        return f"; the last finite state saved is at t = {self.ts[k]:g}"

    def state(self, name: str) -> np.ndarray:
        """Component ``name`` of the state layout at every save time, shape
        ``(T, *shape)`` (``traj.state("R")`` has shape ``(T, 3, 3)`` for the rigid body)."""
        return np.asarray(self.layout.unpack(self.xs)[self.layout.component(name).name])

    def to_csv(self, path: str | os.PathLike, columns: Sequence[str] | None = None) -> None:
        """Write ``t`` and the chosen columns as a CSV file.

        ``columns`` names metrics (default: all, in order) or components of the state layout;
        a component expands to one column per entry, named as
        [``columns``][ambient.Component.columns] does (``Omega_1, Omega_2, Omega_3``).

        **Raises:** [``UnknownKeyError``][ambient.UnknownKeyError] for a name that is neither;
        [``OutputPathError``][ambient.OutputPathError] when ``path`` cannot be written (its
        directory missing, a directory in its place, read-only).
        """
        columns = list(self.metrics) if columns is None else list(columns)
        names = self.layout.names
        missing = [c for c in columns if c not in self.metrics and c not in names]
        if missing:
            raise UnknownKeyError(
                f"Unknown columns {missing}; metrics: {list(self.metrics)}, state "
                f"components: {list(names)}."
            )
        header, data = ["t"], [self.ts]
        for c in columns:
            if c in self.metrics:
                header.append(c)
                data.append(self.metrics[c])
            else:
                header += self.layout.component(c).columns()
                data.append(self.state(c).reshape(len(self.ts), -1))
        with writing(path, "CSV file"):
            np.savetxt(
                path,
                np.column_stack(data),
                delimiter=",",
                header=",".join(header),
                comments="",
                fmt="%.17g",
            )

    def plot(self, **kwargs):
        """Plot the metrics against time; see [``ambient.plot.plot_trajectory``][]."""
        from .. import plot

        return plot.plot_trajectory(self, **kwargs)

    def plot_states(self, **kwargs):
        """Plot the state's components against time; see [``ambient.plot.plot_states``][]."""
        from .. import plot

        return plot.plot_states(self, **kwargs)


def _explain(controller, status: Status, ts, xs, zs, us, x0=None) -> str:
    """For a ``non_finite`` run, the controller's own account
    ([``explain_failure``][ambient.AbstractExplainingController.explain_failure]) at the first
    saved point whose state is finite and whose control is not, else at the last finite
    state, else (no finite save: an adaptive solver fills a failed run with ``inf``) at
    ``x0``; ``""`` otherwise."""
    if status != Status.NON_FINITE:
        return ""
    finite = np.all(np.isfinite(xs), axis=1) & np.all(np.isfinite(zs), axis=1)
    if not finite.any():
        if x0 is None:
            return ""
        return explain_failure(controller, ts[0], jnp.asarray(x0), controller.init_state())
    bad_u = finite & ~np.all(np.isfinite(np.asarray(us)), axis=1)
    k = int(np.argmax(bad_u)) if bad_u.any() else int(np.nonzero(finite)[0][-1])
    return explain_failure(controller, ts[k], jnp.asarray(xs[k]), jnp.asarray(zs[k]))
