"""The differentiable Monte-Carlo cost, the differentiable LQR gain, the gain
parametrizations and ambient.tune.

References: central finite differences of the same cost (for gradients), SciPy's Riccati
solver and its finite differences (for the LQR derivative), NumPy eigenvalues and the paper's
formulas (for the gain conditions), and a NumPy trapezoid over an ``ambient.simulate`` run
(for the cost of one trajectory).
"""

from __future__ import annotations

import equinox as eqx
import hypothesis.strategies as st
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg
from hypothesis import given, settings

import ambient
from ambient import rigid_body as rb
from ambient._tune.tune import loss_and_grad

R0 = np.diag([-1.0, -1.0, 1.0])
BODY = rb.RigidBody(k_e=1.0)
PD = rb.PDStabilizer(R0, 4.0, 2.0)
TS = np.linspace(0.0, 1.0, 26)  # cost grid: every other step of dt = 0.02
DT = 0.02
LIN = ambient.linearize(BODY, rb.pack_state(R0, np.zeros(3)))
Q0 = np.diag(np.r_[np.full(9, 2.0), np.full(3, 8.0)])
# Every closed-loop test below uses this one controller type, so they share one compilation
# of the cost and one of its gradient.
LQR = ambient.StateFeedback(ambient.lqr(LIN, Q0, np.eye(3)), LIN.x0)


@pytest.fixture(scope="module")
def x0s():
    return rb.sample_states(3, 6, rate_radius=1.0)


@pytest.fixture(scope="module")
def cost(x0s):
    return ambient.MonteCarloCost(x0s, TS, dt=DT, control_weight=0.1, chunk_size=4)


def forward(cost, system, controller):
    return cost(system, controller)  # compiled inside; shared by every test here


def _directional_fd(f, h=1e-5):
    return (f(h) - f(-h)) / (2 * h)


def _rel(a, b):
    return abs(a - b) / max(abs(a), abs(b))


def test_trajectory_cost_is_the_trapezoid_of_the_running_cost_of_a_simulation(x0s, cost):
    per = np.asarray(cost.per_trajectory(BODY, LQR))
    assert per.shape == (6,)
    K, xe = np.asarray(LQR.K), np.asarray(LIN.x0)
    for i in (0, 5):  # 5 is the last real row of the padded second chunk
        traj = ambient.simulate(BODY, LQR, x0s[i], TS, solver=ambient.RK4(), dt=DT)
        # Independent transcription of the default cost in NumPy.
        R = traj.xs[:, :9].reshape(-1, 3, 3)
        W = traj.xs[:, 9:]
        u = -(traj.xs - xe) @ K.T
        err_R2 = np.sum((R - R0) ** 2, axis=(1, 2))
        drift2 = np.sum((np.einsum("tji,tjk->tik", R, R) - np.eye(3)) ** 2, axis=(1, 2))
        ell = err_R2 + np.sum(W**2, 1) + drift2 + 0.1 * np.sum(u**2, 1)
        np.testing.assert_allclose(per[i], np.trapezoid(ell, TS), rtol=1e-12)
    np.testing.assert_allclose(float(cost(BODY, LQR)), per.mean(), rtol=1e-14)


@pytest.mark.slow  # reverse mode plus central differences
def test_gradient_agrees_with_central_differences(x0s, cost):
    value, (g_sys, g_ctrl) = cost.value_and_grad(BODY, LQR)
    np.testing.assert_allclose(float(value), float(forward(cost, BODY, LQR)), rtol=1e-14)
    rng = np.random.default_rng(0)
    errors = {}
    for name in ("K", "x0", "u0"):
        V = rng.normal(size=getattr(LQR, name).shape)

        def f(s, name=name, V=V):
            c = eqx.tree_at(lambda c: getattr(c, name), LQR, getattr(LQR, name) + s * V)
            return float(forward(cost, BODY, c))

        exact = float(np.sum(np.asarray(getattr(g_ctrl, name)) * V))
        errors[name] = _rel(_directional_fd(f), exact)
    # A system field: on SO(3) the cost does not depend on k_e; from 5% off it, it does.
    off = x0s.copy()
    off[:, :9] *= 1.05
    # Started off the manifold deliberately, as simulate allows with manifold_tol=None.
    cost_off = ambient.MonteCarloCost(
        off, TS, dt=DT, control_weight=0.1, chunk_size=4, manifold_tol=None
    )
    _, (g_sys, _) = cost_off.value_and_grad(BODY, LQR)

    def f_ke(s):
        return float(forward(cost_off, eqx.tree_at(lambda b: b.k_e, BODY, BODY.k_e + s), LQR))

    assert abs(float(g_sys.k_e)) > 1e-2
    errors["k_e"] = _rel(_directional_fd(f_ke), float(g_sys.k_e))
    assert max(errors.values()) < 1e-6, errors


