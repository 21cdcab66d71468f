"""The quadrotor model, its hover linearization, the flat reference and the rotor allocation,
against closed forms and NumPy transcriptions (no simulation here).

Frame: Lee 2010, ``e3`` down. State ``(x, v, R, Omega)`` in R^18, input ``(f, M)``.
"""

from __future__ import annotations

import re

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg

import ambient
import ambient.experiments

Q = ambient.quadrotor
EX = ambient.experiments
M, G = 4.34, 9.81
J = np.diag([0.0820, 0.0845, 0.1377])
D, C = 0.315, 8.004e-4
E3 = np.array([0.0, 0.0, 1.0])


def _hat(w):
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def _field_numpy(s, u, k_e):
    # Lee 2010's equations with the constraint term, transcribed in NumPy.
    v, R, W = s[3:6], s[6:15].reshape(3, 3), s[15:]
    f, Mt = u[0], u[1:]
    dv = G * E3 - f / M * R @ E3
    dR = R @ _hat(W) - k_e * R @ (R.T @ R - np.eye(3))
    dW = np.linalg.solve(J, Mt - np.cross(W, J @ W))
    return np.concatenate([v, dv, dR.reshape(9), dW])


def _hover_closed_form(k_e):
    # d/dt dx = dv; d/dt dv = -(df/m) e3 - g dR e3; d/dt dR = hat(dW) - k_e (dR + dR^T);
    # d/dt dW = J^-1 dM (hover: R = I, W = 0, f = m g).
    A = np.zeros((18, 18))
    B = np.zeros((18, 4))
    A[0:3, 3:6] = np.eye(3)
    for i in range(3):
        A[3 + i, 6 + 3 * i + 2] = -G
    B[3:6, 0] = -E3 / M
    for i in range(3):
        for j in range(3):
            A[6 + 3 * i + j, 6 + 3 * i + j] -= k_e
            A[6 + 3 * i + j, 6 + 3 * j + i] -= k_e
    for k in range(3):
        Hk = _hat(np.eye(3)[k]).reshape(9)
        A[6:15, 15 + k] = Hk
    B[15:18, 1:] = np.linalg.inv(J)
    return A, B


def test_defaults_are_lee_2010():
    q = Q.Quadrotor()
    np.testing.assert_array_equal(np.asarray(q.inertia), J)
    assert float(q.mass) == M and float(q.gravity) == G
    assert float(q.arm) == D and float(q.c_tau_f) == C
    assert q.state_dim == 18 and q.input_dim == 4
    assert q.layout.names == ("x", "v", "R", "Omega")
    assert [q.layout.slice(n) for n in q.layout.names] == [
        slice(0, 3),
        slice(3, 6),
        slice(6, 15),
        slice(15, 18),
    ]


def test_vector_field_matches_a_numpy_transcription_off_the_manifold():
    rng = np.random.default_rng(3)
    q = Q.Quadrotor(k_e=1.7)
    field = jax.jit(lambda s, u: q.vector_field(s, u))
    for _ in range(3):
        s = rng.normal(size=18)  # R not a rotation: the constraint term is active
        u = rng.normal(size=4) * [40.0, 1.0, 1.0, 0.1]
        np.testing.assert_allclose(
            np.asarray(field(s, u)), _field_numpy(s, u, 1.7), rtol=1e-12, atol=1e-12
        )


