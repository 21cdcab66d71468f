"""Saturation as part of a run's result: the fraction of save times the commanded input is
beyond the system's limits, its peak, and with ``saturation_tol`` the status ``saturated``.

The reference is closed form: a vehicle whose rotors top out at ``f_max = 0.9 m g / 4`` and
which is commanded the hover thrust ``m g`` throughout asks each rotor for ``m g / 4``, beyond
its limit at every save time by ``(m g / 4 - f_max) / f_max = 1/9`` of the range ``[0, f_max]``;
it gets ``4 f_max`` and sinks at ``g - 4 f_max / m = 0.1 g``.
"""

from __future__ import annotations

import numpy as np
import pytest

import ambient
from ambient import quadrotor as qr
from ambient import rigid_body as rb

M, G = 4.34, 9.81
F_MAX = 0.9 * M * G / 4
WEAK = qr.Quadrotor(f_max=F_MAX)
HOVER = ambient.StateFeedback(np.zeros((4, 18)), qr.hover_state(), WEAK.hover_input())
TS = np.linspace(0.0, 2.0, 21)
OPTS = {"solver": ambient.RK4(), "dt": 0.01}
X0S = np.stack([np.asarray(qr.hover_state()), np.asarray(qr.hover_state((0.5, 0.0, 0.0)))])


def _excess_numpy(us):
    # NumPy's solve of Lee's allocation for the rotor thrusts, against [0, f_max].
    A = np.asarray(qr.allocation_matrix())
    f = np.linalg.solve(A, us.T).T
    return np.maximum(np.maximum(f - F_MAX, -f).max(axis=1), 0.0) / F_MAX


def test_a_saturated_run_records_its_fraction_and_peak_and_says_so():
    traj = ambient.simulate(WEAK, HOVER, X0S[0], TS, **OPTS)
    np.testing.assert_allclose(np.abs(traj.state("x")[:, 2]), 0.05 * G * TS**2, rtol=1e-9)
    assert traj.status == "success"  # recorded, not judged, by default
    np.testing.assert_allclose(traj.input_excess, _excess_numpy(traj.us), rtol=1e-12)
    assert traj.saturated_fraction == 1.0
    assert traj.peak_input_excess == pytest.approx(1 / 9, rel=1e-12)
    assert "beyond the system's limits at 100% of the save times" in traj.message


def test_with_saturation_tol_the_run_the_batch_row_and_the_cost_are_saturated():
    traj = ambient.simulate(WEAK, HOVER, X0S[0], TS, saturation_tol=0.5, throw=False, **OPTS)
    assert traj.status == "saturated" and traj.t_failure == 0.0
    assert "more than saturation_tol = 0.5" in traj.message
    with pytest.raises(ambient.SimulationError, match="beyond the system's limits"):
        ambient.simulate(WEAK, HOVER, X0S[0], TS, saturation_tol=0.5, **OPTS)
    batch = ambient.simulate_batch(WEAK, HOVER, X0S, TS, saturation_tol=0.5, **OPTS)
    assert batch.status.tolist() == ["saturated", "saturated"]
    np.testing.assert_array_equal(batch.saturated_fraction, [1.0, 1.0])
    np.testing.assert_allclose(batch.peak_input_excess, [1 / 9, 1 / 9], rtol=1e-12)
    report = batch.report()
    assert report.n_saturated == 2 and report.n_input_saturated == 2
    assert "saturated 2" in report.summary() and "input beyond its limits" in report.summary()
    cost = ambient.MonteCarloCost(X0S, TS, dt=0.01, saturation_tol=0.5)
    assert cost.status(WEAK, HOVER).tolist() == ["saturated", "saturated"]
    # Without the option the rows are judged by their error alone, and the report still shows
    # the saturation.
    plain = ambient.simulate_batch(WEAK, HOVER, X0S, TS, threshold=1e3, **OPTS)
    assert plain.status.tolist() == ["converged", "converged"]
    assert plain.report().n_input_saturated == 2 and plain.report().n_saturated == 0


def test_a_run_within_its_limits_or_without_them_records_no_saturation():
    strong = qr.Quadrotor(f_max=2 * M * G / 4)
    within = ambient.simulate(strong, HOVER, X0S[0], TS, saturation_tol=0.0, **OPTS)
    assert within.status == "success" and within.saturated_fraction == 0.0
    assert within.peak_input_excess == 0.0 and "limits" not in within.message
    system, pd, x0, _ = (rb.RigidBody(), rb.PDStabilizer(np.eye(3), 4.0, 2.0),
                         rb.pack_state(np.eye(3), np.ones(3)), None)  # fmt: skip
    body = ambient.simulate(system, pd, x0, TS, saturation_tol=0.0, **OPTS)
    assert body.saturated_fraction == 0.0 and np.all(body.input_excess == 0.0)


@pytest.mark.parametrize("bad", [1.0, 1.5, -0.1, float("nan"), True, "0.1"])
def test_saturation_tol_is_a_fraction_below_one_or_none(bad):
    with pytest.raises((ambient.ArgumentError, ambient.ArgumentTypeError), match="saturation_tol"):
        ambient.SolveOptions(saturation_tol=bad)
