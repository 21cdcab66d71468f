"""The quadrotor parametrizations for ambient.tune: HoverLQRWeights (the hover LQR's weights)
and LeeGains (Lee's four gains).

References: ``hover_lqr`` / ``default_weights`` and the LeeController as built (theta = 0
must give them back), and central finite differences of the same Monte-Carlo cost (for the
gradient through the parametrization, the Riccati solve and the closed loop).
"""

from __future__ import annotations

import numpy as np
import pytest

import ambient
from ambient import quadrotor as qr
from ambient._tune.tune import loss_and_grad
from ambient.experiments import TuningOutcome, tuned_against_untuned

QUAD = qr.Quadrotor()
TS = np.linspace(0.0, 0.5, 26)
DT = 0.01


def _rotation(axis, angle):
    return ambient.so3.exp(np.asarray(axis, dtype=float) / np.linalg.norm(axis) * angle)


# The designs are fixtures, not module constants: building Lee's controller checks its
# reference (compilations), which a worker collecting this file without running it need not pay.
@pytest.fixture(scope="module")
def lqr_ctrl():
    return qr.hover_lqr(QUAD)[0]


@pytest.fixture(scope="module")
def lee_ctrl():
    return qr.LeeController(qr.hover_reference(QUAD), QUAD)


@pytest.fixture(scope="module")
def cost():
    # Two tilted starts with some rate, 0.5 s: short enough to compile once per controller.
    x0s = np.stack([
        qr.pack_state(np.zeros(3), np.zeros(3), _rotation([1, 0.3, 0], 0.6), [0.2, -0.1, 0.3]),
        qr.pack_state([0.1, 0, -0.1], np.zeros(3), _rotation([0, 1, 0.5], 1.2), np.zeros(3)),
    ])  # fmt: skip
    # The LQR's own quadratic cost on the flat state, the study's training cost.
    ell = ambient.QuadraticCost(*qr.default_weights(QUAD))
    return ambient.MonteCarloCost(x0s, TS, dt=DT, running_cost=ell, failure_cost=1e3)


def test_theta_zero_gives_back_the_starting_controllers(lqr_ctrl, lee_ctrl):
    par = qr.HoverLQRWeights(QUAD)
    theta = par.init(QUAD, lqr_ctrl)
    Q, R = par.weights(theta)
    Q0, R0 = qr.default_weights(QUAD)
    assert np.array_equal(np.asarray(Q), Q0) and np.array_equal(np.asarray(R), R0)
    _, ctrl = par.apply(theta, QUAD, lqr_ctrl)
    np.testing.assert_allclose(np.asarray(ctrl.K), np.asarray(lqr_ctrl.K), rtol=1e-10, atol=1e-10)
    assert np.array_equal(np.asarray(ctrl.x0), np.asarray(lqr_ctrl.x0))
    par.check(QUAD, ctrl)

    lee = qr.LeeGains()
    _, ctrl = lee.apply(lee.init(QUAD, lee_ctrl), QUAD, lee_ctrl)
    for k in ("k_x", "k_v", "k_R", "k_Omega"):
        assert float(getattr(ctrl, k)) == float(getattr(lee_ctrl, k))
    # A step in theta scales the gains by its exponential.
    _, scaled = lee.apply({"k_x": 0.5, "k_v": 0.0, "k_R": -1.0, "k_Omega": 0.0}, QUAD, lee_ctrl)
    np.testing.assert_allclose(float(scaled.k_x), float(lee_ctrl.k_x) * np.exp(0.5), rtol=1e-15)
    np.testing.assert_allclose(float(scaled.k_R), float(lee_ctrl.k_R) * np.exp(-1.0), rtol=1e-15)


def test_the_parametrizations_refuse_the_other_controller(lqr_ctrl, lee_ctrl):
    with pytest.raises(ambient.ArgumentTypeError, match="StateFeedback"):
        qr.HoverLQRWeights(QUAD).init(QUAD, lee_ctrl)
    with pytest.raises(ambient.ArgumentTypeError, match="LeeController"):
        qr.LeeGains().init(QUAD, lqr_ctrl)
    with pytest.raises(ambient.ArgumentTypeError, match="Quadrotor"):
        qr.HoverLQRWeights(lqr_ctrl)
    with pytest.raises(ambient.ShapeError, match="diagonal"):
        qr.HoverLQRWeights(QUAD, Q=np.ones((18, 18)) + 18 * np.eye(18))