def test_constraint_is_the_rigid_bodys():
    rng = np.random.default_rng(4)
    q = Q.Quadrotor(k_e=0.8)
    body = ambient.rigid_body.RigidBody(k_e=0.8)
    s = rng.normal(size=18)
    R = s[6:15].reshape(3, 3)
    x_body = np.concatenate([R.reshape(9), s[15:]])
    np.testing.assert_array_equal(np.asarray(q.constraint(s)), np.asarray(body.constraint(x_body)))
    np.testing.assert_array_equal(
        np.asarray(q.constraint_weight()), np.asarray(body.constraint_weight())
    )
    assert q.codimension() == body.codimension() == 6
    grad = np.asarray(jax.jit(lambda s: q.potential_gradient(s))(s))
    expected = np.zeros(18)
    expected[6:15] = (0.8 * R @ (R.T @ R - np.eye(3))).reshape(9)
    np.testing.assert_allclose(grad, expected, rtol=1e-12, atol=1e-12)
    assert float(q.domain_margin(s)) == pytest.approx(np.linalg.det(R), rel=1e-12)
    assert q.is_regular_at(Q.hover_state())


def test_hover_linearization_matches_the_closed_form():
    k_e = 1.5
    q = Q.Quadrotor(k_e=k_e)
    lin = Q.hover_linearization(q)
    A, B = _hover_closed_form(k_e)
    np.testing.assert_allclose(lin.A, A, atol=1e-12)
    np.testing.assert_allclose(lin.B, B, atol=1e-12)
    # Six modes at -2 k_e (symmetric dR), twelve at 0.
    ev = np.sort(np.linalg.eigvals(A).real)
    np.testing.assert_allclose(ev[:6], -2 * k_e, atol=1e-9)
    np.testing.assert_allclose(ev[6:], 0.0, atol=1e-9)
    # Controllable part of dimension 12, by the Kalman rank of the closed form.
    kalman = np.hstack([np.linalg.matrix_power(A, i) @ B for i in range(18)])
    assert np.linalg.matrix_rank(kalman, tol=1e-8 * np.linalg.norm(kalman)) == 12
    assert lin.controllability_rank() == 12 and lin.input_dim == 4
    np.testing.assert_allclose(lin.uncontrollable_modes().real, -2 * k_e, atol=1e-9)
    assert lin.is_stabilizable()


def test_hover_lqr_accepts_the_uncontrollable_pair_and_keeps_those_modes():
    k_e = 1.5
    ctrl, lin = Q.hover_lqr(Q.Quadrotor(k_e=k_e))
    closed = np.linalg.eigvals(lin.A - lin.B @ np.asarray(ctrl.K))
    assert np.all(closed.real < 0)
    # The six uncontrollable modes cannot move: they stay at -2 k_e.
    assert np.sum(np.abs(closed + 2 * k_e) < 1e-6) >= 6
    np.testing.assert_allclose(np.asarray(ctrl.u0), [M * G, 0, 0, 0], atol=1e-12)


def test_default_weights_scale_with_the_vehicle():
    # tau = sqrt(J_max / (arm m g / 4)); excursions 2 arm / 3, that / tau, 0.05, 0.2 / tau and
    # the hover thrust of one rotor (or the headroom under f_max when smaller).
    for mass, inertia, arm, f_max in (
        (M, J, D, None),
        (1.5, np.diag([0.01, 0.012, 0.02]), 0.1, 4.0),
    ):
        q = Q.Quadrotor(mass=mass, inertia=inertia, arm=arm, f_max=f_max)
        hover = mass * G / 4
        tau = np.sqrt(inertia.max() / (arm * hover))
        assert Q.vehicle_time_scale(q) == pytest.approx(tau, rel=1e-12)
        p = 2 * arm / 3
        expected = [p] * 3 + [p / tau] * 3 + [0.05] * 9 + [0.2 / tau] * 3
        Qw, Ru = Q.default_weights(q)
        np.testing.assert_allclose(np.diag(Qw), 1 / np.square(expected), rtol=1e-12)
        f = hover if f_max is None else min(hover, f_max - hover)
        A_inv = np.linalg.inv(Q.allocation_matrix(arm))
        np.testing.assert_allclose(Ru, A_inv.T @ A_inv / f**2, rtol=1e-12)
    # yaw_thrust prices the yaw torque's rotor thrusts alone: (M3 / (4 c))^2 * 4 / yaw_thrust^2.
    _, Ru = Q.default_weights(Q.Quadrotor(), yaw_thrust=40.0)
    assert Ru[3, 3] == pytest.approx(4 * (1 / (4 * C)) ** 2 / 40.0**2, rel=1e-12)
    np.testing.assert_allclose(Ru[:3, :3], Q.default_weights(Q.Quadrotor())[1][:3, :3])
    with pytest.raises(ambient.ArgumentError, match="rotor_thrust"):
        Q.default_weights(Q.Quadrotor(f_max=M * G / 4))  # no headroom above hover


