"""The estimation study end to end at a small size (the 1,000-run study is ``ambient reproduce
estimation``), its batch rows against single runs, and the ahrs adapters' frame conversions."""

from __future__ import annotations

import csv
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ambient import estimation as est
from ambient.experiments import attitude_scenarios as scenarios
from ambient.experiments import estimation as study
from ambient.experiments.writers import reproduce_estimation

# Slow set (CI runs it too): the study end to end, compiling every estimator.
pytestmark = pytest.mark.slow

HEADER = "estimator,rmse_deg,rmse_after_10s_deg,nees_mean,converged_from_179_deg,us_per_update"


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    out = tmp_path_factory.mktemp("estimation")
    paths = reproduce_estimation(out, n=4, n_large=2, n_ahrs=1, duration=12.0, chunk=2)
    return out, paths


def test_reproduce_writes_the_table_the_issue_asks_for(written):
    out, paths = written
    assert [p.name for p in paths] == [
        "estimation.png",
        "estimation.csv",
        "estimation_summary.json",
    ]
    text = (out / "estimation.csv").read_text().splitlines()
    assert text[0] == HEADER
    rows = {r["estimator"]: r for r in csv.DictReader(text)}
    want = ["ambient_observer", "ambient_ekf", "mekf", "mahony"]
    if study._ahrs_available():
        want += ["ahrs_mahony", "ahrs_ekf"]
    assert list(rows) == want
    for name, r in rows.items():
        filt = name in ("ambient_ekf", "mekf", "ahrs_ekf")
        assert (r["nees_mean"] != "") == filt, name  # empty where it does not apply
        assert 0 < float(r["rmse_after_10s_deg"]) < 20, (name, r)
        assert 0 <= float(r["converged_from_179_deg"]) <= 1 and float(r["us_per_update"]) > 0
    summary = json.loads((out / "estimation_summary.json").read_text())
    assert summary["n"] == 4 and len(summary["nees_band_95"]) == 2
    assert set(summary["ambient_observer"]["large_errors"]) == {
        f"{a}_{z}" for a in ("30", "90", "179", "haar") for z in ("noise", "clean")
    }
    assert (out / "estimation.png").stat().st_size > 10_000


def test_a_batch_row_is_its_single_run():
    f = est.MEKF(scenarios.benchmark_sensors())

    def make(k):
        return scenarios.benchmark(k, duration=11.0)

    st = study.run_batch(f, make, 4, seed=3, chunk=2)
    key = jax.random.split(jax.random.PRNGKey(3), 4)[3]
    one = study.run_errors(f, make(key))
    err = np.asarray(one["err"])
    np.testing.assert_allclose(st.per_run["rmse"][3], np.sqrt(np.mean(err**2)), rtol=1e-12)
    # The NEES band of a mean of n chi2(3): the chi2(3n) quantiles over n.
    lo, hi = study.nees_band(4)
    assert abs(lo - 4.40379 / 4) < 1e-4 and abs(hi - 23.3367 / 4) < 1e-4


def test_the_batch_route_takes_each_runs_errors_as_a_single_run_does():
    # run_batch takes the errors inside the scan of a vmapped chunk (_scan_errors); the
    # reference is run_errors of one run at a time, from its stored estimates.
    f = est.MEKF(scenarios.benchmark_sensors(bias_std=np.deg2rad(1.0)), estimate_bias=True)

    def make(k):
        return scenarios.bias_scenario(k, duration=11.0)

    n = 3
    keys = jax.random.split(jax.random.PRNGKey(5), n)
    batch = jax.jit(jax.vmap(lambda sc: study._scan_errors(f, sc)))(jax.vmap(make)(keys))
    singles = [study.run_errors(f, make(k)) for k in keys]
    for name in ("err", "nees", "sigma", "bias_err", "drift"):
        one = np.stack([np.asarray(s[name]) for s in singles])
        assert one.shape == (n, 1101) and np.all(np.isfinite(one)), name
        # drift, ||R^T R - I|| ~ 1e-14, is rounding itself: its own rounding differs in vmap
        atol = 1e-14 if name == "drift" else 1e-15
        np.testing.assert_allclose(np.asarray(batch[name]), one, rtol=1e-12, atol=atol)
    err = np.stack([np.asarray(s["err"]) for s in singles])
    assert err.max() > np.deg2rad(1.0)  # not a run that sits on the truth
    st = study.run_batch(f, make, n, seed=5, chunk=n)
    np.testing.assert_allclose(st.per_run["rmse"], np.sqrt(np.mean(err**2, axis=1)), rtol=1e-12)
    np.testing.assert_allclose(st.rms_err, np.sqrt(np.mean(err**2, axis=0)), rtol=1e-12)
    bias_err = np.stack([np.asarray(s["bias_err"]) for s in singles])
    np.testing.assert_allclose(
        st.per_run["bias_final"], np.mean(bias_err[:, -1000:], axis=1), rtol=1e-12
    )


