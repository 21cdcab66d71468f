"""Fuzz the public constructors, simulate and simulate_batch with random shapes, dtypes,
NaN/inf, negative and zero tolerances, non-rotations and things of the wrong kind: whatever
they raise must be an ``ambient.AmbientError`` (issue 8).

Each argument is either a valid value or a fuzzed one, so most examples fail validation at
once; the few that run share a handful of compilations (one save grid, one state shape, a
fixed step limit, the default tolerances).
"""

import functools

import hypothesis.strategies as st
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings

import ambient
from ambient import estimation as est
from ambient import quadrotor as quad
from ambient import rigid_body as rb
from ambient.experiments import attitude_scenarios as scenarios
from ambient.rigid_body import sample_initial_state

TS = np.linspace(0.0, 1.0, 11)
R0 = np.diag([-1.0, -1.0, 1.0])
X0 = np.asarray(rb.pack_state(ambient.so3.exp(jnp.array([0.1, 0.2, 0.3])), jnp.zeros(3)))
REF = rb.paper_reference()


def _array(shape, dtype, fill, seed):
    rng = np.random.default_rng(seed)
    a = rng.normal(size=tuple(shape)) * 3
    if fill == "nan" and a.size:
        a.flat[0] = np.nan
    elif fill == "inf" and a.size:
        a.flat[-1] = np.inf
    elif fill == "zero":
        a = np.zeros(shape)
    if dtype == "complex":
        return a + 1j
    with np.errstate(invalid="ignore"):  # NaN cast to int is part of the fuzz
        return a.astype(
            {"float": np.float64, "float32": np.float32, "int": np.int64, "bool": bool}[dtype]
        )


ARRAYS = st.builds(
    _array,
    st.lists(st.integers(0, 4), max_size=3),
    st.sampled_from(["float", "float32", "int", "bool", "complex"]),
    st.sampled_from(["normal", "nan", "inf", "zero"]),
    st.integers(0, 5),
)
MATRICES = st.sampled_from(
    [
        np.eye(3),
        R0,
        2.0 * np.eye(3),
        np.diag([1.0, 1.0, -1.0]),
        np.zeros((3, 3)),
        np.full((3, 3), np.nan),
        -np.eye(3),
        np.eye(3) * (1 + 1e-5),
    ]
)
JUNK = st.sampled_from(
    [None, "abc", b"x", 1j, -1, 0, True, np.nan, np.inf, -np.inf, -1e-9, object(), {}, [1, [2, 3]]]
    + [(np.eye(3), np.zeros(3)), lambda t: t, int]
)
NUMBERS = st.floats(allow_nan=True, allow_infinity=True) | st.integers(-3, 3)
FUZZ = JUNK | ARRAYS | MATRICES | NUMBERS


def _either(valid, fuzz=FUZZ):
    return st.just(valid) | fuzz


def _only_ambient_errors(call):
    try:
        call()
    except ambient.AmbientError:
        pass
    # anything else propagates and fails the test, with its traceback


def _turn(x, u):
    return u[0] * jnp.array([-x[1], x[0]])


def _circle(x):
    return jnp.array([x @ x - 1.0])


CONSTRUCTORS = {
    "RigidBody": (rb.RigidBody, [None, 1.0]),
    "TorqueRigidBody": (rb.TorqueRigidBody, [np.eye(3), 1.0]),
    "PDStabilizer": (rb.PDStabilizer, [R0, 4.0, 2.0]),
    "PIDStabilizer": (rb.PIDStabilizer, [R0, 4.0, 1.0, 2.0]),
    "TrackingPD": (rb.TrackingPD, [REF, 4.0, 2.0]),
    "TrackingPDCrossTerm": (rb.TrackingPDCrossTerm, [REF, 4.0, 2.0, 1.0]),
    "TrackingCompensatedPD": (rb.TrackingCompensatedPD, [REF, 4.0, 2.0]),
    "TorqueFree": (rb.TorqueFree, [np.eye(3), R0]),
    "RigidBodyReference": (rb.RigidBodyReference, [REF.R, REF.Omega, REF.u]),
    "constant_reference": (rb.constant_reference, [R0, np.zeros(3)]),
    "ComputedTorque": (rb.ComputedTorque, [rb.PDStabilizer(R0, 4.0, 2.0), np.eye(3)]),
    "ConstrainedSystem": (ambient.ConstrainedSystem, [_turn, 2, 1, _circle, 1.0]),
    "StateFeedback": (ambient.StateFeedback, [np.ones((1, 2)), np.array([1.0, 0.0])]),
    "SampledStates": (
        ambient.SampledStates,
        [functools.partial(sample_initial_state, rate_radius=1.0), 0, 4],
    ),
}


