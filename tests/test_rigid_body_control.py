"""The paper's rigid-body controllers: gain conditions, control laws, and closed loops.

Independent references: characteristic polynomials evaluated and interpolated in NumPy,
Routh--Hurwitz, the control laws re-implemented in NumPy from the paper's equations, the
linear time-varying error systems integrated with SciPy (state transition matrices, Floquet
multipliers), and closed-form rates from the paper (``-1 +- i sqrt 3``).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import paper_numpy as paper
import pytest
from scipy.integrate import cumulative_trapezoid, solve_ivp
from scipy.linalg import expm
from scipy.optimize import linear_sum_assignment
from scipy.spatial.transform import Rotation

import ambient as am
import ambient.experiments

# -- NumPy versions of the paper's objects (written from the paper, not from ambient) -----


hat, vee_skew, sym = paper.hat, paper.vee_skew, paper.sym
R0_paper, Omega0_paper, u0_paper = paper.R0, paper.Omega0, paper.u0


def charpoly_roots(coeff_mats):
    """Roots of ``det(sum_k l^k C_k)`` (``C_k`` given lowest degree first, the top one I).

    The determinant is a polynomial of degree ``3 d``; its coefficients are recovered from
    its values at the ``3 d + 1`` roots of unity (a discrete Fourier transform).
    """
    d = len(coeff_mats) - 1
    n = 3 * d + 1
    nodes = np.exp(2j * np.pi * np.arange(n) / n)
    vals = np.array(
        [np.linalg.det(sum(l**k * C for k, C in enumerate(coeff_mats))) for l in nodes]
    )
    coeffs = np.fft.fft(vals) / n  # c_k = 1/n sum_j p(w^j) w^{-jk}
    return np.roots(coeffs[::-1].real)


def assert_same_roots(a, b, tol):
    a, b = np.asarray(a, complex), np.asarray(b, complex)
    assert a.shape == b.shape
    rows, cols = linear_sum_assignment(np.abs(a[:, None] - b[None, :]))
    assert np.max(np.abs(a[rows] - b[cols])) < tol, (np.sort_complex(a), np.sort_complex(b))


# -- shared set-up (module scope, so each closed loop compiles once) ----------------------

TS = np.linspace(0.0, 10.0, 1001)
SYS = am.rigid_body.RigidBody(k_e=1.0)
R0_STAB = np.diag([-1.0, -1.0, 1.0])
E2 = np.array([0.0, 1.0, 0.0])
X0_STAB = am.rigid_body.pack_state(expm(2 * np.pi / 3 * hat(E2)), jnp.array([0.0, 1.0, 1.0]))
REF = am.rigid_body.paper_reference()
X0_TRACK = am.rigid_body.pack_state(expm(0.99 * np.pi * hat(E2)), jnp.array([1.0, 1.0, 1.0]))
# A moderate tracking error: 0.47 rad off R0(0) and 0.37 off Omega0(0).
X0_MODERATE = am.rigid_body.pack_state(
    R0_paper(0.0) @ expm(hat([0.3, -0.2, 0.3])), Omega0_paper(0.0) + np.array([0.3, -0.2, 0.1])
)
# (l + 1)(l^2 + 2 l + 4) = l^3 + 3 l^2 + 6 l + 4: PID roots -1 and -1 +- i sqrt(3).
PID_GAINS = {"K_P": 6.0, "K_I": 4.0, "K_D": 3.0}


def unpack(xs):
    xs = np.asarray(xs)
    return xs[:, :9].reshape(-1, 3, 3), xs[:, 9:]


def fit_rate(ts, err, lo, hi):
    """Decay rate ``-slope`` of a least-squares line through ``log err`` on ``[lo, hi]``."""
    m = (ts >= lo - 1e-9) & (ts <= hi + 1e-9)
    return -np.polyfit(ts[m], np.log(err[m]), 1)[0]


@pytest.fixture(scope="module")
def stabilization():
    return am.simulate(SYS, am.rigid_body.PDStabilizer(R0_STAB, 4.0, 2.0), X0_STAB, TS)


@pytest.fixture(scope="module")
def tracking():
    return am.simulate(SYS, am.rigid_body.TrackingPDCrossTerm(REF, 4.0, 2.0, 1.0), X0_TRACK, TS)


# == gain conditions =======================================================================


def test_pd_matrix_eigenvalues_for_the_papers_gains():
    eig = np.linalg.eigvals(am.rigid_body.pd_matrix(4.0, 2.0))
    expected = np.repeat(np.roots([1.0, 2.0, 4.0]), 3)  # l^2 + k_D l + k_P, per axis
    assert_same_roots(eig, expected, 1e-7)
    assert_same_roots(eig, np.repeat([-1 + 1j * np.sqrt(3), -1 - 1j * np.sqrt(3)], 3), 1e-7)


def _random_gains(seed):
    rng = np.random.default_rng(seed)
    kp, kd = rng.uniform(-1.0, 5.0), rng.uniform(-1.0, 4.0)
    return kp * np.eye(3) + 0.8 * rng.normal(size=(3, 3)), kd * np.eye(3) + 0.8 * rng.normal(
        size=(3, 3)
    )


SEEDS = range(16)


def test_random_gains_cover_both_outcomes():
    hurwitz = [
        charpoly_roots([K_P, K_D, np.eye(3)]).real.max() < 0
        for K_P, K_D in map(_random_gains, SEEDS)
    ]
    assert 3 <= sum(hurwitz) <= len(hurwitz) - 3


@pytest.mark.parametrize("seed", SEEDS)
def test_pd_hurwitz_test_with_general_gains(seed):
    K_P, K_D = _random_gains(seed)
    assert np.abs(K_P - K_P.T).max() > 0.1  # neither symmetric nor diagonal
    # The eigenvalues of [[0, I], [-K_P, -K_D]] are the roots of det(l^2 I + l K_D + K_P).
    expected = charpoly_roots([K_P, K_D, np.eye(3)])
    eig = np.linalg.eigvals(am.rigid_body.pd_matrix(K_P, K_D))
    assert_same_roots(eig, expected, 1e-6)
    for lam in eig:
        M = lam**2 * np.eye(3) + lam * K_D + K_P
        assert abs(np.linalg.det(M)) < 1e-8 * np.linalg.norm(M) ** 3
    bad = expected[expected.real >= 0]
    for make in (am.rigid_body.PDStabilizer, am.rigid_body.TrackingCompensatedPD):
        first = R0_STAB if make is am.rigid_body.PDStabilizer else REF
        if bad.size == 0:
            make(first, K_P, K_D)
        else:
            with pytest.raises(am.GainConditionError, match=r"\(point:stab:Hurwitz\)") as e:
                make(first, K_P, K_D)
            for lam in bad:
                assert f"{lam.real:.4g}" in str(e.value)


@pytest.mark.parametrize(
    "K_P, K_D, shown",
    [
        (-1.0, 2.0, "0.4142"),  # l^2 + 2 l - 1: roots -1 +- sqrt(2)
        (4.0, 0.0, "0+2j"),  # undamped: +-2i sit on the axis, which is not Hurwitz
        (4.0, -2.0, "1+1.732j"),  # 1 +- i sqrt(3)
    ],
)
def test_pd_rejects_bad_gains_naming_the_eigenvalues(K_P, K_D, shown):
    match = r"must be Hurwitz, but [36] of its eigenvalues have non-negative real part: \[.*"
    with pytest.raises(am.GainConditionError, match=match + shown.replace("+", r"\+")):
        am.rigid_body.PDStabilizer(R0_STAB, K_P, K_D)
    with pytest.raises(am.GainConditionError, match=match):
        am.rigid_body.TrackingCompensatedPD(REF, K_P, K_D)


def test_pid_companion_eigenvalues_for_diagonal_gains():
    # Axis 2 is (l + 1)(l + 2)(l + 3); simple roots keep the eigenvalues well conditioned.
    K_P, K_I, K_D = np.diag([6.0, 11.0, 4.0]), np.diag([4.0, 6.0, 1.0]), np.diag([3.0, 6.0, 2.0])
    expected = np.concatenate([np.roots([1.0, K_D[i, i], K_P[i, i], K_I[i, i]]) for i in range(3)])
    eig = np.linalg.eigvals(am.rigid_body.pid_matrix(K_P, K_I, K_D))
    assert eig.shape == (9,)
    assert_same_roots(eig, expected, 1e-6)
    # The simulation gains: roots -1 and -1 +- i sqrt(3), three times each.
    eig = np.linalg.eigvals(am.rigid_body.pid_matrix(**PID_GAINS))
    assert_same_roots(eig, np.repeat([-1.0, -1 + 1j * np.sqrt(3), -1 - 1j * np.sqrt(3)], 3), 1e-6)


@pytest.mark.parametrize("seed", range(4))
def test_pid_companion_eigenvalues_for_general_gains(seed):
    rng = np.random.default_rng(100 + seed)
    K_P, K_I, K_D = (a * np.eye(3) + 0.5 * rng.normal(size=(3, 3)) for a in (6.0, 4.0, 3.0))
    eig = np.linalg.eigvals(am.rigid_body.pid_matrix(K_P, K_I, K_D))
    assert_same_roots(eig, charpoly_roots([K_I, K_P, K_D, np.eye(3)]), 1e-6)
    for lam in eig:
        M = lam**3 * np.eye(3) + lam**2 * K_D + lam * K_P + K_I
        assert abs(np.linalg.det(M)) < 1e-8 * np.linalg.norm(M) ** 3


@pytest.mark.parametrize(
    "k_D, k_P, k_I",
    [(3.0, 6.0, 4.0), (2.0, 4.0, 1.0), (2.0, 4.0, 9.0), (2.0, 4.0, 8.0), (1.0, -1.0, 1.0)],
)
def test_pid_condition_agrees_with_routh_hurwitz(k_D, k_P, k_I):
    # l^3 + a l^2 + b l + c is Hurwitz iff a, b, c > 0 and a b > c.
    hurwitz = k_D > 0 and k_P > 0 and k_I > 0 and k_D * k_P > k_I
    for make, first in (
        (am.rigid_body.PIDStabilizer, R0_STAB),
        (am.rigid_body.TrackingCompensatedPID, REF),
    ):
        if hurwitz:
            make(first, k_P, k_I, k_D)
            continue
        roots = np.roots([1.0, k_D, k_P, k_I])
        worst = roots[np.argmax(roots.real)]
        with pytest.raises(am.GainConditionError, match=r"roots of \(PID:poly\)") as e:
            make(first, k_P, k_I, k_D)
        if abs(worst.real) > 1e-8:  # on the boundary (a b = c) the real part is rounding
            assert f"{worst.real:.4g}" in str(e.value)


@pytest.mark.parametrize(
    "k_P, K_D, bound",
    [
        (4.0, 2.0, 1.6),  # the paper's gains: min{2, 32 / 20}
        (4.0, np.diag([1.0, 2.0, 3.0]), 16.0 / 25.0),  # min{2, 4*4*1 / (16 + 9)}
        (0.25, 2.0, 0.4),  # min{0.5, 2 / 5}
        (4.0, 4.0, 2.0),  # K_D = 2 sqrt(k_P) I: both terms equal sqrt(k_P)
    ],
)
def test_tracking_epsilon_bound_closed_form(k_P, K_D, bound):
    assert am.rigid_body.tracking_epsilon_bound(k_P, K_D) == pytest.approx(bound, rel=1e-12)


def test_cross_term_law_checks_theorem_delta_4():
    am.rigid_body.TrackingPDCrossTerm(REF, 4.0, 2.0, 1.0)
    am.rigid_body.TrackingPDCrossTerm(REF, 4.0, 2.0, 1.5999)
    for eps in (1.6, 1.7, 0.0, -1.0):
        with pytest.raises(am.GainConditionError, match=r"0 < eps < 1\.6 \(Theorem delta:4"):
            am.rigid_body.TrackingPDCrossTerm(REF, 4.0, 2.0, eps)
    with pytest.raises(am.GainConditionError, match=r"0 < eps < 0\.64 .*\[1, 2, 3\]"):
        am.rigid_body.TrackingPDCrossTerm(REF, 4.0, np.diag([1.0, 2.0, 3.0]), 0.65)


@pytest.mark.parametrize("make", [am.rigid_body.TrackingPD, am.rigid_body.TrackingPDCrossTerm])
def test_kp_kd_laws_reject_bad_gains(make):
    extra = (0.5,) if make is am.rigid_body.TrackingPDCrossTerm else ()
    for k_P in (0.0, -4.0, np.nan):
        with pytest.raises(am.GainConditionError, match=r"k_P must be a positive number"):
            make(REF, k_P, 2.0, *extra)
    with pytest.raises(am.GainConditionError, match=r"K_D must be symmetric; max \|K_D - K_D\^T"):
        make(REF, 4.0, np.array([[2.0, 1.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 2.0]]), *extra)
    with pytest.raises(am.GainConditionError, match=r"positive definite; .* \[-1, 1, 2\]"):
        make(REF, 4.0, np.diag([1.0, -1.0, 2.0]), *extra)
    make(REF, 4.0, np.array([[2.0, 0.5, 0.0], [0.5, 2.0, 0.0], [0.0, 0.0, 1.0]]), *extra)


def test_gains_of_the_wrong_shape_or_non_finite_are_rejected():
    with pytest.raises(am.ShapeError, match=r"K_P must have shape \(3, 3\), got shape \(2, 2\)"):
        am.rigid_body.PDStabilizer(R0_STAB, np.eye(2), 2.0)
    with pytest.raises(am.NonFiniteError, match=r"K_D must be finite"):
        am.rigid_body.PDStabilizer(R0_STAB, 4.0, np.diag([2.0, np.inf, 2.0]))


@pytest.mark.parametrize(
    "R0, match",
    [
        (1.1 * np.eye(3), r"R0 is not a rotation matrix: \|\|R0\^T R0 - I\|\| = 0.364"),
        (np.diag([1.0, 1.0, -1.0]), r"det R0 = -1"),
    ],
)
def test_non_rotation_R0_is_rejected(R0, match):
    with pytest.raises(am.NotOnManifoldError, match=match):
        am.rigid_body.PDStabilizer(R0, 4.0, 2.0)
    with pytest.raises(am.NotOnManifoldError, match=match):
        am.rigid_body.PIDStabilizer(R0, **PID_GAINS)
    for make in (am.rigid_body.TrackingCompensatedPD, am.rigid_body.TrackingPD):
        with pytest.raises(am.NotOnManifoldError, match=match):
            make(R0, 4.0, 2.0)


# == the control laws, re-implemented from the paper =======================================


def _random_point(seed):
    rng = np.random.default_rng(seed)
    # An ambient R (off SO(3)): the laws are defined on all of R^{3x3} x R^3.
    R = Rotation.random(rng=rng).as_matrix() @ (np.eye(3) + 0.05 * rng.normal(size=(3, 3)))
    Om, z = rng.normal(size=3), rng.normal(size=3)
    return rng.uniform(0.0, 10.0), R, Om, z


GENERAL_KP = 4.0 * np.eye(3) + 0.3 * np.random.default_rng(7).normal(size=(3, 3))
GENERAL_KD = 2.0 * np.eye(3) + 0.3 * np.random.default_rng(8).normal(size=(3, 3))
SPD_KD = np.array([[2.0, 0.3, -0.1], [0.3, 1.5, 0.2], [-0.1, 0.2, 2.5]])


def test_general_gains_used_below_are_admissible():
    assert charpoly_roots([GENERAL_KP, GENERAL_KD, np.eye(3)]).real.max() < 0
    assert np.linalg.eigvalsh(SPD_KD).min() > 0
    assert charpoly_roots([np.eye(3), GENERAL_KP, GENERAL_KD, np.eye(3)]).real.max() < 0


@pytest.mark.parametrize("seed", range(3))
def test_stabilizers_match_linear_control_rigid_and_pid_rigid(seed):
    t, R, Om, z = _random_point(seed)
    x = am.rigid_body.pack_state(R, Om)
    zk = vee_skew(R0_STAB.T @ R)
    pd = am.rigid_body.PDStabilizer(R0_STAB, GENERAL_KP, GENERAL_KD)
    expected = -GENERAL_KP @ zk - GENERAL_KD @ Om  # (linear:control:rigid)
    np.testing.assert_allclose(pd(t, x, pd.init_state()), expected, atol=1e-13)
    assert pd.init_state().shape == (0,)
    pid = am.rigid_body.PIDStabilizer(R0_STAB, GENERAL_KP, np.eye(3), GENERAL_KD)
    np.testing.assert_allclose(pid(t, x, z), expected - z, atol=1e-13)  # (PID:rigid), K_I = I
    np.testing.assert_allclose(pid.state_rate(t, x, z), zk, atol=1e-14)
    np.testing.assert_allclose(pid.init_state(), np.zeros(3))
    x_ref, u_ref = pd.reference(t)
    np.testing.assert_allclose(x_ref, np.concatenate([R0_STAB.reshape(9), np.zeros(3)]))
    np.testing.assert_allclose(u_ref, np.zeros(3))


@pytest.mark.parametrize("seed", range(3))
def test_tracking_laws_match_the_paper(seed):
    t, R, Om, z = _random_point(10 + seed)
    x = am.rigid_body.pack_state(R, Om)
    R0, Om0, u0 = R0_paper(t), Omega0_paper(t), u0_paper(t)
    zk, dOm = vee_skew(R0.T @ R), Om - Om0
    dzk = np.cross(zk, Om0) + dOm
    KP, KD = GENERAL_KP, GENERAL_KD
    # (Delta:u:rigid)
    du1 = -KP @ zk - KD @ dzk - np.cross(dzk, Om0) - np.cross(zk, u0)
    law = am.rigid_body.TrackingCompensatedPD(REF, KP, KD)
    np.testing.assert_allclose(law(t, x, law.init_state()), u0 + du1, atol=1e-12)
    # (Delta:u:rigid:PID), K_I = I, z = int_0^t Z_k^vee
    law = am.rigid_body.TrackingCompensatedPID(REF, KP, np.eye(3), KD)
    np.testing.assert_allclose(law(t, x, z), u0 + du1 - z, atol=1e-12)
    np.testing.assert_allclose(law.state_rate(t, x, z), zk, atol=1e-14)
    # (delta:u:kpd)
    law = am.rigid_body.TrackingPD(REF, 3.0, SPD_KD)
    np.testing.assert_allclose(law(t, x, z[:0]), u0 - 3.0 * zk - SPD_KD @ dOm, atol=1e-12)
    # (delta:u:kpd:Omega0)
    law = am.rigid_body.TrackingPDCrossTerm(REF, 3.0, SPD_KD, 0.4)
    expected = u0 - 3.0 * zk - SPD_KD @ dOm - 0.4 * np.cross(zk, Om0)
    np.testing.assert_allclose(law(t, x, z[:0]), expected, atol=1e-12)
    x_ref, u_ref = law.reference(t)
    np.testing.assert_allclose(x_ref, np.concatenate([R0.reshape(9), Om0]), atol=1e-14)
    np.testing.assert_allclose(u_ref, u0, atol=1e-14)


# == the linear time-varying error system along the paper's reference ======================


@pytest.mark.parametrize("t", [0.0, 1.7, 4.2])
def test_linearization_along_the_reference_is_rigid_tilde_ell(t):
    # jvp of (rigid:tilde:eq) at (R0(t), Omega0(t), u0(t)) against the paper's formula.
    rng = np.random.default_rng(int(10 * t))
    dR, dOm, du = rng.normal(size=(3, 3)), rng.normal(size=3), rng.normal(size=3)
    R0, Om0 = R0_paper(t), Omega0_paper(t)
    for k_e in (0.0, 1.0, 2.5):
        system = am.rigid_body.RigidBody(k_e=k_e)
        _, tangent = jax.jvp(
            system.vector_field,
            (am.rigid_body.pack_state(R0, Om0), jnp.asarray(u0_paper(t))),
            (am.rigid_body.pack_state(dR, dOm), jnp.asarray(du)),
        )
        dR_dot = dR @ hat(Om0) + R0 @ hat(dOm) - 2 * k_e * R0 @ sym(R0.T @ dR)
        np.testing.assert_allclose(tangent[:9], dR_dot.reshape(9), atol=1e-12)
        np.testing.assert_allclose(tangent[9:], du, atol=1e-14)


def _ltv_delta_1(k_e, K_P, K_D):
    """(rigid:tilde:ell) in (Delta R, Delta Omega), closed with (Delta:u:rigid)."""

    def f(t, y):
        dR, dOm = y[:9].reshape(3, 3), y[9:]
        R0, Om0, u0 = R0_paper(t), Omega0_paper(t), u0_paper(t)
        zk = vee_skew(R0.T @ dR)
        dzk = np.cross(zk, Om0) + dOm
        du = -K_P @ zk - K_D @ dzk - np.cross(dzk, Om0) - np.cross(zk, u0)
        dR_dot = dR @ hat(Om0) + R0 @ hat(dOm) - 2 * k_e * R0 @ sym(R0.T @ dR)
        return np.concatenate([dR_dot.reshape(9), du])

    return f


@pytest.mark.parametrize("k_e", [0.5, 1.0, 2.0])
def test_Zs_decays_like_exp_minus_2_ke_t(k_e):
    # Proof of Theorem delta:1: d/dt ||Z_s||^2 = -4 k_e ||Z_s||^2, so (Zs:exp) holds with
    # equality. Integrated by SciPy on the linear system, not by ambient.
    rng = np.random.default_rng(3)
    y0 = np.concatenate([rng.normal(size=9), rng.normal(size=3)])
    ts = np.linspace(0.0, 3.0, 61)
    sol = solve_ivp(
        _ltv_delta_1(k_e, 4 * np.eye(3), 2 * np.eye(3)),
        (0.0, 3.0),
        y0,
        t_eval=ts,
        method="DOP853",
        rtol=1e-12,
        atol=1e-15,
    )
    zs = np.array(
        [
            np.linalg.norm(sym(R0_paper(t).T @ y[:9].reshape(3, 3)))
            for t, y in zip(ts, sol.y.T, strict=True)
        ]
    )
    assert zs[0] > 0.5
    bound = np.exp(-2 * k_e * ts) * zs[0]
    assert np.all(zs <= bound * (1 + 1e-7))
    np.testing.assert_allclose(zs, bound, rtol=1e-7)


def test_theorem_delta_1_stabilizes_the_whole_linear_error():
    rng = np.random.default_rng(4)
    y0 = np.concatenate([rng.normal(size=9), rng.normal(size=3)])
    sol = solve_ivp(
        _ltv_delta_1(1.0, GENERAL_KP, GENERAL_KD),
        (0.0, 10.0),
        y0,
        method="DOP853",
        rtol=1e-10,
        atol=1e-13,
    )
    size = [np.linalg.norm(y) for y in (sol.y[:, 0], sol.y[:, -1])]
    # The slowest root of det(l^2 I + l K_D + K_P) has real part about -0.55.
    assert size[1] < 1e-2 * size[0]


def _ltv_delta_4(t, y):
    """(Zs:Zk:Om:tv:b, c) with (delta:u:kpd:Omega0), k_P = 4, K_D = 2I, eps = 1, for
    y = (Z_k^vee, dOmega)."""
    zk, dOm = y[:3], y[3:]
    Om0 = Omega0_paper(t)
    return np.concatenate([np.cross(zk, Om0) + dOm, -4.0 * zk - 2.0 * dOm - np.cross(zk, Om0)])


@pytest.fixture(scope="module")
def floquet_exponents():
    """Floquet exponents of the tracking error system: Omega0 has period 2 pi."""

    def stm(t, y):
        Phi = y.reshape(6, 6)
        return np.column_stack([_ltv_delta_4(t, Phi[:, j]) for j in range(6)]).reshape(36)

    T = 2 * np.pi
    sol = solve_ivp(stm, (0.0, T), np.eye(6).reshape(36), method="DOP853", rtol=1e-12, atol=1e-14)
    monodromy = sol.y[:, -1].reshape(6, 6)
    return np.log(np.abs(np.linalg.eigvals(monodromy))) / T, monodromy


def test_floquet_exponents_of_the_tracking_error_system(floquet_exponents):
    exps, monodromy = floquet_exponents
    # Liouville: det Phi(2 pi) = exp(int tr A) = exp(-2 pi tr K_D), the trace of the
    # Omega0 terms being zero; so the exponents average -1.
    assert np.linalg.det(monodromy) == pytest.approx(np.exp(-2 * np.pi * 6.0), rel=1e-8)
    assert exps.sum() == pytest.approx(-6.0, abs=1e-8)
    assert exps.max() < -0.99  # all of them sit at -1: the rate of the paper's tracking


# == the paper's two simulations ===========================================================


def test_stabilization_starts_at_the_maximal_error(stabilization):
    assert stabilization.status == "success"
    assert stabilization.metrics["err_R"][0] == pytest.approx(2 * np.sqrt(2), abs=1e-12)
    assert stabilization.metrics["err_Omega"][0] == pytest.approx(np.sqrt(2), abs=1e-14)


def test_stabilization_converges_at_the_linearizations_rate(stabilization):
    ts, m = stabilization.ts, stabilization.metrics
    # Closed loop (rigid:Z:sys) with K_P = 4I, K_D = 2I: roots of l^2 + 2 l + 4.
    rate = -np.roots([1.0, 2.0, 4.0]).real.max()
    assert rate == pytest.approx(1.0)
    assert fit_rate(ts, m["err_R"], 4.0, 10.0) == pytest.approx(rate, abs=0.1)
    assert fit_rate(ts, m["err_Omega"], 4.0, 10.0) == pytest.approx(rate, abs=0.1)
    # Without the oscillation: for z' = w, w' = -4 z - 2 w the form
    # Q = 4|z|^2 + 2 z.w + |w|^2 obeys Q' = -2 Q exactly, so sqrt(Q) decays at the rate.
    R, Om = unpack(stabilization.xs)
    zk = np.array([vee_skew(R0_STAB.T @ r) for r in R])
    Q = 4 * np.sum(zk**2, 1) + 2 * np.sum(zk * Om, 1) + np.sum(Om**2, 1)
    assert fit_rate(ts, np.sqrt(Q), 4.0, 10.0) == pytest.approx(rate, abs=0.01)
    assert m["err_R"][-1] < 1e-3


def test_stabilization_drift_stays_tiny(stabilization):
    assert stabilization.metrics["drift"].max() < 1e-7


def test_tracking_starts_near_the_maximal_error(tracking):
    assert tracking.status == "success"
    # ||exp(0.99 pi hat e2) - R0(0)||, R0(0) = I: 2 sqrt(2) sin(0.99 pi / 2).
    expected = 2 * np.sqrt(2) * np.sin(0.99 * np.pi / 2)
    assert tracking.metrics["err_R"][0] == pytest.approx(expected, abs=1e-12)


def test_tracking_converges_at_the_floquet_rate(tracking, floquet_exponents):
    ts, m = tracking.ts, tracking.metrics
    rate = -floquet_exponents[0].max()
    # Fitted over one period of Omega0, [10 - 2 pi, 10], the periodic factor averages out.
    lo = 10.0 - 2 * np.pi
    assert fit_rate(ts, m["err_R"], lo, 10.0) == pytest.approx(rate, abs=0.1)
    assert fit_rate(ts, m["err_Omega"], lo, 10.0) == pytest.approx(rate, abs=0.1)
    assert m["err_R"][-1] < 1e-2 and m["err_Omega"][-1] < 1e-2
    assert m["drift"].max() < 1e-7


def test_tracking_error_follows_the_linear_time_varying_system(tracking):
    # From t = 6 (error ~0.1) the nonlinear run and (Zs:Zk:Om:tv) started from its state
    # should agree to first order in the error.
    ts = tracking.ts
    i = int(np.searchsorted(ts, 6.0))
    R, Om = unpack(tracking.xs)
    y0 = np.concatenate([vee_skew(R0_paper(ts[i]).T @ R[i]), Om[i] - Omega0_paper(ts[i])])
    sol = solve_ivp(
        _ltv_delta_4, (ts[i], 10.0), y0, t_eval=ts[i:], method="DOP853", rtol=1e-11, atol=1e-14
    )
    lin_R = np.sqrt(2) * np.linalg.norm(sol.y[:3], axis=0)  # ||Z|| ~ ||Z_k|| = sqrt 2 |Z_k^vee|
    lin_Om = np.linalg.norm(sol.y[3:], axis=0)
    np.testing.assert_allclose(tracking.metrics["err_R"][i:], lin_R, rtol=0.05)
    np.testing.assert_allclose(tracking.metrics["err_Omega"][i:], lin_Om, rtol=0.05)
    for sim, lin in (
        (tracking.metrics["err_R"][i:], lin_R),
        (tracking.metrics["err_Omega"][i:], lin_Om),
    ):
        assert fit_rate(ts[i:], sim, 6.0, 10.0) == pytest.approx(
            fit_rate(ts[i:], lin, 6.0, 10.0), abs=0.02
        )


# == every law in closed loop ==============================================================


@pytest.mark.parametrize(
    "make",
    [
        lambda: am.rigid_body.TrackingCompensatedPD(REF, 4.0, 2.0),
        lambda: am.rigid_body.TrackingCompensatedPID(REF, **PID_GAINS),
        lambda: am.rigid_body.TrackingPD(REF, 4.0, 2.0),
        lambda: am.rigid_body.TrackingPDCrossTerm(REF, 4.0, 2.0, 1.0),
    ],
    ids=["Delta:u:rigid", "Delta:u:rigid:PID", "delta:u:kpd", "delta:u:kpd:Omega0"],
)
def test_every_tracking_law_tracks_the_papers_reference(make):
    # Default Tsit5: the last law shares its compiled closed loop with `tracking`.
    traj = am.simulate(SYS, make(), X0_MODERATE, TS)
    err_R, err_Om = traj.metrics["err_R"], traj.metrics["err_Omega"]
    assert err_R[0] > 0.5 and err_Om[0] > 0.3
    assert err_R[-1] < 1e-2 * err_R[0]
    assert err_Om[-1] < 1e-2 * err_Om[0]
    # The metrics measure against the paper's reference.
    np.testing.assert_allclose(traj.x_refs[-1, :9], R0_paper(10.0).reshape(9), atol=1e-14)


def test_pid_stabilizer_carries_its_integrator():
    traj = am.simulate(
        SYS,
        am.rigid_body.PIDStabilizer(R0_STAB, **PID_GAINS),
        X0_STAB,
        TS,
        solver=am.RK4(),
        dt=0.01,
    )
    assert traj.zs.shape == (TS.size, 3)
    R, _ = unpack(traj.xs)
    zk = np.array([vee_skew(R0_STAB.T @ r) for r in R])
    integral = cumulative_trapezoid(zk, TS, axis=0, initial=0.0)
    # Trapezoid error ~ h^2/12 int |zk''| ~ 1e-5 here.
    np.testing.assert_allclose(traj.zs, integral, atol=1e-4)
    assert np.abs(traj.zs).max() > 0.1  # the integral is not trivially zero
    assert traj.metrics["err_R"][-1] < 1e-2


class Disturbed(am.AbstractController):
    """``inner``'s input plus a constant disturbance ``d``."""

    inner: am.AbstractController
    d: jax.Array

    def init_state(self):
        return self.inner.init_state()

    def __call__(self, t, x, z):
        return self.inner(t, x, z) + self.d

    def state_rate(self, t, x, z):
        return self.inner.state_rate(t, x, z)

    def reference(self, t):
        return self.inner.reference(t)