def test_ahrs_adapters_get_the_frames_right():
    pytest.importorskip("ahrs")
    from ambient.interop.ahrs import ahrs_ekf, ahrs_mahony

    sc = scenarios.large_error_scenario(jax.random.PRNGKey(0), 0.0, noise=False, duration=10.0)
    sc = jax.tree_util.tree_map(np.asarray, sc)
    sensors = scenarios.benchmark_sensors()
    for fn, tol in ((ahrs_ekf, 1e-3), (ahrs_mahony, 0.2)):
        R = fn(sc.data, sensors, sc.R[0])
        err = Rotation.from_matrix(np.einsum("kji,kjl->kil", R, sc.R)).magnitude()
        # From the truth without noise a wrong frame would turn the estimate by tens of degrees.
        assert np.rad2deg(err).max() < tol, (fn.__name__, np.rad2deg(err).max())


def test_ahrs_ekf_covariance_is_read_from_its_own_steps():
    pytest.importorskip("ahrs")
    from ambient.interop.ahrs import ahrs_ekf

    sc = jax.tree_util.tree_map(
        np.asarray, scenarios.benchmark(jax.random.PRNGKey(1), duration=3.0)
    )
    sensors = scenarios.benchmark_sensors()
    R_batch = ahrs_ekf(sc.data, sensors, sc.R0_hat, sc.P0)
    R_steps, P = ahrs_ekf(sc.data, sensors, sc.R0_hat, sc.P0, covariance=True)
    # Stepping its update ourselves is its batch constructor's loop, bit for bit.
    np.testing.assert_array_equal(R_steps, R_batch)
    assert P.shape == (len(sc.ts), 3, 3)
    np.testing.assert_allclose(P[0], sc.P0, rtol=1e-9, atol=1e-15)  # P0 there and back
    np.testing.assert_allclose(P, np.transpose(P, (0, 2, 1)), atol=1e-15)
    assert np.linalg.eigvalsh(P[1:]).min() > 0 and np.trace(P[-1]) < np.trace(P[0])


def test_quaternion_jacobian_is_the_body_frame_derivative():
    # Central differences of SciPy's quaternion of R exp(theta), scalar first, sign aligned.
    R = Rotation.from_rotvec([0.4, -1.1, 0.7])
    x, y, z, w = R.as_quat()
    q = np.array([w, x, y, z])

    def quat(th):
        x, y, z, w = (R * Rotation.from_rotvec(th)).as_quat()
        p = np.array([w, x, y, z])
        return p if p @ q > 0 else -p

    from ambient.interop.ahrs import quaternion_jacobian

    h = 1e-6
    fd = np.stack([(quat(h * e) - quat(-h * e)) / (2 * h) for e in np.eye(3)], axis=1)
    J = quaternion_jacobian(q)
    np.testing.assert_allclose(J, fd, atol=1e-9)
    np.testing.assert_allclose(J.T @ J, np.eye(3) / 4, atol=1e-14)


def test_ahrs_mahony_bias_is_read_from_its_own_steps():
    pytest.importorskip("ahrs")
    from ambient.interop.ahrs import ahrs_mahony

    sensors = scenarios.benchmark_sensors()
    # Noiseless sensors with a constant bias of 1 deg/s per axis: the bias is then observable
    # to the end (with the benchmark's noise its estimate wanders by tenths of a deg/s).
    biased = est.SensorModel(
        sensors.references, jnp.zeros(2), 0.0, sensors.dt, "constant", float(np.deg2rad(1.0))
    )
    sc = scenarios.scenario(jax.random.PRNGKey(5), biased, duration=100.0)
    sc = jax.tree_util.tree_map(np.asarray, sc)
    R_batch = ahrs_mahony(sc.data, sensors, sc.R0_hat)
    R_steps, b = ahrs_mahony(sc.data, sensors, sc.R0_hat, bias=True)
    np.testing.assert_array_equal(R_steps, R_batch)  # its batch constructor's loop, bit for bit
    assert b.shape == (len(sc.ts), 3) and np.all(b[0] == 0)
    # Its b is the gyro's bias in omega_m = Omega + b + n (body frame): a sign or frame slip
    # would leave the error at or above the bias itself instead of a tenth of it.
    err = np.linalg.norm(b[-1] - sc.bias[-1])
    assert err < 0.1 * np.linalg.norm(sc.bias[-1]), np.rad2deg([err, np.linalg.norm(sc.bias[-1])])


def test_ahrs_runs_in_worker_processes_are_those_of_one_process():
    # The process boundary is the subject: runs shipped to spawned workers come back whole.
    pytest.importorskip("ahrs")
    import functools

    make = functools.partial(scenarios.bias_scenario, duration=12.0)
    one = study.ahrs_runs("ahrs_mahony", make, 3, seed=4, workers=1)
    two = study.ahrs_runs("ahrs_mahony", make, 3, seed=4, workers=2)
    for key in ("rmse", "rmse10", "final", "t_conv", "bias_final", "rms_err"):
        np.testing.assert_array_equal(one[key], two[key], err_msg=key)
    assert one["mean_nees"] is None and np.all(np.isfinite(one["bias_final"]))
