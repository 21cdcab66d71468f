"""The attitude-estimation study (issue 18): the ambient observer and EKF against the MEKF,
Mahony's filter and, when installed, the ``ahrs`` package, on the UKF-M benchmark, with a
gyro bias, and from large initial errors.

Every run is drawn from its own key (``jax.random.split(PRNGKey(seed), n)``); batches are a
``jax.vmap`` of the estimators' ``lax.scan`` in chunks of fixed size, so one compilation
serves a whole study and a row is reproducible on its own. The scan takes each step's errors
as it goes (``_scan_errors``) rather than storing the estimates of 100-s runs for a second
pass.
"""

from __future__ import annotations

import dataclasses
import functools
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from scipy.stats import chi2

from .._batch.chunks import Chunks
from .._batch.executors import map_processes
from .._estimation.base import AbstractAttitudeEstimator, scan_run
from .._estimation.ekf import AmbientEKF
from .._estimation.mahony import Mahony
from .._estimation.mekf import MEKF
from .._estimation.observer import AmbientObserver
from .._estimation.sensors import SensorModel, check_sensor_data
from .._files import writing
from .._linalg import polar3, spd_solve
from .._manifolds import so3
from .._validate import positive_int, random_key
from .attitude_scenarios import (
    DEG,
    Scenario,
    benchmark,
    benchmark_sensors,
    bias_scenario,
    large_error_scenario,
)

ESTIMATORS = ("ambient_observer", "ambient_ekf", "mekf", "mahony")
AHRS_ESTIMATORS = ("ahrs_mahony", "ahrs_ekf")
CSV_HEADER = "estimator,rmse_deg,rmse_after_10s_deg,nees_mean,converged_from_179_deg,us_per_update"
#: An estimate has converged once its error stays below this, degrees.
CONVERGED_DEG = 5.0
#: Errors and NEES are averaged from this time on for the "after the transient" figures, s.
TRANSIENT = 10.0
LARGE_ERRORS = (30.0, 90.0, 179.0, None)  # None: Haar-uniform


def estimators(
    sensors: SensorModel | None = None, *, estimate_bias: bool = False
) -> dict[str, AbstractAttitudeEstimator]:
    """The four estimators of the study, as configured in it: the ambient observer (LQR
    design) and EKF with ``k_e = 1``, the MEKF, and Mahony's filter (``k_P = 1``,
    ``k_I = 0.3``, ``k_i = 1``, always estimating its bias)."""
    sensors = benchmark_sensors() if sensors is None else sensors
    return {
        "ambient_observer": AmbientObserver.from_design(sensors, estimate_bias=estimate_bias),
        "ambient_ekf": AmbientEKF(sensors, estimate_bias=estimate_bias),
        "mekf": MEKF(sensors, estimate_bias=estimate_bias),
        "mahony": Mahony(sensors),
    }


def _errors_at(R_hat, P, R):
    th = so3.log(polar3(R_hat).T @ R, tol=None)
    nees = th @ spd_solve(P, th)  # NaN for an observer's NaN P
    return th, nees, jnp.sqrt(jnp.trace(P))


def run_errors(estimator: AbstractAttitudeEstimator, sc: Scenario) -> dict[str, jax.Array]:
    """One run's error series, each shape ``(N+1,)``: ``err`` (rad, the angle of
    ``polar(R_hat)^T R``), ``nees`` (NaN for an observer), ``sigma`` (``sqrt(tr P)``, rad),
    ``bias_err`` (``|b_hat - b|``, rad/s) and ``drift`` (``||R_hat^T R_hat - I||``), from the
    run's [``Estimates``][ambient.estimation.Estimates]."""
    e = estimator.run(sc.data, sc.R0_hat, sc.P0)
    th, nees, sigma = jax.vmap(_errors_at)(e.R_hat, e.P, sc.R)
    return {
        "err": jnp.linalg.norm(th, axis=1),
        "nees": nees,
        "sigma": sigma,
        "bias_err": jnp.linalg.norm(e.b_hat - sc.bias, axis=1),
        "drift": e.drift,
    }