def test_pid_stabilizer_rejects_a_constant_input_disturbance():
    d = jnp.array([0.5, -0.3, 0.2])
    law = Disturbed(am.rigid_body.PIDStabilizer(R0_STAB, **PID_GAINS), d)
    traj = am.simulate(SYS, law, X0_STAB, TS, solver=am.RK4(), dt=0.01)
    # At rest on R0 the input -K_I z + d must vanish: z -> K_I^{-1} d = d / 4. A PD law
    # would instead settle at Z_k^vee = K_P^{-1} d, an error of about sqrt(2) |d| / 6 = 0.15.
    np.testing.assert_allclose(traj.zs[-1], np.asarray(d) / PID_GAINS["K_I"], atol=1e-3)
    assert traj.metrics["err_R"][-1] < 5e-3  # 1.4e-3, still decaying at rate 1
    assert traj.metrics["err_Omega"][-1] < 5e-3


class _LogPD(am.AbstractStaticController):
    """A user's own law, u = -K_P log(R0^T R) - K_D Omega, with so3.log's default tol."""

    R0: jax.Array

    def control(self, t, x):
        R, Omega = am.rigid_body.unpack_state(x)
        return -4.0 * am.so3.log(self.R0.T @ R) - 2.0 * Omega

    def reference(self, t):
        return am.rigid_body.pack_state(self.R0, jnp.zeros(3)), jnp.zeros(3)


