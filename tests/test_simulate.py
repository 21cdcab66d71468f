"""The closed-loop simulator, its input checks, its solvers and its result type.

Independent references: SciPy's DOP853 on a NumPy copy of the closed loop, the exact
torque-free spin about a principal axis, and metrics recomputed in NumPy from the saved
states.
"""

from __future__ import annotations

import diffrax
import jax
import jax.numpy as jnp
import matplotlib
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm
from scipy.spatial.transform import Rotation

import ambient as am
import ambient.experiments

matplotlib.use("Agg")


def hat(w):
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def vee_skew(a):
    return 0.5 * np.array([a[2, 1] - a[1, 2], a[0, 2] - a[2, 0], a[1, 0] - a[0, 1]])


# The paper's stabilization run; identical arguments to tests/test_rigid_body_control.py,
# so in one pytest process the closed loop compiles once.
TS = np.linspace(0.0, 10.0, 1001)
SYS = am.rigid_body.RigidBody(k_e=1.0)
R0_STAB = np.diag([-1.0, -1.0, 1.0])
PD = am.rigid_body.PDStabilizer(R0_STAB, 4.0, 2.0)
X0_STAB = am.rigid_body.pack_state(
    expm(2 * np.pi / 3 * hat([0.0, 1.0, 0.0])), jnp.array([0.0, 1.0, 1.0])
)

# Torque-free asymmetric body, RK4 with a fixed step: the order and drift tests share the
# save-grid shape (401,) and k_e = 1, so they share one compiled loop.
INERTIA = np.diag([1.0, 2.0, 3.0])
TORQUE_FREE = am.rigid_body.TorqueFree(INERTIA)
FREE_SYS = {k_e: am.rigid_body.RigidBody(INERTIA, k_e=k_e) for k_e in (0.0, 1.0)}
N_SAVE = 401


@pytest.fixture(scope="module")
def stabilization():
    return am.simulate(SYS, PD, X0_STAB, TS)


def closed_loop_numpy(t, y, k_e=1.0, K_P=4.0, K_D=2.0):
    """(rigid:tilde:eq) with (linear:control:rigid), written in NumPy."""
    R, Om = y[:9].reshape(3, 3), y[9:]
    u = -K_P * vee_skew(R0_STAB.T @ R) - K_D * Om
    dR = R @ hat(Om) - k_e * R @ (R.T @ R - np.eye(3))
    return np.concatenate([dR.reshape(9), u])


# == input checks ==========================================================================


def test_x0_of_the_wrong_shape_is_rejected():
    with pytest.raises(am.ShapeError, match=r"x must have shape \(12,\), got shape \(9,\)"):
        am.simulate(SYS, PD, np.zeros(9), TS)


@pytest.mark.parametrize(
    "ts, match",
    [
        (np.zeros((2, 5)), r"ts must have shape \(T,\) with T >= 2, got shape \(2, 5\)"),
        (np.zeros(1), r"got shape \(1,\)"),
    ],
)
def test_ts_of_the_wrong_shape_is_rejected(ts, match):
    with pytest.raises(am.ShapeError, match=match):
        am.simulate(SYS, PD, X0_STAB, ts)


def test_non_finite_inputs_are_rejected():
    x0 = np.array(X0_STAB).copy()
    x0[10] = np.nan
    with pytest.raises(am.NonFiniteError, match=r"x must be finite; .* index \(10,\)"):
        am.simulate(SYS, PD, x0, TS)
    ts = TS.copy()
    ts[5] = np.inf
    with pytest.raises(am.NonFiniteError, match=r"ts must be finite"):
        am.simulate(SYS, PD, X0_STAB, ts)


