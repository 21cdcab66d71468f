"""Issue 28.6: design arguments are checked at the call, and ``place`` holds each pole to its
own scale. References: the argument helpers' messages, and NumPy's eigenvalues of the closed
loop computed here, outside ``place``."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import scipy.optimize
import scipy.signal

import ambient
import ambient.quadrotor as quad


@pytest.fixture(scope="module")
def hover():
    model = quad.Quadrotor()
    return model, quad.hover_reference(model)


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"t_span": (0.0,)}, ambient.ArgumentTypeError, r"t_span must be a pair \(t0, t1\)"),
        ({"t_span": 2.0}, ambient.ArgumentTypeError, r"t_span must be a pair \(t0, t1\)"),
        ({"t_span": (1.0, 0.0)}, ambient.ArgumentError, r"t_span must be \(t0, t1\) with t0 < t1"),
        ({"check_points": 1.5}, ambient.ArgumentError, "check_points must be an integer >= 2"),
        ({"check_points": 1}, ambient.ArgumentError, "check_points must be an integer >= 2"),
        ({"check_points": "11"}, ambient.ArgumentTypeError, "check_points must be an integer"),
        ({"num_points": 2.5}, ambient.ArgumentError, "num_points must be an integer >= 2"),
    ],
)
def test_tracking_tvlqr_checks_its_grid_at_the_call(hover, kwargs, error, match):
    model, ref = hover
    args = {"t_span": (0.0, 1.0), "num_points": 11, "check_points": 11} | kwargs
    with pytest.raises(error, match=match):
        quad.tracking_tvlqr(model, ref, args.pop("t_span"), **args)


def test_tracking_tvlqr_names_a_reference_or_model_of_another_kind(hover):
    model, ref = hover
    with pytest.raises(ambient.ArgumentTypeError, match="reference must be an ambient.quadrotor"):
        quad.tracking_tvlqr(model, ambient.rigid_body.paper_reference(), (0.0, 1.0))
    with pytest.raises(ambient.ArgumentTypeError, match="quadrotor must be an ambient.quadrotor"):
        quad.tracking_tvlqr(ambient.rigid_body.RigidBody(), ref, (0.0, 1.0))


def test_an_integral_float_grid_is_the_integer_grid(hover):
    model, ref = hover
    a = quad.tracking_tvlqr(model, ref, (0, 1), num_points=11, check_points=11)
    b = quad.tracking_tvlqr(model, ref, (0.0, 1.0), num_points=11.0, check_points=11.0)
    np.testing.assert_array_equal(np.asarray(a.gain.Ps), np.asarray(b.gain.Ps))


def test_monte_carlo_save_points_are_checked_at_the_call():
    from ambient.experiments import montecarlo

    with pytest.raises(ambient.ArgumentError, match="save_points must be an integer >= 2"):
        montecarlo.monte_carlo_comparison(2, save_points=10.5)


# -- place: each pole held to its own scale ---------------------------------------------------

# Controllable (two inputs), small integers; poles over twelve decades.
A = np.array([[-1.0, 1, 1, 1], [1, 1, -1, 0], [-2, 2, 2, 1], [1, -1, -1, 0]])
B = np.array([[-1.0, -1], [0, 1], [-1, 1], [0, 0]])
WIDE = np.array([-1.0, -1e4, -1e8, -1e12])


def _matched_distances(got):
    dist = np.abs(got[:, None] - WIDE[None, :])
    rows, cols = scipy.optimize.linear_sum_assignment(dist)
    return dist[rows, cols], cols


def test_place_refuses_a_gain_that_misses_a_slow_pole():
    lin = ambient.LinearSystem(A, B)
    # The gain place() computes (SciPy on the controllable part, back through Vc), and its
    # closed loop by NumPy here: the slow poles are far off, the loop even unstable ...
    kd = lin.kalman_decomposition()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        K_c = scipy.signal.place_poles(kd.A_c, kd.B_c, WIDE).gain_matrix
    old_check = _matched_distances(np.linalg.eigvals(kd.A_c - kd.B_c @ K_c))
    got = np.linalg.eigvals(A - B @ (K_c @ kd.Vc.T))
    dist, cols = _matched_distances(got)
    assert dist[cols == 0][0] > 1e5 and np.max(got.real) > 1e5  # -1 asked, +8e5 got
    # ... yet both within the old tolerance of the spectrum's scale, 1e-6 (1 + max |p|) = 1e6
    # (the old check looked at A_c - B_c K_c).
    assert np.max(old_check[0]) <= 1e-6 * (1.0 + 1e12) and np.max(dist) <= 1e-6 * (1.0 + 1e12)
    with pytest.raises(ambient.PolePlacementError, match=r"did not place the pole -1(\D|$)"):
        ambient.place(lin, WIDE)


def test_place_accepts_each_pole_to_its_own_tolerance():
    lin = ambient.LinearSystem(A, B)
    for poles in ([-1.0, -2.0, -3.0, -4.0], [-1.0, -10.0, -100.0, -1000.0], [0.0, 0.0, -1, -2]):
        K = ambient.place(lin, poles)
        got = np.linalg.eigvals(A - B @ K)
        dist = np.abs(got[:, None] - np.asarray(poles)[None, :])
        rows, cols = scipy.optimize.linear_sum_assignment(dist)
        assert np.all(dist[rows, cols] <= 1e-6 * np.abs(np.asarray(poles))[cols] + 1e-11)
