"""MonteCarloCost's ``failure_cost``: one failed trajectory costs a finite penalty with zero
gradient, instead of turning the mean and its gradient into ``nan``.

References: the same cost on the good rows alone (the mean and gradient the penalised cost
must reduce to), and the plain cost (``failure_cost=None``) on the same sample, which is
``nan``, so the planted row does fail.
"""

from __future__ import annotations

import numpy as np
import pytest

import ambient
from ambient import rigid_body as rb

R0 = np.diag([-1.0, -1.0, 1.0])
BODY = rb.RigidBody(k_e=1.0)
TS = np.linspace(0.0, 1.0, 26)
DT = 0.02
LIN = ambient.linearize(BODY, rb.pack_state(R0, np.zeros(3)))
LQR = ambient.StateFeedback(
    ambient.lqr(LIN, np.diag(np.r_[np.full(9, 2.0), np.full(3, 8.0)]), np.eye(3)), LIN.x0
)
PENALTY = 50.0


@pytest.fixture(scope="module")
def samples():
    good = rb.sample_states(3, 3, rate_radius=1.0)
    # 1000 rad/s at dt = 0.02: h |Omega| = 20 is far outside RK4's stability region, so this
    # row's solve blows up while the others are fine.
    bad = rb.pack_state(np.eye(3), np.array([1000.0, 0.0, 0.0]))
    return good, np.vstack([good, bad])


def test_a_failed_row_costs_the_penalty_and_is_counted(samples):
    good, planted = samples
    plain = ambient.MonteCarloCost(planted, TS, dt=DT)
    per_plain = np.asarray(plain.per_trajectory(BODY, LQR))
    assert np.isnan(float(plain(BODY, LQR))) and np.isnan(per_plain[3])  # the row does fail
    robust = ambient.MonteCarloCost(planted, TS, dt=DT, failure_cost=PENALTY)
    assert robust.status(BODY, LQR)[:3].tolist() == ["success"] * 3
    assert robust.failures(BODY, LQR) == 1
    per = np.asarray(robust.per_trajectory(BODY, LQR))
    assert per[3] == PENALTY and np.all(np.isfinite(per))
    # The good rows cost what the plain cost gives them (same runs, no penalty).
    np.testing.assert_allclose(per[:3], per_plain[:3], rtol=1e-12)


@pytest.mark.slow  # reverse mode through both costs (16 s); the forward test above stays
def test_a_failed_row_has_zero_gradient(samples):
    good, planted = samples
    robust = ambient.MonteCarloCost(planted, TS, dt=DT, failure_cost=PENALTY)
    value, (_, g_ctrl), status = robust.value_grad_and_status(BODY, LQR)
    assert status[:3].tolist() == ["success"] * 3 and status[3] != "success"

    reference = ambient.MonteCarloCost(good, TS, dt=DT)
    ref_value, (_, ref_ctrl) = reference.value_and_grad(BODY, LQR)
    n = len(planted)
    assert np.isfinite(float(value))
    np.testing.assert_allclose(float(value), (3 * float(ref_value) + PENALTY) / n, rtol=1e-12)
    g, g_ref = np.asarray(g_ctrl.K), np.asarray(ref_ctrl.K)
    assert np.all(np.isfinite(g)) and np.max(np.abs(g_ref)) > 1e-3
    # The good rows' part of the mean is (3 / n) times the good rows' own mean.
    np.testing.assert_allclose(g, 3 / n * g_ref, rtol=0, atol=1e-9)


@pytest.mark.slow  # tune end to end through a differentiable Riccati solve (12 s); the cost-level test above stays in the everyday run
def test_tune_runs_through_failures_and_counts_them(samples):
    _, planted = samples
    robust = ambient.MonteCarloCost(planted, TS, dt=DT, failure_cost=PENALTY)
    par = ambient.LQRWeights(LIN, np.diag(np.r_[np.full(9, 2.0), np.full(3, 8.0)]), np.eye(3))
    res = ambient.tune(par, BODY, LQR, robust, steps=1, learning_rate=0.01)
    assert res.failures.tolist() == [1, 1]
    assert np.all(np.isfinite(res.losses)) and np.all(np.isfinite(res.grad_norms))


def test_failure_cost_must_be_a_finite_number_at_least_zero():
    for bad in (float("nan"), float("inf"), -1.0):
        with pytest.raises(ambient.ArgumentError, match="failure_cost"):
            ambient.MonteCarloCost(np.zeros((1, 12)), TS, dt=DT, failure_cost=bad)
