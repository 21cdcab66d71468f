"""Fuzz the public constructors, simulate and simulate_batch with random shapes, dtypes,
NaN/inf, negative and zero tolerances, non-rotations and things of the wrong kind: whatever
they raise must be an ``ambient.AmbientError`` (issue 8).

Each argument is either a valid value or a fuzzed one, so most examples fail validation at
once; the few that run share a handful of compilations (one save grid, one state shape, a
fixed step limit, the default tolerances).
"""

import functools

import hypothesis.strategies as st
import jax.numpy as jnp
import numpy as np
from hypothesis import given, settings

import ambient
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
