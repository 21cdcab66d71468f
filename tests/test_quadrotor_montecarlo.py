"""The quadrotor Monte-Carlo's bookkeeping (issue 20.1), against independent references: tilt
bins of equal Haar probability (SciPy's uniform rotations), tilt and yaw of known rotations,
McNemar's exact test by hand, and how an adaptive re-run's outcome replaces RK4's."""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import ambient
from ambient.experiments import montecarlo as M
from ambient.quadrotor import pack_state


def _states(Rs) -> np.ndarray:
    z = jnp.zeros(3)
    return np.stack([np.asarray(pack_state(z, z, jnp.asarray(R), z)) for R in Rs])


def test_tilt_bins_hold_a_fifth_of_uniform_attitudes_each():
    Rs = Rotation.random(20_000, random_state=3).as_matrix()
    tilt = np.degrees(np.arccos(np.clip(Rs[:, 2, 2], -1, 1)))
    counts = np.histogram(tilt, bins=M.TILT_BINS)[0] / len(tilt)
    np.testing.assert_allclose(counts, 0.2, atol=0.012)  # 4 sigma at n = 20,000
    assert M.TILT_BINS[0] == 0.0 and M.TILT_BINS[-1] == pytest.approx(180.0)
    # The study's own default sample (n = 500, seed 0) puts at least 50 states in every bin.
    tilt, _ = M.tilt_and_yaw(M.sample_initial_states(0, 500))
    assert np.histogram(tilt, bins=M.TILT_BINS)[0].min() >= 50


def test_tilt_and_yaw_of_known_rotations():
    cases = [(0.0, 0.0), (30.0, 40.0), (100.0, -120.0), (170.0, 179.0)]
    Rs = [Rotation.from_euler("ZX", [yaw, tilt], degrees=True).as_matrix() for tilt, yaw in cases]
    tilt, yaw = M.tilt_and_yaw(_states(Rs))
    np.testing.assert_allclose(tilt, [c[0] for c in cases], atol=1e-9)
    np.testing.assert_allclose(yaw, [abs(c[1]) for c in cases], atol=1e-9)


def test_paired_comparison_is_mcnemars_exact_test():
    a = np.array([1, 1, 1, 0, 0, 1, 1, 0, 1, 1] * 3, dtype=bool)
    b = np.array([1, 0, 1, 1, 1, 1, 1, 1, 1, 1] * 3, dtype=bool)
    d = M.paired_comparison(a, b)
    only_a, only_b = 3, 9  # per block of ten: a alone at index 1, b alone at 3, 4 and 7
    assert (d["only_a"], d["only_b"]) == (only_a, only_b)
    m = only_a + only_b
    p = min(1.0, 2 * sum(math.comb(m, k) for k in range(min(only_a, only_b) + 1)) / 2**m)
    assert d["p_value"] == pytest.approx(p, rel=1e-12)
    assert d["difference"] == pytest.approx((b.mean() - a.mean()), abs=1e-15)
    lo, hi = d["difference_ci"]
    assert lo < d["difference"] < hi
    same = M.paired_comparison(a, a)
    assert same["p_value"] == 1.0 and same["difference"] == 0.0


@pytest.fixture(scope="module")
def batches():
    # The paper's PD loop (rigid body) stands in for any model: RK4 with a strict threshold,
    # and a "re-run" of rows 1 and 3 with a loose one, so those two recover there.
    rb = ambient.rigid_body
    system = rb.RigidBody(k_e=1.0)
    ctrl = rb.PDStabilizer(jnp.diag(jnp.array([-1.0, -1.0, 1.0])), K_P=4.0, K_D=2.0)
    x0s = rb.sample_states(0, 4, rate_radius=1.0)
    ts = np.linspace(0.0, 2.0, 21)
    kw = dict(solver=ambient.RK4(), dt=0.01, progress=False)
    strict = ambient.simulate_batch(system, ctrl, x0s, ts, threshold=1e-12, **kw)
    loose = ambient.simulate_batch(system, ctrl, x0s[[1, 3]], ts, threshold=10.0, **kw)
    # An adaptive re-run with too few steps: it verifies nothing.
    short = ambient.simulate_batch(system, ctrl, x0s[[2]], ts, threshold=10.0, max_steps=3,
                                   progress=False)  # fmt: skip
    return strict, loose, short