def _scan_errors(estimator: AbstractAttitudeEstimator, sc: Scenario) -> dict[str, jax.Array]:
    """``run_errors`` with the errors taken inside the run's scan, step by step: the batch
    carries five numbers a step instead of the estimates (``R_hat``, ``b_hat``, ``P``: 22),
    so a chunk of 100-s runs writes and re-reads a sixth of the memory. The same operations
    on the same values as ``run_errors`` (tests/test_estimation_study.py compares them)."""
    check_sensor_data(sc.data, estimator.sensors)

    def errors(s, truth):
        R, bias = truth
        th, nees, sigma = _errors_at(s.R, estimator.attitude_covariance(s), R)
        drift = so3.orthogonality_error(s.R)
        return jnp.stack([jnp.linalg.norm(th), nees, sigma, jnp.linalg.norm(s.b - bias), drift])

    R0_hat = jnp.asarray(sc.R0_hat, dtype=jnp.float64)
    e = scan_run(estimator, sc.data, R0_hat, sc.P0, errors, (sc.R, sc.bias)).T
    return dict(zip(("err", "nees", "sigma", "bias_err", "drift"), e, strict=True))


def _summarize(series, dt: float):
    """Per-time sums over a chunk and per-run scalars."""
    err = series["err"]
    k10 = int(round(TRANSIENT / dt))
    above = err > CONVERGED_DEG * DEG
    idx = jnp.arange(err.shape[1])
    last_above = jnp.max(jnp.where(above, idx[None, :], -1), axis=1)
    t_conv = jnp.where(above[:, -1], jnp.inf, (last_above + 1) * dt)
    return {
        "sum_err2": jnp.sum(err**2, axis=0),
        "sum_nees": jnp.sum(series["nees"], axis=0),
        "sum_sigma2": jnp.sum(series["sigma"] ** 2, axis=0),
        "rmse": jnp.sqrt(jnp.mean(err**2, axis=1)),
        "rmse10": jnp.sqrt(jnp.mean(err[:, k10:] ** 2, axis=1)),
        "final": jnp.mean(err[:, -k10:], axis=1),
        "t_conv": t_conv,
        "bias_final": jnp.mean(series["bias_err"][:, -k10:], axis=1),
        "drift_max": jnp.max(series["drift"], axis=1),
        "drift_max10": jnp.max(series["drift"][:, k10:], axis=1),
        "example_err": err[0],
        "example_sigma": series["sigma"][0],
    }


@dataclasses.dataclass
class BatchStats:
    """One estimator on ``n`` runs of one scenario: per-time means (``rms_err``, rad;
    ``mean_nees``; ``rms_sigma``, rad) and per-run arrays (``rmse``, ``rmse10``, ``final``,
    ``t_conv``, ``bias_final``, ``drift_max``, ``drift_max10``), run 0's ``example_err`` and
    ``example_sigma``, and ``us_per_step`` (batched, per run and step)."""

    ts: np.ndarray
    rms_err: np.ndarray
    mean_nees: np.ndarray
    rms_sigma: np.ndarray
    per_run: dict[str, np.ndarray]
    example_err: np.ndarray
    example_sigma: np.ndarray
    us_per_step: float