def test_hover_lqr_holds_a_yaw():
    q = Q.Quadrotor()
    ctrl0, lin0 = Q.hover_lqr(q)
    ctrl, lin = Q.hover_lqr(q, yaw=0.7)
    c, s = np.cos(0.7), np.sin(0.7)
    Rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    np.testing.assert_allclose(np.asarray(ctrl.x0)[6:15], Rz.reshape(9), atol=1e-15)
    np.testing.assert_allclose(
        np.asarray(ctrl.control(0.0, ctrl.x0)), [M * G, 0, 0, 0], atol=1e-12
    )
    # The dynamics are invariant under yaw, so the closed loop is the same up to that rotation.
    ev0 = np.sort_complex(np.linalg.eigvals(lin0.A - lin0.B @ np.asarray(ctrl0.K)))
    ev = np.sort_complex(np.linalg.eigvals(lin.A - lin.B @ np.asarray(ctrl.K)))
    np.testing.assert_allclose(ev, ev0, atol=1e-7)


@pytest.mark.slow  # a TV-LQR design and a flight
def test_tvlqr_past_its_horizon_is_the_infinite_horizon_lqr_at_the_final_point():
    # Along the hover reference the frozen linearization is the hover one: past t1 = 1 the
    # TV-LQR is the hover LQR (gain from SciPy's Riccati solve on the closed form), and a
    # 10 cm position error is fed back (it used to get exactly the hover input).
    import scipy.linalg

    q = Q.Quadrotor()
    Qw, Ru = Q.default_weights(q)
    tv = Q.tracking_tvlqr(q, Q.hover_reference(q), (0.0, 1.0), num_points=11, check_points=11)
    A, B = _hover_closed_form(1.0)
    K = np.linalg.solve(Ru, B.T @ scipy.linalg.solve_continuous_are(A, B, Qw, Ru))
    for t in (1.0, 2.5):
        np.testing.assert_allclose(
            np.asarray(tv.gain(t)), K, rtol=1e-7, atol=1e-7 * np.abs(K).max()
        )
    x = np.asarray(Q.hover_state((0.1, 0.0, 0.0)))
    u = np.asarray(tv.control(2.5, x))
    # Roll and yaw torques are zero here: held to rounding of the input's scale (1e-15 of
    # 42.6 N moves with the last bits of A^-1), as the gain above is to K's.
    expected = [M * G, 0, 0, 0] - K @ (x - np.asarray(Q.hover_state()))
    np.testing.assert_allclose(u, expected, rtol=1e-7, atol=1e-12 * np.abs(expected).max())
    assert np.abs(u[1:]).max() > 1e-2


def test_lqr_refuses_k_e_zero_and_names_the_normal_modes():
    with pytest.raises(ambient.NotStabilizableError) as info:
        Q.hover_lqr(Q.Quadrotor(k_e=0.0))
    msg = str(info.value)
    assert "6 uncontrollable eigenvalue(s)" in msg
    listed = re.search(r"half-plane: \[([^\]]*)\]", msg).group(1).split(",")
    assert len(listed) == 6 and all(abs(float(v)) < 1e-12 for v in listed)
    assert "dimension 12 of 18" in msg
    assert "normal to the constraint manifold" in msg and "k_e > 0" in msg


