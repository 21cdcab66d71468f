"""One status for a run, a batch row and a cost trajectory.

The vehicle that falls is the independent reference: with no thrust it is in free fall, so
its height after ``t`` seconds is ``g t^2 / 2`` (closed form), and it is past the model's
``position_bound`` (100 m) once ``t > sqrt(200 / g) = 4.52 s``. A run over 6 s must then be
``diverged`` wherever it is reported, and never ``success``.
"""

from __future__ import annotations

import numpy as np
import pytest

import ambient
from ambient import quadrotor as qr
from ambient._simulation import status as st

Q = qr.Quadrotor()
FALL = ambient.StateFeedback(np.zeros((4, 18)), qr.hover_state(), np.zeros(4))
TS = np.linspace(0.0, 6.0, 13)
DT = 0.01
X0S = np.stack([np.asarray(qr.hover_state()), np.asarray(qr.hover_state((1.0, 0.0, 0.0)))])


def test_one_code_per_name_and_the_names_round_trip():
    codes = [s.code for s in ambient.Status]
    assert sorted(codes) == list(range(len(ambient.Status)))  # distinct, dense
    assert st.names(codes).tolist() == [s.value for s in ambient.Status]
    assert [st.status_of(c) for c in codes] == list(ambient.Status)
    assert {s for s in ambient.Status if s.failed} == set(st.FAILURES)
    assert st.SUCCESS != st.CONVERGED  # a single run's word and a batch row's are two codes


def test_a_fall_is_diverged_in_the_run_the_batch_and_the_cost():
    traj = ambient.simulate(Q, FALL, X0S[0], TS, solver=ambient.RK4(), dt=DT, throw=False)
    # The closed form of free fall: the run is what the test says it is.
    z = traj.state("x")[:, 2]
    np.testing.assert_allclose(np.abs(z), 0.5 * 9.81 * TS**2, rtol=1e-9)
    assert traj.status == "diverged"
    t_out = TS[np.argmax(0.5 * 9.81 * TS**2 > 100.0)]
    assert traj.t_failure == t_out == 5.0

    batch = ambient.simulate_batch(Q, FALL, X0S, TS, solver=ambient.RK4(), dt=DT)
    assert batch.status.tolist() == ["diverged", "diverged"]
    np.testing.assert_array_equal(batch.t_failure, [t_out, t_out])

    cost = ambient.MonteCarloCost(X0S, TS, dt=DT)
    assert cost.status(Q, FALL).tolist() == ["diverged", "diverged"]
    assert cost.failures(Q, FALL) == 2
    assert np.all(np.isnan(np.asarray(cost.per_trajectory(Q, FALL))))


def test_failure_cost_applies_to_a_run_out_of_bounds():
    cost = ambient.MonteCarloCost(X0S, TS, dt=DT, failure_cost=7.0)
    np.testing.assert_array_equal(np.asarray(cost.per_trajectory(Q, FALL)), [7.0, 7.0])
    assert float(cost(Q, FALL)) == 7.0


@pytest.mark.slow  # compiles tune's step (value and gradient) for the quadrotor
def test_tune_stops_when_every_run_fails():
    # Bounds of 0.5 m around the reference and starts 1 m off it: every run is out of bounds
    # at t = 0, so the cost is failure_cost everywhere, with no gradient to follow.
    near = qr.Quadrotor(position_bound=0.5)
    lin = ambient.linearize(near, qr.hover_state(), near.hover_input())
    lqr = ambient.StateFeedback(ambient.lqr(lin, np.eye(18), np.eye(4)), lin.x0, lin.u0)
    x0s = np.stack([np.asarray(qr.hover_state(p)) for p in ((1.0, 0, 0), (0, -1.0, 0))])
    cost = ambient.MonteCarloCost(x0s, TS, dt=DT, failure_cost=7.0)
    assert cost.status(near, lqr).tolist() == ["diverged", "diverged"]
    with pytest.raises(ambient.TuningError, match=r"all 2 trajectories .*diverged 2"):
        ambient.tune(ambient.LQRWeights(lin, np.eye(18), np.eye(4)), near, lqr, cost, steps=2)
