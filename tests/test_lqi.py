"""LQR with integral action (ambient.lqi): the gains against python-control's LQR on the
augmented system, the refusals, and the point of it: a mass the design does not know leaves
the LQR at hover with the closed-form steady-state offset and the LQI with none."""

from __future__ import annotations

import control
import numpy as np
import pytest

import ambient
import ambient.quadrotor as Q


def test_gains_match_python_control_on_the_augmented_system():
    rng = np.random.default_rng(4)
    A = rng.normal(size=(4, 4))
    B = rng.normal(size=(4, 2))
    C = rng.normal(size=(2, 4))
    Q_x, R, Q_i = np.diag([1.0, 2.0, 3.0, 4.0]), np.diag([0.5, 2.0]), np.diag([3.0, 0.7])
    K, K_i = ambient.lqi(ambient.LinearSystem(A, B), C, Q_x, R, Q_i)
    A_a = np.block([[A, np.zeros((4, 2))], [C, np.zeros((2, 2))]])
    B_a = np.vstack([B, np.zeros((2, 2))])
    K_ref, _, _ = control.lqr(A_a, B_a, np.diag([1.0, 2.0, 3.0, 4.0, 3.0, 0.7]), R)
    np.testing.assert_allclose(np.hstack([K, K_i]), K_ref, rtol=1e-8, atol=1e-10)


def test_refusals():
    lin = ambient.LinearSystem(np.zeros((2, 2)), np.array([[1.0], [0.0]]))
    with pytest.raises(ambient.ShapeError, match=r"C must have shape \(p, 2\)"):
        ambient.lqi(lin, np.ones(2), np.eye(2), 1.0, np.eye(1))
    # The integral of an output no input reaches cannot be stabilized.
    with pytest.raises(ambient.NotStabilizableError):
        ambient.lqi(lin, np.array([[0.0, 1.0]]), np.eye(2), 1.0, np.eye(1))
    # Without the constraint term the six normal modes sit at 0, as for lqr.
    with pytest.raises(ambient.NotStabilizableError, match="normal to the constraint"):
        Q.hover_lqi(Q.Quadrotor(k_e=0.0))


@pytest.mark.slow  # two quadrotor compilations
def test_integral_action_removes_the_offset_of_an_unknown_mass():
    model, plant = Q.Quadrotor(), Q.Quadrotor(mass=1.2 * 4.34)
    x0 = Q.hover_state((0.5, -0.3, 0.2))
    ts = np.linspace(0.0, 20.0, 201)
    lqr = Q.hover_lqr(model)[0]
    lqi = Q.hover_lqi(model)[0]
    runs = [ambient.simulate(plant, c, x0, ts, solver=ambient.RK4(), dt=0.005) for c in (lqr, lqi)]
    # At the LQR's equilibrium only the altitude is off, by the thrust missing over the gain of
    # the thrust row on the altitude: |e_z| = (m_true - m_model) g / |K_fz|.
    offset = 0.2 * 4.34 * 9.81 / abs(float(lqr.K[0, 2]))
    assert runs[0].metrics["err_x"][-1] == pytest.approx(offset, rel=1e-6)
    assert runs[1].metrics["err_x"][-1] < 1e-6
    assert runs[1].metrics["drift"][-1] < 1e-10  # the constraint term pulls R back
