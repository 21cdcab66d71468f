"""Batched simulation: element-by-element agreement with single runs, statuses and times."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import stats

import ambient
from ambient import so3

TS = np.linspace(0.0, 3.0, 31)
DT = 0.01
THRESHOLD = 0.25
PLANTED = 3  # index of the planted diverging trajectory


def _paper_pd():
    system = ambient.rigid_body.RigidBody(k_e=1.0)
    controller = ambient.rigid_body.PDStabilizer(jnp.diag(jnp.array([-1.0, -1.0, 1.0])), 4.0, 2.0)
    return system, controller


def _initial_states(n, seed=0):
    keys = jax.random.split(jax.random.PRNGKey(seed), n)
    Rs = np.asarray(jax.vmap(so3.random)(keys)).reshape(n, 9)
    rates = 0.5 * np.asarray(jax.random.normal(jax.random.PRNGKey(seed + 1), (n, 3)))
    return np.concatenate([Rs, rates], axis=1)


def _planted_states():
    x0s = _initial_states(16)
    # Far off SO(3): the cubic constraint term makes fixed-step RK4 at dt = 0.01 unstable
    # (k_e |R|^2 dt = 100 >> 2.8), so this trajectory overflows to inf/NaN.
    x0s[PLANTED, :9] = (100.0 * np.eye(3)).ravel()
    return x0s


@pytest.fixture(scope="module")
def setup():
    system, controller = _paper_pd()
    x0s = _planted_states()
    result = ambient.simulate_batch(
        system,
        controller,
        x0s,
        TS,
        solver=ambient.RK4(),
        dt=DT,
        threshold=THRESHOLD,
        converge_on=("err_R", "err_Omega"),
        history=True,
        chunk_size=8,
        manifold_tol=None,
        progress=False,
    )
    singles = [
        ambient.simulate(
            system,
            controller,
            x0,
            TS,
            solver=ambient.RK4(),
            dt=DT,
            manifold_tol=None,
            throw=False,
        )
        for x0 in x0s
    ]
    return system, controller, x0s, result, singles


def test_batched_results_equal_single_runs(setup):
    _, _, x0s, result, singles = setup
    assert len(result) == 16
    np.testing.assert_array_equal(result.x0, x0s)
    for i, traj in enumerate(singles):
        if i == PLANTED:
            continue
        np.testing.assert_allclose(result.x_final[i], traj.xs[-1], rtol=1e-12, atol=1e-13)
        for name in ("err_R", "err_Omega", "drift"):
            np.testing.assert_allclose(
                result.history[name][i], traj.metrics[name], rtol=1e-12, atol=1e-13
            )
            assert result.final_metrics[name][i] == pytest.approx(traj.metrics[name][-1])
            assert result.initial_metrics[name][i] == pytest.approx(traj.metrics[name][0])


def test_planted_divergence_is_flagged_and_others_finish(setup):
    _, _, _, result, singles = setup
    assert result.status[PLANTED] == "non_finite" == ambient.Status.NON_FINITE
    assert result.non_finite.sum() == 1 and result.failed.sum() == 1
    assert singles[PLANTED].status == "non_finite"
    assert not np.all(np.isfinite(result.x_final[PLANTED]))
    # Its divergence time is the first non-finite save time of the single run.
    assert np.isfinite(singles[PLANTED].t_failure)
    assert result.t_failure[PLANTED] == singles[PLANTED].t_failure
    others = np.arange(16) != PLANTED
    assert np.all(np.isfinite(result.x_final[others]))
    assert np.all(np.isnan(result.t_failure[others]))


def test_status_and_convergence_time_match_the_definition(setup):
    _, _, _, result, singles = setup
    for i, traj in enumerate(singles):
        if i == PLANTED:
            continue
        err = np.maximum(traj.metrics["err_R"], traj.metrics["err_Omega"])
        assert result.final_error[i] == pytest.approx(err[-1])
        if err[-1] <= THRESHOLD:
            # The last save time where the error is above threshold, plus one step.
            above = np.flatnonzero(err > THRESHOLD)
            k = 0 if above.size == 0 else above[-1] + 1
            assert result.status[i] == "converged"
            assert result.t_converged[i] == TS[k]
        else:
            assert result.status[i] == "not_converged"
            assert np.isnan(result.t_converged[i])
    # The sample must exercise both outcomes for this test to mean anything.
    assert result.converged.sum() >= 2 and result.not_converged.sum() >= 2


def test_initial_angle_is_the_geodesic_distance_to_the_target(setup):
    _, controller, x0s, result, _ = setup
    for i in range(16):
        if i == PLANTED:
            continue
        R = x0s[i, :9].reshape(3, 3)
        # Independent formula: cos(theta) = (tr(R0^T R) - 1) / 2.
        c = 0.5 * (np.trace(np.asarray(controller.R0).T @ R) - 1.0)
        theta = np.arccos(np.clip(c, -1, 1))
        assert result.initial_distances["R"][i] == pytest.approx(theta, abs=1e-7)
        # The rigid body's distance is sqrt(theta^2 + |Omega - 0|^2) (layout R, Omega).
        d = np.hypot(theta, np.linalg.norm(x0s[i, 9:]))
        assert result.initial_distance[i] == pytest.approx(d, abs=1e-7)
    assert result.primary == ("R", "rad")


def test_chunk_size_does_not_change_the_numbers(setup):
    system, controller, x0s, result, _ = setup
    # 16 = 6 + 6 + 4: the last chunk is padded to 6 rows. The drift, now also judged, is
    # far below the threshold except on the planted trajectory, which diverges anyway.
    other = ambient.simulate_batch(
        system,
        controller,
        x0s,
        TS,
        solver=ambient.RK4(),
        dt=DT,
        threshold=THRESHOLD,
        chunk_size=6,
        manifold_tol=None,
        progress=False,
    )
    assert other.history is None
    np.testing.assert_array_equal(other.status, result.status)
    np.testing.assert_array_equal(other.x_final, result.x_final)
    np.testing.assert_array_equal(other.t_converged, result.t_converged)


def test_solver_failure_is_flagged_as_max_steps():
    system, controller = _paper_pd()
    x0s = _initial_states(2)
    # Tsit5 needs far more than 4 steps on [0, 3]; diffrax stops and fills the rest with inf.
    result = ambient.simulate_batch(
        system, controller, x0s, TS, max_steps=4, chunk_size=2, solver=None, progress=False
    )
    assert np.all(result.max_steps) and np.all(result.failed)
    assert np.all(result.t_failure > TS[0]) and np.all(result.t_failure <= TS[-1])
    assert result.report().n_max_steps == 2
    # A fixed step needs ceil(3 / 0.01) = 300 steps: refused before the run.
    with pytest.raises(ambient.ArgumentError, match=r"takes 300 steps, more than max_steps = 4"):
        ambient.simulate_batch(system, controller, x0s, TS, max_steps=4, **_kwargs())


def _kwargs():
    return dict(solver=ambient.RK4(), dt=DT, progress=False)


def test_bad_inputs_get_clear_errors():
    system, controller = _paper_pd()
    x0s = _initial_states(4)
    with pytest.raises(ambient.ShapeError, match=r"x0s must have shape \(N, 12\).*\(4, 9\)"):
        ambient.simulate_batch(system, controller, x0s[:, :9], TS, **_kwargs())
    bad = x0s.copy()
    bad[2, :9] *= 1.1
    with pytest.raises(ambient.NotOnManifoldError, match=r"x0s\[2\] is .* from the state"):
        ambient.simulate_batch(system, controller, bad, TS, **_kwargs())
    bad[2, 0] = np.nan
    with pytest.raises(ambient.NonFiniteError, match="x0s must be finite"):
        ambient.simulate_batch(system, controller, bad, TS, **_kwargs())
    with pytest.raises(ValueError, match="chunk_size must be a positive integer, got 0"):
        ambient.simulate_batch(system, controller, x0s, TS, chunk_size=0, **_kwargs())
    with pytest.raises(ValueError, match="threshold must be a positive number, got -1"):
        ambient.simulate_batch(system, controller, x0s, TS, threshold=-1.0, **_kwargs())
    with pytest.raises(ValueError, match=r"converge_on must name metrics among .*'err_R'"):
        ambient.simulate_batch(system, controller, x0s, TS, converge_on=["angle"], **_kwargs())
    with pytest.raises(ValueError, match="ts must be strictly increasing"):
        ambient.simulate_batch(system, controller, x0s, TS[::-1], **_kwargs())
    with pytest.raises(ValueError, match="dt must be a positive number"):
        ambient.simulate_batch(system, controller, x0s, TS, solver=ambient.RK4(), dt=-0.1)


# -- verification report (synthetic results: no simulation needed) -------------------------


def _synthetic_result():
    rng = np.random.default_rng(0)
    n = 40
    status = np.array(["converged"] * 30 + ["not_converged"] * 7 + ["diverged"] * 3)
    final_error = rng.uniform(0, 0.1, n)
    final_error[30:37] = rng.uniform(0.2, 0.9, 7)
    final_error[31] = 5.0  # the worst that did not diverge
    final_error[37:] = np.nan
    t_conv = np.full(n, np.nan)
    t_conv[:30] = rng.uniform(0.5, 2.5, 30)
    t_conv[12] = 2.9  # the slowest
    metrics = {"err_R": final_error.copy(), "err_Omega": final_error.copy()}
    return ambient.BatchResult(
        ts=np.linspace(0, 3, 31),
        x0=np.zeros((n, 12)),
        x_final=np.zeros((n, 12)),
        status=status,
        t_converged=t_conv,
        t_failure=np.where(status == "diverged", 1.0, np.nan),
        final_error=final_error,
        initial_distance=np.zeros(n),
        initial_distances={"R": rng.uniform(0, np.pi, n), "Omega": np.zeros(n)},
        initial_metrics=metrics,
        final_metrics=metrics,
        history=None,
        threshold=0.1,
        converge_on=("err_R", "err_Omega"),
        primary=("R", "rad"),
    )


def test_report_counts_worst_and_slowest():
    report = _synthetic_result().report()
    assert (report.n, report.n_converged, report.n_not_converged, report.n_diverged) == (
        40,
        30,
        7,
        3,
    )
    assert report.fraction_converged == 0.75
    assert (report.worst_index, report.worst_final_error) == (31, 5.0)
    assert (report.slowest_index, report.slowest_convergence_time) == (12, 2.9)
    ci = stats.binomtest(30, 40).proportion_ci(confidence_level=0.95, method="wilson")
    assert report.interval == pytest.approx((ci.low, ci.high), abs=1e-12)
    d = report.to_dict()
    assert d["n_converged"] == 30 and d["interval"] == list(report.interval)
    assert "30" in report.summary() and "trajectory 31" in report.summary()


@pytest.mark.parametrize("method", ["wilson", "clopper-pearson"])
@pytest.mark.parametrize("k, n", [(0, 10), (3, 10), (10, 10), (97, 100), (1, 1000), (517, 1000)])
@pytest.mark.parametrize("confidence", [0.9, 0.99])
def test_binomial_interval_matches_scipy(method, k, n, confidence):
    scipy_method = "exact" if method == "clopper-pearson" else "wilson"
    ci = stats.binomtest(k, n).proportion_ci(confidence_level=confidence, method=scipy_method)
    got = ambient.binomial_interval(k, n, confidence, method)
    assert got == pytest.approx((ci.low, ci.high), abs=1e-10)


def test_binomial_interval_rejects_bad_arguments():
    with pytest.raises(ValueError, match=r"k must be an integer in \[0, n\] = \[0, 5\], got 6"):
        ambient.binomial_interval(6, 5)
    with pytest.raises(ValueError, match="n must be a positive integer, got 0"):
        ambient.binomial_interval(0, 0)
    with pytest.raises(ValueError, match="confidence must lie strictly between 0 and 1"):
        ambient.binomial_interval(1, 5, 1.0)
    with pytest.raises(ValueError, match="method must be one of"):
        ambient.binomial_interval(1, 5, method="agresti")


def test_report_plot_shows_every_trajectory():
    import matplotlib

    matplotlib.use("Agg")
    report = _synthetic_result().report(method="clopper-pearson")
    fig = report.plot(bins=10)
    scatter, hist = fig.axes
    points = {line.get_label(): len(line.get_xdata()) for line in scatter.get_lines()}
    assert points["converged"] == 30 and points["not_converged"] == 7
    assert points["diverged"] == 3
    assert sum(p.get_height() for p in hist.patches) == 30
    ci = stats.binomtest(30, 40).proportion_ci(method="exact")
    assert f"[{ci.low:.3f}, {ci.high:.3f}]" in hist.get_title()
    import matplotlib.pyplot as plt

    plt.close(fig)


def _turn(x, u):
    return u[0] * jnp.array([-x[1], x[0]])


def _circle(x):
    return jnp.array([x @ x - 1.0])


def test_any_system_batches_and_matches_a_closed_form():
    # A point on the unit circle in R^2, turned by u: dx/dt = u J x, with f(x) = |x|^2 - 1.
    # Feedback u = -2 x_2 = -2 sin(theta) gives d(theta)/dt = -2 sin(theta), whose solution
    # is tan(theta/2) = tan(theta0/2) exp(-2 t); the error |x - (1, 0)| = 2 |sin(theta/2)|
    # decreases monotonically.
    system = ambient.ConstrainedSystem(_turn, 2, 1, _circle)
    controller = ambient.StateFeedback(np.array([[0.0, 2.0]]), np.array([1.0, 0.0]))
    theta0 = np.linspace(-3.0, 3.0, 8)
    x0s = np.stack([np.cos(theta0), np.sin(theta0)], axis=1)
    result = ambient.simulate_batch(
        system, controller, x0s, TS, threshold=0.05, converge_on=["err"], **_kwargs()
    )
    theta = 2 * np.arctan(np.tan(theta0[:, None] / 2) * np.exp(-2 * TS[None, :]))
    np.testing.assert_allclose(result.x_final[:, 0], np.cos(theta[:, -1]), atol=1e-8)
    np.testing.assert_allclose(result.x_final[:, 1], np.sin(theta[:, -1]), atol=1e-8)
    err = 2 * np.abs(np.sin(theta / 2))
    converged = err[:, -1] <= 0.05
    assert converged.sum() == 6  # theta0 = +-3 is too close to pi to make it by t = 3
    np.testing.assert_array_equal(result.status, np.where(converged, "converged", "not_converged"))
    for i in np.flatnonzero(converged):
        assert result.t_converged[i] == TS[np.argmax(err[i] <= 0.05)]
    # A flat layout has no primary component; the initial distance is the ambient one.
    assert result.primary is None
    np.testing.assert_allclose(result.initial_distance, 2 * np.abs(np.sin(theta0 / 2)), atol=1e-12)


def test_per_trajectory_systems_and_controllers():
    # The circle again, with a weight S_i and a gain k_i per trajectory. Rows 0-3 start on
    # the x axis off the circle, where u = -k x_2 = 0 and only the constraint term acts:
    # f = |x|^2 - 1 obeys df/dt = -4 S f (1 + f), so f / (1 + f) = f0 / (1 + f0) exp(-4 S t).
    # Rows 4-7 start on the circle, where f stays 0 and tan(theta/2) decays as exp(-k t).
    S = np.array([0.5, 1.0, 2.0, 0.25, 1.0, 3.0, 0.1, 1.0])
    k = np.array([1.0, 2.0, 3.0, 4.0, 0.5, 1.0, 2.0, 3.0])
    systems = [ambient.ConstrainedSystem(_turn, 2, 1, _circle, S=[[s]]) for s in S]
    controllers = [ambient.StateFeedback(np.array([[0.0, ki]]), np.array([1.0, 0.0])) for ki in k]
    r0 = np.array([1.5, 0.7, 1.2, 2.0])
    theta0 = np.array([2.5, -1.0, 0.5, -2.0])
    x0s = np.concatenate(
        [np.stack([r0, 0 * r0], 1), np.stack([np.cos(theta0), np.sin(theta0)], 1)]
    )
    result = ambient.simulate_batch(
        systems, controllers, x0s, TS, manifold_tol=None, converge_on=["err"], **_kwargs()
    )
    f0 = r0**2 - 1
    g = f0 / (1 + f0) * np.exp(-4 * S[:4] * TS[-1])
    np.testing.assert_allclose(
        result.final_metrics["drift"][:4], np.abs(g / (1 - g)), rtol=1e-6, atol=1e-13
    )
    np.testing.assert_array_equal(result.x_final[:4, 1], 0.0)
    theta = 2 * np.arctan(np.tan(theta0 / 2) * np.exp(-k[4:] * TS[-1]))
    np.testing.assert_allclose(result.x_final[4:, 0], np.cos(theta), atol=1e-8)
    np.testing.assert_allclose(result.x_final[4:, 1], np.sin(theta), atol=1e-8)
    # Only array fields may differ, and there must be one per trajectory.
    with pytest.raises(ambient.ShapeError, match="system is a sequence of 7 but x0s has 8"):
        ambient.simulate_batch(
            systems[:7], controllers[0], x0s, TS, manifold_tol=None, **_kwargs()
        )
    mixed = systems[:7] + [ambient.ConstrainedSystem(_turn, 2, 1, lambda x: _circle(x))]
    with pytest.raises(ValueError, match=r"system\[7\] differs from system\[0\]"):
        ambient.simulate_batch(mixed, controllers[0], x0s, TS, manifold_tol=None, **_kwargs())
    with pytest.raises(TypeError, match="controller must be an AbstractController or a"):
        ambient.simulate_batch(systems[0], [1, 2], x0s, TS, manifold_tol=None, **_kwargs())