def run_batch(
    estimator: AbstractAttitudeEstimator,
    make_scenario: Callable[[jax.Array], Scenario],
    n: int,
    *,
    seed: int = 0,
    chunk: int = 100,
) -> BatchStats:
    """``n`` runs of ``make_scenario(key)`` (keys ``split(PRNGKey(seed), n)``), in chunks of
    at most ``chunk`` runs (one compilation). ``us_per_step`` times the chunks after the
    first, NaN when there is one chunk only."""
    n = positive_int("n", n)
    # The largest chunk size <= chunk that divides n: every chunk has one shape.
    chunks = Chunks.dividing(n, chunk, name="chunk")
    keys = jax.random.split(random_key(seed, "seed"), n)

    draw = _drawer(make_scenario)
    parts, ts = [], None
    elapsed, steps = 0.0, 0
    for lo, hi in chunks:
        scs = draw(keys[lo:hi])
        t0 = time.perf_counter()
        out, ts = _one_chunk(estimator, scs)
        parts.append(jax.tree_util.tree_map(np.asarray, out))
        if lo > 0:  # the first chunk pays the compilation
            elapsed += time.perf_counter() - t0
            steps += (hi - lo) * (len(ts) - 1)
    sums = {k: np.asarray(sum(p[k] for p in parts)) for k in _SUMS}
    per_run = {k: np.concatenate([p[k] for p in parts]) for k in _PER_RUN}
    return BatchStats(
        np.asarray(ts),
        np.sqrt(sums["sum_err2"] / n),
        sums["sum_nees"] / n,
        np.sqrt(sums["sum_sigma2"] / n),
        per_run,
        parts[0]["example_err"],
        parts[0]["example_sigma"],
        1e6 * elapsed / steps if steps else float("nan"),
    )


@functools.lru_cache(maxsize=64)
def _drawer(make_scenario):
    # One compiled draw per scenario function, shared by every estimator that runs on it.
    return jax.jit(jax.vmap(make_scenario))


@eqx.filter_jit
def _one_chunk(est, scs):
    # Scenarios come in as data, so one compilation per estimator serves every scenario.
    series = jax.vmap(lambda sc: _scan_errors(est, sc))(scs)
    return _summarize(series, est.sensors.dt), scs.ts[0]


_SUMS = ("sum_err2", "sum_nees", "sum_sigma2")
_PER_RUN = ("rmse", "rmse10", "final", "t_conv", "bias_final", "drift_max", "drift_max10")


def time_single_run(estimator: AbstractAttitudeEstimator, sc: Scenario, repeats: int = 3) -> float:
    """Microseconds per update of one run (one ``lax.scan``), after compilation."""
    estimator.run(sc.data, sc.R0_hat, sc.P0).R_hat.block_until_ready()
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        estimator.run(sc.data, sc.R0_hat, sc.P0).R_hat.block_until_ready()
        best = min(best, time.perf_counter() - t0)
    return 1e6 * best / sc.data.num_steps


def nees_band(n: int, dim: int = 3, level: float = 0.95) -> tuple[float, float]:
    """The ``level`` band of the mean of ``n`` independent ``chi2(dim)`` NEES values."""
    lo, hi = chi2.ppf([(1 - level) / 2, (1 + level) / 2], dim * n) / n
    return float(lo), float(hi)


def _ahrs_available() -> bool:
    import importlib.util

    return importlib.util.find_spec("ahrs") is not None


def _ahrs_one(which: str, sc) -> dict[str, Any]:
    """One run of an ``ahrs`` filter on the NumPy scenario ``sc``: its per-step ``err`` (rad),
    ``nees`` and ``sigma`` (``ahrs_ekf``) or ``bias_err`` (``ahrs_mahony``, rad/s), and the
    ``seconds`` its filter loop took. A module-level function, so worker processes run it."""
    from scipy.spatial.transform import Rotation

    from ..interop.ahrs import ahrs_ekf, ahrs_mahony

    sensors = benchmark_sensors()
    out: dict[str, Any] = {}
    t0 = time.perf_counter()
    if which == "ahrs_mahony":
        R_hat, b_hat = ahrs_mahony(sc.data, sensors, sc.R0_hat, bias=True)
    else:
        R_hat, P = ahrs_ekf(sc.data, sensors, sc.R0_hat, sc.P0, covariance=True)
    out["seconds"] = time.perf_counter() - t0
    th = Rotation.from_matrix(np.einsum("kji,kjl->kil", R_hat, sc.R)).as_rotvec()
    out["err"] = np.linalg.norm(th, axis=1)
    if which == "ahrs_mahony":
        out["bias_err"] = np.linalg.norm(b_hat - sc.bias, axis=1)
    else:
        out["nees"] = np.einsum("ki,ki->k", th, np.linalg.solve(P, th[..., None])[..., 0])
        out["sigma"] = np.sqrt(np.trace(P, axis1=1, axis2=2))
    return out