@settings(max_examples=80)
@given(st.sampled_from(sorted(CONSTRUCTORS)), st.data())
def test_constructors_raise_only_ambient_errors(name, data):
    make, valid = CONSTRUCTORS[name]
    args = [data.draw(_either(v), label=f"arg{i}") for i, v in enumerate(valid)]
    _only_ambient_errors(lambda: make(*args))


# Tolerances and steps: valid values that keep one compilation, or values never valid.
BAD_TOLERANCES = st.sampled_from([0.0, -1.0, np.nan, np.inf, "1e-9", None, 1j, np.ones(2)])
TS_FUZZ = st.sampled_from(
    [TS[::-1], TS[:1], np.array([0.0, np.nan]), "ts", None, TS.reshape(1, -1), TS + 0j]
    + [np.zeros(11), np.array([[0.0, 1.0]]), (0.0, "1")]
)
SOLVERS = st.sampled_from([None, ambient.RK4(), "rk4", object()])
STEPS = st.sampled_from([None, 0.05, 0.1]) | st.sampled_from([0.0, -0.05, np.nan, 2.0, "0.1", 1j])
TOLS = st.sampled_from([None, 1e-6, 0.5, 1e9]) | BAD_TOLERANCES
SYSTEMS = _either(rb.RigidBody(k_e=1.0), JUNK | st.just(rb.RigidBody(k_e=200.0)))
CONTROLLERS = _either(rb.PDStabilizer(R0, 4.0, 2.0), JUNK | st.just(rb.TorqueFree()))


@settings(max_examples=40)
@given(
    SYSTEMS,
    CONTROLLERS,
    _either(X0, ARRAYS | MATRICES | JUNK | st.just(X0 * 1.1)),
    _either(TS, TS_FUZZ),
    SOLVERS,
    STEPS,
    st.just(1e-9) | BAD_TOLERANCES,
    st.just(1_000) | st.sampled_from([0, -1, 2.5, "10", None, np.nan]),
    TOLS,
    TOLS,
)
def test_simulate_raises_only_ambient_errors(
    system, controller, x0, ts, solver, dt, rtol, max_steps, manifold_tol, drift_tol
):
    def call():
        traj = ambient.simulate(
            system,
            controller,
            x0,
            ts,
            solver=solver,
            dt=dt,
            rtol=rtol,
            max_steps=max_steps,
            manifold_tol=manifold_tol,
            drift_tol=drift_tol,
            throw=False,
        )
        assert traj.status in ("success", "max_steps", "non_finite", "left_manifold", "diverged")

    _only_ambient_errors(call)


X0S = np.stack([X0, X0])


@settings(max_examples=25)
@given(
    SYSTEMS | st.just([rb.RigidBody(k_e=1.0), rb.RigidBody(k_e=2.0)]),
    CONTROLLERS | st.just([]),
    _either(X0S, ARRAYS | JUNK | st.just(X0S * 1.1) | st.just(X0)),
    _either(TS, TS_FUZZ),
    STEPS,
    _either(2, st.sampled_from([0, -1, 2.5, "2", None])),
    _either(1e-2, BAD_TOLERANCES),
    st.sampled_from([None, "err_R", ["err_R", "drift"]]) | st.sampled_from(["angle", 5, [1]]),
    _either(None, JUNK),
)
def test_simulate_batch_raises_only_ambient_errors(
    system, controller, x0s, ts, dt, chunk_size, threshold, converge_on, metadata
):
    def call():
        ambient.simulate_batch(
            system,
            controller,
            x0s,
            ts,
            solver=ambient.RK4() if dt is not None else None,
            dt=dt,
            max_steps=1_000,
            chunk_size=chunk_size,
            threshold=threshold,
            converge_on=converge_on,
            metadata=metadata,
            progress=False,
        )

    _only_ambient_errors(call)


