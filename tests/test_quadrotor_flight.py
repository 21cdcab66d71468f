"""Lee 2010's two cases flown by Lee's controller and the ambient designs, through
``ambient reproduce quadrotor``; Lee's ``Omega_c`` and ``dOmega_c`` against finite
differences along the simulated closed loop; the Monte-Carlo path on a tiny batch.

One reproduce run (module fixture) compiles the closed loops; the other tests reuse them, all
in the slow set (CI runs it; `-m slow`).
"""

from __future__ import annotations

import json

import equinox as eqx
import jax
import jax.numpy as jnp
import matplotlib.image
import numpy as np
import pytest

import ambient
import ambient.experiments
from ambient.cli import main

Q = ambient.quadrotor
EX = ambient.experiments
M, G = 4.34, 9.81
HEADER = "t,lee_err_x,lee_err_R,lee_thrust,ambient_err_x,ambient_err_R,ambient_thrust"


@pytest.fixture(scope="module")
def out(tmp_path_factory):
    # What `ambient reproduce quadrotor` writes, less the rotor-limited pair (the tests below
    # fly those through run_case, which reuses the compiled closed loops).
    from ambient.experiments.writers import reproduce_quadrotor

    path = tmp_path_factory.mktemp("quadrotor")
    reproduce_quadrotor(path, rotor_limits=False)
    return path


@pytest.fixture(scope="module")
def limited_case_2():
    return EX.run_case(2, f_max=M * G / 2)


def _csv(path):
    with open(path) as f:
        header = f.readline().strip()
    return header, np.loadtxt(path, delimiter=",", skiprows=1)


@pytest.mark.slow  # runs `ambient reproduce quadrotor`
@pytest.mark.parametrize("name", ["case1", "case2"])
def test_reproduce_writes_the_csv_on_lee_grid_and_a_png(out, name):
    header, data = _csv(out / f"quadrotor_{name}.csv")
    assert header == HEADER
    assert data.shape == (1001, 7)
    np.testing.assert_allclose(data[:, 0], np.arange(1001) * 0.01, atol=1e-12)
    img = matplotlib.image.imread(out / f"quadrotor_{name}.png")
    assert img.shape[0] > 800 and img[..., :3].std() > 0.05


@pytest.mark.slow  # reads the module's reproduce run
def test_case_1_lee_converges_by_t5_and_tv_lqr_by_t10(out):
    _, d = _csv(out / "quadrotor_case1.csv")
    t, lee_x, lee_R, _, amb_x, _, _ = d.T
    assert lee_x[0] == pytest.approx(0.6, abs=1e-12)  # x(0) = 0 against x_d(0) = (0, 0, 0.6)
    assert lee_x[t >= 5].max() < 1e-3 and lee_R[-1] < 1e-6
    assert amb_x[0] == pytest.approx(0.6, abs=1e-12)
    assert amb_x[-1] < 1e-3


def _settle_time(t, err, tol=0.02):
    # The first save time after which |e_x| < tol holds to the end.
    return t[np.nonzero(err >= tol)[0].max() + 1]


@pytest.mark.slow  # reads the module's reproduce run
def test_case_1_tv_lqr_converges_to_1e_8_and_settles_within_1_2_of_lee(out):
    # From Lee's initial state the TV-LQR converges below 1e-8 by 10 s (it stopped at 1.4e-4
    # with yaw priced at the rotor thrust it takes: the slow yaw mode held the position error).
    _, d = _csv(out / "quadrotor_case1.csv")
    t, lee_x, _, _, amb_x, _, _ = d.T
    assert amb_x[-1] < 1e-8
    assert _settle_time(t, amb_x) <= 1.2 * _settle_time(t, lee_x)


@pytest.mark.slow  # reads the module's reproduce run
def test_case_1_tv_lqr_from_the_exact_initial_state_stays_at_solver_tolerance(out):
    plant, ctrl, _, ts = EX.ambient_setup(1)
    x_d0 = EX.case_reference(1, plant).state(0.0)
    traj = ambient.simulate(plant, ctrl, x_d0, ts, rtol=1e-9, atol=1e-10)
    assert traj.status == "success"
    assert traj.metrics["err_x"].max() < 1e-9 and traj.metrics["err_R"].max() < 1e-9


@pytest.mark.slow  # reads the module's reproduce run
def test_case_2_lee_turns_over_with_negative_thrust_first(out):
    _, d = _csv(out / "quadrotor_case2.csv")
    t, lee_x, _, lee_f, amb_x, _, _ = d.T
    R0, _ = EX.case2_initial_attitude()
    # f = -F . R e3 with F = -m g e3 at rest on target: f(0) = m g R_33(0) < 0.
    assert lee_f[0] == pytest.approx(M * G * R0[2, 2], rel=1e-12) and lee_f[0] < 0
    assert lee_f[-1] == pytest.approx(M * G, rel=1e-6)  # hovering upright at the end
    assert lee_x[t >= 5].max() < 1e-3
    summary = json.loads((out / "quadrotor_summary.json").read_text())["cases"]
    case2 = next(c for c in summary if c["case"] == 2)
    assert "nearest rotation" in case2["notes"][0]


