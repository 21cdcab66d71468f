"""Issue 16: the design functions, references, parameters and options refuse what is not
valid, each class with at least two instances; valid inputs keep their results."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import ambient
import ambient.quadrotor as quad
import ambient.rigid_body as rb

# -- 16.2 design functions validate every argument -------------------------------------------


@pytest.fixture(scope="module")
def double_integrators():
    # Two decoupled double integrators: rank(B) = 2, controllable (python-control's test of
    # a pole repeated beyond rank(B) uses a system of this kind).
    A = np.array([[0, 1, 0, 0], [0, 0, 0, 0], [0, 0, 0, 1], [0, 0, 0, 0.0]])
    B = np.array([[0, 0], [1, 0], [0, 0], [0, 1.0]])
    return ambient.LinearSystem(A, B)


def test_place_accepts_what_scipy_can_place(double_integrators):
    lin = double_integrators
    for poles in ([-1, -1, -2, -3], [-1 + 1j, -1 - 1j, -2, -3]):
        K = ambient.place(lin, poles)
        got = np.sort_complex(np.linalg.eigvals(lin.A - lin.B @ K))
        np.testing.assert_allclose(got, np.sort_complex(np.asarray(poles, complex)), atol=1e-9)


@pytest.mark.parametrize(
    ("poles", "match"),
    [
        ([-0.5, -0.5, -0.5, -8.0], r"pole -0.5 is repeated 3 times.*rank\(B\) = 2"),
        ([-2, -2, -2, -2], r"pole -2 is repeated 4 times.*rank\(B\) = 2"),
        ([-1 + 1j, -1, -2, -3], r"poles\[0\] = -1\+1j is complex but its conjugate -1-1j"),
        ([-1 + 1j, -1 + 1j, -1 - 1j, -3], r"poles\[0\] = -1\+1j is complex"),
        ([np.nan, -1, -2, -3], r"poles\[0\] = nan is not finite"),
        ([-1, -np.inf, -2, -3], r"poles\[1\] = -inf is not finite"),
    ],
)
def test_place_names_the_pole_it_cannot_place(double_integrators, poles, match):
    with pytest.raises(ambient.PolePlacementError, match=match) as e:
        ambient.place(double_integrators, poles)
    assert isinstance(e.value, ambient.ArgumentError)


def test_place_refuses_a_gain_that_misses_the_poles(double_integrators):
    # SciPy's iteration does not converge for this set (it only warns) and its gain puts
    # the closed loop far from the request: refused, not returned.
    with pytest.raises(ambient.PolePlacementError, match="did not place the pole"):
        ambient.place(double_integrators, [-1 + 1j, -1 - 1j, -2, -2])


@pytest.mark.parametrize("poles", [["a", "b", "c", "d"], [True, True, False, False]])
def test_place_refuses_poles_that_are_not_numbers(double_integrators, poles):
    with pytest.raises(ambient.ArgumentTypeError, match="poles must be an array of numbers"):
        ambient.place(double_integrators, poles)


@pytest.mark.parametrize(("which", "bad"), [("Q", 1j * np.eye(4)), ("R", np.eye(2) + 1e-3j)])
def test_lqr_refuses_complex_weights(double_integrators, which, bad):
    weights = {"Q": np.eye(4), "R": np.eye(2)} | {which: bad}
    with pytest.raises(ambient.ArgumentTypeError, match=f"{which} must be real, got complex"):
        ambient.lqr(double_integrators, weights["Q"], weights["R"])


@pytest.fixture(scope="module")
def paper_tracking():
    body = rb.RigidBody()
    ref = rb.paper_reference()
    return ref, ambient.linearize_along(body, ref.state, ref.u, np.linspace(0.0, 1.0, 3))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"rtol": -1e-8}, "rtol must be a finite positive tolerance"),
        ({"rtol": np.nan}, "rtol must be a finite positive tolerance"),
        ({"atol": 0.0}, "atol must be a finite positive tolerance"),
        ({"num_points": 1}, "num_points must be an integer >= 2"),
        ({"t_span": (0.0, np.nan)}, r"t_span must be \(t0, t1\) with t0 < t1"),
    ],
)
def test_tvlqr_refuses_bad_tolerances_and_grids(paper_tracking, kwargs, match):
    _, lin = paper_tracking
    args = {"t_span": (0.0, 1.0)} | kwargs
    t_span = args.pop("t_span")
    with pytest.raises(ambient.ArgumentError, match=match):
        ambient.tvlqr(lin, np.eye(12), np.eye(3), t_span, **args)


def test_tvlqr_refuses_complex_weights(paper_tracking):
    _, lin = paper_tracking
    for Q, R in ((np.eye(12) * (1 + 1j), np.eye(3)), (np.eye(12), np.eye(3) * 1j)):
        with pytest.raises(ambient.ArgumentTypeError, match="must be real, got complex"):
            ambient.tvlqr(lin, Q, R, (0.0, 1.0))


@pytest.mark.parametrize("tol", [np.nan, -1e-8, 0.0, np.inf])
def test_reference_checks_refuse_tolerances_that_switch_them_off(paper_tracking, tol):
    ref, _ = paper_tracking
    body = rb.RigidBody()
    with pytest.raises(ambient.ArgumentError, match="tol must be a finite positive tolerance"):
        ambient.linearize_along(body, ref.state, ref.u, np.linspace(0.0, 1.0, 3), tol=tol)
    with pytest.raises(ambient.ArgumentError, match="tol must be a finite positive tolerance"):
        ref.check(np.linspace(0.0, 1.0, 3), tol=tol)


@pytest.mark.parametrize(
    ("ts", "error", "match"),
    [
        (np.zeros(0), ambient.ShapeError, r"at least 2 times, got shape \(0,\)"),
        (np.array([0.5]), ambient.ShapeError, r"at least 2 times, got shape \(1,\)"),
        (np.array([0.0, 1.0, 0.5]), ambient.ArgumentError, r"ts\[2\] = 0.5 <= ts\[1\] = 1.0"),
        (np.array([0.0, np.nan]), ambient.NonFiniteError, "ts must be finite"),
    ],
)
def test_linearize_along_refuses_bad_grids(paper_tracking, ts, error, match):
    ref, _ = paper_tracking
    with pytest.raises(error, match=match):
        ambient.linearize_along(rb.RigidBody(), ref.state, ref.u, ts)


# -- 16.3 references are checked as functions -------------------------------------------------
# One structure for every flat reference below (module functions with array parameters), so
# the jump check compiles once: a kink of size `kink` in x (a jump in v) at t = 1.05, and a
# turn of the heading by `turn` radians at t = 0.55 (a jump in R_d).


def _kinked_position(kink, t):
    return jnp.array([kink * jnp.where(t < 1.05, 0.0, t - 1.05), 0.0, 0.0]) + 0.0 * t


def _turning_heading(turn, t):
    a = jnp.where(t < 0.55, 0.0, turn) + 0.0 * t
    return jnp.stack([jnp.cos(a), jnp.sin(a), jnp.zeros_like(a)])


def _flat(model, kink, turn):
    P = jax.tree_util.Partial
    return quad.FlatReference(
        P(_kinked_position, jnp.asarray(kink)), P(_turning_heading, jnp.asarray(turn)), model
    )


@pytest.fixture(scope="module")
def model():
    return quad.Quadrotor()


CHECK_TS = np.linspace(0.0, 2.0, 21)


def test_a_smooth_flat_reference_passes(model):
    ref = _flat(model, 0.0, 0.0)
    lin = ref.linearize(model, CHECK_TS)
    assert isinstance(lin, ambient.TrajectoryLinearization)
    quad.LeeController(ref, model, check_ts=CHECK_TS)


@pytest.mark.parametrize(
    ("kink", "turn", "where", "entry"),
    [
        (0.1, 0.0, r"between t = 1 and t = 1.1", r"v_1"),  # the velocity jumps
        (0.0, 0.5, r"between t = 0.5 and t = 0.6", r"R_\d\d"),  # the attitude jumps
    ],
)
def test_a_flat_reference_that_jumps_is_refused(model, kink, turn, where, entry):
    ref = _flat(model, kink, turn)
    # Every sample time on its own is fine: the pointwise residuals pass.
    res = ambient.TrajectoryLinearization(model, ref.state, ref.u).residuals(CHECK_TS)
    assert np.max(res["dynamics"]) < 1e-8 and np.max(res["manifold"]) < 1e-8
    with pytest.raises(ambient.ReferenceTrajectoryError, match=f"jumps {where}.*{entry}"):
        ambient.linearize_along(model, ref.state, ref.u, CHECK_TS, tol=1e-10)
    with pytest.raises(ambient.ReferenceTrajectoryError, match=f"jumps {where}"):
        quad.tracking_tvlqr(model, ref, (0.0, 2.0), num_points=21, check_points=21)
    with pytest.raises(ambient.ReferenceTrajectoryError, match=f"jumps {where}.*{entry}"):
        quad.LeeController(ref, model, check_ts=CHECK_TS)


def _jumping_rate(jump, t):
    # A steady spin about e3 whose rate steps from 1 to 1 + jump at t = 0.55; R integrates
    # the rate exactly on both sides (so dR/dt = R hat(Omega) holds at every sample).
    w = jnp.where(t < 0.55, 1.0, 1.0 + jump)
    angle = jnp.where(t < 0.55, t, 0.55 + (1.0 + jump) * (t - 0.55))
    return w, angle


def _rate_R(jump, t):
    _, a = _jumping_rate(jump, t)
    c, s = jnp.cos(a), jnp.sin(a)
    return jnp.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rate_Omega(jump, t):
    w, _ = _jumping_rate(jump, t)
    return jnp.array([0.0, 0.0, 1.0]) * w


def _rate_u(jump, t):
    return jnp.zeros(3) + 0.0 * t


def _spin(jump):
    P = jax.tree_util.Partial
    j = jnp.asarray(jump)
    return rb.RigidBodyReference(P(_rate_R, j), P(_rate_Omega, j), P(_rate_u, j))


def test_a_rigid_body_reference_whose_rate_jumps_is_refused():
    ts = np.linspace(0.0, 1.0, 11)
    _spin(0.0).check(ts)  # the smooth spin passes
    ref = _spin(0.5)
    assert max(np.max(r) for r in ref.residuals(ts).values()) < 1e-12  # pointwise fine
    with pytest.raises(ambient.ReferenceTrajectoryError, match=r"between t = 0.5 and t = 0.6"):
        ref.check(ts)
    with pytest.raises(ambient.ReferenceTrajectoryError, match=r"jumps.*Omega_3"):
        rb.TrackingPD(ref, 4.0, 2.0, check_ts=ts)
    with pytest.raises(ambient.ReferenceTrajectoryError, match=r"between t = 0.5 and t = 0.6"):
        ambient.linearize_along(rb.RigidBody(), ref.state, ref.u, ts)


def test_controllers_refuse_a_reference_of_another_model(model):
    flat = _flat(model, 0.0, 0.0)
    for law in (rb.TrackingPD, rb.TrackingCompensatedPD):
        with pytest.raises(ambient.ArgumentTypeError, match="got a FlatReference"):
            law(flat, 4.0, 2.0)
    for ref in (rb.paper_reference(), np.eye(3)):
        with pytest.raises(ambient.ArgumentTypeError, match="must be an ambient.quadrotor.Flat"):
            quad.LeeController(ref, model)


# -- 16.5 parameters everywhere -----------------------------------------------------------------


@pytest.mark.parametrize(
    "build",
    [
        lambda: quad.Quadrotor(mass=True),
        lambda: quad.Quadrotor(arm=False),
        lambda: quad.Quadrotor(gravity=True),
        lambda: rb.RigidBody(k_e=True),
        lambda: ambient.spherical_pendulum.system(length=True),
        lambda: ambient.sample_ball(0, 3, radius=True),
    ],
)
def test_booleans_are_not_numbers(build):
    with pytest.raises(ambient.ArgumentTypeError, match="got bool"):
        build()


def test_lee_gains_refuse_booleans_and_non_positive_values(model):
    ref = quad.hover_reference(model)
    with pytest.raises(ambient.ArgumentTypeError, match="k_R must be a positive number"):
        quad.LeeController(ref, model, k_R=True, check_ts=None)
    with pytest.raises(ambient.GainConditionError, match="k_x must be a positive number"):
        quad.LeeController(ref, model, k_x=-1.0, check_ts=None)


@pytest.mark.parametrize(("arm", "c"), [(0.0, 8e-4), (-0.3, 8e-4), (0.3, np.nan), (0.3, -1.0)])
def test_allocation_refuses_a_degenerate_geometry(arm, c):
    with pytest.raises(ambient.ArgumentError, match=r"(arm|c_tau_f) must be a positive number"):
        quad.allocation_matrix(arm, c)


def test_allocation_keeps_lee_s_matrix():
    d, c = quad.LEE_ARM if hasattr(quad, "LEE_ARM") else 0.315, 8.004e-4
    A = quad.allocation_matrix(d, c)
    expected = np.array([[1, 1, 1, 1], [0, -d, 0, d], [d, 0, -d, 0], [-c, c, -c, c]])
    np.testing.assert_array_equal(A, expected)


@pytest.mark.parametrize(
    "build",
    [
        lambda: quad.HarmonicPosition(frequency=np.nan),
        lambda: quad.HarmonicPosition(offset=(0.0, np.nan, 0.0)),
        lambda: quad.PlanarHeading(rate=np.inf),
        lambda: quad.PlanarHeading(yaw=np.nan),
    ],
)
def test_reference_parameters_must_be_finite(build):
    with pytest.raises(
        (ambient.ArgumentError, ambient.NonFiniteError), match="must be (a )?finite"
    ):
        build()


@pytest.mark.parametrize(
    "sample",
    [
        lambda: ambient.sample_rotations(0, -3),
        lambda: ambient.sample_ball(0, -1, 1.0),
        lambda: rb.sample_states(0, -2),
        lambda: rb.sample_principal_moments(0, -1, 1.0, 2.0),
        lambda: rb.sample_inertia(0, 0, 1.0, 2.0),
    ],
)
def test_samplers_refuse_negative_counts_before_jax_random(sample, monkeypatch):
    def boom(*args, **kwargs):  # pragma: no cover - must not be reached
        raise AssertionError("jax.random was called with a bad count")

    monkeypatch.setattr(jax.random, "split", boom)
    monkeypatch.setattr(jax.random, "uniform", boom)
    with pytest.raises(ambient.ArgumentError, match="n must be a positive integer"):
        sample()


@pytest.fixture(scope="module")
def small_batch():
    body = rb.RigidBody()
    ctrl = rb.PDStabilizer(np.eye(3), 4.0, 2.0)
    x0s = np.stack([rb.pack_state(np.eye(3), np.zeros(3))] * 2)
    return body, ctrl, x0s, np.linspace(0.0, 0.1, 3)


@pytest.mark.parametrize(
    ("option", "value", "match"),
    [
        ("progress", "yes", "progress must be True, False or None"),
        ("fast", "yes", "fast must be True, False or None"),
        ("history", "yes", "history must be True or False"),
        ("fast", 1, "fast must be True, False or None"),
    ],
)
def test_batch_flags_are_refused_alike(small_batch, option, value, match):
    body, ctrl, x0s, ts = small_batch
    with pytest.raises(ambient.ArgumentTypeError, match=match):
        ambient.simulate_batch(body, ctrl, x0s, ts, **{option: value})


@pytest.mark.parametrize("throw", ["yes", 1])
def test_simulate_refuses_a_throw_that_is_no_flag(small_batch, throw):
    body, ctrl, x0s, ts = small_batch
    with pytest.raises(ambient.ArgumentTypeError, match="throw must be True or False"):
        ambient.simulate(body, ctrl, x0s[0], ts, throw=throw)


@pytest.mark.parametrize("client", [42, object()])
def test_a_dask_client_of_the_wrong_kind_is_named(small_batch, client):
    body, ctrl, x0s, ts = small_batch
    with pytest.raises(ambient.ArgumentTypeError, match="client must be None, a scheduler"):
        ambient.simulate_batch(body, ctrl, x0s, ts, client=client)


# -- parametrizations refuse a margin that leaves their set ------------------------------------


@pytest.mark.parametrize("eps", [0.0, -1e-3, np.nan, np.inf])
@pytest.mark.parametrize("make", [rb.PDGains, rb.PIDGains, rb.TrackingPDGains, rb.CrossTermGains])
def test_parametrizations_refuse_a_margin_outside_their_set(make, eps):
    with pytest.raises(ambient.ArgumentError, match="eps must be a finite margin > 0"):
        make(eps=eps)


def test_lqr_weights_refuse_a_margin_outside_the_spd_set(double_integrators):
    for eps in (0.0, -1.0):
        with pytest.raises(ambient.ArgumentError, match="eps must be a finite margin > 0"):
            ambient.LQRWeights(double_integrators, np.eye(4), np.eye(2), eps=eps)
    with pytest.raises(ambient.ArgumentTypeError, match="diagonal must be True or False"):
        ambient.LQRWeights(double_integrators, np.eye(4), np.eye(2), diagonal="yes")
    assert rb.PDGains().eps == 1e-3  # the default margin is kept


# -- Lee's controller explains its singular points ----------------------------------------------


def _parallel_heading(t):
    return jnp.array([0.0, 0.0, 1.0]) + 0.0 * t


def test_lee_explains_a_vanishing_commanded_force(model):
    from ambient._core.controller import explain_failure

    ref = quad.hover_reference(model)
    lee = quad.LeeController(ref, model, check_ts=None)
    x = np.asarray(ref.state(0.0)).copy()
    assert explain_failure(lee, 0.0, x, None) == ""  # at the reference: regular
    # p = x_d - (m g / k_x) e3 at rest: -k_x e_x cancels -m g e3, so F = 0.
    x[2] = -float(model.gravity * model.mass / lee.k_x)
    assert not np.all(np.isfinite(np.asarray(lee.control(0.0, x))))
    msg = explain_failure(lee, 0.0, x, None)
    assert "commanded force" in msg and "vanishes" in msg and "t = 0" in msg
    # a second instance: the same cancellation at t = 0.5 with a velocity error instead
    x2 = np.asarray(ref.state(0.5)).copy()
    x2[5] = -float(model.gravity * model.mass / lee.k_v)
    assert "|F| = 0" in explain_failure(lee, 0.5, x2, None)


def test_lee_explains_a_heading_parallel_to_the_thrust_axis(model):
    from ambient._core.controller import explain_failure

    ref = quad.FlatReference(quad.HarmonicPosition(), _parallel_heading, model)
    with pytest.raises(ambient.ReferenceTrajectoryError, match="not finite.*singular"):
        quad.LeeController(ref, model)  # the reference itself is singular there
    lee = quad.LeeController(ref, model, check_ts=None)
    x = np.asarray(quad.hover_reference(model).state(0.0))
    assert not np.all(np.isfinite(np.asarray(lee.control(0.0, x))))
    for t in (0.0, 1.0):
        msg = explain_failure(lee, t, x, None)
        assert "parallel to the commanded thrust axis" in msg and f"t = {t:g}" in msg


def test_a_controller_without_singular_points_explains_nothing():
    from ambient._core.controller import explain_failure

    for ctrl in (rb.PDStabilizer(np.eye(3), 4.0, 2.0), rb.PIDStabilizer(np.eye(3), 4.0, 1.0, 2.0)):
        assert explain_failure(ctrl, 0.0, np.zeros(12), ctrl.init_state()) == ""
