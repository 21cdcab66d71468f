"""Output feedback (issue 19): the sampled-data loop of plant, sensors, estimator and
controller, against an independent SciPy transcription of the sampled loop and against
itself (zero noise, per-row reproducibility)."""

from __future__ import annotations

import numpy as np
import pytest
from paper_numpy import hat, vee_skew
from scipy.integrate import solve_ivp

import ambient
from ambient import estimation as est
from ambient.experiments import attitude_scenarios as scenarios
from ambient.experiments import stabilization_setup

TS = np.linspace(0.0, 1.0, 11)
DT = 0.01


@pytest.fixture(scope="module")
def setup():
    system, controller, x0, _ = stabilization_setup()
    return system, controller, np.asarray(x0)


def _run(system, loop, x0, ts=TS, dt=DT):
    return ambient.simulate(system, loop, x0, ts, solver=ambient.RK4(), dt=dt)


def _scipy_sampled_pd(x0, ts, period, K_P=4.0, K_D=2.0, k_e=1.0):
    """The Fig. 1 PD law on the exact state sampled every ``period`` and held, on the
    modified rigid body ``dR = R hat(W) - k_e R (R^T R - I)``, ``dW = u``, written from the
    paper with SciPy."""
    R0 = np.diag([-1.0, -1.0, 1.0])

    def field(t, y, u):
        R, W = y[:9].reshape(3, 3), y[9:]
        dR = R @ hat(W) - k_e * R @ (R.T @ R - np.eye(3))
        return np.concatenate([dR.reshape(9), u])

    y = np.asarray(x0, dtype=float)
    out = [y]
    n_samples = round((ts[-1] - ts[0]) / period)
    save_every = round((ts[1] - ts[0]) / period)
    for k in range(n_samples):
        R, W = y[:9].reshape(3, 3), y[9:]
        u = -K_P * vee_skew(R0.T @ R) - K_D * W
        sol = solve_ivp(field, (0.0, period), y, args=(u,), rtol=1e-12, atol=1e-13)
        y = sol.y[:, -1]
        if (k + 1) % save_every == 0:
            out.append(y)
    return np.array(out)


def test_sampled_full_state_loop_matches_scipy(setup):
    system, controller, x0 = setup
    sensors = scenarios.benchmark_sensors()
    loop = est.OutputFeedback(system, controller, None, sensors)
    traj = _run(system, loop, x0, dt=DT / 4)
    ref = _scipy_sampled_pd(x0, TS, sensors.dt)
    assert np.max(np.abs(traj.xs - ref)) < 1e-9
    # and the hold matters: the continuous-time loop is measurably elsewhere
    cont = _run(system, controller, x0, dt=DT / 4)
    assert np.max(np.abs(cont.xs - ref)) > 1e-4


@pytest.fixture(scope="module")
def noiseless_runs(setup):
    system, controller, x0 = setup
    clean = scenarios.benchmark_sensors().noiseless()
    # the filters keep the benchmark's noise model (they need a positive R), fed clean data
    estimators = {
        "ekf": est.AmbientEKF(scenarios.benchmark_sensors()),
        "observer": est.AmbientObserver.from_design(scenarios.benchmark_sensors()),
    }
    full = _run(system, est.OutputFeedback(system, controller, None, clean), x0)
    runs = {}
    for name, e in estimators.items():
        loop = est.OutputFeedback(system, controller, e, clean, initial_error_std=0.0)
        runs[name] = _run(system, loop, x0)
    return full, runs


@pytest.mark.slow  # compiles both estimators' loops
@pytest.mark.parametrize("name", ["ekf", "observer"])
def test_zero_noise_perfect_start_follows_full_state(noiseless_runs, name):
    full, runs = noiseless_runs
    traj = runs[name]
    # the estimate starts on the truth; the only gap is the estimator's own discretization
    # (the previous gyro sample held over a period in which Omega changes by up to ~0.1)
    gap = np.max(np.abs(traj.xs - full.xs))
    assert gap < 1e-2, gap
    assert traj.status == "success"


@pytest.mark.slow  # a batch and single runs of the sampled loop
def test_batch_rows_rerun_alone(setup):
    system, controller, x0 = setup
    sensors = scenarios.benchmark_sensors()
    loop = est.OutputFeedback(system, controller, est.AmbientEKF(sensors), sensors, key=3)
    rng = np.random.default_rng(0)
    x0s = np.stack([x0, x0.copy()])
    x0s[1, 9:] = rng.normal(size=3)
    batch = ambient.simulate_batch(
        system, loop, x0s, TS, solver=ambient.RK4(), dt=DT, history=True, progress=False
    )
    for i in range(2):
        alone = _run(system, loop, x0s[i])
        for name, values in alone.metrics.items():
            np.testing.assert_allclose(batch.history[name][i], values, rtol=0, atol=1e-12)
    # different rows draw different noise: the held gyro samples differ beyond their truth
    a = _run(system, loop, x0s[0])
    b = _run(system, loop.with_key(4), x0s[0])
    assert np.max(np.abs(a.xs - b.xs)) > 1e-6


def test_sampled_loop_refuses_bad_steps_and_rates(setup):
    system, controller, x0 = setup
    sensors = scenarios.benchmark_sensors()
    loop = est.OutputFeedback(system, controller, None, sensors)
    with pytest.raises(ambient.ArgumentError, match="fixed step"):
        ambient.simulate(system, loop, x0, TS)
    with pytest.raises(ambient.ArgumentError, match="does not divide"):
        _run(system, loop, x0, dt=0.003)
    with pytest.raises(ambient.SampleRateError, match="rate = 50"):
        est.OutputFeedback(system, controller, None, sensors, rate=50.0)
    slow = est.SensorModel(sensors.references, sensors.direction_std, sensors.gyro_std, 0.02)
    with pytest.raises(ambient.SampleRateError, match="estimator was built"):
        est.OutputFeedback(system, controller, est.AmbientEKF(slow), sensors)
    with pytest.raises(ambient.ArgumentTypeError, match="angular velocity"):
        est.OutputFeedback(system, controller, None, sensors, angular_velocity="W")