def _numpy_runs(make_scenario, keys, chunk: int = 50):
    # The runs' scenarios as NumPy, drawn by the batches' own compiled draw (so an ahrs
    # filter sees the data the JAX estimators see), a chunk of keys at a time.
    draw = _drawer(make_scenario)
    for lo, hi in Chunks.at_most(len(keys), chunk):
        scs = jax.tree_util.tree_map(np.asarray, draw(keys[lo:hi]))
        for k in range(len(scs.ts)):
            yield jax.tree_util.tree_map(lambda a, k=k: a[k], scs)


def ahrs_runs(
    which: str, make_scenario, n: int, *, seed: int = 0, workers: int = 1
) -> dict[str, Any]:
    """``n`` runs of an ``ahrs`` filter (``"ahrs_mahony"`` or ``"ahrs_ekf"``) on
    ``make_scenario`` with the study's keys: per-run ``rmse``, ``rmse10``, ``final``, ``t_conv``
    and ``bias_final`` (``ahrs_mahony``'s bias error over the last 10 s, rad/s; NaN for
    ``ahrs_ekf``, which has no bias state), the per-time ``rms_err``, ``us_per_step`` (its
    Python loop, per update) and, for ``ahrs_ekf``, the per-time ``mean_nees`` and
    ``rms_sigma`` from its covariance mapped to the body-frame angle (``None`` for
    ``ahrs_mahony``).

    The filters are Python loops, one sample at a time: ``workers > 1`` runs them in that many
    worker processes (started by ``spawn``, so a calling script needs the usual
    ``if __name__ == "__main__":`` guard), each run whole; ``1`` runs them in this process.
    """
    n = positive_int("n", n)
    workers = positive_int("workers", workers)
    keys = jax.random.split(random_key(seed, "seed"), n)
    run = functools.partial(_ahrs_one, which)
    outs = map_processes(run, _numpy_runs(make_scenario, keys), count=n, workers=workers)
    ekf = which == "ahrs_ekf"

    def stacked(key):  # (n, N+1); NaN where the filter has no such figure
        return np.array([o[key] if key in o else np.full_like(o["err"], np.nan) for o in outs])

    series = {k: stacked(k) for k in ("err", "nees", "sigma", "bias_err", "drift")}
    # The JAX estimators' per-run and per-time figures, by the same definitions.
    st = jax.tree_util.tree_map(np.asarray, _summarize(series, benchmark_sensors().dt))
    steps = series["err"].shape[1] - 1
    return {
        **{k: st[k] for k in ("rmse", "rmse10", "final", "t_conv", "bias_final")},
        "rms_err": np.sqrt(st["sum_err2"] / n),
        "us_per_step": 1e6 * sum(o["seconds"] for o in outs) / (n * steps),
        "mean_nees": st["sum_nees"] / n if ekf else None,
        "rms_sigma": np.sqrt(st["sum_sigma2"] / n) if ekf else None,
    }


@dataclasses.dataclass
class EstimationStudy:
    """What [``estimation_study``][ambient.experiments.estimation_study] measured: ``rows``
    (the CSV's, one dict per estimator), ``summary`` (everything else, JSON-ready),
    ``curves`` (per estimator: ``ts``, ``rms_err``, ``rms_sigma``, ``example_err``,
    ``example_sigma``) and ``notes``."""

    rows: list[dict]
    summary: dict
    curves: dict
    notes: list[str]