def test_lqr_gain_matches_scipy_and_its_derivative_matches_finite_differences():
    rng = np.random.default_rng(2)
    n, m = 4, 2
    A = rng.normal(size=(n, n))
    B = rng.normal(size=(n, m))
    Q = np.diag(rng.uniform(0.5, 2.0, n))
    R = np.diag(rng.uniform(0.5, 2.0, m))
    P = scipy.linalg.solve_continuous_are(A, B, Q, R)
    np.testing.assert_allclose(np.asarray(ambient.riccati(A, B, Q, R)), P, atol=1e-12)
    np.testing.assert_allclose(
        np.asarray(ambient.lqr_gain(A, B, Q, R)), np.linalg.solve(R, B.T @ P), atol=1e-12
    )
    tangents = [rng.normal(size=a.shape) for a in (A, B, Q, R)]
    tangents[2] = tangents[2] + tangents[2].T
    tangents[3] = tangents[3] + tangents[3].T
    _, dP = jax.jvp(ambient.riccati, (A, B, Q, R), tuple(tangents))
    h = 1e-6
    plus = scipy.linalg.solve_continuous_are(
        *(a + h * t for a, t in zip((A, B, Q, R), tangents, strict=True))
    )
    minus = scipy.linalg.solve_continuous_are(
        *(a - h * t for a, t in zip((A, B, Q, R), tangents, strict=True))
    )
    np.testing.assert_allclose(np.asarray(dP), (plus - minus) / (2 * h), atol=1e-7)


# -- the parametrizations keep every theorem's condition ------------------------------------

raw = st.floats(-30.0, 30.0, allow_nan=False, allow_subnormal=False)


def arrays(shape):
    size = int(np.prod(shape))
    return st.lists(raw, min_size=size, max_size=size).map(
        lambda v: jnp.asarray(np.reshape(v, shape))
    )


def _hurwitz(M):
    return np.max(np.linalg.eigvals(M).real) < 0


@settings(max_examples=40)
@given(arrays((3, 3)), arrays((3, 3)))
def test_pd_parametrization_is_always_hurwitz(LP, LD):
    _, c = rb.PDGains().apply({"K_P": LP, "K_D": LD}, BODY, PD)
    K_P, K_D = np.asarray(c.K_P), np.asarray(c.K_D)
    M = np.block([[np.zeros((3, 3)), np.eye(3)], [-K_P, -K_D]])  # (point:stab:Hurwitz)
    assert _hurwitz(M)
    rb.PDStabilizer(R0, K_P, K_D)  # the constructor's own check passes too


@settings(max_examples=40)
@given(arrays((3,)), arrays((3,)), arrays((3,)))
def test_pid_parametrization_is_always_hurwitz(p, i, d):
    pid = rb.PIDStabilizer(R0, 4.0, 1.0, 3.0)
    _, c = rb.PIDGains().apply({"K_P": p, "K_I": i, "K_D": d}, BODY, pid)
    K_P, K_I, K_D = (np.diag(np.asarray(getattr(c, k))) for k in ("K_P", "K_I", "K_D"))
    for kp, ki, kd in zip(K_P, K_I, K_D, strict=True):  # (PID:poly), per axis
        assert np.max(np.roots([1.0, kd, kp, ki]).real) < 0
    rb.PIDStabilizer(R0, np.diag(K_P), np.diag(K_I), np.diag(K_D))


