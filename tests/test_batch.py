"""Batched simulation: element-by-element agreement with single runs, statuses and times."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import ambient
from ambient import so3

TS = np.linspace(0.0, 3.0, 31)
DT = 0.01
THRESHOLD = 0.25
PLANTED = 3  # index of the planted diverging trajectory


def _paper_pd():
    system = ambient.RigidBody(k_e=1.0)
    controller = ambient.PDStabilizer(jnp.diag(jnp.array([-1.0, -1.0, 1.0])), 4.0, 2.0)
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
    assert result.status[PLANTED] == ambient.BatchResult.status_names.index("diverged")
    assert result.diverged.sum() == 1
    assert not np.all(np.isfinite(result.x_final[PLANTED]))
    # Its divergence time is the first non-finite save time of the single run.
    assert np.isfinite(singles[PLANTED].t_failure)
    assert result.t_diverged[PLANTED] == singles[PLANTED].t_failure
    others = np.arange(16) != PLANTED
    assert np.all(np.isfinite(result.x_final[others]))
    assert np.all(np.isnan(result.t_diverged[others]))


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
            assert result.status[i] == 0
            assert result.t_converged[i] == TS[k]
        else:
            assert result.status[i] == 1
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
        assert result.initial_angle[i] == pytest.approx(np.arccos(np.clip(c, -1, 1)), abs=1e-7)


def test_chunk_size_does_not_change_the_numbers(setup):
    system, controller, x0s, result, _ = setup
    # 16 = 6 + 6 + 4: the last chunk is padded to 6 rows.
    other = ambient.simulate_batch(
        system,
        controller,
        x0s,
        TS,
        solver=ambient.RK4(),
        dt=DT,
        threshold=THRESHOLD,
        converge_on=("err_R", "err_Omega"),
        chunk_size=6,
        manifold_tol=None,
        progress=False,
    )
    assert other.history is None
    np.testing.assert_array_equal(other.status, result.status)
    np.testing.assert_array_equal(other.x_final, result.x_final)
    np.testing.assert_array_equal(other.t_converged, result.t_converged)


def test_solver_failure_is_flagged_as_diverged():
    system, controller = _paper_pd()
    x0s = _initial_states(2)
    # 300 steps of dt = 0.01 are needed; with 4 allowed diffrax stops and fills the rest
    # with inf.
    result = ambient.simulate_batch(
        system, controller, x0s, TS, max_steps=4, chunk_size=2, **_kwargs()
    )
    assert np.all(result.diverged)
    assert np.all(result.t_diverged > TS[0]) and np.all(result.t_diverged <= TS[-1])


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