def _quantile(x, q: float) -> float:
    # "higher": no interpolation, so a run that never converged (inf) gives inf, not NaN.
    return float(np.percentile(x, q, method="higher"))


def _fmt(v, digits: int = 4) -> str:
    return "" if v is None or not np.isfinite(v) else f"{v:.{digits}g}"


def _rms_deg(x) -> float:
    return float(np.rad2deg(np.sqrt(np.mean(np.asarray(x) ** 2))))


def large_error_label(angle: float | None, noise: bool) -> str:
    """A large-error column's key: ``"30_noise"``, ..., ``"haar_clean"`` (``angle`` None)."""
    return f"{'haar' if angle is None else int(angle)}_{'noise' if noise else 'clean'}"


def convergence(per_run) -> dict[str, float]:
    """A large-error cell from its runs' ``final`` and ``t_conv``: the fraction converged and
    the median and 90th percentile of the convergence time (s, inf: never)."""
    return {
        "converged_fraction": float(np.mean(per_run["final"] < CONVERGED_DEG * DEG)),
        "t_conv_median_s": _quantile(per_run["t_conv"], 50),
        "t_conv_p90_s": _quantile(per_run["t_conv"], 90),
    }


def _large_errors(est, fns, n_large: int, seed: int, chunk: int) -> dict:
    out = {}
    for (angle, noise), fn in fns.items():
        st = run_batch(est, fn, n_large, seed=seed + 2, chunk=min(chunk, n_large))
        out[large_error_label(angle, noise)] = convergence(st.per_run)
    return out


def _estimator_entry(name, est, est_b, fns, sizes, seed: int, chunk: int, single, band):
    """One estimator's CSV row, summary entry and curves."""
    n, n_bias, n_large = sizes
    bench = run_batch(est, fns["bench"], n, seed=seed, chunk=chunk)
    bias = run_batch(est_b, fns["bias"], n_bias, seed=seed + 1, chunk=chunk)
    large = _large_errors(est, fns["large"], n_large, seed, chunk)
    k10 = int(round(TRANSIENT / est.sensors.dt))
    has_cov = bool(np.all(np.isfinite(bench.mean_nees)))
    nees = bench.mean_nees[k10:]
    row = {
        "estimator": name,
        "rmse_deg": _rms_deg(bench.per_run["rmse"]),
        "rmse_after_10s_deg": _rms_deg(bench.per_run["rmse10"]),
        "nees_mean": float(np.mean(nees)) if has_cov else None,
        "converged_from_179_deg": large["179_noise"]["converged_fraction"],
        "us_per_update": time_single_run(est, single),
    }
    entry = {
        "us_per_update_batched": bench.us_per_step,
        "nees_fraction_of_times_in_band_after_10s": (
            float(np.mean((nees > band[0]) & (nees < band[1]))) if has_cov else None
        ),
        "drift_max": float(np.max(bench.per_run["drift_max"])),
        "drift_max_after_10s": float(np.max(bench.per_run["drift_max10"])),
        "bias_scenario_rmse_after_10s_deg": _rms_deg(bias.per_run["rmse10"]),
        "bias_error_last_10s_deg_s": float(np.rad2deg(np.mean(bias.per_run["bias_final"]))),
        "large_errors": large,
    }
    curve = {
        "ts": bench.ts,
        "rms_err": bench.rms_err,
        "rms_sigma": bench.rms_sigma if has_cov else None,
        "example_err": bench.example_err,
        "example_sigma": bench.example_sigma if has_cov else None,
    }
    return row, entry, curve


def _ahrs_single_us(name: str, make_scenario, seed: int) -> float:
    """Microseconds per update of one ``ahrs`` run in this process (the seed's first run)."""
    sc = next(_numpy_runs(make_scenario, jax.random.split(random_key(seed, "seed"), 1)))
    return 1e6 * _ahrs_one(name, sc)["seconds"] / (len(sc.ts) - 1)