def test_rotor_thrusts_invert_the_allocation_of_any_layout():
    # A^-1 is computed once, when the model is built: it must be the inverse of the
    # allocation the model applies, for an irregular layout and a non-diagonal inertia too.
    positions = np.array([[0.21, 0.05, 0.0], [-0.04, 0.26, 0.01], [-0.19, -0.02, 0.0],
                          [0.03, -0.24, -0.01]])  # fmt: skip
    J = np.array([[0.09, 0.004, -0.002], [0.004, 0.08, 0.001], [-0.002, 0.001, 0.14]])
    q = Q.Quadrotor(3.0, J, rotor_positions=positions, rotor_directions=[1, -1, 1, -1])
    A = np.stack(
        [np.ones(4), -positions[:, 1], positions[:, 0], 8.004e-4 * np.array([1, -1, 1, -1])]
    )
    u = np.array([30.0, 0.4, -0.7, 0.02])
    np.testing.assert_allclose(np.asarray(q.rotor_thrusts(u)), np.linalg.solve(A, u), rtol=1e-12)
    # dOmega/dt = J^-1 (M - Omega x J Omega), against SciPy's solve
    x = np.asarray(
        Q.pack_state(jnp.zeros(3), jnp.zeros(3), jnp.eye(3), jnp.array([0.3, -1.2, 2.0]))
    )
    W = x[15:18]
    want = scipy.linalg.solve(J, u[1:] - np.cross(W, J @ W))
    np.testing.assert_allclose(np.asarray(q.dynamics(x, u))[15:18], want, rtol=1e-12)


def test_allocation_and_rotor_limits():
    A = np.array([[1, 1, 1, 1], [0, -D, 0, D], [D, 0, -D, 0], [-C, C, -C, C]])
    np.testing.assert_array_equal(Q.allocation_matrix(), A)
    free = Q.Quadrotor()
    np.testing.assert_allclose(np.asarray(free.allocation()), A, atol=0)
    rotors = np.array([-1.0, 3.0, 7.0, 2.0])
    u = A @ rotors
    np.testing.assert_allclose(np.asarray(free.rotor_thrusts(u)), rotors, atol=1e-10)
    # Off by default: u acts unchanged, bit for bit, negative rotor thrust included.
    np.testing.assert_array_equal(np.asarray(free.applied_input(u)), u)
    limited = Q.Quadrotor(f_max=5.0)
    clipped = np.array([0.0, 3.0, 5.0, 2.0])
    np.testing.assert_allclose(np.asarray(limited.applied_rotor_thrusts(u)), clipped, atol=1e-10)
    np.testing.assert_allclose(np.asarray(limited.applied_input(u)), A @ clipped, atol=1e-10)
    s = np.asarray(Q.hover_state())
    np.testing.assert_allclose(
        np.asarray(limited.vector_field(s, u)), _field_numpy(s, A @ clipped, 1.0), atol=1e-10
    )
    m = limited.input_metrics(s, u)
    assert float(m["rotor_max"]) == pytest.approx(7.0)
    assert float(m["rotor_below_zero"]) == pytest.approx(1.0)
    assert float(m["thrust"]) == pytest.approx(clipped.sum())


