"""What the estimators and their loops refuse at construction (issue 28, items 3 to 5):
singular measurement noise, gains of the wrong sign, sensor noise that is no standard
deviation, flags that are not booleans, loop parts that do not fit, seeds past int64 and
durations that are not whole sample periods."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import ambient
from ambient import estimation as est
from ambient import quadrotor as q
from ambient.experiments import attitude_scenarios as scenarios
from ambient.experiments import lee_setup, stabilization_setup
from ambient.experiments.estimation import run_batch

BENCH = scenarios.benchmark_sensors()


def _one_direction(s=BENCH):
    return est.SensorModel(s.references[:1], s.direction_std[:1], s.gyro_std, s.dt)


# -- item 3: the estimators refuse what they cannot run -----------------------------------------
@pytest.mark.parametrize(
    "build",
    [
        lambda: est.AmbientEKF(BENCH.noiseless()),
        lambda: est.AmbientEKF(BENCH.noiseless(), estimate_bias=True),
        lambda: est.MEKF(BENCH.noiseless()),
        lambda: q.navigation_ekf(q.Quadrotor(), q.mocap_sensors().noiseless()),
        lambda: q.navigation_ekf(q.Quadrotor(), q.mocap_sensors(position_std=0.0)),
    ],
    ids=["ekf", "ekf-bias", "mekf", "navigation", "navigation-no-position-noise"],
)
def test_filters_refuse_a_singular_measurement_covariance(build):
    # Before: built, and the first update returned NaN (H P H^T + 0 is singular).
    with pytest.raises(ambient.CovarianceError, match="singular"):
        build()


def test_filters_still_run_noiseless_data_on_a_noise_model():
    sc = scenarios.large_error_scenario(jax.random.PRNGKey(0), 0.0, noise=False, duration=0.05)
    got = est.AmbientEKF(BENCH).run(sc.data, sc.R[0])
    assert np.all(np.isfinite(np.asarray(got.R_hat)))


@pytest.mark.parametrize(
    "gains, error",
    [
        ({"k_P": -1.0}, ambient.GainConditionError),
        ({"k_P": 0.0}, ambient.GainConditionError),
        ({"k_P": float("nan")}, ambient.GainConditionError),
        ({"k_P": float("inf")}, ambient.GainConditionError),
        ({"k_P": True}, ambient.ArgumentTypeError),
        ({"k_I": -0.3}, ambient.GainConditionError),
        ({"k_I": float("nan")}, ambient.GainConditionError),
        ({"k_I": False}, ambient.ArgumentTypeError),
        ({"k_i": (1.0, -1.0)}, ambient.GainConditionError),
        ({"k_i": (1.0, float("nan"))}, ambient.GainConditionError),
        ({"k_i": (1.0, True)}, ambient.ArgumentTypeError),
        ({"k_i": (1.0,)}, ambient.ShapeError),
        ({"k_i": 2.0}, ambient.ArgumentTypeError),
    ],
)
def test_mahony_refuses_bad_gains(gains, error):
    name = next(iter(gains))
    with pytest.raises(error, match=name):
        est.Mahony(BENCH, **gains)


@pytest.mark.parametrize(
    "gains, error",
    [
        ({"k_P": -1.0}, ambient.GainConditionError),
        ({"k_P": float("nan")}, ambient.GainConditionError),
        ({"k_I": -0.3}, ambient.GainConditionError),
        ({"k_I": True}, ambient.ArgumentTypeError),
        ({"bias": "False"}, ambient.ArgumentTypeError),
    ],
)
def test_the_ahrs_mahony_wrapper_checks_its_gains_as_mahony_does(gains, error):
    from ambient.interop.ahrs import ahrs_mahony

    sc = scenarios.benchmark(jax.random.PRNGKey(0), duration=0.05)
    with pytest.raises(error, match=next(iter(gains))):
        ahrs_mahony(sc.data, BENCH, sc.R0_hat, **gains)


def test_mahony_accepts_good_gains():
    est.Mahony(BENCH, k_P=2, k_I=0.0, k_i=(1.0, 0.5))
    est.Mahony(BENCH, estimate_bias=False)


@pytest.mark.parametrize(
    "std, error",
    [
        ([float("nan"), 0.3], ambient.ArgumentError),
        ([0.4, float("inf")], ambient.ArgumentError),
        ([-0.4, 0.3], ambient.ArgumentError),
        ([True, True], ambient.ArgumentTypeError),
    ],
)
def test_sensor_noise_is_finite_and_non_negative(std, error):
    with pytest.raises(error, match="direction_std"):
        est.SensorModel(BENCH.references, jnp.asarray(std), BENCH.gyro_std, BENCH.dt)


def test_mocap_sensors_refuse_a_negative_magnetometer_std():
    with pytest.raises(ambient.ArgumentError, match=r"direction_std.*-1"):
        q.mocap_sensors(magnetometer_std=-1)
    with pytest.raises(ambient.ArgumentTypeError, match="direction_std"):
        q.mocap_sensors(magnetometer_std=True)


@pytest.mark.parametrize(
    "build",
    [
        lambda flag: est.AmbientEKF(BENCH, estimate_bias=flag),
        lambda flag: est.MEKF(BENCH, estimate_bias=flag),
        lambda flag: est.Mahony(BENCH, estimate_bias=flag),
        lambda flag: est.AmbientObserver.from_design(BENCH, estimate_bias=flag),
        lambda flag: est.design_observer(BENCH, estimate_bias=flag),
        lambda flag: q.navigation_ekf(q.Quadrotor(), estimate_bias=flag),
    ],
    ids=["ekf", "mekf", "mahony", "observer", "design", "navigation"],
)
@pytest.mark.parametrize("flag", ["False", 0, 1.0])
def test_boolean_options_take_booleans_only(build, flag):
    # Before: bool("False") is True, so estimate_bias="False" estimated the bias.
    with pytest.raises(ambient.ArgumentTypeError, match="estimate_bias"):
        build(flag)


# -- item 4: the parts of a loop are checked together -------------------------------------------
@pytest.fixture(scope="module")
def plants():
    system, pd, _, _ = stabilization_setup()
    plant, lee, _, _ = lee_setup(2)
    return system, pd, plant, lee


def test_output_feedback_refuses_an_estimator_for_other_directions(plants):
    system, pd, _, _ = plants
    for e in (est.AmbientEKF(_one_direction()), est.Mahony(_one_direction())):
        with pytest.raises(ambient.ShapeError, match=r"\((AmbientEKF|Mahony)\).*loop's sensors"):
            est.OutputFeedback(system, pd, e, BENCH)


def test_output_feedback_refuses_a_controller_for_another_plant(plants):
    system, _, _, lee = plants
    with pytest.raises(ambient.ShapeError, match=r"LeeController.*RigidBody"):
        est.OutputFeedback(system, lee, est.AmbientEKF(BENCH), BENCH)
    with pytest.raises(ambient.ShapeError, match=r"LeeController.*RigidBody"):
        est.OutputFeedback(system, lee, None, BENCH)


def test_navigation_feedback_refuses_parts_that_do_not_fit(plants):
    _, pd, plant, lee = plants
    s = q.mocap_sensors()
    with pytest.raises(ambient.ShapeError, match=r"PDStabilizer.*Quadrotor"):
        est.NavigationFeedback(plant, pd, q.navigation_ekf(plant), s, plant.specific_force)
    two = est.NavigationSensors(BENCH, 0.05, 0.01)
    with pytest.raises(ambient.ShapeError, match=r"NavigationEKF.*2 direction.*loop's sensors"):
        est.NavigationFeedback(plant, lee, q.navigation_ekf(plant, two), s, plant.specific_force)
    with pytest.raises(ambient.ShapeError, match="specific_force"):
        est.NavigationFeedback(plant, lee, None, s, lambda x, u: x[:2])


def test_loops_that_fit_are_built(plants):
    system, pd, plant, lee = plants
    est.OutputFeedback(system, pd, est.Mahony(BENCH), BENCH)
    s = q.mocap_sensors()
    est.NavigationFeedback(plant, lee, q.navigation_ekf(plant), s, plant.specific_force)


# -- item 5: seeds and counts -------------------------------------------------------------------
def test_scenario_takes_an_int_seed_like_the_rest_of_the_library():
    a = scenarios.scenario(3, duration=0.05)
    b = scenarios.scenario(jax.random.PRNGKey(3), duration=0.05)
    for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b), strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


@pytest.mark.parametrize(
    "draw",
    [
        lambda seed: scenarios.scenario(seed, duration=0.05),
        lambda seed: est.OutputFeedback(*stabilization_setup()[:2], None, BENCH, key=seed),
        lambda seed: est.OutputFeedback(*stabilization_setup()[:2], None, BENCH).with_key(seed),
        lambda seed: run_batch(est.Mahony(BENCH), scenarios.benchmark, 2, seed=seed),
        lambda seed: ambient.so3.random(seed),
    ],
    ids=["scenario", "output-feedback", "with-key", "study", "so3"],
)
def test_seeds_follow_one_rule(draw):
    with pytest.raises(ambient.ArgumentError, match="1180591620717411303424"):
        draw(2**70)
    with pytest.raises(ambient.ArgumentTypeError):
        draw(True)


@pytest.mark.parametrize("duration", [0.015, 1.005, 0.004])
def test_a_duration_is_a_whole_number_of_samples(duration):
    # Before: 0.015 s ran to 0.02 s unseen (and 0.004 s to 0.01 s).
    with pytest.raises(ambient.ArgumentError, match=rf"duration = {duration}.*dt = 0.01"):
        scenarios.scenario(jax.random.PRNGKey(0), duration=duration)


def test_whole_durations_keep_their_length():
    for duration, steps in ((0.02, 2), (37 * 0.01, 37)):
        assert scenarios.scenario(jax.random.PRNGKey(0), duration=duration).data.num_steps == steps
