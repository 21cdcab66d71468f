"""What each experiment of ``ambient reproduce`` computes and the files it writes (moved here
from the command line, which loops over [``EXPERIMENTS``][ambient.experiments.EXPERIMENTS]).

Each ``reproduce_*`` takes an existing output folder (the registry's ``Experiment.run`` makes
it) and returns the paths it wrote, in the order the command line prints them.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np

from .._files import writing
from .._simulation.simulate import simulate
from ..quadrotor._design import hover_linearization
from ..quadrotor._model import Quadrotor
from .estimation import estimation_study, plot_estimation, write_csv
from .lee_cases import LEE_TS, ambient_controller, case_reference, run_case
from .montecarlo import (
    ATTITUDE,
    CONTROLLER_LABELS,
    F_MAX,
    PEAK_ROTOR,
    markdown_table,
    monte_carlo_comparison,
    paired_table,
    tilt_and_yaw,
    tilt_table,
)
from .output_feedback import (
    QUAD_N,
    run_output_feedback,
    run_quadrotor_output_feedback,
    write_output_feedback,
)
from .paper import (
    DRIFT_DT,
    DRIFT_TS,
    METRIC_LABELS,
    run_drift,
    stabilization_setup,
    tracking_setup,
)
from .plots import (
    plot_drift_comparison,
    plot_quadrotor_case,
    plot_quadrotor_monte_carlo,
    plot_rotorpy_comparison,
)
from .rotorpy import run_rotorpy_comparison, write_rotorpy_csv

# -- the paper (rigid body) -------------------------------------------------------------------
#: The columns of the paper figures' CSV files, after ``t``.
CSV_COLUMNS = ("err_R", "err_Omega", "drift")
STABILIZATION_TITLE = (
    "Fig. 1: PD stabilization of $R_0 = \\mathrm{diag}(-1,-1,1)$\n"
    "$K_P = 4I$, $K_D = 2I$, $k_e = 1$"
)
TRACKING_TITLE = (
    "Fig. 2: tracking the paper's reference, law (delta:u:kpd:Omega0)\n"
    "$k_P = 4$, $K_D = 2I$, $\\epsilon = 1$, $k_e = 1$"
)


def _paper_figure(out: Path, name: str, setup, title: str) -> list[Path]:
    from .. import plot

    png, csv = out / f"{name}.png", out / f"{name}.csv"
    system, controller, x0, ts = setup()
    traj = simulate(system, controller, x0, ts)
    traj.to_csv(csv, CSV_COLUMNS)
    fig = plot.plot_trajectory(traj, ("err_R", "err_Omega"), labels=METRIC_LABELS, title=title)
    plot.save(fig, png)
    return [png, csv]


def reproduce_stabilization(out: Path) -> list[Path]:
    """Fig. 1 (``stabilization_setup``): writes ``stabilization.png`` and ``stabilization.csv``
    (header ``t,err_R,err_Omega,drift``, a row for each ``t = 0, 0.01, ..., 10``)."""
    return _paper_figure(out, "stabilization", stabilization_setup, STABILIZATION_TITLE)


def reproduce_tracking(out: Path) -> list[Path]:
    """Fig. 2 (``tracking_setup``): writes ``tracking.png`` and ``tracking.csv`` (as
    ``reproduce_stabilization``)."""
    return _paper_figure(out, "tracking", tracking_setup, TRACKING_TITLE)


def reproduce_drift(out: Path) -> list[Path]:
    """The drift comparison (``run_drift``): writes ``drift.png`` and ``drift.csv`` (header
    ``t,drift_ke1,drift_ke0``, a row for each time of ``DRIFT_TS``)."""
    from .. import plot

    png, csv = out / "drift.png", out / "drift.csv"
    runs = run_drift()
    fig = plot_drift_comparison(runs, dt=DRIFT_DT)
    data = np.column_stack([DRIFT_TS, runs[1.0].metrics["drift"], runs[0.0].metrics["drift"]])
    with writing(csv, "CSV file"):
        np.savetxt(
            csv, data, delimiter=",", header="t,drift_ke1,drift_ke0", comments="", fmt="%.17g"
        )
    plot.save(fig, png)
    return [png, csv]


# -- quadrotor --------------------------------------------------------------------------------
QUADROTOR_HEADER = "t,lee_err_x,lee_err_R,lee_thrust,ambient_err_x,ambient_err_R,ambient_thrust"


def _at(ts, y, t) -> float:
    return float(np.asarray(y)[int(np.argmin(np.abs(np.asarray(ts) - t)))])


def _settle_time(ts, err, tol: float) -> float | None:
    # The first save time after which |e_x| < tol holds to the end (None: never).
    bad = np.nonzero(~(np.asarray(err) < tol))[0]
    if bad.size == 0:
        return float(ts[0])
    return float(ts[bad[-1] + 1]) if bad[-1] + 1 < len(ts) else None


def _case_summary(c, residual: float) -> dict:
    def run(r):
        return {
            "label": r.label,
            "status": r.trajectory.status,
            "err_x_t5": _at(c.ts, r.err_x, 5.0),
            "err_x_t10": _at(c.ts, r.err_x, 10.0),
            "err_R_t10": _at(c.ts, r.err_R, 10.0),
            "thrust_t0": float(r.thrust[0]),
            "thrust_max": float(np.nanmax(r.thrust)),
            "settle_time_2cm": _settle_time(c.ts, r.err_x, 0.02),
            "rotor_max_commanded": float(np.nanmax(r.rotors_commanded)),
            "rotor_min_commanded": float(np.nanmin(r.rotors_commanded)),
            "max_drift": float(np.nanmax(r.trajectory.metrics["drift"])),
        }

    return {
        "case": c.case,
        "f_max": c.f_max,
        "reference_residual": residual,
        "lee": run(c.lee),
        "ambient": run(c.ambient),
        "notes": list(c.notes),
    }


def reproduce_quadrotor(out: Path, *, rotor_limits: bool = True) -> list[Path]:
    """Lee 2010's two cases, Lee's controller against the ambient design (TV-LQR along the
    flat reference for case 1, LQR at hover for case 2), without and with rotor limits.

    Writes ``quadrotor_case{1,2}.png|csv`` (no limits, as in Lee 2010),
    ``quadrotor_case{1,2}_rotor_limits.png|csv`` (rotors clipped to ``[0, f_max]``,
    thrust-to-weight 2; skipped with ``rotor_limits=False``) and ``quadrotor_summary.json``
    (the hover linearization's controllable dimension and uncontrollable modes; per case the
    reference residual, errors at ``t = 5`` and ``10``, initial and peak thrust, peak rotor
    thrust, the settle time (``|e_x| < 2 cm`` from then on), notes). Each CSV has the header
    ``QUADROTOR_HEADER`` and a row for each ``t = 0, 0.01, ..., 10``.
    """
    from .. import plot

    paths: list[Path] = []
    summary = []
    model = Quadrotor()
    residuals, designs = {}, {}
    for case in (1, 2):  # linearize_along raises if the residual exceeds 1e-10
        lin = case_reference(case, model).linearize(model, LEE_TS, tol=1e-10)
        residuals[case] = float(np.max(lin.residuals(LEE_TS)["dynamics"]))
        designs[case] = ambient_controller(case)  # the same design flies with and without limits
    runs = ((None, ""), (F_MAX, "_rotor_limits")) if rotor_limits else ((None, ""),)
    for f_max, suffix in runs:
        for case in (1, 2):
            residual = residuals[case]
            c = run_case(case, f_max=f_max, ambient=designs[case])
            for note in c.notes if not suffix else ():
                print(note)
            header, data = c.csv_columns()
            csv = out / f"quadrotor_case{case}{suffix}.csv"
            with writing(csv, "CSV file"):
                np.savetxt(
                    csv, data, delimiter=",", header=",".join(header), comments="", fmt="%.17g"
                )
            limits = (
                f", rotors limited to [0, {f_max:.3g}] N (thrust-to-weight 2)"
                if f_max is not None
                else ", no rotor limits"
            )
            what = (
                "case 1: tracking a helix-like path, Lee vs ambient TV-LQR"
                if case == 1
                else "case 2: recovery from 178 deg (nearest rotation to Lee's R(0)), Lee vs "
                "ambient LQR at hover"
            )
            fig = plot_quadrotor_case(c, title=f"Lee 2010 {what}{limits}")
            png = out / f"quadrotor_case{case}{suffix}.png"
            plot.save(fig, png)
            paths += [png, csv]
            summary.append(_case_summary(c, residual))
    hover = hover_linearization(model)
    report = {
        # LQR accepts the stabilizable but uncontrollable ambient pair; this is its report.
        "hover_linearization": {
            "state_dim": hover.state_dim,
            "input_dim": hover.input_dim,
            "controllable_dimension": hover.controllability_rank(),
            "uncontrollable_modes": [float(v.real) for v in hover.uncontrollable_modes()],
            "k_e": float(model.k_e),
        },
        "cases": summary,
    }
    path = out / "quadrotor_summary.json"
    with writing(path, "summary"):
        path.write_text(json.dumps(report, indent=2, allow_nan=True))
    return paths + [path]


def reproduce_quadrotor_monte_carlo(out: Path, *, n: int = 500, seed: int = 0) -> list[Path]:
    """The Monte-Carlo comparison ([``ambient.experiments.monte_carlo_comparison``][]) with
    ``n`` trajectories per controller and scenario: writes ``quadrotor_montecarlo.md`` (the
    table, the paired comparison with Lee's controller and the recovered fraction by tilt),
    ``.json`` (rows, fractions by tilt and yaw, paired tests, settings), ``.npz`` (per
    trajectory: initial angle, tilt and yaw, final and RK4 status, whether RK4's failure was
    an artefact, recovery time, final ``err_x`` and drift, peak rotor thrust) and ``.png``."""
    from .. import plot

    mc = monte_carlo_comparison(n, seed=seed, progress=None)
    table = "\n\n".join([markdown_table(mc), paired_table(mc), tilt_table(mc)])
    md = out / "quadrotor_montecarlo.md"
    with writing(md, "table"):
        md.write_text(table + "\n")
    print(table)
    js = out / "quadrotor_montecarlo.json"
    with writing(js, "summary"):
        js.write_text(_monte_carlo_json(mc))
    per_run = _monte_carlo_per_run(mc)
    npz = out / "quadrotor_montecarlo.npz"
    with writing(npz, "per-run file"):
        np.savez_compressed(npz, allow_pickle=False, **per_run)
    fig = plot_quadrotor_monte_carlo(
        mc,
        labels=CONTROLLER_LABELS,
        title=f"Quadrotor at hover from uniform attitudes, N = {mc.n} per cell (RK4, dt = "
        f"{mc.settings['dt']:g})",
    )
    png = out / "quadrotor_montecarlo.png"
    plot.save(fig, png)
    return [md, js, npz, png]


def _monte_carlo_json(mc) -> str:
    cells = list(mc.results)
    names = list(dict.fromkeys(c for _, c in cells))
    return json.dumps(
        {
            "n": mc.n,
            "seed": mc.seed,
            "settings": mc.settings,
            "rows": [r.to_dict() for r in mc.rows],
            "by_tilt": {f"{s}/{c}": mc.by_tilt(s, c).tolist() for s, c in cells},
            "by_yaw": {f"{s}/{c}": mc.by_yaw(s, c).tolist() for s, c in cells},
            "paired_against_lee": {
                f"{s}/{c}": mc.paired(s, "lee", c)
                for s, c in cells
                if c != "lee" and "lee" in names
            },
        },
        indent=2,
    )


def _monte_carlo_per_run(mc) -> dict[str, Any]:
    per_run: dict[str, Any] = {}
    for (scenario, name), res in mc.results.items():
        key, o = f"{scenario}/{name}", mc.outcomes[(scenario, name)]
        tilt, yaw = tilt_and_yaw(res.x0)
        per_run[f"{key}/initial_angle"] = res.initial_distances[ATTITUDE]
        per_run[f"{key}/initial_tilt_deg"] = tilt
        per_run[f"{key}/initial_abs_yaw_deg"] = yaw
        per_run[f"{key}/status"] = o.status
        per_run[f"{key}/rk4_status"] = res.status
        per_run[f"{key}/rk4_artefact"] = o.artefact
        per_run[f"{key}/t_recovered"] = o.t_recovered
        per_run[f"{key}/final_err_x"] = o.final_err_x
        per_run[f"{key}/final_drift"] = res.final_metrics["drift"]
        per_run[f"{key}/peak_rotor"] = res.peak_input_metrics[PEAK_ROTOR]
    return per_run


# -- attitude estimation ----------------------------------------------------------------------
def _finite(v):
    """JSON-ready: NumPy scalars to floats, and NaN or infinity (never converged, not
    measured) to null."""
    if isinstance(v, dict):
        return {k: _finite(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_finite(x) for x in v]
    if isinstance(v, float | np.floating):
        return float(v) if np.isfinite(v) else None
    return v


def reproduce_estimation(out: Path, *, n: int = 1000, seed: int = 0, **kw) -> list[Path]:
    """The estimation study (``ambient.experiments.estimation_study``, ``kw`` are its
    options): ``estimation.png`` (attitude error against time per estimator, 3-sigma for the
    filters), ``estimation.csv`` (header ``CSV_HEADER`` of ``ambient.experiments.estimation``,
    one row per estimator) and ``estimation_summary.json`` (NEES band, batched timings, drift,
    bias errors, convergence from 30/90/179 degrees and Haar, with and without noise; null
    where a run never converged or a number was not measured)."""
    from .. import plot

    study = estimation_study(n, seed=seed, **kw)
    for note in study.notes:
        print(note)
    png, csv, js = out / "estimation.png", out / "estimation.csv", out / "estimation_summary.json"
    write_csv(study, csv)
    with writing(js, "summary"):
        js.write_text(json.dumps(_finite(study.summary), indent=2) + "\n")
    plot.save(plot_estimation(study), png)
    return [png, csv, js]


# -- output feedback --------------------------------------------------------------------------
def reproduce_output_feedback(out: Path, *, n: int = 1000, seed: int = 0) -> list[Path]:
    """The output-feedback study,
    [``run_output_feedback``][ambient.experiments.run_output_feedback] from ``n`` random
    attitudes, with its quadrotor rows
    ([``run_quadrotor_output_feedback``][ambient.experiments.run_quadrotor_output_feedback],
    ``min(n, QUAD_N)`` noise seeds): writes the files of
    [``write_output_feedback``][ambient.experiments.write_output_feedback]."""
    study = run_output_feedback(n=n, seed=seed)
    quad = run_quadrotor_output_feedback(n=min(n, QUAD_N), seed=seed)
    return write_output_feedback(dataclasses.replace(study, quadrotor=quad), out)


# -- rotorpy ----------------------------------------------------------------------------------
def reproduce_rotorpy(out: Path, **kw) -> list[Path]:
    """``rotorpy``'s Crazyflie and Hummingbird on its circle, Lissajous curve and minimum-snap
    path, with and without its wind, flown by ``rotorpy``'s ``SE3Control`` and the ambient
    designs ([``run_rotorpy_comparison``][ambient.experiments.run_rotorpy_comparison], ``kw``
    are its options): writes ``rotorpy.csv`` (header ``CSV_HEADER`` of
    ``ambient.experiments.rotorpy``, one row per flight) and ``rotorpy.png``. Needs the
    ``rotorpy`` extra."""
    from .. import plot
    from ..interop.rotorpy import require_rotorpy

    require_rotorpy()
    rows = run_rotorpy_comparison(**kw)
    csv = write_rotorpy_csv(rows, out / "rotorpy.csv")
    png = out / "rotorpy.png"
    plot.save(plot_rotorpy_comparison(rows), png)
    return [csv, png]