def test_non_increasing_ts_is_rejected_naming_the_index():
    with pytest.raises(
        ValueError, match=r"strictly increasing, but ts\[3\] = 0.2 <= ts\[2\] = 0.3"
    ):
        am.simulate(SYS, PD, X0_STAB, [0.0, 0.1, 0.3, 0.2, 0.4])
    with pytest.raises(ValueError, match=r"ts\[2\] = 0.1 <= ts\[1\] = 0.1"):
        am.simulate(SYS, PD, X0_STAB, [0.0, 0.1, 0.1])


def test_rk4_needs_a_step_and_steps_must_be_positive():
    with pytest.raises(ValueError, match=r"RK4 has no error estimate: give a fixed step dt"):
        am.simulate(SYS, PD, X0_STAB, TS, solver=am.RK4())
    for dt in (-0.01, 0.0, np.nan):
        with pytest.raises(ValueError, match=r"dt must be a positive number or None, got"):
            am.simulate(SYS, PD, X0_STAB, TS, solver=am.RK4(), dt=dt)


def test_tolerances_and_step_limit_are_checked():
    for kw, match in (
        ({"rtol": 0.0}, r"rtol must be a positive number, got 0.0"),
        ({"atol": -1e-9}, r"atol must be a positive number, got -1e-09"),
        ({"max_steps": 0}, r"max_steps must be a positive integer, got 0"),
        ({"max_steps": 10.5}, r"max_steps must be a positive integer, got 10.5"),
    ):
        with pytest.raises(ValueError, match=match):
            am.simulate(SYS, PD, X0_STAB, TS, **kw)


def test_torque_free_needs_a_positive_definite_inertia():
    with pytest.raises(am.GainConditionError, match=r"inertia must be positive definite"):
        am.rigid_body.TorqueFree(np.diag([1.0, 0.0, 2.0]))
    with pytest.raises(am.ShapeError, match=r"inertia must have shape \(3, 3\)"):
        am.rigid_body.TorqueFree(np.eye(2))


def test_non_rotation_x0_is_rejected_unless_tol_is_none():
    R = 1.05 * np.array(X0_STAB[:9]).reshape(3, 3)
    x0 = am.rigid_body.pack_state(R, X0_STAB[9:])
    with pytest.raises(am.NotOnManifoldError, match=r"R is not a rotation .* manifold_tol=None"):
        am.simulate(SYS, PD, x0, TS)
    traj = am.simulate(SYS, PD, x0, TS, manifold_tol=None)
    drift = traj.metrics["drift"]
    # ||R^T R - I|| = sqrt(3) (1.05^2 - 1) at the start; k_e = 1 pulls R back to SO(3):
    # S = R^T R - I obeys S' = [S, hat Omega] - 2 k_e S - 2 k_e S^2, so ||S|| ~ e^{-2 k_e t}.
    assert drift[0] == pytest.approx(np.sqrt(3) * (1.05**2 - 1), rel=1e-12)
    m = (traj.ts >= 1.0) & (traj.ts <= 5.0)
    rate = -np.polyfit(traj.ts[m], np.log(drift[m]), 1)[0]
    assert rate == pytest.approx(2.0, abs=0.02)
    assert drift[-1] < 1e-6 * drift[0]


# == failures ==============================================================================


class Runaway(am.AbstractStaticController):
    """u = |Omega|^2 Omega: |Omega| blows up in finite time 1 / (2 |Omega(0)|^2)."""

    def control(self, t, x):
        Om = x[9:]
        return jnp.dot(Om, Om) * Om

    def reference(self, t):
        return am.rigid_body.pack_state(jnp.eye(3), jnp.zeros(3)), jnp.zeros(3)