@settings(max_examples=40)
@given(raw, arrays((3, 3)), raw)
def test_cross_term_parametrization_keeps_eps_in_the_open_interval(kp, LD, e):
    ctrl = rb.TrackingPDCrossTerm(rb.paper_reference(), 4.0, 2.0, 1.0)
    _, c = rb.CrossTermGains().apply(
        {"k_P": jnp.asarray(kp), "K_D": LD, "eps": jnp.asarray(e)}, BODY, ctrl
    )
    k_P, K_D, eps = float(c.k_P), np.asarray(c.K_D), float(c.eps)
    eig = np.linalg.eigvalsh(K_D)
    assert k_P > 0 and eig[0] > 0 and np.array_equal(K_D, K_D.T)
    bound = min(np.sqrt(k_P), 4 * k_P * eig[0] / (4 * k_P + eig[-1] ** 2))  # Theorem delta:4
    assert 0 < eps < bound
    rb.TrackingPDCrossTerm(rb.paper_reference(), k_P, K_D, eps)


@settings(max_examples=25)
@given(arrays((12,)), arrays((3,)))
def test_lqr_weights_are_always_positive_definite_and_stabilize(q, r):
    lin = ambient.linearize(BODY, rb.pack_state(R0, np.zeros(3)))
    par = ambient.LQRWeights(lin, np.eye(12), np.eye(3))
    Q, R = (np.asarray(w) for w in par.weights({"q": q, "r": r}))
    assert np.linalg.eigvalsh(Q)[0] > 0 and np.linalg.eigvalsh(R)[0] > 0
    sf = ambient.StateFeedback(np.zeros((3, 12)), lin.x0)
    _, c = par.apply({"q": q, "r": r}, BODY, sf)
    assert _hurwitz(lin.A - lin.B @ np.asarray(c.K))


def test_init_reproduces_the_starting_gains():
    ctrl = rb.TrackingPDCrossTerm(rb.paper_reference(), 4.0, np.diag([1.0, 2.0, 3.0]), 0.5)
    par = rb.CrossTermGains()
    _, c = par.apply(par.init(BODY, ctrl), BODY, ctrl)
    for k in ("k_P", "K_D", "eps"):
        np.testing.assert_allclose(
            np.asarray(getattr(c, k)), np.asarray(getattr(ctrl, k)), atol=1e-12
        )
    pid = rb.PIDStabilizer(R0, np.diag([4.0, 5.0, 6.0]), 1.0, 3.0)
    _, c = rb.PIDGains().apply(rb.PIDGains().init(BODY, pid), BODY, pid)
    for k in ("K_P", "K_I", "K_D"):
        np.testing.assert_allclose(
            np.asarray(getattr(c, k)), np.asarray(getattr(pid, k)), atol=1e-12
        )


def test_parametrizations_refuse_gains_outside_their_set():
    with pytest.raises(ambient.GainConditionError, match="eigenvalues"):
        rb.PDGains(eps=1.0).init(BODY, rb.PDStabilizer(R0, 4.0, 0.5))
    with pytest.raises(ambient.GainConditionError, match="diagonal"):
        K_D = np.array([[3.0, 0.1, 0.0], [0.1, 3.0, 0.0], [0.0, 0.0, 3.0]])
        rb.PIDGains().init(BODY, rb.PIDStabilizer(R0, 4.0, 1.0, K_D))
    lin = ambient.linearize(BODY, rb.pack_state(R0, np.zeros(3)))
    with pytest.raises(TypeError, match="StateFeedback"):
        ambient.LQRWeights(lin, np.eye(12), np.eye(3)).init(BODY, PD)
    with pytest.raises(ambient.NotStabilizableError):
        ambient.LQRWeights(ambient.linearize(rb.RigidBody(k_e=0.0), lin.x0), np.eye(12), 1.0)


def test_monte_carlo_cost_checks_its_input():
    with pytest.raises(ambient.ShapeError, match="x0s"):
        ambient.MonteCarloCost(np.zeros(12), TS, dt=DT)
    with pytest.raises(ambient.NonFiniteError, match="x0s"):
        ambient.MonteCarloCost(np.full((2, 12), np.nan), TS, dt=DT)
    with pytest.raises(ValueError, match="checkpoints"):
        ambient.MonteCarloCost(np.zeros((2, 12)), TS, dt=DT, checkpoints=0)


def test_a_failed_trajectory_costs_nan_not_a_low_number(x0s):
    # RK4 at dt = 0.5 with 1000 times the LQR gain is unstable (closed-loop modes near
    # -1000 put h * lambda far outside RK4's stability region): every trajectory blows up.
    # Same step count as the fixture, so the compiled cost is reused.
    stiff = eqx.tree_at(lambda c: c.K, LQR, 1000.0 * LQR.K)
    cost = ambient.MonteCarloCost(x0s, np.linspace(0.0, 25.0, 26), dt=0.5, chunk_size=4)
    per = np.asarray(cost.per_trajectory(BODY, stiff))
    assert per.shape == (6,) and np.all(np.isnan(per))
    assert np.isnan(float(cost(BODY, stiff)))


