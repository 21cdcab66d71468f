"""Output feedback on the rigid body (issue 19): the paper's Fig. 1 PD stabilizer closed on the
ambient EKF's and the ambient observer's estimates, fed by the UKF-M benchmark's sensors at
100 Hz with a zero-order hold, against full-state feedback (continuous and sampled).

What ``ambient reproduce output-feedback`` runs: the Fig. 1 initial condition, and ``n``
Haar-random initial attitudes at rest, per loop.
"""

from __future__ import annotations

import csv
import dataclasses
from collections.abc import Callable
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._batch.report import binomial_interval
from .._batch.result import BatchResult
from .._batch.sweep import simulate_batch
from .._files import make_directory, writing
from .._simulation.simulate import simulate
from .._simulation.solvers import RK4
from .._simulation.trajectory import Trajectory
from .._tune.cost import MonteCarloCost
from .._tune.tune import Parametrization, TuneResult, tune
from ..estimation import (
    AmbientEKF,
    AmbientObserver,
    NavigationFeedback,
    OutputFeedback,
)
from ..quadrotor._sensing import mocap_sensors, navigation_ekf
from ..rigid_body._sampling import sample_states
from ..rigid_body._tuning import PDGains
from .attitude_scenarios import benchmark_sensors
from .montecarlo import ANGLE_BINS, recovered_by_angle
from .paper import stabilization_setup

#: Save grid (10 s, every 0.1 s) and the fixed step (one per 100 Hz sample).
OF_TS = np.linspace(0.0, 10.0, 101)
OF_DT = 0.01
#: Converged: attitude error below 10 degrees from ``t_converged`` to the end (the noise
#: floor of the estimated loops is a few degrees, so the full-state threshold 1e-3 is not
#: reachable), as ``||R - R0||_F = 2 sqrt(2) sin(theta / 2)``.
THRESHOLD_DEG = 10.0
THRESHOLD = float(2 * np.sqrt(2) * np.sin(np.radians(THRESHOLD_DEG) / 2))
LOOPS = ("full_state", "sampled_full_state", "ambient_ekf", "ambient_observer")
CSV_HEADER = (
    "plant,estimator,controller,n,converged_fraction,ci_low,ci_high,"
    "median_final_error_deg,p95_final_error_deg,fig1_final_error_deg,fig1_t_converged"
)


def angle_deg(err_R) -> np.ndarray:
    """The rotation angle (degrees) of ``R0^T R`` from ``err_R = ||R - R0||_F``."""
    s = np.clip(np.asarray(err_R) / (2 * np.sqrt(2)), 0.0, 1.0)
    return np.degrees(2 * np.arcsin(s))


def output_feedback_setup(seed: int = 0):
    """``(system, loops, x0, ts)``: the Fig. 1 plant, PD gains and initial state, and the
    controllers named in ``LOOPS`` (the PD law itself; it sampled at 100 Hz on the exact
    state; on the ambient EKF's estimate; on the ambient observer's), with the benchmark's
    sensors and initial estimate error (10 degrees), noise from ``seed``."""
    system, pd, x0, _ = stabilization_setup()
    sensors = benchmark_sensors()
    loops = {
        "full_state": pd,
        "sampled_full_state": OutputFeedback(system, pd, None, sensors, key=seed),
        "ambient_ekf": OutputFeedback(system, pd, AmbientEKF(sensors), sensors, key=seed),
        "ambient_observer": OutputFeedback(
            system, pd, AmbientObserver.from_design(sensors), sensors, key=seed
        ),
    }
    return system, loops, x0, OF_TS


def t_converged(traj: Trajectory, threshold: float = THRESHOLD) -> float:
    """The first save time from which ``err_R`` stays at or below ``threshold`` (``nan``
    if it does not end there)."""
    err = np.asarray(traj.metrics["err_R"])
    above = np.flatnonzero(err > threshold)
    if above.size == 0:
        return float(traj.ts[0])
    if above[-1] == err.size - 1:
        return float("nan")
    return float(traj.ts[above[-1] + 1])


