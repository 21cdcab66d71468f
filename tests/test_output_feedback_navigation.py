"""The quadrotor closed on the navigation EKF (issue 19, item 3): the accelerometer's specific
force against the model's own acceleration, the loop's argument checks, and (slow) the
zero-noise loop against the full-state sampled one."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest

import ambient
from ambient import estimation as est
from ambient import quadrotor as q
from ambient.experiments import ambient_setup, lee_setup
from ambient.experiments import attitude_scenarios as scenarios


def test_specific_force_is_the_acceleration_less_gravity_in_the_body_frame():
    rng = np.random.default_rng(0)
    for f_max in (None, 12.0):
        plant = q.Quadrotor(f_max=f_max)
        R = ambient.so3.exp(jnp.asarray(rng.normal(size=3)))
        x = q.pack_state(rng.normal(size=3), rng.normal(size=3), R, rng.normal(size=3))
        u = jnp.asarray([50.0, 0.3, -0.2, 0.1])
        dv = np.asarray(eqx.filter_jit(plant.dynamics)(x, u))[3:6]
        expected = np.asarray(R).T @ (dv - 9.81 * q.E3)  # R^T (dv/dt - g e3)
        got = eqx.filter_jit(plant.specific_force)(x, u)
        np.testing.assert_allclose(got, expected, atol=1e-12)


def test_navigation_loop_refuses_parts_that_do_not_fit():
    plant, lee, _, _ = lee_setup(2)
    s = q.mocap_sensors()
    ekf = q.navigation_ekf(plant)
    with pytest.raises(ambient.ArgumentTypeError, match="NavigationEKF"):
        est.NavigationFeedback(plant, lee, est.AmbientEKF(scenarios.benchmark_sensors()), s,
                               plant.specific_force)  # fmt: skip
    with pytest.raises(ambient.ArgumentTypeError, match="NavigationSensors"):
        est.NavigationFeedback(
            plant, lee, ekf, scenarios.benchmark_sensors(), plant.specific_force
        )
    with pytest.raises(ambient.ArgumentTypeError, match="specific_force"):
        est.NavigationFeedback(plant, lee, ekf, s, 9.81)
    with pytest.raises(ambient.ArgumentTypeError, match="position=..."):
        est.NavigationFeedback(plant, lee, ekf, s, plant.specific_force, position="p")
    with pytest.raises(ambient.SampleRateError, match="same dt"):
        est.NavigationFeedback(plant, lee, q.navigation_ekf(plant, q.mocap_sensors(dt=0.02)), s,
                               plant.specific_force)  # fmt: skip
    with pytest.raises(ambient.CovarianceError):
        est.NavigationFeedback(plant, lee, ekf, s, plant.specific_force, P0=-np.eye(9))
    with pytest.raises(ambient.ArgumentError, match="initial_error_scale"):
        est.NavigationFeedback(plant, lee, ekf, s, plant.specific_force, initial_error_scale=-1)


TS = np.linspace(0.0, 2.0, 21)


def _zero_noise_gap(case, setup):
    plant, controller, x0, _ = setup(case)
    clean = q.mocap_sensors().noiseless()
    # the filter keeps its noise model (it needs a positive R), fed clean samples
    ekf = q.navigation_ekf(plant)
    full = est.NavigationFeedback(plant, controller, None, clean, plant.specific_force)
    nav = est.NavigationFeedback(
        plant, controller, ekf, clean, plant.specific_force, initial_error_scale=0.0
    )
    a, b = (ambient.simulate(plant, c, x0, TS, solver=ambient.RK4(), dt=0.01) for c in (full, nav))
    assert a.status == b.status == "success"
    return np.max(np.abs(a.xs - b.xs)), np.max(np.abs(a.xs - a.xs[0]))


@pytest.mark.slow  # compiles two loops per case and controller
@pytest.mark.parametrize("setup", [lee_setup, ambient_setup], ids=["lee", "lqr"])
def test_zero_noise_case2_follows_the_full_state_loop_to_rounding(setup):
    # Case 2 turns about e1 only, so Omega is affine over each held period and the filter's
    # RK4 step with the gyro linear between its samples is the plant's RK4 step: the same
    # arithmetic, and the loops agree to rounding while the vehicle turns over.
    gap, motion = _zero_noise_gap(2, setup)
    assert motion > 1.0
    assert gap < 1e-9, gap


@pytest.mark.slow
def test_zero_noise_case1_follows_the_full_state_loop_to_the_filters_discretization():
    # In 3-D the gyroscopic term makes Omega curve within a period; the filter's linear gyro
    # then differs from the plant's RK4 stages by O(dt^3) a step: measured 4e-4 over 2 s
    # (Lee), against metres of motion.
    gap, motion = _zero_noise_gap(1, lee_setup)
    assert motion > 1.0
    assert gap < 2e-3, gap