def test_a_diverging_run_fails_with_a_status_or_an_error():
    x0 = am.rigid_body.pack_state(jnp.eye(3), jnp.array([1.0, 1.0, 0.0]))  # blow-up at t = 0.25
    traj = am.simulate(SYS, Runaway(), x0, TS, max_steps=512, throw=False)
    # Tsit5's steps shrink towards the blow-up until the step limit is spent.
    assert traj.status == "max_steps" and traj.n_steps == 512
    assert traj.t_failure <= 0.26
    assert not np.all(np.isfinite(traj.xs))
    assert np.all(np.isfinite(traj.xs[traj.ts < 0.2]))
    assert traj.message.startswith("Simulation on [0, 10] failed")
    assert "step limit (max_steps = 512; 512 steps were taken)" in traj.message
    with pytest.raises(am.SimulationError, match=r"Simulation on \[0, 10\] failed"):
        am.simulate(SYS, Runaway(), x0, TS, max_steps=512, throw=True)


# == solvers ===============================================================================


def test_rk4_is_fourth_order_on_a_principal_axis_spin():
    # Omega along an eigenvector of the inertia stays constant under zero torque, so
    # R(t) = R(0) exp(t hat Omega) exactly.
    R_init = Rotation.from_rotvec([0.4, -0.3, 1.0]).as_matrix()
    Om = np.array([0.0, 0.0, 2.0])
    x0 = am.rigid_body.pack_state(R_init, Om)
    ts = np.linspace(0.0, 2.0, N_SAVE)
    exact = R_init @ expm(2.0 * hat(Om))
    errors = []
    for dt in (0.1, 0.05, 0.025):
        traj = am.simulate(FREE_SYS[1.0], TORQUE_FREE, x0, ts, solver=am.RK4(), dt=dt)
        np.testing.assert_allclose(traj.xs[:, 9:], np.tile(Om, (N_SAVE, 1)), atol=1e-12)
        errors.append(np.linalg.norm(traj.xs[-1, :9].reshape(3, 3) - exact))
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    assert errors[-1] > 1e-12  # well above rounding, so the ratios mean something
    np.testing.assert_allclose(ratios, 16.0, rtol=0.1)


def test_tsit5_matches_scipy_dop853(stabilization):
    sol = solve_ivp(
        closed_loop_numpy,
        (TS[0], TS[-1]),
        np.asarray(X0_STAB),
        t_eval=TS,
        method="DOP853",
        rtol=1e-12,
        atol=1e-13,
    )
    assert sol.success
    np.testing.assert_allclose(stabilization.xs, sol.y.T, atol=1e-8)  # measured 1.1e-9
    assert np.abs(stabilization.xs - sol.y.T).max() > 0  # not trivially the same numbers


def _batch_x0s():
    rots = Rotation.random(3, rng=np.random.default_rng(5)).as_matrix()
    oms = np.random.default_rng(6).normal(size=(3, 3))
    return jnp.stack([am.rigid_body.pack_state(r, w) for r, w in zip(rots, oms, strict=True)])


def test_vmap_of_solve_closed_loop_equals_single_runs():
    args = (diffrax.Tsit5(), diffrax.PIDController(rtol=1e-9, atol=1e-10), None, 200_000)
    ts = jnp.asarray(TS)
    x0s = _batch_x0s()
    xs, zs, us, ok = jax.vmap(lambda x0: am.solve_closed_loop(SYS, PD, x0, ts, *args))(x0s)
    assert xs.shape == (3, TS.size, 12) and us.shape == (3, TS.size, 3)
    assert zs.shape == (3, TS.size, 0) and ok.shape == (3,)
    assert bool(jnp.all(ok))
    for i in range(3):
        xi, _, ui, oki = am.solve_closed_loop(SYS, PD, x0s[i], ts, *args)
        assert bool(oki)
        np.testing.assert_allclose(xs[i], xi, atol=1e-10)
        np.testing.assert_allclose(us[i], ui, atol=1e-10)


# == the drift check of issue 2 ============================================================


@pytest.fixture(scope="module")
def drift_runs():
    """Torque-free tumbling of an asymmetric body, RK4 with dt = 0.05 on [0, 200]."""
    R_init = Rotation.from_rotvec([0.3, -0.2, 0.5]).as_matrix()
    x0 = am.rigid_body.pack_state(R_init, jnp.array([1.3, 0.8, 1.1]))
    ts = np.linspace(0.0, 200.0, N_SAVE)
    return {
        k_e: am.simulate(FREE_SYS[k_e], TORQUE_FREE, x0, ts, solver=am.RK4(), dt=0.05)
        for k_e in (1.0, 0.0)
    }