@dataclasses.dataclass(frozen=True)
class OutputFeedbackStudy:
    """The Fig. 1 runs and the Monte-Carlo batches, per loop name (``LOOPS``)."""

    fig1: dict[str, Trajectory]
    batches: dict[str, BatchResult]
    n: int
    seed: int
    quadrotor: QuadrotorOutputFeedback | None = None

    def rows(self) -> list[dict]:
        """One row per (plant, estimator, controller), the CSV's columns."""
        out = []
        for name in LOOPS:
            b, traj = self.batches[name], self.fig1[name]
            k, n = int(np.sum(b.converged)), len(b)
            lo, hi = binomial_interval(k, n)
            final = angle_deg(b.final_metrics["err_R"])
            estimator = {"ambient_ekf": "ambient_ekf", "ambient_observer": "ambient_observer"}
            out.append(
                {
                    "plant": "rigid_body",
                    "estimator": estimator.get(name, "none" if name == "full_state" else "exact"),
                    "controller": "pd" if name == "full_state" else "pd_zoh_100hz",
                    "n": n,
                    "converged_fraction": k / n,
                    "ci_low": lo,
                    "ci_high": hi,
                    "median_final_error_deg": float(np.nanmedian(final)),
                    "p95_final_error_deg": float(np.nanpercentile(final, 95)),
                    "fig1_final_error_deg": float(angle_deg(traj.metrics["err_R"][-1])),
                    "fig1_t_converged": t_converged(traj),
                }
            )
        if self.quadrotor is not None:
            out += self.quadrotor.rows()
        return out


def run_output_feedback(
    n: int = 1000, seed: int = 0, *, rate_radius: float = 0.0
) -> OutputFeedbackStudy:
    """The study: every loop from the Fig. 1 initial state and from ``n`` Haar-random
    attitudes (``sample_states(seed, n, rate_radius=rate_radius)``: at rest by default, else
    with body rates uniform in the ball of that radius, rad/s); RK4 with ``dt = 0.01``."""
    system, loops, x0, ts = output_feedback_setup(seed)
    x0s = sample_states(seed, n, rate_radius=rate_radius)
    fig1, batches = {}, {}
    for name, loop in loops.items():
        fig1[name] = simulate(system, loop, x0, ts, solver=RK4(), dt=OF_DT, throw=False)
        batches[name] = simulate_batch(
            system, loop, x0s, ts, solver=RK4(), dt=OF_DT, threshold=THRESHOLD,
            converge_on=["err_R"], progress=False,
        )  # fmt: skip
    return OutputFeedbackStudy(fig1, batches, n, seed)


def write_output_feedback(study: OutputFeedbackStudy, out: Path) -> list[Path]:
    """``out/output_feedback.csv`` (``CSV_HEADER``) and ``out/output_feedback.png`` (Fig. 1
    attitude error against time per loop, and the converged fraction by initial angle)."""
    import matplotlib.pyplot as plt

    out = make_directory(out)
    csv_path, png = out / "output_feedback.csv", out / "output_feedback.png"
    _write_csv(csv_path, CSV_HEADER, study.rows)
    paths = [png, csv_path]
    if study.quadrotor is not None:
        paths.append(out / "output_feedback_quadrotor.csv")
        _write_csv(paths[-1], QUAD_CSV_HEADER, study.quadrotor.detail_rows)
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4))
    for name in LOOPS:
        traj = study.fig1[name]
        ax1.semilogy(traj.ts, angle_deg(traj.metrics["err_R"]), label=name)
        by = recovered_by_angle(study.batches[name])
        ax2.plot(0.5 * (ANGLE_BINS[1:] + ANGLE_BINS[:-1]), by[:, 1], marker="o", label=name)
    ax1.axhline(THRESHOLD_DEG, color="k", lw=0.5, ls="--")
    ax1.set(xlabel="t (s)", ylabel="attitude error (deg)", title="Fig. 1 set-up")
    ax2.set(
        xlabel="initial angle (deg)",
        ylabel=f"converged fraction (< {THRESHOLD_DEG:g} deg)",
        title=f"{study.n} Haar-random attitudes at rest",
        ylim=(-0.02, 1.02),
    )
    ax1.legend(fontsize=8)
    fig.tight_layout()
    try:
        with writing(png, "figure"):
            fig.savefig(png, dpi=120)
    finally:
        plt.close(fig)
    return paths