# -- the surfaces added since (issue 16.7): the quadrotor, the design functions, tuning -------
# Beside "raises only AmbientErrors": where nothing is raised, the result holds no NaN (every
# array in it; an infinite rotor limit means "none"). Valid values are fixed, so the runs that pass validation share one
# compilation each.


def _finite_or_flagged(result):
    leaves = [
        np.asarray(a)
        for a in jax.tree_util.tree_leaves(result)
        if isinstance(a, np.ndarray | jax.Array) and np.issubdtype(np.asarray(a).dtype, np.number)
    ]
    for a in leaves:  # +-inf is meaningful (no rotor limits); NaN never is
        assert not np.any(np.isnan(a)), f"a NaN result without an error: {a}"


def _checked(call):
    def run():
        _finite_or_flagged(call())

    _only_ambient_errors(run)


QUAD = quad.Quadrotor()
HOVER = quad.hover_reference(QUAD)
LIN4 = ambient.LinearSystem(
    np.array([[0, 1, 0, 0], [0, 0, 0, 0], [0, 0, 0, 1], [0, 0, 0, 0.0]]),
    np.array([[0, 0], [1, 0], [0, 0], [0, 1.0]]),
)
LIN_T = ambient.linearize_along(rb.RigidBody(), REF.state, REF.u, np.linspace(0.0, 1.0, 3))
POLES = st.sampled_from(
    [
        [-1.0, -2.0, -3.0, -4.0],
        [-1 + 1j, -1 - 1j, -2.0, -3.0],
        [-1.0, -1.0, -1.0, -2.0],
        [-1 + 1j, -1.0, -2.0, -3.0],
        [np.nan, -1.0, -2.0, -3.0],
        [-1.0, -2.0],
    ]
)

NEW_CONSTRUCTORS = {
    "Quadrotor": (quad.Quadrotor, [4.34, np.diag([0.082, 0.0845, 0.1377])]),
    "LeeController": (
        lambda ref, model, k_x: quad.LeeController(ref, model, k_x=k_x, check_ts=None),
        [HOVER, QUAD, 16.0],
    ),
    "FlatReference": (quad.FlatReference, [quad.HarmonicPosition(), quad.PlanarHeading(), QUAD]),
    "HarmonicPosition": (quad.HarmonicPosition, [np.zeros(3), np.ones(3), 0.0, 0.0, 1.0]),
    "PlanarHeading": (quad.PlanarHeading, [0.5, 0.1]),
    "hover_reference": (quad.hover_reference, [QUAD, np.zeros(3), 0.0]),
    "allocation_matrix": (quad.allocation_matrix, [0.315, 8.004e-4]),
    "place": (ambient.place, [LIN4, [-1.0, -2.0, -3.0, -4.0]]),
    "lqr": (ambient.lqr, [LIN4, np.eye(4), np.eye(2)]),
    "LQRWeights": (ambient.LQRWeights, [LIN4, np.eye(4), np.eye(2)]),
    "PDGains": (rb.PDGains, [1e-3]),
    "TrackingPDGains": (rb.TrackingPDGains, [1e-3]),
    "MonteCarloCost": (
        functools.partial(ambient.MonteCarloCost, dt=0.05),
        [X0S, np.linspace(0.0, 0.1, 3)],
    ),
    "schedule_lqr": (
        ambient.schedule_lqr,
        [rb.RigidBody(), np.stack([X0, X0]), np.eye(12), np.eye(3)],
    ),
}


@settings(max_examples=60, deadline=None)
@given(st.sampled_from(sorted(NEW_CONSTRUCTORS)), st.data())
def test_new_surfaces_raise_only_ambient_errors_or_give_finite_results(name, data):
    make, valid = NEW_CONSTRUCTORS[name]
    fuzz = POLES | FUZZ if name == "place" else FUZZ
    args = [data.draw(_either(v, fuzz), label=f"arg{i}") for i, v in enumerate(valid)]
    _checked(lambda: make(*args))