def test_drift_is_bounded_with_ke_1_and_grows_without(drift_runs):
    ts = drift_runs[1.0].ts
    d1, d0 = drift_runs[1.0].metrics["drift"], drift_runs[0.0].metrics["drift"]
    first, second = ts <= 100.0, ts >= 100.0
    # k_e = 1: bounded, at the level of RK4's O(dt^4) error (measured max 1.6e-6).
    assert d1.max() < 1e-5
    assert d1[second].max() < 1.5 * d1[first].max()
    # k_e = 0: nothing pulls R back, so the RK4 defect accumulates linearly in t
    # (measured 5.5e-5 at t = 200).
    assert d0[-1] == pytest.approx(2 * d0[ts == 100.0][0], rel=0.15)
    assert d0[-1] > 10 * d1.max()
    # The Euler equations conserve kinetic energy and |I Omega|; both runs keep them.
    for traj in drift_runs.values():
        Om = traj.xs[:, 9:]
        energy = np.einsum("ti,ij,tj->t", Om, INERTIA, Om)
        np.testing.assert_allclose(energy, energy[0], rtol=1e-4)


# == the result type =======================================================================


def test_trajectory_arrays_and_metrics(stabilization):
    traj = stabilization
    T = TS.size
    assert traj.status == "success" and np.isnan(traj.t_failure)
    assert traj.xs.shape == (T, 12) and traj.us.shape == (T, 3) and traj.zs.shape == (T, 0)
    assert traj.x_refs.shape == (T, 12)
    np.testing.assert_array_equal(traj.ts, TS)
    R, Om = traj.xs[:, :9].reshape(-1, 3, 3), traj.xs[:, 9:]
    zk = np.array([vee_skew(R0_STAB.T @ r) for r in R])
    np.testing.assert_allclose(traj.us, -4.0 * zk - 2.0 * Om, atol=1e-12)
    np.testing.assert_allclose(traj.metrics["err_R"], np.linalg.norm(R - R0_STAB, axis=(1, 2)))
    np.testing.assert_allclose(traj.metrics["err_Omega"], np.linalg.norm(Om, axis=1))
    drift = np.linalg.norm(np.einsum("tji,tjk->tik", R, R) - np.eye(3), axis=(1, 2))
    np.testing.assert_allclose(traj.metrics["drift"], drift, atol=1e-15)


def test_to_csv_writes_the_header_and_one_row_per_time(stabilization, tmp_path):
    path = tmp_path / "out.csv"
    stabilization.to_csv(path)
    lines = path.read_text().splitlines()
    assert lines[0] == "t,err_R,err_Omega,drift"
    assert len(lines) == 1 + TS.size
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    np.testing.assert_array_equal(data[:, 0], TS)
    for j, name in enumerate(("err_R", "err_Omega", "drift"), start=1):
        np.testing.assert_array_equal(data[:, j], stabilization.metrics[name])
    stabilization.to_csv(path, columns=["drift"])
    assert path.read_text().splitlines()[0] == "t,drift"
    with pytest.raises(
        KeyError, match=r"Unknown columns \['nope'\].*components: \['R', 'Omega'\]"
    ):
        stabilization.to_csv(path, columns=["nope"])