def test_yaw_first_saturation_keeps_thrust_and_roll_pitch_and_gives_up_yaw():
    A = Q.allocation_matrix()
    f_max = M * G / 2
    q = Q.Quadrotor(f_max=f_max, saturation="yaw_first")
    # Hover thrust, a small roll torque and Lee's case-1 scale of yaw torque (+-1,698 N/rotor).
    u = np.array([M * G, 0.5, 0.0, 4 * C * 1698.0])
    applied = np.asarray(q.applied_input(u))
    np.testing.assert_allclose(applied[:3], u[:3], rtol=1e-12, atol=1e-12)  # f, M1, M2 kept
    # Independently: the largest yaw fraction on a fine grid that keeps rotors in [0, f_max].
    base = np.linalg.solve(A, np.r_[u[:3], 0.0])
    yaw = np.linalg.solve(A, u) - base
    grid = np.linspace(0, 1, 200001)
    ok = np.all(
        (base + grid[:, None] * yaw >= -1e-12) & (base + grid[:, None] * yaw <= f_max + 1e-12),
        axis=1,
    )
    assert applied[3] / u[3] == pytest.approx(grid[ok].max(), abs=1e-5)
    assert 0 < applied[3] < u[3]
    rotors = np.asarray(q.applied_rotor_thrusts(u))
    assert rotors.min() >= -1e-12 and rotors.max() <= f_max + 1e-12
    # Plain clipping of the same command loses thrust and roll torque.
    clipped = np.asarray(Q.Quadrotor(f_max=f_max).applied_input(u))
    assert abs(clipped[1] - u[1]) > 1e-3
    with pytest.raises(ambient.ArgumentError, match="saturation"):
        Q.Quadrotor(f_max=f_max, saturation="yaw")


@pytest.mark.parametrize(
    "kwargs, error, match",
    [
        ({"mass": -1.0}, ValueError, "mass must be a positive number"),
        ({"inertia": np.diag([1.0, -1.0, 1.0])}, ambient.GainConditionError, "positive definite"),
        ({"inertia": np.eye(2)}, ambient.ShapeError, r"inertia must have shape \(3, 3\)"),
        ({"f_max": 0.0}, ValueError, "f_max must be a positive number"),
        ({"k_e": -1.0}, ValueError, "k_e must be a finite number >= 0"),
    ],
)
def test_bad_parameters_are_named(kwargs, error, match):
    with pytest.raises(error, match=match):
        Q.Quadrotor(**kwargs)


def test_bad_gains_and_references_are_named():
    q = Q.Quadrotor()
    with pytest.raises(ambient.GainConditionError, match="k_R must be a positive number"):
        Q.LeeController(Q.hover_reference(q), q, k_R=0.0)
    with pytest.raises(ambient.ShapeError, match=r"position\(t\) must return shape \(3,\)"):
        Q.FlatReference(lambda t: jnp.zeros(2) + t, lambda t: jnp.ones(3), q)
    with pytest.raises(ValueError, match="case must be 1 or 2"):
        EX.lee_setup(3)


# -- the flat reference --------------------------------------------------------------------
TS = np.linspace(0.0, 10.0, 1001)


@pytest.mark.parametrize("case", [1, 2])
def test_flat_reference_satisfies_the_dynamics_to_1e_10(case):
    q = Q.Quadrotor()
    lin = EX.case_reference(case, q).linearize(q, TS, tol=1e-10)  # raises above 1e-10
    res = lin.residuals(TS)
    assert res["dynamics"].max() < 1e-10 and res["manifold"].max() < 1e-12


def test_flat_reference_matches_closed_forms_on_case_1():
    ref = Q.lee_case1_reference(Q.Quadrotor())
    w = np.pi
    times = np.array([0.0, 0.37, 2.9])

    @eqx.filter_jit
    def parts(ref, t):
        return ref.velocity(t), ref.acceleration(t), ref.thrust(t), ref.attitude(t)

    values = jax.vmap(lambda t: parts(ref, t))(jnp.asarray(times))
    for k, t in enumerate(times):
        vel, acc, thrust, R = (np.asarray(v[k]) for v in values)
        a = np.array([0.0, -0.4 * w**2 * np.sin(w * t), -0.6 * w**2 * np.cos(w * t)])
        fv = M * (G * E3 - a)
        np.testing.assert_allclose(acc, a, atol=1e-12)
        assert float(thrust) == pytest.approx(np.linalg.norm(fv), rel=1e-13)
        np.testing.assert_allclose(R[:, 2], fv / np.linalg.norm(fv), atol=1e-14)
        b1 = np.array([np.cos(w * t), np.sin(w * t), 0.0])
        assert abs(R[:, 1] @ b1) < 1e-14  # b1_d lies in the plane of the first and third axes
        assert R[:, 0] @ b1 > 0
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-14)
        np.testing.assert_allclose(
            vel, [0.4, 0.4 * w * np.cos(w * t), -0.6 * w * np.sin(w * t)], atol=1e-14
        )


