"""Every estimator that can estimates a constant gyro bias (noiseless data, so the bias is the
only thing to learn)."""

from __future__ import annotations

import jax
import numpy as np
import pytest

from ambient import estimation as est
from ambient.experiments import attitude_scenarios as scenarios

DEG = np.pi / 180


@pytest.mark.slow  # four 60-s filter runs (8 s); the 1,000-run study measures the same
def test_bias_is_estimated_by_every_estimator():
    sensors = scenarios.benchmark_sensors(bias_std=DEG)
    clean = sensors.noiseless()
    sc = scenarios.scenario(jax.random.PRNGKey(4), clean, duration=60.0, initial_error=0.0)
    b = np.asarray(sc.bias[0])
    assert np.abs(b).max() > 0.2 * DEG  # a real bias to find
    filters = {
        "observer": est.AmbientObserver.from_design(sensors, estimate_bias=True),
        "ekf": est.AmbientEKF(sensors, estimate_bias=True),
        "mekf": est.MEKF(sensors, estimate_bias=True),
        "mahony": est.Mahony(sensors),
    }
    for name, f in filters.items():
        got = np.asarray(f.run(sc.data, sc.R0_hat, sc.P0).b_hat[-1])
        assert np.abs(got - b).max() < 0.1 * np.abs(b).max(), (name, got / DEG, b / DEG)
