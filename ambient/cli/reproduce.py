"""``ambient reproduce``: the paper's figures (and the drift comparison) as PNG and CSV files;
``quadrotor`` and ``quadrotor-montecarlo`` compare Lee's controller with the ambient designs.

The experiments themselves are [``ambient.experiments``][]: the ``*_setup`` functions,
``run_case`` and ``monte_carlo_comparison``; this module writes their files.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from .._errors import ArgumentError, UnknownKeyError
from .._files import make_directory, writing
from .._simulation.simulate import simulate
from .._simulation.trajectory import Trajectory
from .._validate import positive_int, random_key
from ..experiments.paper import (
    DRIFT_DT,
    DRIFT_TS,
    METRIC_LABELS,
    run_drift,
    stabilization_setup,
    tracking_setup,
)
from ..experiments.plots import (
    plot_drift_comparison,
    plot_quadrotor_case,
    plot_quadrotor_monte_carlo,
)
from .choices import EXPERIMENTS, OPTIONS

CSV_COLUMNS = ("err_R", "err_Omega", "drift")


def _run(setup) -> Trajectory:
    system, controller, x0, ts = setup()
    return simulate(system, controller, x0, ts)


def check_options(which: str, *, n: int | None = None, seed: int | None = None) -> None:
    """Raise unless experiment ``which`` takes each option given (not ``None``; see
    ``OPTIONS``), ``n`` is a positive count and ``seed`` an int seed.

    **Raises:** [``ArgumentError``][ambient.ArgumentError] naming the option and the
    experiments that take it; [``ArgumentTypeError``][ambient.ArgumentTypeError]."""
    for name, value in (("n", n), ("seed", seed)):
        if value is not None and name not in OPTIONS.get(which, ()):
            takers = ", ".join(k for k, v in OPTIONS.items() if name in v)
            raise ArgumentError(
                f"experiment {which!r} takes no --{name} (it would be ignored); drop it, or "
                f"run one of the experiments that take it: {takers}."
            )
    if n is not None:
        positive_int("--n", n)
    if seed is not None:
        random_key(seed, "--seed")


def reproduce(
    which: str, out: str | Path, *, n: int | None = None, seed: int | None = None
) -> list[Path]:
    """Run one experiment (``"stabilization"``, ``"tracking"`` or ``"drift"``) and write
        ``out/<which>.png`` and ``out/<which>.csv``; ``"quadrotor"`` and
        ``"quadrotor-montecarlo"`` write the files listed in ``reproduce_quadrotor`` and
        ``reproduce_quadrotor_monte_carlo`` (``n``, default 500, and ``seed`` are the latter's);
        ``"estimation"`` writes those of ``reproduce_estimation`` (``n`` runs per estimator and
        scenario, default 1000); ``"output-feedback"`` writes ``output_feedback.png`` and
        ``output_feedback.csv`` ([``run_output_feedback``][ambient.experiments.run_output_feedback],
        ``n`` default 1000, and ``seed``), with the quadrotor rows and
        ``output_feedback_quadrotor.csv``
        ([``run_quadrotor_output_feedback``][ambient.experiments.run_quadrotor_output_feedback],
        ``min(n, 200)`` noise seeds); ``"rotorpy"`` writes ``rotorpy.csv`` and ``rotorpy.png``
    (``reproduce_rotorpy``). Returns the paths written. ``n`` and ``seed`` (default 0) are
    refused for the experiments that do not take them (``check_options``)."""
    from .. import plot

    if which not in EXPERIMENTS:
        raise UnknownKeyError(
            f"Unknown experiment {which!r}; choose from {', '.join(EXPERIMENTS)}."
        )
    check_options(which, n=n, seed=seed)
    seed = 0 if seed is None else seed
    out = make_directory(out)
    if which == "quadrotor":
        return reproduce_quadrotor(out)
    if which == "quadrotor-montecarlo":
        return reproduce_quadrotor_monte_carlo(out, n=500 if n is None else n, seed=seed)
    if which == "estimation":
        workers = os.cpu_count() or 1  # the ahrs filters' Python loops, one process per core
        return reproduce_estimation(
            out, n=1000 if n is None else n, seed=seed, ahrs_workers=workers
        )
    if which == "rotorpy":
        return reproduce_rotorpy(out)
    if which == "output-feedback":
        import dataclasses

        from ..experiments.output_feedback import (
            QUAD_N,
            run_output_feedback,
            run_quadrotor_output_feedback,
            write_output_feedback,
        )

        study = run_output_feedback(n=1000 if n is None else n, seed=seed)
        quad_n = QUAD_N if n is None else min(n, QUAD_N)
        quad = run_quadrotor_output_feedback(n=quad_n, seed=seed)
        return write_output_feedback(dataclasses.replace(study, quadrotor=quad), out)
    png, csv = out / f"{which}.png", out / f"{which}.csv"
    if which == "drift":
        runs = run_drift()
        fig = plot_drift_comparison(runs, dt=DRIFT_DT)
        data = np.column_stack([DRIFT_TS, runs[1.0].metrics["drift"], runs[0.0].metrics["drift"]])
        with writing(csv, "CSV file"):
            np.savetxt(
                csv, data, delimiter=",", header="t,drift_ke1,drift_ke0", comments="", fmt="%.17g"
            )
    else:
        setup = stabilization_setup if which == "stabilization" else tracking_setup
        traj = _run(setup)
        traj.to_csv(csv, CSV_COLUMNS)
        title = (
            "Fig. 1: PD stabilization of $R_0 = \\mathrm{diag}(-1,-1,1)$\n"
            "$K_P = 4I$, $K_D = 2I$, $k_e = 1$"
            if which == "stabilization"
            else "Fig. 2: tracking the paper's reference, law (delta:u:kpd:Omega0)\n"
            "$k_P = 4$, $K_D = 2I$, $\\epsilon = 1$, $k_e = 1$"
        )
        fig = plot.plot_trajectory(traj, ("err_R", "err_Omega"), labels=METRIC_LABELS, title=title)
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
    thrust, the settle time (``|e_x| < 2 cm`` from then on), notes). Each CSV has the header ``QUADROTOR_HEADER`` and a row for each
    ``t = 0, 0.01, ..., 10``.
    """
    from .. import plot
    from ..experiments.lee_cases import LEE_TS, ambient_controller, case_reference, run_case
    from ..experiments.montecarlo import F_MAX
    from ..quadrotor.design import hover_linearization
    from ..quadrotor.model import Quadrotor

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
    from ..experiments.montecarlo import (
        CONTROLLER_LABELS,
        markdown_table,
        monte_carlo_comparison,
        paired_table,
        tilt_table,
    )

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
    from ..experiments.montecarlo import ATTITUDE, PEAK_ROTOR, tilt_and_yaw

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
    from ..experiments.estimation import estimation_study, plot_estimation, write_csv

    study = estimation_study(n, seed=seed, **kw)
    for note in study.notes:
        print(note)
    png, csv, js = out / "estimation.png", out / "estimation.csv", out / "estimation_summary.json"
    write_csv(study, csv)
    with writing(js, "summary"):
        js.write_text(json.dumps(_finite(study.summary), indent=2) + "\n")
    plot.save(plot_estimation(study), png)
    return [png, csv, js]


# -- rotorpy ----------------------------------------------------------------------------------
def reproduce_rotorpy(out: Path, **kw) -> list[Path]:
    """``rotorpy``'s Crazyflie and Hummingbird on its circle, Lissajous curve and minimum-snap
    path, with and without its wind, flown by ``rotorpy``'s ``SE3Control`` and the ambient
    designs ([``run_rotorpy_comparison``][ambient.experiments.run_rotorpy_comparison], ``kw``
    are its options): writes ``rotorpy.csv`` (header ``CSV_HEADER`` of
    ``ambient.experiments.rotorpy``, one row per flight) and ``rotorpy.png``. Needs the
    ``rotorpy`` extra."""
    from .. import plot
    from ..experiments.plots import plot_rotorpy_comparison
    from ..experiments.rotorpy import run_rotorpy_comparison, write_rotorpy_csv
    from ..interop.rotorpy import require_rotorpy

    require_rotorpy()
    rows = run_rotorpy_comparison(**kw)
    csv = write_rotorpy_csv(rows, out / "rotorpy.csv")
    png = out / "rotorpy.png"
    plot.save(plot_rotorpy_comparison(rows), png)
    return [csv, png]