def test_an_adaptive_rerun_replaces_only_its_rows(batches):
    strict, loose, _ = batches
    assert not strict.converged.any() and loose.converged.all()
    rows = np.array([1, 3])
    out = M.outcome(strict, loose, rows, offset="err_R")
    np.testing.assert_array_equal(out.recovered, [False, True, False, True])
    np.testing.assert_array_equal(out.artefact, [False, True, False, True])
    np.testing.assert_array_equal(out.status[[0, 2]], np.asarray(strict.status)[[0, 2]])
    np.testing.assert_array_equal(out.status[rows], loose.status)
    np.testing.assert_array_equal(out.t_recovered[rows], loose.t_converged)
    np.testing.assert_array_equal(out.final_err_x[[0, 2]], strict.final_metrics["err_R"][[0, 2]])
    assert not out.unverified.any()
    none = M.outcome(strict, None, np.array([], dtype=int), offset="err_R")
    np.testing.assert_array_equal(none.recovered, strict.converged)
    assert not none.artefact.any()


def test_a_rerun_out_of_steps_keeps_rk4s_result_and_counts_as_unverified(batches):
    strict, _, short = batches
    assert list(short.status) == ["max_steps"]
    out = M.outcome(strict, short, np.array([2]), offset="err_R")
    np.testing.assert_array_equal(out.unverified, [False, False, True, False])
    np.testing.assert_array_equal(out.status, strict.status)
    np.testing.assert_array_equal(out.recovered, strict.converged)
    assert not out.artefact.any()


def test_the_rotor_limited_plant_gives_up_yaw_first():
    plants = M._plants("rotor_limits", 2, 0)
    assert len(plants) == 2 and M.SATURATION == "yaw_first"
    assert bool(plants[0].yaw_first) and bool(plants[0].rotor_limits)
    assert float(plants[0].f_max) == pytest.approx(M.F_MAX)
    assert M.F_MAX == pytest.approx(4.34 * 9.81 / 2)  # thrust-to-weight 2, Lee's vehicle
    assert not bool(M._plants("nominal", 1, 0)[0].rotor_limits)


def test_yaw_first_keeps_lees_thrust_and_tilt_torque_where_clipping_gives_them_to_yaw():
    Q = ambient.quadrotor
    yaw_first = Q.Quadrotor(f_max=M.F_MAX, saturation=M.SATURATION)
    clip = Q.Quadrotor(f_max=M.F_MAX)
    A = Q.allocation_matrix()
    control = eqx.filter_jit(lambda c, xs: jax.vmap(lambda x: c.control(0.0, x))(xs))
    # Lee's case-1 controller from its own start and from 8 tumbling starts (uniform attitudes,
    # 0.5 rad/s on each axis), and Lee's case-2 start.
    _, lee1, x1, _ = ambient.experiments.lee_setup(1)
    tumbling = _states(Rotation.random(8, random_state=1).as_matrix())
    tumbling[:, 15:] = 0.5
    _, lee2, x2, _ = ambient.experiments.lee_setup(2)
    us = np.concatenate([
        np.asarray(control(lee1, jnp.asarray(np.vstack([np.asarray(x1), tumbling])))),
        np.asarray(control(lee2, jnp.asarray(x2)[None])),
    ])  # fmt: skip
    kept_more = 0
    for u in us:
        # Plain clipping, transcribed: Lee's yaw torque (thousands of N a rotor) sets which
        # rotors sit at 0 and which at f_max, whatever thrust and tilt torque were asked.
        clipped = A @ np.clip(np.linalg.solve(A, u), 0.0, M.F_MAX)
        np.testing.assert_allclose(np.asarray(clip.applied_input(u)), clipped, atol=1e-9)
        kept = np.asarray(yaw_first.applied_input(u))
        if np.all(np.linalg.solve(A, np.r_[u[:3], 0.0]) <= 0):
            # Thrust and tilt torque alone ask every rotor to pull (case 2's start, f < 0):
            # nothing can be kept, by either allocation.
            np.testing.assert_allclose(kept, 0.0, atol=1e-12)
            continue
        kept_more += 1
        assert np.linalg.norm(kept[:3] - u[:3]) < np.linalg.norm(clipped[:3] - u[:3]) - 1.0
    assert kept_more >= 8


def test_an_unknown_controller_is_refused_before_anything_runs():
    with pytest.raises(ambient.UnknownKeyError, match=r"'pid'.*choose from \['lee'"):
        M.monte_carlo_comparison(1, controllers=("lqr", "pid"))
    with pytest.raises(ambient.UnknownKeyError, match="'pid'"):
        M.hover_controllers(ambient.quadrotor.Quadrotor(), ("pid",))