def test_reference_check_fails_for_another_mass():
    # The reference's thrust belongs to m = 4.34; a heavier plant does not follow it.
    ref = Q.lee_case1_reference(Q.Quadrotor())
    with pytest.raises(ambient.ReferenceTrajectoryError, match="does not satisfy the dynamics"):
        ref.linearize(Q.Quadrotor(mass=5.0), TS, tol=1e-10)


def test_case_2_starts_from_the_nearest_rotation():
    R, note = EX.case2_initial_attitude()
    printed = EX.CASE2_R0_PRINTED
    # Independent: the polar factor of the printed matrix, by NumPy's SVD.
    u, _, vt = np.linalg.svd(printed)
    np.testing.assert_allclose(R, u @ vt, atol=1e-14)
    assert 1e-5 < np.linalg.norm(printed.T @ printed - np.eye(3)) < 3e-5
    assert abs(np.linalg.det(printed) - 1) == pytest.approx(1.38e-5, rel=0.01)
    assert "nearest rotation" in note and "178.20 degrees" in note


def test_median_interval_is_the_order_statistic_interval():
    # n = 10 at 95%: the classical distribution-free interval is (x_(2), x_(9)).
    v = np.array([5.0, 1.0, 9.0, 3.0, 7.0, 2.0, 8.0, 4.0, 6.0, 10.0])
    med, lo, hi = EX.median_interval(v)
    assert (med, lo, hi) == (5.5, 2.0, 9.0)
    assert np.isnan(EX.median_interval([np.nan, 1.0])[1])


# -- general rotor geometry (rotorpy's "x" layouts, full inertia) ---------------------------
def _allocation_numpy(positions, signs, c):
    # Rotor i at r_i pushes f_i along -e3: torque r_i x (-f_i e3) = f_i (-r_y, r_x, 0), plus
    # its reaction torque c s_i f_i about e3.
    cols = [
        np.concatenate([[1.0], np.cross(r, -E3) + c * s * E3])
        for r, s in zip(positions, signs, strict=True)
    ]
    return np.stack(cols, axis=1)


def test_lee_layout_from_positions_is_lee_bit_for_bit():
    lee = Q.Quadrotor()
    same = Q.Quadrotor(
        rotor_positions=D * np.array([[1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]]),
        rotor_directions=[-1, 1, -1, 1],
    )
    np.testing.assert_array_equal(np.asarray(same.allocation()), Q.allocation_matrix())
    assert float(same.arm) == D
    np.testing.assert_array_equal(np.asarray(lee.allocation()), np.asarray(same.allocation()))


def test_an_x_layout_with_full_inertia_and_a_thrust_floor():
    d = 0.17 / np.sqrt(2.0)
    pos = np.array([[d, d, 0.0], [d, -d, 0.0], [-d, -d, 0.0], [-d, d, 0.0]])
    signs = np.array([1.0, -1.0, 1.0, -1.0])
    inertia = np.array([[3.65e-3, 1e-5, -2e-5], [1e-5, 3.68e-3, 3e-6], [-2e-5, 3e-6, 7.03e-3]])
    q = Q.Quadrotor(0.5, inertia, c_tau_f=0.0244, rotor_positions=pos, rotor_directions=signs,
                    f_max=12.0, f_min=0.5)  # fmt: skip
    A = _allocation_numpy(pos, signs, 0.0244)
    np.testing.assert_allclose(np.asarray(q.allocation()), A, rtol=0, atol=1e-15)
    assert float(q.arm) == pytest.approx(0.17, rel=1e-12)
    rotors = np.array([-1.0, 3.0, 20.0, 2.0])
    np.testing.assert_allclose(
        np.asarray(q.applied_input(A @ rotors)), A @ np.array([0.5, 3.0, 12.0, 2.0]), atol=1e-12
    )
    # Euler's equations with the full inertia, against NumPy.
    s = np.array(Q.hover_state())
    s[15:] = [0.3, -0.2, 0.5]
    u = A @ np.array([1.0, 1.5, 2.0, 1.2])
    dW = np.linalg.solve(inertia, u[1:] - np.cross(s[15:], inertia @ s[15:]))
    np.testing.assert_allclose(np.asarray(q.dynamics(jnp.asarray(s), u))[15:], dW, rtol=1e-12)
    # The headroom under f_max and above f_min sizes the default rotor-thrust weight.
    hover = 0.5 * G / 4
    _, Ru = Q.default_weights(q)
    A_inv = np.linalg.inv(A)
    f = min(hover, 12.0 - hover, hover - 0.5)
    np.testing.assert_allclose(Ru, A_inv.T @ A_inv / f**2, rtol=1e-12)