@settings(max_examples=15, deadline=None)
@given(
    _either(np.eye(12), MATRICES | ARRAYS | JUNK),
    _either(np.eye(3), MATRICES | ARRAYS | JUNK),
    _either((0.0, 1.0), st.sampled_from([(1.0, 0.0), (0.0, np.nan), 3.0, None, ("a", 1)])),
    _either(1e-8, BAD_TOLERANCES),
    _either(1e-10, BAD_TOLERANCES),
    _either(3, st.sampled_from([0, 1, -2, 2.5, True, "3", None])),
)
def test_tvlqr_raises_only_ambient_errors(Q, R, t_span, rtol, atol, num_points):
    def call():
        gain = ambient.tvlqr(LIN_T, Q, R, t_span, rtol=rtol, atol=atol, num_points=num_points)
        return gain(jnp.asarray(0.5))

    _checked(call)


BAD_STEPS = st.sampled_from([0, -1, 2.5, "3", None, True, np.nan])


@settings(max_examples=20, deadline=None)
@given(
    _either(rb.PDGains(), JUNK),
    _either(rb.RigidBody(), JUNK),
    _either(rb.PDStabilizer(R0, 4.0, 2.0), JUNK),
    _either(ambient.MonteCarloCost(X0S, np.linspace(0.0, 0.1, 3), dt=0.05), JUNK),
    BAD_STEPS,
    _either(0.05, st.sampled_from([-0.1, 0.0, np.nan, np.inf, "0.1", None, True])),
)
def test_tune_raises_only_ambient_errors(par, system, controller, cost, steps, learning_rate):
    # steps is never valid here, so nothing is optimized (and nothing compiles).
    def call():
        ambient.tune(par, system, controller, cost, steps=steps, learning_rate=learning_rate)

    _only_ambient_errors(call)


@settings(max_examples=60, deadline=None)
@given(
    _either(4.34),
    _either(None, MATRICES | ARRAYS | JUNK),
    _either(9.81),
    _either(0.315),
    _either(8.004e-4),
    _either(1.0),
    _either(None, NUMBERS | JUNK),
)
def test_quadrotor_raises_only_ambient_errors(mass, inertia, gravity, arm, c_tau_f, k_e, f_max):
    # Constructing a Quadrotor compiles nothing, so this one takes many examples.
    def call():
        return quad.Quadrotor(
            mass, inertia, gravity=gravity, arm=arm, c_tau_f=c_tau_f, k_e=k_e, f_max=f_max
        )

    _checked(call)


# -- estimation, output feedback and the quadrotor designs (issue 28, item 9) -------------
# One sensor model (the benchmark's, dt = 0.01), one short run at rest (6 samples, written
# out: drawing it with scenario() costs a compilation) and one estimator of each kind: the few
# fuzzed calls that pass validation share their compilations.

SENSORS = scenarios.benchmark_sensors()
GYRO = np.zeros((6, 3))
DIRECTIONS = np.broadcast_to(np.asarray(SENSORS.references), (6, 2, 3)).copy()
NAV = quad.mocap_sensors()
NAV_EKF = quad.navigation_ekf(QUAD, NAV)
OTHER_SENSORS = st.sampled_from(
    [
        SENSORS.noiseless(),  # a filter refuses a zero direction_std
        est.SensorModel(SENSORS.references, SENSORS.direction_std, 0.01, 0.02),  # another dt
        est.SensorModel(SENSORS.references[:1], SENSORS.direction_std[:1], 0.01, 0.01),  # p=1
        est.SensorModel(SENSORS.references, SENSORS.direction_std, 0.01, 0.01, "random_walk"),
        NAV,
    ]
)
SENSOR_ARGS = _either(SENSORS, OTHER_SENSORS | JUNK)
STD = _either(0.01, NUMBERS | JUNK | st.just(1e300))  # a std whose square overflows