@pytest.mark.slow  # two adaptive 10 s quadrotor flights (13 s)
def test_rotor_limits_leave_lee_in_free_fall_in_case_2(limited_case_2, tmp_path):
    # Lee's initial command f < 0 asks every rotor for about -10.6 N; clipped to 0, no
    # thrust and no torque remain, so the vehicle falls upside down: x_3 = g t^2 / 2.
    c = limited_case_2
    t = c.ts
    np.testing.assert_allclose(c.lee.err_x, 0.5 * G * t**2, rtol=1e-9, atol=1e-12)
    # Past the vehicle's 100 m position bound (g t^2 / 2 = 100 at t = 4.52 s) the fall is
    # never a success: it ends diverged, at the first save time beyond the bound.
    assert c.lee.trajectory.status == "diverged"
    assert c.lee.trajectory.t_failure == pytest.approx(t[np.argmax(0.5 * G * t**2 > 100.0)])
    assert "left the bounds" in c.lee.trajectory.message
    assert np.all(c.lee.thrust == 0.0) and np.all(c.lee.rotors == 0.0)
    assert np.all(c.lee.rotors_commanded < 0)  # the saturation shows in the commanded column
    # The LQR's demand saturates every rotor at f_max = m g / 2 at the start: f = 2 m g.
    assert c.ambient.thrust[0] == pytest.approx(2 * M * G, rel=1e-12)
    assert np.all(c.ambient.rotors <= M * G / 2 + 1e-12) and np.all(c.ambient.rotors >= 0)
    header, data = c.csv_columns()
    assert ",".join(header) == HEADER and data.shape == (1001, 7)
    from ambient import plot

    plot.save(EX.plot_quadrotor_case(c), tmp_path / "limited.png")
    img = matplotlib.image.imread(tmp_path / "limited.png")
    assert img[..., :3].std() > 0.05


@pytest.mark.slow  # reads the module's reproduce run
def test_summary_records_residuals_and_rotor_demand(out):
    report = json.loads((out / "quadrotor_summary.json").read_text())
    hover = report["hover_linearization"]
    assert hover["controllable_dimension"] == 12 and hover["input_dim"] == 4
    np.testing.assert_allclose(hover["uncontrollable_modes"], [-2.0] * 6, atol=1e-9)
    summary = report["cases"]
    assert len(summary) == 2
    for c in summary:
        assert c["reference_residual"] < 1e-10
    free = {c["case"]: c for c in summary}
    # Case 1's flat reference alone needs a yaw torque worth far more than f_max per rotor.
    assert free[1]["lee"]["rotor_max_commanded"] > 100 and free[1]["lee"]["status"] == "success"
    for case in (1, 2):
        for who in ("lee", "ambient"):
            assert free[case][who]["thrust_max"] >= free[case][who]["thrust_t0"]
            assert free[case][who]["settle_time_2cm"] is not None  # both recover in both cases


# -- Omega_c and dOmega_c: autodiff against finite differences along the closed loop -------
@eqx.filter_jit
def _commanded(ctrl, ts, xs):
    return jax.vmap(ctrl.commanded)(ts, xs)


def _vee(a):
    return 0.5 * np.array([a[2, 1] - a[1, 2], a[0, 2] - a[2, 0], a[1, 0] - a[0, 1]])


@pytest.mark.slow  # reads the module's reproduce run
@pytest.mark.parametrize("case", [1, 2])
def test_commanded_rate_and_its_derivative_match_finite_differences(out, case):
    plant, ctrl, x0, ts = EX.lee_setup(case)  # the closed loop the fixture compiled
    traj = ambient.simulate(plant, ctrl, x0, ts)
    R_c, W_c, dW_c = (np.asarray(a) for a in _commanded(ctrl, jnp.asarray(ts), traj.xs))
    h = ts[1] - ts[0]
    for k in (25, 60, 120, 160, 200, 350, 600):  # t = 0.25 ... 6 s, through the transient
        # Central differences of R_c and of Omega_c along the saved closed loop, steps h and
        # 2h. Their error is c h^2 + O(h^4) plus the integration error (rtol 1e-9) over h,
        # so if autodiff is right it shrinks fourfold from 2h to h; a wrong Omega_c or
        # dOmega_c (a dropped term, say) would leave an error that does not shrink.
        fd_W = [_vee(R_c[k].T @ (R_c[k + s] - R_c[k - s])) / (2 * s * h) for s in (1, 2)]
        fd_dW = [(W_c[k + s] - W_c[k - s]) / (2 * s * h) for s in (1, 2)]
        for exact, fd in ((W_c[k], fd_W), (dW_c[k], fd_dW)):
            err_h, err_2h = (np.linalg.norm(d - exact) for d in fd)
            assert err_h < 1e-2 * max(1.0, np.linalg.norm(exact))
            if err_h > 1e-6:  # above the integration-error floor
                assert 3.0 < err_2h / err_h < 5.0, (k, err_h, err_2h)


