"""The output-feedback study (issue 19) end to end on a few rows: the Fig. 1 set-up converges
with the benchmark noise on both ambient estimators, and the CSV has one row per loop."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from ambient.experiments import run_output_feedback, write_output_feedback
from ambient.experiments.output_feedback import CSV_HEADER, LOOPS, THRESHOLD_DEG

# Slow set (CI runs it too): the study end to end.
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def study():
    return run_output_feedback(n=3, seed=0)


def test_fig1_converges_with_benchmark_noise(study):
    rows = {r["estimator"]: r for r in study.rows()}
    for name in ("ambient_ekf", "ambient_observer"):
        assert np.isfinite(rows[name]["fig1_t_converged"]), rows[name]
        assert rows[name]["fig1_final_error_deg"] < THRESHOLD_DEG
    # full state ends far below the estimated loops' noise floor
    assert rows["none"]["fig1_final_error_deg"] < 0.1
    assert rows["ambient_ekf"]["fig1_final_error_deg"] > rows["none"]["fig1_final_error_deg"]


def test_csv_has_one_row_per_loop(study, tmp_path):
    paths = write_output_feedback(study, tmp_path)
    assert {p.name for p in paths} == {"output_feedback.png", "output_feedback.csv"}
    with open(tmp_path / "output_feedback.csv") as f:
        lines = f.read().splitlines()
    assert lines[0] == CSV_HEADER
    rows = list(csv.DictReader(lines))
    assert len(rows) == len(LOOPS)
    for r in rows:
        assert int(r["n"]) == 3
        assert float(r["ci_low"]) <= float(r["converged_fraction"]) <= float(r["ci_high"])


def test_joint_tuning_study_tunes_on_training_runs_and_compares_on_held_out_ones():
    import ambient
    from ambient import estimation as est
    from ambient.experiments import attitude_scenarios as scenarios
    from ambient.experiments import joint_tuning_study, stabilization_setup
    from ambient.experiments.output_feedback import HELD_OUT, OF_DT, OF_TS
    from ambient.rigid_body import sample_states

    s = joint_tuning_study(2, 3, seed=0, steps=2)
    losses = s.tuning.losses
    assert losses.shape == (3,) and np.all(np.isfinite(losses))
    assert losses[s.tuning.best_step] < losses[0]
    # The held-out rows are other attitudes than the training ones, and each row re-runs alone
    # (simulate, one trajectory, the held-out noise key) to the batch's result.
    held = sample_states(HELD_OUT, 3)
    np.testing.assert_array_equal(s.untuned.x0, held)
    assert not np.allclose(held[:2], sample_states(0, 2))
    system, pd, _, _ = stabilization_setup()
    sensors = scenarios.benchmark_sensors()
    loop = est.OutputFeedback(
        system, pd, est.AmbientObserver.from_design(sensors), sensors, key=HELD_OUT
    )
    row = 1
    one = ambient.simulate(system, loop, held[row], OF_TS, solver=ambient.RK4(), dt=OF_DT)
    final = float(one.metrics["err_R"][-1])
    assert s.untuned.final_metrics["err_R"][row] == pytest.approx(final, rel=1e-9, abs=1e-12)
    rows = s.rows()
    assert [r["gains"] for r in rows] == ["untuned", "tuned"] and rows[0]["n"] == 3
    assert s.cost_tuned != s.cost_untuned


def test_quadrotor_rows_keep_the_header_and_rerun_alone(study, tmp_path):
    import dataclasses

    import ambient
    from ambient.experiments import quadrotor_output_feedback_setup, run_quadrotor_output_feedback
    from ambient.experiments.output_feedback import QUAD_CSV_HEADER, QUAD_DT, QUAD_TS

    quad = run_quadrotor_output_feedback(n=2, seed=5, loops=((1, "lee", "lee"),))
    write_output_feedback(dataclasses.replace(study, quadrotor=quad), tmp_path)
    with open(tmp_path / "output_feedback.csv") as f:
        lines = f.read().splitlines()
    assert lines[0] == CSV_HEADER
    rows = list(csv.DictReader(lines))
    assert [r["plant"] for r in rows[len(LOOPS) :]] == ["quadrotor-case1"] * 2
    assert [r["n"] for r in rows[len(LOOPS) :]] == ["2", "1"]
    with open(tmp_path / "output_feedback_quadrotor.csv") as f:
        detail = list(csv.DictReader(f))
    assert list(detail[0]) == QUAD_CSV_HEADER.split(",")
    # case 1 on the estimates ends within the 5 cm threshold; on the exact state within 1 cm
    assert float(detail[0]["p95_final_position_error_m"]) < 0.05
    assert float(detail[1]["median_final_position_error_m"]) < 0.01
    # a row of the batch re-run alone (its own noise key, seed + 1) gives the same final state
    plant, _, nav, x0 = quadrotor_output_feedback_setup(1, "lee")
    alone = ambient.simulate(plant, nav.with_key(6), x0, QUAD_TS, solver=ambient.RK4(), dt=QUAD_DT)
    batch = quad.batches[(1, "lee", "navigation_ekf")]
    np.testing.assert_allclose(batch.final_metrics["err_x"][1], alone.metrics["err_x"][-1],
                               rtol=0, atol=1e-12)  # fmt: skip