ESTIMATION_CONSTRUCTORS = {
    "SensorModel": (
        est.SensorModel,
        [SENSORS.references, SENSORS.direction_std, 0.01, 0.01, "constant", 0.01, 0.0],
    ),
    "NavigationSensors": (est.NavigationSensors, [NAV.directions, 0.05, 0.01]),
    "benchmark_sensors": (lambda b: scenarios.benchmark_sensors(bias_std=b), [0.01]),
    "mocap_sensors": (
        lambda p, g, a, m, dt, b: quad.mocap_sensors(
            position_std=p, gyro_std=g, accel_std=a, magnetometer_std=m, dt=dt, bias_std=b
        ),
        [0.01, 0.005, 0.05, 0.05, 0.01, 0.0],
    ),
    "check_initial_estimate": (est.check_initial_estimate, [np.eye(3), 0.01 * np.eye(3)]),
    "initial_estimate": (
        scenarios.initial_estimate,
        [jax.random.PRNGKey(0), np.eye(3), "angle", 0.1],
    ),
    "benchmark_rates": (scenarios.benchmark_rates, [5, 0.01]),
    "AmbientEKF": (
        lambda s, k, b, n: est.AmbientEKF(s, k_e=k, estimate_bias=b, update_substeps=n),
        [SENSORS, 1.0, False, 8],
    ),
    "MEKF": (est.MEKF, [SENSORS, False]),
    "Mahony": (est.Mahony, [SENSORS, True, 1.0, 0.3, (1.0, 1.0)]),
    "design_observer": (
        lambda s, k, b, w: est.design_observer(s, k_e=k, estimate_bias=b, bias_walk_std=w),
        [SENSORS, 1.0, True, None],
    ),
    "design_observer_poles": (
        lambda s, p: est.design_observer(s, poles=p),
        [SENSORS, -np.arange(1.0, 10.0)],
    ),
    "AmbientObserver.from_design": (
        lambda s, k: est.AmbientObserver.from_design(s, k_e=k),
        [SENSORS, 1.0],
    ),
    "NavigationEKF": (
        lambda s, g, k, b, n: est.NavigationEKF(s, g, k_e=k, estimate_bias=b, update_substeps=n),
        [NAV, np.array([0.0, 0.0, 9.81]), 1.0, False, 8],
    ),
    "navigation_ekf": (
        lambda q, s, k, b: quad.navigation_ekf(q, s, k_e=k, estimate_bias=b),
        [QUAD, NAV, 1.0, True],
    ),
}


@settings(max_examples=120, deadline=None)
@given(st.sampled_from(sorted(ESTIMATION_CONSTRUCTORS)), st.data())
def test_estimation_constructors_raise_only_ambient_errors(name, data):
    make, valid = ESTIMATION_CONSTRUCTORS[name]
    args = [
        data.draw(SENSOR_ARGS if isinstance(v, est.SensorModel) else _either(v), label=f"arg{i}")
        for i, v in enumerate(valid)
    ]
    _only_ambient_errors(lambda: make(*args))


@settings(max_examples=30, deadline=None)
@given(
    _either(0, JUNK | st.just(2**70) | st.just(jax.random.PRNGKey(1))),
    st.just(None) | SENSOR_ARGS,
    _either(0.05, NUMBERS | JUNK | st.just(0.055) | st.just(1e300)),
    st.sampled_from(["gaussian", "angle", "haar"]) | FUZZ,
    _either(0.1, NUMBERS | JUNK),
    STD,
)
def test_scenario_raises_only_ambient_errors(key, sensors, duration, initial, error, P0_std):
    # Traced by eval_shape, not run: what scenario checks is static (the key's kind, the
    # sensors, duration, initial, the stds), and a run would compile the draw and the scan.
    def call():
        jax.eval_shape(
            lambda: scenarios.scenario(
                key, sensors, duration=duration, initial=initial, initial_error=error,
                P0_std=P0_std,
            )
        )  # fmt: skip

    _only_ambient_errors(call)


def _estimators():
    return {
        "Mahony": est.Mahony(SENSORS),
        "MEKF": est.MEKF(SENSORS),
        "AmbientEKF": est.AmbientEKF(SENSORS),
        "AmbientObserver": est.AmbientObserver.from_design(SENSORS),
    }


ESTIMATORS = _estimators()
SAMPLES = (
    ARRAYS | JUNK | st.sampled_from([np.zeros((6, 3)), np.zeros((6, 2, 3)), np.zeros((5, 3))])
)


@settings(max_examples=40, deadline=None)
@given(
    st.sampled_from(sorted(ESTIMATORS)),
    _either(GYRO, SAMPLES),
    _either(DIRECTIONS, SAMPLES),
    _either(0.01, st.sampled_from([0.02, 0.0, -0.01, np.nan, "0.01", None, True])),
    _either(np.eye(3), MATRICES | ARRAYS | JUNK),
    st.sampled_from([None, 0.01 * np.eye(3)]) | MATRICES | ARRAYS | JUNK,
    st.booleans(),
)
def test_estimator_run_raises_only_ambient_errors(name, gyro, directions, dt, R0, P0, wrap):
    data = est.SensorData(gyro, directions, dt) if wrap else (gyro, directions, dt)
    _only_ambient_errors(lambda: ESTIMATORS[name].run(data, R0, P0))


