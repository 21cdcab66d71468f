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
from hypothesis import given, settings

import ambient
from ambient import quadrotor as quad
from ambient import rigid_body as rb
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