@pytest.mark.parametrize(
    ("kw", "error", "match"),
    [
        ({"arm": 0.2, "rotor_positions": np.eye(4, 3)}, ambient.ArgumentError, "not both"),
        ({"rotor_positions": np.eye(3)}, ambient.ShapeError, r"shape \(4, 3\)"),
        ({"rotor_positions": np.ones((4, 3))}, ambient.ArgumentError, "singular allocation"),
        ({"rotor_directions": [1, 1, 0.5, -1]}, ambient.ArgumentError, r"\+1 or -1"),
        ({"rotor_directions": [1, 1, 1, 1]}, ambient.ArgumentError, "singular allocation"),
        ({"rotor_positions": np.full((4, 3), np.nan)}, ambient.NonFiniteError, "finite"),
        ({"f_max": 5.0, "f_min": 5.0}, ambient.ArgumentError, "f_min must be below f_max"),
        ({"f_max": 5.0, "f_min": -1.0}, ambient.ArgumentError, "f_min must be a number >= 0"),
    ],
)
def test_bad_rotor_geometry_is_refused_by_name(kw, error, match):
    with pytest.raises(error, match=match):
        Q.Quadrotor(**kw)


def _off_so3(R, d, seed):
    # R (I + S) with S symmetric, scaled so that ||(I + S)^2 - I|| = d: drift d off SO(3),
    # polar factor R.
    S = np.random.default_rng(seed).standard_normal((3, 3))
    S = (S + S.T) / 2
    S *= d / np.linalg.norm((np.eye(3) + S) @ (np.eye(3) + S) - np.eye(3))
    for _ in range(30):  # fixed point: the scale above is linear only to first order
        P = np.eye(3) + S
        S *= d / np.linalg.norm(P @ P - np.eye(3))
    return R @ (np.eye(3) + S)


@pytest.mark.parametrize("deg", [0.0, 40.0, 120.0, 179.0])
def test_angle_metric_is_defined_off_so3_within_the_nearest_rotations_bound(deg):
    from scipy.spatial.transform import Rotation

    R0 = Rotation.from_rotvec([0.3, -0.2, 0.9]).as_matrix()
    Rn = R0 @ Rotation.from_rotvec(np.radians(deg) * np.array([0.6, 0.0, 0.8])).as_matrix()
    d = 1e-3
    R = _off_so3(Rn, d, seed=int(deg))
    np.testing.assert_allclose(np.linalg.norm(R.T @ R - np.eye(3)), d, rtol=1e-9)
    # The nearest rotation by NumPy's SVD, its angle to R0 by SciPy.
    u, _, vt = np.linalg.svd(R)
    nearest = Rotation.from_matrix(R0.T @ (u @ vt)).magnitude()
    assert nearest == pytest.approx(np.radians(deg), abs=1e-9)
    bound = np.arcsin(np.sqrt(5) / 2 * d)  # the metrics docstring's bound
    q = Q.Quadrotor()
    z = np.zeros(3)
    x = np.asarray(Q.pack_state(z, z, jnp.asarray(R), z))
    x_ref = np.asarray(Q.pack_state(z, z, jnp.asarray(R0), z))
    for got in (
        q.metrics(x, x_ref)["angle_R"],
        jax.jit(lambda a, b: q.metrics(a, b))(x, x_ref)["angle_R"],
    ):
        assert np.isfinite(float(got))
        assert abs(float(got) - nearest) <= bound