# -- the Monte-Carlo path, tiny --------------------------------------------------------------
def _rk4_numpy(K, x_hover, u_hover, x0, dt, steps, every):
    # The LQR closed loop in NumPy (tests/test_quadrotor.py's transcription of Lee's
    # equations), classical RK4; the states at every `every` steps.
    from test_quadrotor import _field_numpy

    def f(x):
        return _field_numpy(x, u_hover - K @ (x - x_hover), 1.0)

    x, out = np.array(x0, dtype=float), [np.array(x0, dtype=float)]
    for i in range(steps):
        k1 = f(x)
        k2 = f(x + 0.5 * dt * k1)
        k3 = f(x + 0.5 * dt * k2)
        k4 = f(x + dt * k3)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        if (i + 1) % every == 0:
            out.append(x.copy())
    return np.array(out)


@pytest.mark.slow  # the Monte-Carlo end to end, with its adaptive re-run (16 s); its pieces are in test_quadrotor_montecarlo.py
def test_monte_carlo_records_the_peak_rotor_thrust_of_each_trajectory():
    mc = EX.monte_carlo_comparison(
        4, seed=1, scenarios=("nominal",), controllers=("lqr",), t1=2.0, save_points=41
    )
    res = mc.results[("nominal", "lqr")]
    (row,) = mc.rows
    assert row.n == 4 and row.scenario == "nominal" and row.controller == "lqr"
    x0s = EX.sample_initial_states(1, 4)
    np.testing.assert_array_equal(res.x0, x0s)
    np.testing.assert_allclose(x0s[:, :6], 0.0)
    assert np.all(np.linalg.norm(x0s[:, 15:], axis=1) <= 1.0)
    by_angle = mc.by_angle("nominal", "lqr")
    assert by_angle[:, 0].sum() == 4
    # Every final status has a column, and they add up to n; a recovery is a final converged.
    # (Not "saturated": the study does not judge saturation; its peak-thrust column shows it.)
    assert set(row.statuses) == {str(s) for s in ambient.Status} - {"success", "saturated"}
    assert sum(row.statuses.values()) == row.n == 4
    assert row.recovered * row.n == row.statuses["converged"]
    assert mc.by_tilt("nominal", "lqr")[:, 0].sum() == mc.by_yaw("nominal", "lqr")[:, 0].sum() == 4
    # The peak over the save times of max_i (A^-1 u)_i, recomputed independently: NumPy RK4
    # of the same closed loop (dt = 0.005, saved every 0.05 s) and u = u0 - K (x - x_hover).
    ctrl = Q.hover_lqr(Q.Quadrotor())[0]
    K, xh, uh = (np.asarray(a) for a in (ctrl.K, ctrl.x0, ctrl.u0))
    A = Q.allocation_matrix()
    for i in range(2):
        xs = _rk4_numpy(K, xh, uh, x0s[i], 0.005, 400, 10)
        rotors = np.linalg.solve(A, (uh - (xs - xh) @ K.T).T).T
        peak = res.peak_input_metrics["rotor_max"][i]
        assert peak == pytest.approx(rotors.max(), rel=1e-8)
        below = res.peak_input_metrics["rotor_below_zero"][i]
        assert below == pytest.approx(max(0.0, -rotors.min()), rel=1e-8, abs=1e-9)
        err = np.linalg.norm(xs[-1, :3])
        assert res.final_metrics["err_x"][i] == pytest.approx(err, rel=1e-8, abs=1e-12)


def test_default_reproduce_still_writes_only_the_paper_figures(monkeypatch, tmp_path):
    calls = []
    monkeypatch.setattr(
        ambient.experiments.Experiment,
        "run",
        lambda self, out, **kw: calls.append((self.name, kw)) or [],
    )
    assert main(["reproduce", "--out", str(tmp_path)]) == 0
    assert [c[0] for c in calls] == ["stabilization", "tracking"]
    calls.clear()
    assert main(["reproduce", "quadrotor-montecarlo", "--n", "7", "--out", str(tmp_path)]) == 0
    assert calls == [("quadrotor-montecarlo", {"n": 7, "seed": 0})]
    calls.clear()
    assert main(["reproduce", "quadrotor", "--out", str(tmp_path)]) == 0
    assert [c[0] for c in calls] == ["quadrotor"]