def _write_csv(path: Path, header: str, rows: Callable[[], list[dict]]) -> None:
    # rows is called once the file is open, so a bad path is reported before any row is read
    with writing(path, "CSV file"), open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=header.split(","))
        w.writeheader()
        for row in rows():
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()})


#: The quadrotor rows (issue 19.3): Lee's two cases flown on the navigation EKF's estimates
#: from ``mocap_sensors()`` and on the exact sampled state, 10 s at 100 Hz, the plant on RK4
#: with four steps a sample (``QUAD_DT``: case 2's hover LQR turns the vehicle over at
#: 50 rad/s, 0.5 rad a 100 Hz step, where RK4's drift reaches the 1e-3 bound). Converged: position error at most ``QUAD_THRESHOLD_M`` from ``t_converged`` to the
#: end (five times the position fix's 1 cm).
QUAD_TS = np.linspace(0.0, 10.0, 101)
QUAD_DT = 0.0025
QUAD_THRESHOLD_M = 0.05
QUAD_N = 200
QUAD_LOOPS = (
    (2, "lee", "lee"),
    (2, "ambient", "lqr_hover"),
    (1, "lee", "lee"),
    (1, "ambient", "tvlqr"),
)
QUAD_CSV_HEADER = (
    "plant,estimator,controller,n,converged_fraction,ci_low,ci_high,"
    "median_final_position_error_m,p95_final_position_error_m,"
    "median_final_attitude_error_deg,p95_final_attitude_error_deg,failed"
)


@dataclasses.dataclass(frozen=True)
class QuadrotorOutputFeedback:
    """The quadrotor's output-feedback batches, keyed ``(case, controller, estimator)`` with
    estimator ``"navigation_ekf"`` (``n`` noise seeds) or ``"exact"`` (the sampled full state,
    noise-free: one run); ``seed`` the first noise key."""

    batches: dict[tuple[int, str, str], BatchResult]
    n: int
    seed: int

    def _summary(self, key):
        b = self.batches[key]
        k, n = int(np.sum(b.converged)), len(b)
        lo, hi = binomial_interval(k, n)
        pos = np.asarray(b.final_metrics["err_x"])
        att = np.degrees(np.asarray(b.final_metrics["angle_R"]))
        failed = int(np.sum(~np.isin(np.asarray(b.status), ("converged", "success"))))
        case, controller, estimator = key
        head = {"plant": f"quadrotor-case{case}", "estimator": estimator,
                "controller": f"{controller}_zoh_100hz", "n": n, "converged_fraction": k / n,
                "ci_low": lo, "ci_high": hi}  # fmt: skip
        return head, pos, att, failed

    def rows(self) -> list[dict]:
        """The rows of ``output_feedback.csv`` (its header): the final attitude error (degrees,
        the geodesic angle to the reference's attitude) in the error columns, and the first
        seed's run in the ``fig1_*`` columns (its final attitude error and the time from which
        the position error stays within ``QUAD_THRESHOLD_M``)."""
        out = []
        for key, b in self.batches.items():
            head, pos, att, _ = self._summary(key)
            out.append(
                head
                | {
                    "median_final_error_deg": float(np.nanmedian(att)),
                    "p95_final_error_deg": float(np.nanpercentile(att, 95)),
                    "fig1_final_error_deg": float(att[0]),
                    "fig1_t_converged": float(b.t_converged[0]),
                }
            )
        return out

    def detail_rows(self) -> list[dict]:
        """The rows of ``output_feedback_quadrotor.csv`` (``QUAD_CSV_HEADER``): position and
        attitude errors at 10 s, and the count of failed runs (integrator failures, vehicles
        past the position bound)."""
        out = []
        for key in self.batches:
            head, pos, att, failed = self._summary(key)
            out.append(
                head
                | {
                    "median_final_position_error_m": float(np.nanmedian(pos)),
                    "p95_final_position_error_m": float(np.nanpercentile(pos, 95)),
                    "median_final_attitude_error_deg": float(np.nanmedian(att)),
                    "p95_final_attitude_error_deg": float(np.nanpercentile(att, 95)),
                    "failed": failed,
                }
            )
        return out


