"""Monte-Carlo comparison of Lee's controller, ambient LQR and ambient TV-LQR at hover.

Every trajectory starts at rest at the origin (``x = v = 0``) with ``R(0)`` drawn uniformly
(Haar) on SO(3) and ``Omega(0)`` uniformly in a ball, and is asked to hover at the origin
with ``b1_d = e1``. It runs through [``ambient.simulate_batch``][] (fixed-step RK4,
``dt = 0.005``, ``t`` in ``[0, 10]``, saved every 0.01 s). A trajectory has *recovered* when
``|x - x_d| <= 0.02`` m from some save time to the end; that time is its recovery time. The
peak rotor thrust is the largest commanded rotor thrust ``max_i (A^-1 u)_i`` over the save
times (before any limits).

Scenarios: ``nominal`` (plant = model, no limits, ``k_e = 1``); ``rotor_limits`` (plant rotors
clipped to ``[0, f_max]``, thrust-to-weight 2); ``mismatch`` (plant mass and each principal
moment of inertia scaled by independent factors uniform in ``[0.8, 1.2]``; the controllers
keep the nominal values); ``k_e=0`` (the plant integrates without the constraint term; the
ambient designs stay those for ``k_e = 1``, since ``k_e = 0`` has no LQR).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from .._batch.report import binomial_interval
from .._batch.result import BatchResult
from .._batch.sweep import simulate_batch
from .._core.controller import AbstractController
from .._errors import ArgumentError, UnknownKeyError
from .._simulation.solvers import RK4
from .._validate import positive_int, positive_number, random_key
from ..manifolds.sampling import sample_ball, sample_rotations
from ..quadrotor.design import hover_lqr, tracking_tvlqr
from ..quadrotor.lee import LeeController
from ..quadrotor.model import GRAVITY, LEE_INERTIA, LEE_MASS, Quadrotor, pack_state
from ..quadrotor.reference import hover_reference
from .lee_cases import TVLQR_HORIZON

T1 = 10.0
DT = 0.005
SAVE_TS = np.linspace(0.0, T1, 1001)
THRESHOLD = 0.02
RATE_RADIUS = 1.0
#: Thrust-to-weight 2: each rotor gives at most half the hover weight.
F_MAX = LEE_MASS * GRAVITY / 2
MISMATCH = 0.2
ANGLE_BINS = np.arange(0.0, 181.0, 30.0)
CONTROLLERS = ("lee", "lqr", "tvlqr")
CONTROLLER_LABELS = {"lee": "Lee", "lqr": "ambient LQR", "tvlqr": "ambient TV-LQR"}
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


def hover_controllers(model: Quadrotor, names=CONTROLLERS) -> dict:
    """Lee's controller (Lee's gains), ambient LQR at hover and ambient TV-LQR along the
    hover's flat reference (horizon 12 s), all designed on ``model``, hovering at the origin."""
    ref = hover_reference(model)
    out: dict[str, AbstractController] = {}
    for name in names:
        if name == "lee":
            out[name] = LeeController(ref, model)
        elif name == "lqr":
            out[name] = hover_lqr(model)[0]
        elif name == "tvlqr":
            out[name] = tracking_tvlqr(model, ref, (0.0, TVLQR_HORIZON))
        else:
            raise UnknownKeyError(f"Unknown controller {name!r}; choose from {list(CONTROLLERS)}.")
    return out


def _plants(scenario: str, n: int, seed: int) -> list[Quadrotor]:
    # One plant per trajectory in every scenario, the same one n times where the plant is
    # shared: the batches then have one structure, and each controller compiles once for all
    # four scenarios instead of twice (14 s of the 54 s of a first run at n = 1).
    if scenario == "nominal":
        return [Quadrotor()] * n
    if scenario == "rotor_limits":
        return [Quadrotor(f_max=F_MAX)] * n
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


@dataclasses.dataclass(frozen=True)
class MonteCarloRow:
    """One controller in one scenario. Fractions with 95% Wilson intervals; the recovery time
    is over recovered trajectories, the peak thrust over those that did not diverge, both as
    medians with 95% distribution-free intervals."""

    scenario: str
    controller: str
    n: int
    recovered: float
    recovered_ci: tuple[float, float]
    diverged: float
    time_median: float
    time_ci: tuple[float, float]
    peak_median: float
    peak_ci: tuple[float, float]
    negative_thrust: float  # fraction that commands some rotor thrust < 0
    drift_max: float  # largest final ||R^T R - I|| over trajectories that did not diverge

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def summarize(scenario: str, controller: str, result: BatchResult) -> MonteCarloRow:
    """The row of the table for one batch."""
    n = len(result)
    k = int(result.converged.sum())
    alive = ~result.diverged
    t_med, t_lo, t_hi = median_interval(result.t_converged[result.converged])
    peak = result.peak_input_metrics[PEAK_ROTOR][alive]
    p_med, p_lo, p_hi = median_interval(peak)
    neg = result.peak_input_metrics["rotor_below_zero"]
    drift = result.final_metrics["drift"][alive]
    return MonteCarloRow(
        scenario=scenario,
        controller=controller,
        n=n,
        recovered=k / n,
        recovered_ci=binomial_interval(k, n),
        diverged=float(result.diverged.mean()),
        time_median=t_med,
        time_ci=(t_lo, t_hi),
        peak_median=p_med,
        peak_ci=(p_lo, p_hi),
        negative_thrust=float(np.mean(neg[alive] > 0)) if alive.any() else float("nan"),
        drift_max=float(drift.max()) if drift.size else float("nan"),
    )