def _ahrs_entry(name, fns, n_ahrs: int, seed: int, ts, workers: int = 1):
    """An ``ahrs`` filter's CSV row, summary entry and curves: the benchmark, the bias scenario
    and 179 degrees with noise, ``n_ahrs`` runs each, on the keys the JAX estimators use."""
    b = ahrs_runs(name, fns["bench"], n_ahrs, seed=seed, workers=workers)
    c = ahrs_runs(name, fns["large"][179.0, True], n_ahrs, seed=seed + 2, workers=workers)
    bias = ahrs_runs(name, fns["bias"], n_ahrs, seed=seed + 1, workers=workers)
    k10 = int(round(TRANSIENT / float(ts[1] - ts[0])))
    nees = None if b["mean_nees"] is None else b["mean_nees"][k10:]
    band = nees_band(n_ahrs)
    row = {
        "estimator": name,
        "rmse_deg": _rms_deg(b["rmse"]),
        "rmse_after_10s_deg": _rms_deg(b["rmse10"]),
        "nees_mean": None if nees is None else float(np.mean(nees)),
        "converged_from_179_deg": float(np.mean(c["final"] < CONVERGED_DEG * DEG)),
        "us_per_update": _ahrs_single_us(name, fns["bench"], seed),
    }
    has_bias = bool(np.all(np.isfinite(bias["bias_final"])))
    entry: dict[str, Any] = {
        "n": n_ahrs,
        # its loop's time per update over the benchmark runs, in the worker processes
        "us_per_update_in_runs": b["us_per_step"],
        "t_conv_179_median_s": _quantile(c["t_conv"], 50),
        "t_conv_179_p90_s": _quantile(c["t_conv"], 90),
        "bias_scenario_rmse_after_10s_deg": _rms_deg(bias["rmse10"]),
        # None for a filter without a bias state (ahrs's EKF)
        "bias_error_last_10s_deg_s": (
            float(np.rad2deg(np.mean(bias["bias_final"]))) if has_bias else None
        ),
    }
    if nees is not None:
        entry["nees_band_95"] = band
        entry["nees_fraction_of_times_in_band_after_10s"] = float(
            np.mean((nees > band[0]) & (nees < band[1]))
        )
    return row, entry, {"ts": ts, "rms_err": b["rms_err"], "rms_sigma": b["rms_sigma"]}


def estimation_study(
    n: int = 1000,
    *,
    seed: int = 0,
    n_large: int | None = None,
    n_bias: int | None = None,
    n_ahrs: int | None = None,
    duration: float = 100.0,
    chunk: int = 100,
    include_ahrs: bool | None = None,
    ahrs_workers: int = 1,
) -> EstimationStudy:
    """Run the study: ``n`` benchmark runs and ``n_bias`` (default ``n``) bias runs per
    estimator, ``n_large`` (default ``n``) runs from each large initial error (30, 90, 179
    degrees, Haar) with and without noise, and, when the package is installed
    (``include_ahrs=None``: when importable), ``n_ahrs`` (default ``n``) runs of each ``ahrs``
    filter on the benchmark, the bias scenario and 179 degrees with noise. The ``ahrs`` filters
    are Python loops (about 1.2 and 1.6 s per 100-s run), and at ``n = 1000`` they take most of
    the study's time; ``ahrs_workers`` processes share them
    (``ambient reproduce estimation`` uses one per core; a calling script needs the usual
    ``if __name__ == "__main__":`` guard for more than one).
    """
    sizes = (n, n if n_bias is None else n_bias, n if n_large is None else n_large)
    n_ahrs = n if n_ahrs is None else positive_int("n_ahrs", n_ahrs)
    include_ahrs = _ahrs_available() if include_ahrs is None else include_ahrs
    plain, biased = estimators(), estimators(estimate_bias=True)
    band = nees_band(n)
    summary: dict[str, Any] = {"n": n, "n_bias": sizes[1], "n_large": sizes[2], "seed": seed}
    summary.update(nees_band_95=band, converged_deg=CONVERGED_DEG)
    single = benchmark(random_key(seed, "seed"), duration=duration)
    fns = {
        "bench": functools.partial(benchmark, duration=duration),
        "bias": functools.partial(bias_scenario, duration=duration),
        "large": {
            (a, z): functools.partial(
                large_error_scenario, angle_deg=a, noise=z, duration=duration
            )
            for a in LARGE_ERRORS
            for z in (True, False)
        },
    }
    rows: list[dict] = []
    curves: dict[str, dict[str, Any]] = {}
    for name in ESTIMATORS:
        row, summary[name], curves[name] = _estimator_entry(
            name, plain[name], biased[name], fns, sizes, seed, chunk, single, band
        )
        rows.append(row)
    if include_ahrs:
        for name in AHRS_ESTIMATORS:
            row, summary[name], curves[name] = _ahrs_entry(
                name, fns, n_ahrs, seed, single.ts, ahrs_workers
            )
            rows.append(row)
        notes = [f"ahrs_mahony and ahrs_ekf: {n_ahrs} runs each (Python loops), as shipped."]
    else:
        notes = ["ahrs_mahony and ahrs_ekf skipped: the ahrs package is not installed."]
    summary["notes"] = notes
    return EstimationStudy(rows, summary, curves, notes)