@pytest.mark.slow  # reverse mode through a Riccati solve and a Monte-Carlo cost, against central differences (15 s)
def test_lqr_tuning_gradient_agrees_with_central_differences_and_tuning_lowers_the_cost(cost):
    lin, sf = LIN, LQR
    par = ambient.LQRWeights(lin, Q0, np.eye(3))
    theta = par.init(BODY, sf)
    # The function ambient.tune differentiates (through K = lqr_gain(A, B, Q, R)).
    value, g = loss_and_grad(par, BODY, sf, cost, theta)
    rng = np.random.default_rng(1)
    v = {k: rng.normal(size=a.shape) for k, a in theta.items()}
    exact = sum(float(np.sum(np.asarray(g[k]) * v[k])) for k in theta)

    def J(s):
        return float(cost(*par.apply({k: theta[k] + s * v[k] for k in theta}, BODY, sf)))

    assert _rel(_directional_fd(J, h=1e-4), exact) < 1e-6

    res = ambient.tune(par, BODY, sf, cost, steps=4, learning_rate=0.1)
    assert res.losses.shape == (5,) and res.best_step > 0
    np.testing.assert_allclose(res.initial_loss, float(value), rtol=1e-14)
    assert res.best_loss < res.initial_loss
    # The returned controller is the LQR gain of the best weights.
    Qb, Rb = (np.asarray(w) for w in par.weights(res.theta))
    np.testing.assert_allclose(np.asarray(res.controller.K), ambient.lqr(lin, Qb, Rb), atol=1e-10)


# -- the checks of simulate_batch, statuses and tune's stops (issue 16.1) ----------------------


def test_the_cost_refuses_what_simulate_refuses(x0s):
    # A fixed step outside RK4's stability region for the constraint term (dt * 2 k_e > 2.785):
    # simulate refuses it; so does the cost, on every concrete call.
    for k_e, dt in ((200.0, DT), (1.5, 1.0)):
        body = rb.RigidBody(k_e=k_e)
        with pytest.raises(ambient.UnstableStepError, match="dt"):
            ambient.simulate(body, LQR, x0s[0], TS, solver=ambient.RK4(), dt=dt)
        cost = ambient.MonteCarloCost(x0s, TS, dt=dt, chunk_size=4)
        with pytest.raises(ambient.UnstableStepError, match=r"x0s\[0\]"):
            cost(body, LQR)
        with pytest.raises(ambient.UnstableStepError):
            cost.value_and_grad(body, LQR)
    # Initial states off the manifold: scaled, and a reflection (det R = -1).
    scaled, reflected = x0s.copy(), x0s.copy()
    scaled[2, :9] *= 1.01
    reflected[4, :9] = -reflected[4, :9]
    for bad, row in ((scaled, 2), (reflected, 4)):
        cost = ambient.MonteCarloCost(bad, TS, dt=DT, chunk_size=4)
        with pytest.raises(ambient.NotOnManifoldError, match=rf"x0s\[{row}\]"):
            cost.per_trajectory(BODY, LQR)
    # Complex states are refused, not silently cut to their real part.
    for bad in (x0s + 1e-3j, x0s.astype(complex)):
        with pytest.raises(ambient.ArgumentTypeError, match="x0s"):
            ambient.MonteCarloCost(bad, TS, dt=DT)
    with pytest.raises(ambient.ShapeError, match=r"\(12,\)"):
        ambient.MonteCarloCost(x0s[:, :9], TS, dt=DT)(BODY, LQR)
    with pytest.raises(ambient.ArgumentError, match="fixed step"):
        ambient.MonteCarloCost(x0s, TS, solver=ambient.RK4())


def test_options_as_a_value_give_the_same_cost(x0s, cost):
    by_value = ambient.MonteCarloCost(
        x0s, TS, options=ambient.SolveOptions(solver=ambient.RK4(), dt=DT), chunk_size=4
    )
    assert float(by_value(BODY, LQR)) == float(cost(BODY, LQR))
    with pytest.raises(ambient.ArgumentError, match="either"):
        ambient.MonteCarloCost(x0s, TS, options=ambient.SolveOptions(dt=DT), dt=DT)