NAV_X0 = np.asarray(NAV_EKF.layout.pack(jnp.zeros(3), jnp.zeros(3), jnp.eye(3)))
NAV_P0 = 1e-4 * np.eye(9)


@settings(max_examples=25, deadline=None)
@given(
    _either(np.zeros((6, 6)), ARRAYS | JUNK | st.just(np.zeros((5, 6)))),
    _either(np.zeros((6, 6)), ARRAYS | JUNK | st.just(np.zeros((6, 3)))),
    _either(0.01, st.sampled_from([0.02, 0.0, np.nan, None])),
    _either(NAV_X0, ARRAYS | JUNK | st.just(np.zeros(15))),
    _either(NAV_P0, MATRICES | ARRAYS | JUNK),
    st.booleans(),
)
def test_navigation_run_raises_only_ambient_errors(imu, outputs, dt, x0, P0, wrap):
    data = est.NavigationData(imu, outputs, dt) if wrap else (imu, outputs, dt)
    _only_ambient_errors(lambda: NAV_EKF.run(data, x0, P0))


# Output feedback: parts that fit, parts of the other plant (the quadrotor's), and junk.
RB = rb.RigidBody()
PD = rb.PDStabilizer(R0, 4.0, 2.0)
LEE = quad.LeeController(HOVER, QUAD, check_ts=None)  # a quadrotor controller, built at once
LOOP = est.OutputFeedback(RB, PD, ESTIMATORS["Mahony"], SENSORS)
KEYS = _either(0, JUNK | st.sampled_from([2**70, jax.random.PRNGKey(3), jax.random.key(3)]))
NAMES = st.sampled_from(["R", "Omega", "x", "v", "nope"]) | JUNK | ARRAYS


@settings(max_examples=60, deadline=None)
@given(
    _either(RB, JUNK | st.just(QUAD)),
    _either(PD, JUNK | st.just(LEE)),
    st.sampled_from([ESTIMATORS["Mahony"], None, est.MEKF(SENSORS)])
    | st.just(est.Mahony(est.SensorModel(SENSORS.references, SENSORS.direction_std, 0.01, 0.02)))
    | st.just(NAV_EKF)
    | JUNK,
    SENSOR_ARGS,
    KEYS,
    _either(None, st.just(100.0) | NUMBERS | JUNK),
    STD,
    _either(None, MATRICES | ARRAYS | JUNK),
    _either("R", NAMES),
    _either("Omega", NAMES),
)
def test_output_feedback_raises_only_ambient_errors(
    system, controller, estimator, sensors, key, rate, error_std, P0, rotation, rate_name
):
    def call():
        loop = est.OutputFeedback(
            system, controller, estimator, sensors, key=key, rate=rate,
            initial_error_std=error_std, P0=P0, rotation=rotation, angular_velocity=rate_name,
        )  # fmt: skip
        loop.with_key(key)

    _only_ambient_errors(call)
    _only_ambient_errors(lambda: LOOP.with_key(key))


@settings(max_examples=40, deadline=None)
@given(
    _either(QUAD, JUNK | st.just(RB)),
    _either(LEE, JUNK | st.just(PD)),
    _either(NAV_EKF, JUNK | st.just(ESTIMATORS["MEKF"]) | st.just(None)),
    _either(NAV, JUNK | st.just(SENSORS)),
    _either(QUAD.specific_force, JUNK | st.just(lambda x, u: x)),
    KEYS,
    _either(None, MATRICES | ARRAYS | JUNK | st.just(1e-4 * np.eye(9))),
    _either(1.0, NUMBERS | JUNK),
    st.lists(_either("x", NAMES), min_size=4, max_size=4),
)
def test_navigation_feedback_raises_only_ambient_errors(
    system, controller, estimator, sensors, force, key, P0, scale, names
):
    def call():
        est.NavigationFeedback(
            system, controller, estimator, sensors, force, key=key, P0=P0,
            initial_error_scale=scale, position=names[0], velocity=names[1],
            rotation=names[2], angular_velocity=names[3],
        ).with_key(key)  # fmt: skip

    _only_ambient_errors(call)