def test_default_metric_cost_is_finite_off_so3():
    # The default running cost of MonteCarloCost squares every metric, angle_R included: traced
    # off SO(3) it was NaN (so3.geodesic_distance's tolerance), and so was its gradient.
    q = Q.Quadrotor()
    cost = ambient.QuadraticMetricCost(q, 0.1)
    z = np.zeros(3)
    R0 = np.eye(3)
    R = _off_so3(ambient.so3.exp(jnp.array([0.2, 0.1, -0.3])), 1e-3, seed=5)
    x = jnp.asarray(Q.pack_state(z, z, jnp.asarray(R), z))
    x_ref = jnp.asarray(Q.pack_state(z, z, jnp.asarray(R0), z))
    u = jnp.array([M * G, 0.0, 0.0, 0.0])
    value, grad = jax.jit(jax.value_and_grad(cost, argnums=1))(0.0, x, u, x_ref, u)
    m = {k: float(v) for k, v in q.metrics(x, x_ref).items()}
    assert float(value) == pytest.approx(sum(v**2 for v in m.values()), rel=1e-12)
    assert np.all(np.isfinite(np.asarray(grad)))
    # d/dR of angle_R^2 against central differences along one entry.
    h = 1e-6
    e = jnp.zeros(18).at[7].set(h)
    fd = (cost(0.0, x + e, u, x_ref, u) - cost(0.0, x - e, u, x_ref, u)) / (2 * h)
    assert float(grad[7]) == pytest.approx(float(fd), rel=1e-5)


def test_a_motor_time_constant_caps_the_hover_lqrs_fastest_pole():
    import scipy.linalg

    q = Q.Quadrotor()
    A, B = _hover_closed_form(1.0)

    def fastest(Qw, Rw):  # SciPy's Riccati solve on the closed-form linearization
        P = scipy.linalg.solve_continuous_are(A, B, Qw, Rw)
        poles = np.linalg.eigvals(A - B @ np.linalg.solve(Rw, B.T @ P))
        # Six poles stay at -2 k_e = -2, normal to SO(3): no input reaches them.
        assert np.sum(np.abs(poles + 2.0) < 1e-6) >= 6
        return np.sort(np.abs(poles))[-1]

    Q0, R0 = Q.default_weights(q)
    free = fastest(Q0, R0)
    assert free > 40.0  # Lee's vehicle: about 47 rad/s
    tau_m = 0.1  # a 100 ms motor: cap 10 rad/s
    Qw, Rw = Q.default_weights(q, motor_time_constant=tau_m)
    np.testing.assert_array_equal(Qw, Q0)
    rho = Rw[0, 0] / R0[0, 0]
    np.testing.assert_allclose(Rw, rho * R0, rtol=1e-12)  # a scaled input weight, nothing else
    assert rho > 1.0
    assert 10.0 * (1 - 1e-6) <= fastest(Qw, Rw) <= 10.0 * (1 + 1e-9)
    assert Q.hover_bandwidth(q, Qw, Rw) == pytest.approx(fastest(Qw, Rw), rel=1e-8)
    # A motor faster than the loop changes nothing.
    fast = Q.default_weights(q, motor_time_constant=1.0 / (2 * free))
    np.testing.assert_array_equal(fast[1], R0)
    with pytest.raises(ambient.ArgumentError, match="motor_time_constant"):
        Q.default_weights(q, motor_time_constant=-0.1)