def test_layout_names_state_columns_and_components(stabilization, tmp_path):
    # The rigid body's layout: R row-major in x[:9], Omega in x[9:].
    R = stabilization.state("R")
    assert R.shape == (TS.size, 3, 3)
    np.testing.assert_array_equal(R[7], stabilization.xs[7, :9].reshape(3, 3))
    np.testing.assert_array_equal(stabilization.state("Omega"), stabilization.xs[:, 9:])
    path = tmp_path / "states.csv"
    stabilization.to_csv(path, columns=["err_R", "Omega", "R"])
    header = path.read_text().splitlines()[0].split(",")
    assert header[:5] == ["t", "err_R", "Omega_1", "Omega_2", "Omega_3"]
    assert header[5:7] == ["R_11", "R_12"] and header[-1] == "R_33"
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    np.testing.assert_array_equal(data[:, 2:5], stabilization.xs[:, 9:])
    np.testing.assert_array_equal(data[:, 5:], stabilization.xs[:, :9])


def test_plot_states_draws_each_entry_of_each_component(stabilization):
    import matplotlib.pyplot as plt

    fig = stabilization.plot_states()
    try:
        assert [ax.get_ylabel() for ax in fig.axes] == ["R", "Omega"]
        assert len(fig.axes[0].lines) == 9 and len(fig.axes[1].lines) == 3
        np.testing.assert_array_equal(fig.axes[1].lines[2].get_ydata(), stabilization.xs[:, 11])
        assert fig.axes[1].lines[2].get_label() == "Omega_3"
    finally:
        plt.close(fig)


def test_plot_returns_a_figure_with_one_axis_per_metric(stabilization):
    import matplotlib.pyplot as plt
    from matplotlib.figure import Figure

    # The labels are the paper's (ambient.experiments); the generic plot names no metric.
    fig = stabilization.plot(title="stabilization", labels=am.experiments.METRIC_LABELS)
    try:
        assert isinstance(fig, Figure)
        assert len(fig.axes) == 3
        labels = [ax.get_ylabel() for ax in fig.axes]
        assert labels == [r"$\|R - R_0(t)\|$", r"$\|\Omega - \Omega_0(t)\|$", r"$\|R^T R - I\|$"]
        assert all(ax.get_yscale() == "log" for ax in fig.axes)
        np.testing.assert_array_equal(fig.axes[0].lines[0].get_xdata(), TS)
    finally:
        plt.close(fig)
    fig = stabilization.plot(metrics=["drift"], log=False)
    try:
        assert len(fig.axes) == 1 and fig.axes[0].get_yscale() == "linear"
    finally:
        plt.close(fig)


# == options as one value (issue 15) =========================================================


def test_solve_options_as_a_value_equal_the_keyword_shortcuts():
    ts = np.linspace(0.0, 1.0, 11)
    opts = am.SolveOptions(solver=am.RK4(), dt=0.01)
    by_value = am.simulate(SYS, PD, X0_STAB, ts, options=opts)
    by_keyword = am.simulate(SYS, PD, X0_STAB, ts, solver=am.RK4(), dt=0.01)
    np.testing.assert_array_equal(by_value.xs, by_keyword.xs)
    # The defaults are those of the dataclass, in one place.
    assert am.SolveOptions() == am.SolveOptions(
        solver=diffrax.Tsit5(), dt=None, rtol=1e-9, atol=1e-10, max_steps=200_000
    )
    with pytest.raises(am.ArgumentError, match=r"either as options=.*\['dt'\]"):
        am.simulate(SYS, PD, X0_STAB, ts, options=opts, dt=0.02)
    with pytest.raises(am.ArgumentTypeError, match="'step'.*solve options are"):
        am.simulate(SYS, PD, X0_STAB, ts, step=0.01)
    with pytest.raises(am.ArgumentTypeError, match="options must be an ambient.SolveOptions"):
        am.simulate(SYS, PD, X0_STAB, ts, options={"dt": 0.01})
    with pytest.raises(am.ArgumentError, match="dt"):
        am.SolveOptions(dt=-1.0)  # validated when built
    with pytest.raises(am.ArgumentError, match="max_steps"):  # and against the span when used
        am.simulate(SYS, PD, X0_STAB, ts, options=am.SolveOptions(dt=1e-3, max_steps=10))
