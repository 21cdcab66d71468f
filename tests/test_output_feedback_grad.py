"""Gradients through the noisy output-feedback loop (issue 19): reverse-mode autodiff of the
trajectory cost with respect to the controller's and the observer's gains, against central
differences of the same (fixed-noise) cost."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import ambient
from ambient import estimation as est
from ambient.experiments import attitude_scenarios as scenarios
from ambient.experiments import stabilization_setup

# Slow set (CI runs it too): reverse mode through the noisy sampled loop.
pytestmark = pytest.mark.slow

TS = np.linspace(0.0, 0.3, 31)


def test_gradient_through_noisy_loop_matches_central_differences():
    system, controller, x0, _ = stabilization_setup()
    sensors = scenarios.benchmark_sensors()
    loop = est.OutputFeedback(
        system, controller, est.AmbientObserver.from_design(sensors), sensors, key=7
    )
    cost = ambient.MonteCarloCost(np.asarray(x0)[None], TS, dt=0.01)

    def scaled(p):
        c = eqx.tree_at(lambda m: m.controller.K_P, loop, p[0] * loop.controller.K_P)
        return eqx.tree_at(lambda m: m.estimator.gain, c, p[1] * loop.estimator.gain)

    f = jax.jit(lambda p: cost(system, scaled(p)))
    p0 = jnp.array([1.0, 1.0])
    grad = np.asarray(jax.grad(f)(p0))
    eps = 1e-5
    fd = np.array(
        [(float(f(p0 + eps * e)) - float(f(p0 - eps * e))) / (2 * eps) for e in np.eye(2)]
    )
    assert np.all(np.abs(grad) > 1e-6), grad  # both gains matter
    np.testing.assert_allclose(grad, fd, rtol=1e-5, atol=1e-9)


def test_joint_tuning_of_pd_and_observer_gains_runs_and_lowers_the_cost():
    from ambient.experiments import JointGains
    from ambient.rigid_body import PDGains, sample_states

    system, controller, x0, _ = stabilization_setup()
    sensors = scenarios.benchmark_sensors()
    observer = est.AmbientObserver.from_design(sensors)
    loop = est.OutputFeedback(system, controller, observer, sensors, key=1)
    cost = ambient.MonteCarloCost(sample_states(0, 2), TS, dt=0.01)
    result = ambient.tune(JointGains(PDGains(), observer.gain), system, loop, cost, steps=3)
    assert np.all(np.isfinite(result.losses))
    assert result.losses[result.best_step] < result.losses[0]
    assert float(result.theta["log_gain"]) != 0.0