def quadrotor_output_feedback_setup(case: int, controller: str, seed: int = 0):
    """``(plant, full, navigation, x0)`` for Lee's case ``case`` flown by ``controller``
    (``"lee"``: Lee's controller and gains; ``"ambient"``: LQR at hover for case 2, TV-LQR for
    case 1): the loop on the exact sampled state and the loop on the navigation EKF's estimate
    from [``mocap_sensors``][ambient.quadrotor.mocap_sensors] (noise key ``seed``)."""
    from .lee_cases import ambient_setup, lee_setup

    plant, inner, x0, _ = (lee_setup if controller == "lee" else ambient_setup)(case)
    sensors = mocap_sensors()
    full = NavigationFeedback(plant, inner, None, sensors, plant.specific_force, key=seed)
    nav = NavigationFeedback(
        plant, inner, navigation_ekf(plant, sensors), sensors, plant.specific_force, key=seed
    )
    return plant, full, nav, x0


def run_quadrotor_output_feedback(
    n: int = QUAD_N, seed: int = 0, *, loops=QUAD_LOOPS
) -> QuadrotorOutputFeedback:
    """Every loop of ``loops`` (``(case, controller, label)``, default ``QUAD_LOOPS``) from its
    case's start: on the navigation EKF with ``n``
    noise keys ``seed, ..., seed + n - 1`` (the same initial state, so the rows differ only in
    the noise and the initial estimate's error), and once on the exact sampled state."""
    batches = {}
    for case, controller, label in loops:
        plant, full, nav, x0 = quadrotor_output_feedback_setup(case, controller, seed)
        for name, ctrls in (("navigation_ekf", [nav.with_key(seed + i) for i in range(n)]),
                            ("exact", [full])):  # fmt: skip
            x0s = np.tile(np.asarray(x0), (len(ctrls), 1))
            batches[(case, label, name)] = simulate_batch(
                plant, ctrls if len(ctrls) > 1 else ctrls[0], x0s, QUAD_TS, solver=RK4(),
                dt=QUAD_DT, threshold=QUAD_THRESHOLD_M, converge_on=["err_x"], progress=False,
            )  # fmt: skip
    return QuadrotorOutputFeedback(batches, n, seed)


class JointGains(Parametrization):
    """Joint tuning of an output-feedback loop with an ambient observer: ``inner``'s
    parameters for the inner controller (e.g. ``ambient.rigid_body.PDGains()``) and a log-scale
    ``s`` on the observer's gain, ``L = exp(s) L0`` (``L0`` the designed gain).
    ``theta = {"controller": ..., "log_gain": s}``."""

    inner: Parametrization
    gain0: jax.Array

    def init(self, system, controller):
        return {
            "controller": self.inner.init(system, controller.controller),
            "log_gain": jnp.zeros(()),
        }

    def apply(self, theta, system, controller):
        system, inner = self.inner.apply(theta["controller"], system, controller.controller)
        loop = eqx.tree_at(lambda m: m.controller, controller, inner)
        gain = jnp.exp(theta["log_gain"]) * self.gain0
        return system, eqx.tree_at(lambda m: m.estimator.gain, loop, gain)

    def check(self, system, controller):
        self.inner.check(system, controller.controller)