def write_csv(study: EstimationStudy, path) -> Path:
    """The study's table with the header ``CSV_HEADER``; an empty field where a column does not
    apply."""
    path = Path(path)
    lines = [CSV_HEADER]
    for r in study.rows:
        lines.append(
            ",".join(
                [
                    r["estimator"],
                    _fmt(r["rmse_deg"]),
                    _fmt(r["rmse_after_10s_deg"]),
                    _fmt(r["nees_mean"]),
                    _fmt(r["converged_from_179_deg"]),
                    _fmt(r["us_per_update"], 3),
                ]
            )
        )
    with writing(path, "CSV file"):
        path.write_text("\n".join(lines) + "\n")
    return path


def plot_estimation(study: EstimationStudy):
    """Attitude error against time per estimator: the RMS over the runs, one run, and for the
    filters the RMS of their own ``3 sqrt(tr P)``. **Returns:** the ``Figure``."""
    import matplotlib.pyplot as plt

    names = list(study.curves)
    cols = 2
    rows = (len(names) + 1) // cols
    fig, axes = plt.subplots(rows, cols, sharex=True, sharey=True, figsize=(10, 2.6 * rows + 0.6))
    axes = np.atleast_1d(axes).ravel()
    for ax, name in zip(axes, names, strict=False):
        c = study.curves[name]
        ts = np.asarray(c["ts"])
        if c.get("example_err") is not None:
            ax.semilogy(ts, np.rad2deg(c["example_err"]), color="0.6", lw=0.6, label="one run")
        ax.semilogy(ts, np.rad2deg(c["rms_err"]), color="tab:blue", label="RMS over runs")
        if c.get("rms_sigma") is not None:
            ax.semilogy(
                ts, 3 * np.rad2deg(c["rms_sigma"]), "--", color="tab:red", label=r"$3\sigma$ (RMS)"
            )
            if c.get("example_sigma") is not None:
                ax.fill_between(
                    ts, 1e-3, 3 * np.rad2deg(c["example_sigma"]), color="tab:red", alpha=0.1
                )
        ax.set_title(name)
        ax.set_ylim(1e-1, 200)
        ax.grid(True, which="both", alpha=0.3)
    for ax in axes[len(names) :]:
        ax.set_visible(False)
    axes[0].legend(fontsize=8)
    for ax in axes[-cols:]:
        ax.set_xlabel("time $t$ [s]")
    for ax in axes[::cols]:
        ax.set_ylabel("attitude error [deg]")
    fig.suptitle(f"UKF-M attitude benchmark, {study.summary['n']} runs per estimator")
    fig.tight_layout()
    return fig