# The quadrotor designs at hover (one linearization point, the default weights unless fuzzed)
# and Lee's controller (check_ts: one grid or none).
W = quad.default_weights(QUAD)
POSITIONS = _either((0.0, 0.0, 0.0), ARRAYS | JUNK)
QUAD_DESIGNS = {
    "hover_lqr": (
        lambda q, Q, R, p, y: quad.hover_lqr(q, Q, R, position=p, yaw=y),
        [QUAD, W[0], W[1], (0.0, 0.0, 0.0), 0.0],
    ),
    "hover_lqi": (
        lambda q, Q, R, Qi, p, y: quad.hover_lqi(q, Q, R, Qi, position=p, yaw=y),
        [QUAD, W[0], W[1], np.eye(3), (0.0, 0.0, 0.0), 0.0],
    ),
    "default_weights": (
        lambda q, p, v, a, r, f, y: quad.default_weights(
            q, position=p, velocity=v, attitude=a, rate=r, rotor_thrust=f, yaw_thrust=y
        ),
        [QUAD, None, None, 0.05, None, None, None],
    ),
    "vehicle_time_scale": (quad.vehicle_time_scale, [QUAD]),
    "hover_state": (quad.hover_state, [(0.0, 0.0, 0.0), 0.0]),
    "lee_case1_reference": (quad.lee_case1_reference, [QUAD]),
    "LeeController": (
        lambda r, q, kx, kv, kR, kO, ts: quad.LeeController(
            r, q, k_x=kx, k_v=kv, k_R=kR, k_Omega=kO, check_ts=ts
        ),
        [HOVER, QUAD, 16.0, 5.6, 8.81, 2.54, None],
    ),
}
# These linearize the vehicle at hover (one compilation, 4-8 s on 2 cores): the slow set.
HOVER_DESIGNS = {
    "hover_lqr": QUAD_DESIGNS.pop("hover_lqr"),
    "hover_lqi": QUAD_DESIGNS.pop("hover_lqi"),
    "hover_linearization": (quad.hover_linearization, [QUAD, (0.0, 0.0, 0.0), 0.0]),
    "HoverLQRWeights": (
        lambda q, Q, R, p, y: quad.HoverLQRWeights(q, Q, R, position=p, yaw=y),
        [QUAD, W[0], W[1], (0.0, 0.0, 0.0), 0.0],
    ),
}


def _fuzz_designs(designs, name, data):
    make, valid = designs[name]
    args = [data.draw(_either(v), label=f"arg{i}") for i, v in enumerate(valid)]
    _checked(lambda: make(*args))


@settings(max_examples=60, deadline=None)
@given(st.sampled_from(sorted(QUAD_DESIGNS)), st.data())
def test_quadrotor_designs_raise_only_ambient_errors_or_give_finite_results(name, data):
    _fuzz_designs(QUAD_DESIGNS, name, data)


@pytest.mark.slow
@settings(max_examples=40, deadline=None)
@given(st.sampled_from(sorted(HOVER_DESIGNS)), st.data())
def test_hover_designs_raise_only_ambient_errors_or_give_finite_results(name, data):
    _fuzz_designs(HOVER_DESIGNS, name, data)


@pytest.mark.slow
@settings(max_examples=12, deadline=None)
@given(
    _either(QUAD, JUNK),
    _either(HOVER, JUNK | st.just(REF)),
    _either((0.0, 0.2), st.sampled_from([(0.2, 0.0), (0.0, np.nan), 3.0, None, ("a", 1)])),
    _either(W[0], MATRICES | ARRAYS | JUNK),
    _either(W[1], MATRICES | ARRAYS | JUNK),
    _either(5, st.sampled_from([0, 1, -2, 2.5, True, "3", None])),
    _either(5, st.sampled_from([0, 1, -2, 2.5, True, "3", None])),
    _either(1e-8, BAD_TOLERANCES),
)
def test_tracking_tvlqr_raises_only_ambient_errors(q, ref, t_span, Q, R, num, check, tol):
    def call():
        gain = quad.tracking_tvlqr(
            q, ref, t_span, Q, R, num_points=num, check_points=check, tol=tol
        )
        return gain(jnp.asarray(0.1), jnp.asarray(HOVER.state(0.0)), jnp.zeros(0))

    _checked(call)