def recovered_by_angle(result: BatchResult, bins=ANGLE_BINS) -> np.ndarray:
    """Per initial-angle bin (degrees, edges ``bins``): ``(n, recovered fraction, low,
    high)``, shape ``(len(bins) - 1, 4)``."""
    angle = np.degrees(result.initial_distances[ATTITUDE])
    idx = np.clip(np.digitize(angle, bins) - 1, 0, len(bins) - 2)
    out = np.full((len(bins) - 1, 4), np.nan)
    for b in range(len(bins) - 1):
        sel = idx == b
        m = int(sel.sum())
        out[b, 0] = m
        if m:
            k = int(result.converged[sel].sum())
            out[b, 1] = k / m
            out[b, 2:] = binomial_interval(k, m)
    return out


@dataclasses.dataclass(frozen=True)
class MonteCarloComparison:
    """The batches, their table rows and the settings they ran with."""

    results: dict[tuple[str, str], BatchResult]
    rows: list[MonteCarloRow]
    n: int
    seed: int
    settings: dict

    def by_angle(self, scenario: str, controller: str) -> np.ndarray:
        return recovered_by_angle(self.results[(scenario, controller)])


def monte_carlo_comparison(
    n: int,
    *,
    seed: int = 0,
    scenarios=SCENARIOS,
    controllers=CONTROLLERS,
    t1: float = T1,
    dt: float = DT,
    save_points: int = 1001,
    rate_radius: float = RATE_RADIUS,
    progress: bool | None = False,
) -> MonteCarloComparison:
    """Run every controller in every scenario from the same ``n`` initial states.

    **Arguments:** ``n`` trajectories per batch; ``seed`` for the initial states (and
    ``seed + 1`` for the mismatched plants); ``scenarios`` and ``controllers``, subsets of
    ``SCENARIOS`` and ``CONTROLLERS``; ``t1``, ``dt`` and ``save_points``: RK4 on
    ``[0, t1]`` with step ``dt``, saved at ``save_points`` equally spaced times.

    **Returns:** a [``MonteCarloComparison``][ambient.experiments.MonteCarloComparison].
    """
    n = positive_int("n", n)
    x0s = sample_initial_states(seed, n, rate_radius=rate_radius)
    ts = np.linspace(0.0, float(t1), int(save_points))
    ctrls = hover_controllers(Quadrotor(), controllers)
    results, rows = {}, []
    for scenario in scenarios:
        plants = _plants(scenario, n, seed)
        for name in controllers:
            res = simulate_batch(
                plants,
                ctrls[name],
                x0s,
                ts,
                solver=RK4(),
                dt=dt,
                threshold=THRESHOLD,
                converge_on=["err_x"],
                chunk_size=max(1, -(-n // 2)),
                progress=progress,
            )
            results[(scenario, name)] = res
            rows.append(summarize(scenario, name, res))
    settings = {
        "t1": float(t1),
        "dt": float(dt),
        "save_points": int(save_points),
        "threshold": THRESHOLD,
        "rate_radius": float(rate_radius),
        "f_max": F_MAX,
        "mismatch": MISMATCH,
    }
    return MonteCarloComparison(results, rows, n, int(seed), settings)


def _ci(lo: float, hi: float, fmt: str) -> str:
    if not (np.isfinite(lo) and np.isfinite(hi)):
        return "-"
    return f"[{lo:{fmt}}, {hi:{fmt}}]"


def markdown_table(mc: MonteCarloComparison) -> str:
    """The rows as a Markdown table (the README's); ``negative_thrust`` stays in the rows."""
    lines = [
        "| scenario | controller | recovered (95% CI) | diverged | median time to "
        "\\|e_x\\| < 0.02, s (95% CI) | median peak rotor thrust, N (95% CI) "
        "| max final \\|R^T R - I\\| |",
        "|---|---|---|---:|---|---|---:|",
    ]
    for r in mc.rows:
        t = "-" if not np.isfinite(r.time_median) else f"{r.time_median:.2f}"
        lines.append(
            f"| {r.scenario} | {CONTROLLER_LABELS[r.controller]} | {r.recovered:.3f} "
            f"{_ci(*r.recovered_ci, '.3f')} | {r.diverged:.3f} | {t} {_ci(*r.time_ci, '.2f')} "
            f"| {r.peak_median:.0f} {_ci(*r.peak_ci, '.0f')} | {r.drift_max:.1e} |"
        )
    return "\n".join(lines)