def test_the_cost_reports_the_status_of_each_trajectory(x0s, cost):
    assert cost.status(BODY, LQR).tolist() == ["success"] * 6
    value, grads, status = cost.value_grad_and_status(BODY, LQR)
    assert status.tolist() == ["success"] * 6 and np.isfinite(float(value))
    stiff = eqx.tree_at(lambda c: c.K, LQR, 1000.0 * LQR.K)  # see the test above
    coarse = ambient.MonteCarloCost(x0s, np.linspace(0.0, 25.0, 26), dt=0.5, chunk_size=4)
    failed = coarse.status(BODY, stiff)
    assert failed.shape == (6,) and set(failed) <= {"non_finite", "max_steps", "diverged"}
    assert np.all(np.isnan(np.asarray(coarse.per_trajectory(BODY, stiff))))
    # The LQR's own runs at this step stay finite but leave SO(3) (drift above drift_tol):
    # flagged, and costed nan, as simulate flags them; an independent check of the drift.
    assert coarse.status(BODY, LQR).tolist() == ["left_manifold"] * 6
    traj = ambient.simulate(BODY, LQR, x0s[0], np.linspace(0.0, 25.0, 26), solver=ambient.RK4(),
                            dt=0.5, throw=False)  # fmt: skip
    assert traj.status == "left_manifold"
    R = traj.xs[:, :9].reshape(-1, 3, 3)
    assert np.max(np.linalg.norm(np.einsum("tji,tjk->tik", R, R) - np.eye(3), axis=(1, 2))) > 1e-3


def test_tune_checks_its_arguments(cost):
    par = ambient.LQRWeights(LIN, Q0, np.eye(3))
    for lr in (-0.1, float("nan"), 0.0, float("inf")):
        with pytest.raises(ambient.ArgumentError, match="learning_rate"):
            ambient.tune(par, BODY, LQR, cost, steps=1, learning_rate=lr)
    for steps in (0, -3, 1.5):
        with pytest.raises(ambient.ArgumentError, match="steps"):
            ambient.tune(par, BODY, LQR, cost, steps=steps)
    with pytest.raises(ambient.ArgumentTypeError, match="cost"):
        ambient.tune(par, BODY, LQR, lambda s, c: 0.0, steps=1)
    with pytest.raises(ambient.ArgumentTypeError, match="parametrization"):
        ambient.tune(None, BODY, LQR, cost, steps=1)
    with pytest.raises(ambient.ArgumentError, match="on_non_finite"):
        ambient.tune(par, BODY, LQR, cost, steps=1, on_non_finite="ignore")


@pytest.mark.slow  # compiles tune's step twice
def test_tune_stops_naming_the_step_where_the_cost_turns_nan(x0s):
    # RK4 at dt = 0.5: gains 1000 times the LQR's blow up (as above). Starting there fails at
    # step 0; Adam's first step of about 100 on the raw weights fails at step 1. (At this step
    # the LQR's own runs drift off SO(3) by more than 1e-3: drift_tol=None judges them finite.)
    coarse = ambient.MonteCarloCost(
        x0s, np.linspace(0.0, 25.0, 26), dt=0.5, chunk_size=4, drift_tol=None
    )
    big = ambient.LQRWeights(LIN, 1e5 * Q0, np.eye(3))
    stiff = eqx.tree_at(lambda c: c.K, LQR, ambient.lqr(LIN, 1e5 * Q0, np.eye(3)))
    assert np.isnan(float(coarse(BODY, stiff)))
    with pytest.raises(ambient.TuningError, match=r"step 0.*cost is nan.*trajectories"):
        ambient.tune(big, BODY, stiff, coarse, steps=3)
    par = ambient.LQRWeights(LIN, Q0, np.eye(3))
    assert np.isfinite(float(coarse(BODY, LQR)))
    with pytest.raises(ambient.TuningError, match=r"step 1 \(after 1 updates\)"):
        ambient.tune(par, BODY, LQR, coarse, steps=3, learning_rate=100.0)
    # The documented flag steps over them instead, keeping the best finite point.
    res = ambient.tune(par, BODY, LQR, coarse, steps=2, learning_rate=100.0, on_non_finite="skip")
    assert res.best_step == 0 and np.isnan(res.losses[1])