def test_a_log_pd_law_with_so3_log_s_default_tol_runs_fig_1_to_convergence():
    # RK4's stages leave SO(3) by ~1e-5 here, past log's tol of 1e-6: traced, log answers at
    # the nearest rotation (it gave NaN, and the run failed at t = 0.1, non_finite).
    system, pd, x0, ts = am.experiments.stabilization_setup()
    traj = am.simulate(system, _LogPD(pd.R0), x0, ts, solver=am.RK4(), dt=0.01)
    assert traj.status == "success"
    assert traj.metrics["err_R"][-1] < 1e-3 and traj.metrics["err_Omega"][-1] < 1e-3
    # The same law on the exact rotation, in NumPy/SciPy (solve_ivp): the one trajectory.
    R0 = np.asarray(pd.R0)

    def rhs(t, y):
        R, W = y[:9].reshape(3, 3), y[9:]
        U, _, Vt = np.linalg.svd(R)  # the polar factor of R, as the traced log takes it
        u = -4.0 * Rotation.from_matrix(R0.T @ (U @ Vt)).as_rotvec() - 2.0 * W
        dR = R @ np.array([[0, -W[2], W[1]], [W[2], 0, -W[0]], [-W[1], W[0], 0]])
        return np.r_[(dR - R @ (R.T @ R - np.eye(3))).ravel(), u]

    ref = solve_ivp(rhs, (ts[0], ts[-1]), np.asarray(x0), t_eval=ts,
                                    rtol=1e-10, atol=1e-12)  # fmt: skip
    np.testing.assert_allclose(traj.xs, ref.y.T, atol=1e-6)
