"""Monte-Carlo comparison of Lee's controller, ambient LQR and ambient LQI (LQR with integral
action on the position) at hover; ambient TV-LQR on request.

Every trajectory starts at rest at the origin (``x = v = 0``) with ``R(0)`` drawn uniformly
(Haar) on SO(3) and ``Omega(0)`` uniformly in a ball, and is asked to hover at the origin
with ``b1_d = e1``. It runs through [``ambient.simulate_batch``][] (fixed-step RK4,
``dt = 0.005``, ``t`` in ``[0, 10]``, saved every 0.01 s). A trajectory has *recovered* when
its position error ``|x - x_d|`` (m), its geodesic attitude angle to ``R_d`` (rad) and its rate
``|Omega|`` (rad/s) are all at or below 0.02 from some save time to the end; that time is its
recovery time. The attitude angle is measured off SO(3) too (the formula's value, within
``arcsin(sqrt(5) d / 2)`` of the nearest rotation's angle at drift ``d``:
[``Quadrotor.metrics``][ambient.quadrotor.Quadrotor.metrics]), so a run that drifts (``k_e = 0``
on RK4) is judged on its errors, not failed by a NaN. The peak rotor thrust is the largest commanded rotor thrust ``max_i (A^-1 u)_i``
over the save times (before any limits).

**Fixed steps verified.** Every trajectory that does not recover on RK4 runs again on adaptive
Tsit5 (``rtol = 1e-8``, ``atol = 1e-10``, at most ``VERIFY_STEPS`` times RK4's steps); one that
recovers there was an artefact of the fixed
step and counts as recovered (the ``rk4_artefacts`` column), and its status is the adaptive
run's. A re-run that runs out of steps verifies nothing: the trajectory keeps RK4's status and
counts as an integrator failure (its own column), apart from the controller's failures
(``not_converged``, ``diverged``, ``non_finite``).

**Bins and pairs.** The initial tilt (the angle between the body axis ``R e3`` and ``e3``) is
binned with edges ``TILT_BINS``, at which a Haar-uniform attitude falls in each of the five bins
with probability 1/5 (``P(tilt <= t) = (1 - cos t) / 2``: 100 states a bin at ``n = 500``); the
initial yaw (``atan2(R_21, R_11)``, uniform) apart, in ``YAW_BINS``. Controllers run from the same
states, so they are compared pairwise: McNemar's exact test on the runs one recovers and the
other does not, and the paired difference of the recovered fractions with its interval.

Scenarios: ``nominal`` (plant = model, no limits, ``k_e = 1``); ``rotor_limits`` (plant rotors
limited to ``[0, f_max]``, thrust-to-weight 2, with the saturation-aware allocation
``saturation="yaw_first"``: collective thrust and roll/pitch torque are kept and yaw torque is
given up first, so Lee's yaw command, worth thousands of newtons per rotor from a tumbling
start, no longer takes the thrust; it replaced plain per-rotor clipping); ``mismatch`` (plant mass and each principal
moment of inertia scaled by independent factors uniform in ``[0.8, 1.2]``; the controllers
keep the nominal values); ``k_e=0`` (the plant integrates without the constraint term; the
ambient designs stay those for ``k_e = 1``, since ``k_e = 0`` has no LQR).

**Why the TV-LQR is left out by default.** Along the hover reference the frozen linearization
is the hover one at every time, so the TV-LQR's gain is the hover LQR's (past its horizon too;
``tests/test_quadrotor.py``), and at ``n = 500`` its rows were the LQR's run for run. It costs
the most to compile (its design and its chunk: about 40% of the compilation of ``ambient reproduce quadrotor-montecarlo --n 1``), so
``DEFAULT_CONTROLLERS`` leaves it out; ``controllers=CONTROLLERS`` runs it.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from .._batch.executors import run_jobs
from .._batch.report import binomial_interval
from .._batch.result import BatchResult
from .._batch.sweep import simulate_batch
from .._core.controller import AbstractController
from .._errors import ArgumentError, UnknownKeyError
from .._manifolds.sampling import sample_ball, sample_rotations
from .._simulation.fixed_step import step_count
from .._simulation.solvers import RK4
from .._simulation.status import Status
from .._validate import positive_int, positive_number, random_key
from ..quadrotor._design import hover_lqi, hover_lqr, tracking_tvlqr
from ..quadrotor._lee import LeeController
from ..quadrotor._model import GRAVITY, LAYOUT, LEE_INERTIA, LEE_MASS, Quadrotor, pack_state
from ..quadrotor._reference import hover_reference
from .lee_cases import TVLQR_HORIZON

T1 = 10.0
DT = 0.005
SAVE_TS = np.linspace(0.0, T1, 1001)
THRESHOLD = 0.02
#: The errors that must all stay at or below ``THRESHOLD`` (m, rad, rad/s) for a recovery.
RECOVERED_ON = ("err_x", "angle_R", "err_Omega")
#: Tilt bin edges (deg) of equal Haar probability, 1/5 each; yaw bins of ``|yaw|`` (deg).
TILT_BINS = np.degrees(np.arccos(1.0 - 2.0 * np.arange(6) / 5.0))
YAW_BINS = np.arange(0.0, 181.0, 45.0)
#: Tolerances of the adaptive re-run of the trajectories RK4 does not recover.
VERIFY_RTOL, VERIFY_ATOL = 1e-8, 1e-10
#: The adaptive re-run may take this many times RK4's steps; a run that needs more (a vehicle
#: tumbling on clipped rotors takes tiny steps) is an integrator failure.
VERIFY_STEPS = 10
RATE_RADIUS = 1.0
#: Thrust-to-weight 2: each rotor gives at most half the hover weight.
F_MAX = LEE_MASS * GRAVITY / 2
#: The rotor-limited plant's allocation ([``Quadrotor``][ambient.quadrotor.Quadrotor]'s
#: ``saturation``).
SATURATION = "yaw_first"
MISMATCH = 0.2
ANGLE_BINS = np.arange(0.0, 181.0, 30.0)
#: Every controller the comparison can run, and those it runs by default (module docstring).
CONTROLLERS = ("lee", "lqr", "tvlqr", "lqi")
DEFAULT_CONTROLLERS = ("lee", "lqr", "lqi")
CONTROLLER_LABELS = {"lee": "Lee", "lqr": "ambient LQR", "tvlqr": "ambient TV-LQR",
                     "lqi": "ambient LQI"}  # fmt: skip
SCENARIOS = ("nominal", "rotor_limits", "mismatch", "k_e=0")
#: The layout component whose initial distance is the initial attitude angle, and the input
#: metric whose peak is the peak commanded rotor thrust (both the quadrotor's).
ATTITUDE, PEAK_ROTOR = "R", "rotor_max"


def sample_initial_states(key, n: int, *, rate_radius: float = RATE_RADIUS) -> np.ndarray:
    """``n`` states at rest at the origin with ``R`` uniform on SO(3) and ``Omega`` uniform
    in the ball of radius ``rate_radius`` (rad/s). **Returns:** shape ``(n, 18)``."""
    n = positive_int("n", n)
    k_R, k_W = jax.random.split(random_key(key))
    Rs = jnp.asarray(sample_rotations(k_R, n))
    Ws = jnp.asarray(sample_ball(k_W, n, rate_radius))
    z = jnp.zeros(3)
    return np.asarray(jax.vmap(lambda R, W: pack_state(z, z, R, W))(Rs, Ws))


def sample_mismatched_plants(key, n: int, spread: float = MISMATCH, **kwargs) -> list[Quadrotor]:
    """``n`` plants whose mass and principal moments are Lee's times independent factors uniform in
    ``[1 - spread, 1 + spread]``; ``kwargs`` go to [``Quadrotor``][ambient.quadrotor.Quadrotor]."""
    spread = positive_number("spread", spread, allow_zero=True, what="a number in [0, 1)")
    if not spread < 1:
        raise ArgumentError(f"spread must lie in [0, 1), got {spread!r}.")
    n = positive_int("n", n)
    k = random_key(key)
    f = np.asarray(jax.random.uniform(k, (n, 4), minval=1 - spread, maxval=1 + spread))
    moments = np.diag(LEE_INERTIA)
    return [Quadrotor(LEE_MASS * fi[0], np.diag(moments * fi[1:]), **kwargs) for fi in f]


def _check_controllers(names) -> tuple[str, ...]:
    """``names`` as a tuple, each one of ``CONTROLLERS``; an
    [``UnknownKeyError``][ambient.UnknownKeyError] naming the first that is not."""
    names = tuple(names)
    for name in names:
        if name not in CONTROLLERS:
            raise UnknownKeyError(f"Unknown controller {name!r}; choose from {list(CONTROLLERS)}.")
    return names


def hover_controllers(model: Quadrotor, names=CONTROLLERS) -> dict[str, AbstractController]:
    """Lee's controller (Lee's gains), ambient LQR at hover, ambient TV-LQR along the
    hover's flat reference (horizon 12 s) and ambient LQI at hover, all designed on ``model``,
    hovering at the origin."""
    ref = hover_reference(model)
    build = {
        "lee": lambda: LeeController(ref, model),
        "lqr": lambda: hover_lqr(model)[0],
        "tvlqr": lambda: tracking_tvlqr(model, ref, (0.0, TVLQR_HORIZON)),
        "lqi": lambda: hover_lqi(model)[0],
    }
    return {name: build[name]() for name in _check_controllers(names)}


def _plants(scenario: str, n: int, seed: int) -> list[Quadrotor]:
    # One plant per trajectory in every scenario, the same one n times where the plant is
    # shared: the batches then have one structure, and each controller compiles once for all
    # four scenarios instead of twice (14 s of the 54 s of a first run at n = 1).
    if scenario == "nominal":
        return [Quadrotor()] * n
    if scenario == "rotor_limits":
        return [Quadrotor(f_max=F_MAX, saturation=SATURATION)] * n
    if scenario == "mismatch":
        return sample_mismatched_plants(seed + 1, n)
    if scenario == "k_e=0":
        return [Quadrotor(k_e=0.0)] * n
    raise UnknownKeyError(f"Unknown scenario {scenario!r}; choose from {list(SCENARIOS)}.")


def median_interval(values, confidence: float = 0.95) -> tuple[float, float, float]:
    """``(median, low, high)`` of the finite ``values``, with a distribution-free interval
    from binomial order statistics (NaN when there are fewer than 2 values)."""
    from scipy import stats

    v = np.sort(np.asarray(values, dtype=float)[np.isfinite(values)])
    n = v.size
    if n < 2:
        med = float(v[0]) if n else float("nan")
        return med, float("nan"), float("nan")
    a = (1 - confidence) / 2
    lo = int(stats.binom.ppf(a, n, 0.5))
    hi = int(stats.binom.ppf(1 - a, n, 0.5))
    return float(np.median(v)), float(v[max(lo - 1, 0)]), float(v[min(hi, n - 1)])


#: Every status a run of the study can end with, in the order of the table's columns: not
#: ``saturated``, which the study does not judge (no ``saturation_tol``; its rotor limits are
#: the plant's, and the peak rotor thrust column shows how hard they are met).
STATUSES = tuple(str(st) for st in Status if st not in (Status.SUCCESS, Status.SATURATED))


@dataclasses.dataclass(frozen=True)
class MonteCarloRow:
    """One controller in one scenario. ``recovered`` counts the RK4 recoveries and the
    adaptive re-run's (``rk4_artefacts`` of them); ``statuses`` counts every final status
    (``STATUSES``; they add up to ``n``), ``integrator_failures`` the RK4 failures whose
    adaptive re-run ran out of steps (their status stays RK4's).
    Fractions with 95% Wilson intervals; the recovery time is over recovered trajectories, the
    peak thrust and the final position offset (median ``|x - x_d|`` at ``t1``) over those that
    did not diverge, as medians with 95% distribution-free intervals."""

    scenario: str
    controller: str
    n: int
    recovered: float
    recovered_ci: tuple[float, float]
    rk4_artefacts: int
    integrator_failures: int
    statuses: dict[str, int]
    time_median: float
    time_ci: tuple[float, float]
    peak_median: float
    peak_ci: tuple[float, float]
    offset_median: float
    negative_thrust: float  # fraction that commands some rotor thrust < 0
    drift_max: float  # largest finite final ||R^T R - I|| over trajectories that did not diverge

    @property
    def diverged(self) -> float:
        """The fraction whose final status is ``diverged``."""
        return self.statuses["diverged"] / self.n

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True)
class Outcome:
    """Per trajectory, after the adaptive re-run of RK4's failures: ``recovered`` (bool),
    ``status`` (names), ``t_recovered`` (``nan`` if not), ``final_err_x``, ``artefact``
    (recovered only on the re-run) and ``unverified`` (the re-run ran out of steps)."""

    recovered: np.ndarray
    status: np.ndarray
    t_recovered: np.ndarray
    final_err_x: np.ndarray
    artefact: np.ndarray
    unverified: np.ndarray


def outcome(
    rk4: BatchResult, rerun: BatchResult | None, rerun_rows: np.ndarray, *, offset: str = "err_x"
) -> Outcome:
    """Combine the RK4 batch with the adaptive re-run of its rows ``rerun_rows`` (``None``:
    no re-run). A re-run that ends ``max_steps`` verifies nothing: its row keeps RK4's result
    and is marked ``unverified``. ``offset``: the final metric kept as ``final_err_x``."""
    recovered = np.asarray(rk4.converged).copy()
    status = np.asarray(rk4.status).astype(object)
    t_rec = np.asarray(rk4.t_converged, dtype=float).copy()
    err = np.asarray(rk4.final_metrics[offset], dtype=float).copy()
    artefact = np.zeros(len(rk4), dtype=bool)
    unverified = np.zeros(len(rk4), dtype=bool)
    if rerun is not None:
        done = np.asarray(rerun.status) != "max_steps"  # a re-run that finished
        unverified[rerun_rows[~done]] = True
        rows = rerun_rows[done]

        def finished(values):  # the re-run's values of the rows it finished
            return np.asarray(values)[done]

        artefact[rows] = finished(rerun.converged)
        recovered[rows] = finished(rerun.converged)
        status[rows] = finished(rerun.status)
        t_rec[rows] = finished(rerun.t_converged)
        err[rows] = finished(rerun.final_metrics[offset])
    return Outcome(recovered, status.astype(str), t_rec, err, artefact, unverified)


def summarize(scenario: str, controller: str, result: BatchResult, out: Outcome) -> MonteCarloRow:
    """The row of the table for one batch (``result``, the RK4 run) and its ``outcome``."""
    n = len(result)
    k = int(out.recovered.sum())
    alive = out.status != "diverged"
    t_med, t_lo, t_hi = median_interval(out.t_recovered[out.recovered])
    peak = result.peak_input_metrics[PEAK_ROTOR][alive]
    p_med, p_lo, p_hi = median_interval(peak)
    neg = result.peak_input_metrics["rotor_below_zero"]
    drift = result.final_metrics["drift"][alive]
    drift = drift[np.isfinite(drift)]  # a non_finite run has no final drift
    statuses = {name: int(np.sum(out.status == name)) for name in STATUSES}
    return MonteCarloRow(
        scenario=scenario,
        controller=controller,
        n=n,
        recovered=k / n,
        recovered_ci=binomial_interval(k, n),
        rk4_artefacts=int(out.artefact.sum()),
        integrator_failures=int(out.unverified.sum()),
        statuses=statuses,
        time_median=t_med,
        time_ci=(t_lo, t_hi),
        peak_median=p_med,
        peak_ci=(p_lo, p_hi),
        offset_median=median_interval(out.final_err_x[alive])[0],
        negative_thrust=float(np.mean(neg[alive] > 0)) if alive.any() else float("nan"),
        drift_max=float(drift.max()) if drift.size else float("nan"),
    )


def recovered_in_bins(values, recovered, bins) -> np.ndarray:
    """Per bin of ``values`` (edges ``bins``): ``(n, recovered fraction, low, high)``, shape
    ``(len(bins) - 1, 4)``, with 95% Wilson intervals (``nan`` for an empty bin)."""
    values, recovered = np.asarray(values), np.asarray(recovered, dtype=bool)
    idx = np.clip(np.digitize(values, bins) - 1, 0, len(bins) - 2)
    out = np.full((len(bins) - 1, 4), np.nan)
    for b in range(len(bins) - 1):
        sel = idx == b
        m = int(sel.sum())
        out[b, 0] = m
        if m:
            k = int(recovered[sel].sum())
            out[b, 1] = k / m
            out[b, 2:] = binomial_interval(k, m)
    return out


def recovered_by_angle(result: BatchResult, bins=ANGLE_BINS) -> np.ndarray:
    """Per initial-angle bin (degrees, edges ``bins``): ``(n, recovered fraction, low,
    high)``, shape ``(len(bins) - 1, 4)``."""
    angle = np.degrees(result.initial_distances[ATTITUDE])
    return recovered_in_bins(angle, result.converged, bins)


def tilt_and_yaw(x0s) -> tuple[np.ndarray, np.ndarray]:
    """The initial tilt (angle from ``R e3`` to ``e3``) and ``|yaw|`` (``atan2(R_21, R_11)``)
    in degrees, shapes ``(N,)``, of quadrotor states ``x0s`` (shape ``(N, 18)``)."""
    R = np.asarray(x0s)[:, LAYOUT.slice("R")].reshape(-1, 3, 3)
    tilt = np.degrees(np.arccos(np.clip(R[:, 2, 2], -1.0, 1.0)))
    yaw = np.abs(np.degrees(np.arctan2(R[:, 1, 0], R[:, 0, 0])))
    return tilt, yaw


def paired_comparison(a: np.ndarray, b: np.ndarray) -> dict:
    """Two controllers' recoveries from the same states (bool arrays, shape ``(N,)``):
    ``only_a``, ``only_b`` (the discordant pairs), McNemar's exact two-sided ``p_value``
    (binomial on the discordant pairs), and the paired difference ``b - a`` of the recovered
    fractions with its 95% Wald interval."""
    from scipy import stats

    a, b = np.asarray(a, dtype=bool), np.asarray(b, dtype=bool)
    n = a.size
    only_a, only_b = int(np.sum(a & ~b)), int(np.sum(b & ~a))
    m = only_a + only_b
    p = float(stats.binomtest(min(only_a, only_b), m, 0.5).pvalue) if m else 1.0
    diff = (only_b - only_a) / n
    se = np.sqrt(max(m - (only_b - only_a) ** 2 / n, 0.0)) / n
    z = float(stats.norm.ppf(0.975))
    return {"only_a": only_a, "only_b": only_b, "p_value": p, "difference": diff,
            "difference_ci": (diff - z * se, diff + z * se)}  # fmt: skip


@dataclasses.dataclass(frozen=True)
class MonteCarloComparison:
    """The batches, their outcomes after verification, the table rows and the settings."""

    results: dict[tuple[str, str], BatchResult]
    outcomes: dict[tuple[str, str], Outcome]
    rows: list[MonteCarloRow]
    n: int
    seed: int
    settings: dict

    def by_angle(self, scenario: str, controller: str) -> np.ndarray:
        """Recovered fraction per initial geodesic angle bin (``ANGLE_BINS``)."""
        res = self.results[(scenario, controller)]
        angle = np.degrees(res.initial_distances[ATTITUDE])
        return recovered_in_bins(angle, self.outcomes[(scenario, controller)].recovered,
                                 ANGLE_BINS)  # fmt: skip

    def by_tilt(self, scenario: str, controller: str) -> np.ndarray:
        """Recovered fraction per initial tilt bin (``TILT_BINS``)."""
        tilt, _ = tilt_and_yaw(self.results[(scenario, controller)].x0)
        return recovered_in_bins(tilt, self.outcomes[(scenario, controller)].recovered,
                                 TILT_BINS)  # fmt: skip

    def by_yaw(self, scenario: str, controller: str) -> np.ndarray:
        """Recovered fraction per initial ``|yaw|`` bin (``YAW_BINS``)."""
        _, yaw = tilt_and_yaw(self.results[(scenario, controller)].x0)
        return recovered_in_bins(yaw, self.outcomes[(scenario, controller)].recovered,
                                 YAW_BINS)  # fmt: skip

    def paired(self, scenario: str, a: str, b: str) -> dict:
        """[``paired_comparison``][ambient.experiments.paired_comparison] of controllers ``a``
        and ``b`` in ``scenario``."""
        return paired_comparison(self.outcomes[(scenario, a)].recovered,
                                 self.outcomes[(scenario, b)].recovered)  # fmt: skip


def monte_carlo_comparison(
    n: int,
    *,
    seed: int = 0,
    scenarios=SCENARIOS,
    controllers=DEFAULT_CONTROLLERS,
    t1: float = T1,
    dt: float = DT,
    save_points: int = 1001,
    rate_radius: float = RATE_RADIUS,
    verify: bool = True,
    progress: bool | None = False,
) -> MonteCarloComparison:
    """Run every controller in every scenario from the same ``n`` initial states.

    **Arguments:** ``n`` trajectories per batch; ``seed`` for the initial states (and
    ``seed + 1`` for the mismatched plants); ``scenarios`` and ``controllers``, subsets of
    ``SCENARIOS`` and ``CONTROLLERS`` (default ``DEFAULT_CONTROLLERS``); ``t1``, ``dt`` and ``save_points``: RK4 on
    ``[0, t1]`` with step ``dt``, saved at ``save_points`` equally spaced times; ``verify``:
    re-run RK4's failures on adaptive Tsit5 (module docstring); ``progress``: a bar over the
    batches (``None``: only after 3 seconds). The controllers run in threads of their own
    (their compilations overlap); the results are those of running them one after another.

    **Returns:** a [``MonteCarloComparison``][ambient.experiments.MonteCarloComparison].
    """
    n = positive_int("n", n)
    save_points = positive_int("save_points", save_points, least=2)
    x0s = sample_initial_states(seed, n, rate_radius=rate_radius)
    ts = np.linspace(0.0, positive_number("t1", t1), save_points)
    plants = {scenario: _plants(scenario, n, seed) for scenario in scenarios}
    controllers = _check_controllers(controllers)  # before anything compiles
    chunk = max(1, -(-n // 2))
    common: dict[str, Any] = {
        "threshold": THRESHOLD,
        "converge_on": list(RECOVERED_ON),
        "chunk_size": chunk,
        "progress": False,
    }
    verify_steps = VERIFY_STEPS * step_count(t1, dt) if verify else None
    jobs = [
        functools.partial(_controller_batches, name, plants=plants, x0s=x0s, ts=ts, dt=dt,
                          verify_steps=verify_steps, common=common)
        for name in controllers
    ]  # fmt: skip
    # One job (a thread) per controller: compilation is most of a small comparison (each
    # controller compiles an RK4 program and an adaptive one), and side by side the
    # controllers' compilations overlap on the cores (run_jobs). Each job computes what it
    # would alone; the rows keep the scenario-major order.
    done = run_jobs(jobs, total=len(scenarios) * len(controllers), unit="batch",
                    desc="monte-carlo", progress=progress)  # fmt: skip
    by_controller = dict(zip(controllers, done, strict=True))
    results, outcomes, rows = {}, {}, []
    for scenario in scenarios:
        for name in controllers:
            res, out = by_controller[name][scenario]
            results[(scenario, name)] = res
            outcomes[(scenario, name)] = out
            rows.append(summarize(scenario, name, res, out))
    settings = _settings(t1, dt, save_points, verify, rate_radius)
    return MonteCarloComparison(results, outcomes, rows, n, int(seed), settings)


def _controller_batches(name, done, *, plants, x0s, ts, dt, verify_steps, common):
    """One controller designed and run in every scenario (``plants``: scenario -> plants), each
    RK4 failure re-run on adaptive Tsit5 when ``verify_steps`` (its step budget) is set:
    scenario -> ``(RK4 result, outcome)``. ``done()`` is called after each scenario."""
    ctrl = hover_controllers(Quadrotor(), (name,))[name]
    out = {}
    for scenario, rows in plants.items():
        res = simulate_batch(rows, ctrl, x0s, ts, solver=RK4(), dt=dt, **common)
        rows_failed = np.flatnonzero(~np.asarray(res.converged))
        rerun = None
        if verify_steps is not None and rows_failed.size:
            # Padded to whole chunks of the first batch's size, so the adaptive program
            # compiles once per controller whatever the number of failures.
            rerun = simulate_batch(
                [rows[i] for i in rows_failed], ctrl, x0s[rows_failed], ts,
                rtol=VERIFY_RTOL, atol=VERIFY_ATOL, max_steps=verify_steps, **common,
            )  # fmt: skip
        out[scenario] = (res, outcome(res, rerun, rows_failed))
        done()
    return out


def _settings(t1, dt, save_points, verify, rate_radius) -> dict:
    """What the comparison ran with, JSON-ready (its ``settings``)."""
    return {
        "t1": float(t1),
        "dt": float(dt),
        "save_points": int(save_points),
        "threshold": THRESHOLD,
        "recovered_on": list(RECOVERED_ON),
        "verified_on_adaptive": bool(verify),
        "verify_rtol": VERIFY_RTOL,
        "verify_atol": VERIFY_ATOL,
        "tilt_bins_deg": TILT_BINS.tolist(),
        "yaw_bins_deg": YAW_BINS.tolist(),
        "rate_radius": float(rate_radius),
        "f_max": F_MAX,
        "saturation": SATURATION,
        "mismatch": MISMATCH,
    }


def _ci(lo: float, hi: float, fmt: str) -> str:
    if not (np.isfinite(lo) and np.isfinite(hi)):
        return "-"
    return f"[{lo:{fmt}}, {hi:{fmt}}]"


def markdown_table(mc: MonteCarloComparison) -> str:
    """The rows as a Markdown table (the README's): one column per final status, which add up
    to ``n``; ``negative_thrust`` stays in the rows."""
    heads = " | ".join(STATUSES)
    lines = [
        f"| scenario | controller | recovered (95% CI) | of which RK4 artefacts "
        f"| integrator failures | {heads} "
        "| median time to recover, s (95% CI) | median final \\|e_x\\|, m "
        "| median peak rotor thrust, N (95% CI) | max final \\|R^T R - I\\| |",
        "|---|---|---|---:|---:|" + "---:|" * len(STATUSES) + "---|---:|---|---:|",
    ]
    for r in mc.rows:
        t = "-" if not np.isfinite(r.time_median) else f"{r.time_median:.2f}"
        counts = " | ".join(str(r.statuses[k]) for k in STATUSES)
        lines.append(
            f"| {r.scenario} | {CONTROLLER_LABELS[r.controller]} | {r.recovered:.3f} "
            f"{_ci(*r.recovered_ci, '.3f')} | {r.rk4_artefacts} | {r.integrator_failures} "
            f"| {counts} "
            f"| {t} {_ci(*r.time_ci, '.2f')} | {r.offset_median:.1e} "
            f"| {r.peak_median:.0f} {_ci(*r.peak_ci, '.0f')} | {r.drift_max:.1e} |"
        )
    return "\n".join(lines)


def paired_table(mc: MonteCarloComparison, baseline: str = "lee") -> str:
    """Each controller against ``baseline`` on the same states, per scenario, as a Markdown
    table: the discordant pairs, McNemar's exact p-value and the paired difference."""
    lines = [
        f"| scenario | controller | recovered, {CONTROLLER_LABELS[baseline]} only "
        "| recovered, controller only | McNemar p | difference (95% CI) |",
        "|---|---|---:|---:|---:|---|",
    ]
    scenarios = list(dict.fromkeys(s for s, _ in mc.results))
    names = list(dict.fromkeys(c for _, c in mc.results))
    for scenario in scenarios:
        for name in names:
            if name == baseline or (scenario, baseline) not in mc.results:
                continue
            d = mc.paired(scenario, baseline, name)
            lo, hi = d["difference_ci"]
            lines.append(
                f"| {scenario} | {CONTROLLER_LABELS[name]} | {d['only_a']} | {d['only_b']} "
                f"| {d['p_value']:.2g} | {d['difference']:+.3f} [{lo:+.3f}, {hi:+.3f}] |"
            )
    return "\n".join(lines)


def tilt_table(mc: MonteCarloComparison) -> str:
    """Recovered fraction per initial tilt bin, per scenario and controller (Markdown)."""
    edges = [f"{a:.0f}-{b:.0f}" for a, b in zip(TILT_BINS[:-1], TILT_BINS[1:], strict=True)]
    lines = [
        "| scenario | controller | " + " | ".join(f"tilt {e} deg" for e in edges) + " |",
        "|---|---|" + "---|" * len(edges),
    ]
    for scenario, name in mc.results:
        t = mc.by_tilt(scenario, name)
        cells = " | ".join(f"{f:.2f} (n = {m:.0f})" for m, f in t[:, :2])
        lines.append(f"| {scenario} | {CONTROLLER_LABELS[name]} | {cells} |")
    return "\n".join(lines)