def _directional_check(par, controller, cost, seed):
    theta = par.init(QUAD, controller)
    value, g = loss_and_grad(par, QUAD, controller, cost, theta)
    assert np.isfinite(float(value))
    rng = np.random.default_rng(seed)
    v = {k: rng.normal(size=np.shape(a)) for k, a in theta.items()}
    exact = sum(float(np.sum(np.asarray(g[k]) * v[k])) for k in theta)

    def J(s):
        moved = {k: theta[k] + s * v[k] for k in theta}
        return float(cost(*par.apply(moved, QUAD, controller)))

    h = 1e-4
    fd = (J(h) - J(-h)) / (2 * h)
    assert abs(exact) > 1e-3 * abs(float(value))
    assert abs(fd - exact) / abs(exact) < 1e-5, (fd, exact)


@pytest.mark.slow  # compiles the quadrotor cost and its gradient
def test_hover_lqr_weight_gradient_matches_central_differences(cost, lqr_ctrl):
    _directional_check(qr.HoverLQRWeights(QUAD), lqr_ctrl, cost, seed=0)


@pytest.mark.slow  # compiles the quadrotor cost and its gradient for Lee's controller
def test_lee_gain_gradient_matches_central_differences(cost, lee_ctrl):
    _directional_check(qr.LeeGains(), lee_ctrl, cost, seed=1)


@pytest.mark.slow  # an end-to-end tuning study, tiny: compiles the cost, its gradient, a batch
def test_the_tuning_study_counts_add_up():
    from ambient.experiments import quadrotor_tuning_study

    s = quadrotor_tuning_study(n_train=2, n_test=6, train_t1=0.2, train_dt=0.01, steps=1,
                               test_t1=0.5, test_dt=0.01)  # fmt: skip
    assert set(s.held_out) == {"lqr", "lqr_tuned", "lee"}
    for o in s.held_out.values():
        assert sum(o.statuses.values()) == 6
        assert o.recovered == o.statuses.get("converged", 0) / 6
        assert o.recovered_ci[0] <= o.recovered <= o.recovered_ci[1]
    r = s.tuning["lqr"]
    assert r.failures.shape == (2,) and r.losses.shape == (2,)
    assert "recovered" in s.summary()
    # The paired test runs on the held-out states, state by state.
    for o in s.held_out.values():
        assert o.recovered_each.shape == (6,) and o.recovered_each.sum() == o.recovered * 6
    d = s.paired["lqr_tuned"]
    a, b = s.held_out["lqr"].recovered_each, s.held_out["lqr_tuned"].recovered_each
    assert (d["only_a"], d["only_b"]) == (int(np.sum(a & ~b)), int(np.sum(b & ~a)))
    assert set(s.paired) == {"lqr_tuned"} and "McNemar" in s.summary()


def _outcome(recovered):
    r = np.asarray(recovered, dtype=bool)
    return TuningOutcome(r.size, r.mean(), (0.0, 1.0), 0.0, {}, r)


def test_tuned_designs_are_paired_with_their_untuned_ones_state_by_state():
    # 12 held-out states: the untuned LQR alone recovers 2, the tuned alone 8 (McNemar: 10
    # discordant pairs, p = 2 (C(10,0) + C(10,1) + C(10,2)) / 2^10); Lee has no tuned twin.
    untuned = [1, 0, 0, 0, 0, 0, 0, 0, 1, 1, 1, 0]
    tuned = [0, 1, 1, 1, 1, 1, 1, 1, 0, 1, 1, 1]
    held_out = {"lqr": _outcome(untuned), "lqr_tuned": _outcome(tuned), "lee": _outcome(tuned)}
    ((name, d),) = tuned_against_untuned(held_out).items()
    assert name == "lqr_tuned"
    assert (d["only_a"], d["only_b"]) == (2, 8)
    assert d["p_value"] == pytest.approx(2 * (1 + 10 + 45) / 2**10, rel=1e-12)
    assert d["difference"] == pytest.approx(6 / 12, abs=1e-15)
    # The pairing is by state: the same recoveries on other states give other pairs.
    held_out["lqr_tuned"] = _outcome(tuned[::-1])
    d = tuned_against_untuned(held_out)["lqr_tuned"]
    assert (d["only_a"], d["only_b"]) == (0, 6)