#: The joint-tuning study's settings: training horizon and save grid, Adam steps and rate.
TUNE_TS = np.linspace(0.0, 2.0, 21)
TUNE_STEPS = 15
TUNE_LEARNING_RATE = 0.1
#: Held-out initial states and noise come from ``seed + HELD_OUT`` (training: ``seed``).
HELD_OUT = 1000


@dataclasses.dataclass(frozen=True)
class JointTuningStudy:
    """The observer loop's PD gains and observer gain tuned together (issue 19.4), and both
    pairs on held-out runs: ``tuning`` is the [``TuneResult``][ambient.TuneResult];
    ``untuned``, ``tuned`` the held-out batches (``n`` Haar-random attitudes at rest, another
    noise key, 10 s); ``cost_untuned``, ``cost_tuned`` the training cost of both pairs on the
    held-out states (first ``n_train`` of them, training horizon)."""

    tuning: TuneResult
    untuned: BatchResult
    tuned: BatchResult
    cost_untuned: float
    cost_tuned: float
    n_train: int
    seed: int

    def rows(self) -> list[dict]:
        """One row per pair: converged fraction (95% Wilson interval), median and 95th
        percentile of the final attitude error (degrees), held-out training cost."""
        out = []
        for name, b, c in (("untuned", self.untuned, self.cost_untuned),
                           ("tuned", self.tuned, self.cost_tuned)):  # fmt: skip
            k, n = int(np.sum(b.converged)), len(b)
            final = angle_deg(b.final_metrics["err_R"])
            out.append(
                {
                    "gains": name,
                    "n": n,
                    "converged_fraction": k / n,
                    "ci": binomial_interval(k, n),
                    "median_final_error_deg": float(np.nanmedian(final)),
                    "p95_final_error_deg": float(np.nanpercentile(final, 95)),
                    "held_out_cost": c,
                }
            )
        return out


def joint_tuning_study(
    n_train: int = 8, n_held_out: int = 1000, *, seed: int = 0, steps: int = TUNE_STEPS
) -> JointTuningStudy:
    """Tune ``JointGains(PDGains(), L0)`` on the observer loop (Adam, ``steps`` steps, learning
    rate ``TUNE_LEARNING_RATE``) over ``n_train`` Haar-random attitudes at rest and the
    training horizon ``TUNE_TS``, with the noise key ``seed``; then run the untuned and the
    tuned pair from ``n_held_out`` other attitudes with another noise key (``seed +
    HELD_OUT``) over 10 s, as the output-feedback study does."""
    system, pd, _, _ = stabilization_setup()
    sensors = benchmark_sensors()
    observer = AmbientObserver.from_design(sensors)
    train_loop = OutputFeedback(system, pd, observer, sensors, key=seed)
    params = JointGains(PDGains(), observer.gain)
    cost = MonteCarloCost(sample_states(seed, n_train), TUNE_TS, dt=OF_DT)
    result = tune(params, system, train_loop, cost, steps=steps,
                  learning_rate=TUNE_LEARNING_RATE)  # fmt: skip
    held = seed + HELD_OUT
    untuned = OutputFeedback(system, pd, observer, sensors, key=held)
    _, tuned = params.apply(result.theta, system, untuned)
    x0s = sample_states(held, n_held_out)
    held_cost = MonteCarloCost(x0s[:n_train], TUNE_TS, dt=OF_DT)
    batches = [
        simulate_batch(
            system,
            loop,
            x0s,
            OF_TS,
            solver=RK4(),
            dt=OF_DT,
            threshold=THRESHOLD,
            converge_on=["err_R"],
            progress=False,
        )  # fmt: skip
        for loop in (untuned, tuned)
    ]
    return JointTuningStudy(
        tuning=result,
        untuned=batches[0],
        tuned=batches[1],
        cost_untuned=float(held_cost(system, untuned)),
        cost_tuned=float(held_cost(system, tuned)),
        n_train=n_train,
        seed=seed,
    )
