"""ambient.interop.rotorpy against rotorpy itself: its parameters, its equations of motion
(``Multirotor.statedot``), its controller's attitude construction and its own simulation loop
(``Environment.run``). References are rotorpy's numbers and NumPy transcriptions, never the
adapter's code."""

from __future__ import annotations

import copy

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import ambient
from ambient import quadrotor as Q

rotorpy = pytest.importorskip("rotorpy")

from rotorpy.controllers.quadrotor_control import SE3Control  # noqa: E402
from rotorpy.environments import Environment  # noqa: E402
from rotorpy.trajectories.circular_traj import ThreeDCircularTraj  # noqa: E402
from rotorpy.vehicles.crazyflie_params import quad_params as CRAZYFLIE  # noqa: E402
from rotorpy.vehicles.hummingbird_params import quad_params as HUMMINGBIRD  # noqa: E402
from rotorpy.vehicles.multirotor import Multirotor  # noqa: E402
from rotorpy.wind.default_winds import SinusoidWind  # noqa: E402

from ambient.interop import rotorpy as RP  # noqa: E402

FLIP = np.diag([1.0, -1.0, -1.0])
VEHICLES = {"crazyflie": CRAZYFLIE, "hummingbird": HUMMINGBIRD}


def _inertia(p):
    return np.array(
        [
            [p["Ixx"], p["Ixy"], p["Ixz"]],
            [p["Ixy"], p["Iyy"], p["Iyz"]],
            [p["Ixz"], p["Iyz"], p["Izz"]],
        ]
    )


def _allocation_z_up(p):
    # Rotor i at r_i pushes k_eta w^2 along +z and turns the body by d_i k_m w^2 about +z:
    # per newton of thrust the wrench (1, r_i x e_z + d_i (k_m / k_eta) e_z).
    ez = np.array([0.0, 0.0, 1.0])
    c = p["k_m"] / p["k_eta"]
    cols = [
        np.concatenate([[1.0], np.cross(r, ez) + d * c * ez])
        for r, d in zip(p["rotor_pos"].values(), p["rotor_directions"], strict=True)
    ]
    return np.stack(cols, axis=1)


def _tilted(p, seed):
    # A full, non-diagonal inertia (rotorpy's own vehicles are diagonal).
    q = copy.deepcopy(p)
    rng = np.random.default_rng(seed)
    scale = min(p["Ixx"], p["Iyy"]) * 0.05
    q["Ixy"], q["Ixz"], q["Iyz"] = rng.uniform(-scale, scale, 3)
    return q


@pytest.mark.parametrize("name", sorted(VEHICLES))
def test_parameters_match_rotorpys_numbers(name):
    p = _tilted(VEHICLES[name], 1)
    quad = RP.quadrotor_from_rotorpy(p)
    assert float(quad.mass) == p["mass"] and float(quad.gravity) == 9.81
    np.testing.assert_allclose(np.asarray(quad.inertia), FLIP @ _inertia(p) @ FLIP, rtol=1e-15)
    # The allocation in Lee's frame is rotorpy's with the torque rows turned by P ...
    lee_rows = np.diag([1.0, 1.0, -1.0, -1.0])
    A = lee_rows @ _allocation_z_up(p)
    np.testing.assert_allclose(np.asarray(quad.allocation()), A, rtol=1e-12, atol=1e-18)
    # ... and rotorpy's own f_to_TM says the same.
    np.testing.assert_allclose(lee_rows @ Multirotor(p).f_to_TM, A, rtol=1e-12, atol=1e-18)
    assert float(quad.f_max) == pytest.approx(p["k_eta"] * p["rotor_speed_max"] ** 2, rel=1e-15)
    assert float(quad.f_min) == p["k_eta"] * p["rotor_speed_min"] ** 2
    assert float(quad.c_tau_f) == pytest.approx(p["k_m"] / p["k_eta"], rel=1e-15)


@pytest.fixture(scope="module")
def hummingbird():
    quad = RP.quadrotor_from_rotorpy(HUMMINGBIRD, rotor_limits=False)
    traj = ThreeDCircularTraj(radius=np.array([1.0, 0.8, 0.0]), freq=np.array([0.2, 0.4, 0.0]))
    ref = RP.reference_from_rotorpy(traj, quad, 2.0)
    return quad, traj, ref


def _states(n, seed):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        R = Rotation.random(rng=rng).as_matrix()
        p, v, W = rng.normal(size=(3, 3))
        yield np.asarray(Q.pack_state(*(jnp.asarray(a) for a in (p, v, R, W))))


class _Integral(ambient.AbstractController):
    # An ambient controller with a state: z integrates the position, u = hover - (0, z).
    def init_state(self):
        return jnp.zeros(3)

    def __call__(self, t, x, z):
        return jnp.concatenate([jnp.array([4.905]), -z])

    def state_rate(self, t, x, z):
        return x[:3] + t

    def reference(self, t):
        return Q.hover_state(), jnp.array([4.905, 0.0, 0.0, 0.0])


def test_an_ambient_controller_through_the_conversion_and_back_gives_its_own_commands(
    hummingbird,
):
    quad = hummingbird[0]
    K = np.random.default_rng(0).normal(size=(4, 18))  # any gain: the law is not the subject
    lqr = ambient.StateFeedback(K, Q.hover_state(yaw=0.4), quad.hover_input())
    wrapped = RP.RotorpyController(lqr, HUMMINGBIRD)
    TM_to_f = Multirotor(HUMMINGBIRD).TM_to_f
    for k, x in enumerate(_states(5, 2)):
        state = RP.state_to_rotorpy(x)
        np.testing.assert_allclose(RP.state_from_rotorpy(state), x, rtol=0, atol=1e-14)
        cmd = wrapped.update(0.3 * k, state, None)
        # Identical to rounding: P flips signs exactly and the quaternion round trip moves R
        # by 1e-16.
        u = np.asarray(lqr.K) @ (np.asarray(lqr.x0) - x) + np.asarray(lqr.u0)
        np.testing.assert_allclose(RP.input_from_rotorpy(cmd), u, rtol=1e-13, atol=1e-13)
        # rotorpy's allocation turns the converted command into the same rotor thrusts.
        TM = np.concatenate([[cmd["cmd_thrust"]], cmd["cmd_moment"]])
        np.testing.assert_allclose(cmd["cmd_motor_thrusts"], TM_to_f @ TM, rtol=1e-10, atol=1e-12)
        f = cmd["cmd_motor_thrusts"]
        speeds = np.sign(f) * np.sqrt(np.abs(f) / HUMMINGBIRD["k_eta"])
        np.testing.assert_allclose(cmd["cmd_motor_speeds"], speeds, rtol=1e-14)
        # The reference attitude R_z(0.4) in Lee's frame is a yaw of -0.4 in rotorpy's.
        want = Rotation.from_euler("z", -0.4)
        assert (Rotation.from_quat(cmd["cmd_q"]) * want.inv()).magnitude() < 1e-12
        np.testing.assert_array_equal(cmd["cmd_w"], np.zeros(3))


def test_a_controller_state_is_integrated_between_calls():
    wrapped = RP.RotorpyController(_Integral(), HUMMINGBIRD)
    x = np.asarray(Q.hover_state((1.0, 2.0, 3.0)))
    state = RP.state_to_rotorpy(x)
    z = np.zeros(3)
    for t in (0.0, 0.01, 0.02, 0.05):  # forward Euler between the calls
        cmd = wrapped.update(t, state, None)
        np.testing.assert_allclose(RP.input_from_rotorpy(cmd)[1:], -z, atol=1e-15)
        z = z + (0.01 if t < 0.02 else 0.03) * (x[:3] + t)
    wrapped.reset()
    np.testing.assert_allclose(RP.input_from_rotorpy(wrapped.update(1.0, state))[1:], 0.0)


def test_the_converted_model_has_rotorpys_equations_of_motion(hummingbird):
    # Without aerodynamics and with the motors at their commanded speeds, rotorpy's
    # accelerations are ambient's, turned by P.
    quad, *_ = hummingbird
    p = _tilted(HUMMINGBIRD, 3)
    quad = RP.quadrotor_from_rotorpy(p, rotor_limits=False)
    vehicle = Multirotor(p, aero=False)
    rng = np.random.default_rng(4)
    for x in _states(4, 5):
        speeds = rng.uniform(600.0, 1400.0, 4)
        f = p["k_eta"] * speeds**2
        u = np.asarray(quad.allocation()) @ f
        state = RP.state_to_rotorpy(x, rotor_speeds=speeds)
        dot = vehicle.statedot(state, {"cmd_motor_speeds": speeds}, 0.01)
        ours = np.asarray(quad.dynamics(jnp.asarray(x), jnp.asarray(u)))
        np.testing.assert_allclose(FLIP @ dot["vdot"], ours[3:6], rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(FLIP @ dot["wdot"], ours[15:18], rtol=1e-10, atol=1e-8)


@eqx.filter_jit
def _reference_at(ref, ts):
    def one(t):
        snap = jax.jacfwd(jax.jacfwd(ref.acceleration))(t)
        return ref.position(t), ref.velocity(t), ref.acceleration(t), snap, ref.attitude(t)

    return jax.vmap(one)(ts)


def test_the_reference_is_rotorpys_flat_outputs(hummingbird):
    quad, traj, ref = hummingbird
    se3 = SE3Control(HUMMINGBIRD)
    ts = np.array([0.0, 0.37, 0.5, 1.255, 2.0])  # on and between the knots
    x, v, a, snap, R = (np.asarray(q) for q in _reference_at(ref, jnp.asarray(ts)))
    for k, t in enumerate(ts):
        flat = traj.update(t)
        np.testing.assert_allclose(x[k], FLIP @ flat["x"], atol=1e-12)
        np.testing.assert_allclose(v[k], FLIP @ flat["x_dot"], atol=1e-11)
        np.testing.assert_allclose(a[k], FLIP @ flat["x_ddot"], atol=1e-10)
        np.testing.assert_allclose(snap[k], FLIP @ flat["x_ddddot"], atol=1e-6)
        # On the reference, rotorpy's controller asks for the flat attitude.
        state = {
            "x": flat["x"],
            "v": flat["x_dot"],
            "q": np.array([0, 0, 0, 1.0]),
            "w": np.zeros(3),
        }
        R_des = Rotation.from_quat(se3.update(t, state, flat)["cmd_q"]).as_matrix()
        np.testing.assert_allclose(R[k], FLIP @ R_des @ FLIP, atol=1e-10)


def test_flat_outputs_that_are_not_each_others_derivatives_are_refused():
    # rotorpy 3.0's ThreeDCircularTraj gives z jerk +r w^3 cos(w t) for z = r sin(w t): the
    # sign is wrong, and a reference that differentiated x_d itself would disagree with it.
    tilted = ThreeDCircularTraj(radius=np.array([1.0, 1.0, 0.3]), freq=np.array([0.2, 0.2, 0.4]))
    with pytest.raises(ambient.ReferenceTrajectoryError, match="'x_dddot' and 'x_ddot' disagree"):
        RP.reference_from_rotorpy(tilted, Q.Quadrotor(), 1.0)


def _start(params, traj):
    flat = traj.update(0.0)
    hover = np.sqrt(params["mass"] * 9.81 / (4 * params["k_eta"]))
    return {
        "x": flat["x"],
        "v": flat["x_dot"],
        "q": np.array([0.0, 0.0, 0.0, 1.0]),
        "w": np.zeros(3),
        "wind": np.zeros(3),
        "rotor_speeds": np.full(4, hover),
    }


def test_the_harness_flies_se3control_as_environment_run_does():
    traj = ThreeDCircularTraj(radius=np.array([1.0, 1.0, 0.0]), freq=np.array([0.3, 0.3, 0.0]))
    wind = SinusoidWind(amplitudes=np.array([1.0, 0.5, 0.2]), frequencies=np.array([0.5, 1, 2]))
    start = _start(HUMMINGBIRD, traj)
    theirs = Environment(
        vehicle=Multirotor(HUMMINGBIRD, initial_state=copy.deepcopy(start)),
        controller=SE3Control(HUMMINGBIRD),
        trajectory=traj,
        wind_profile=wind,
        sim_rate=100,
    ).run(t_final=0.5)
    ours = RP.fly(
        Multirotor(HUMMINGBIRD, initial_state=copy.deepcopy(start)),
        SE3Control(HUMMINGBIRD),
        traj,
        0.5,
        wind=wind,
    )
    assert ours.status == "success"
    np.testing.assert_array_equal(ours.time, theirs["time"])
    for key in ("x", "v", "q", "w", "rotor_speeds", "wind"):
        np.testing.assert_array_equal(ours.state[key], theirs["state"][key], err_msg=key)
    np.testing.assert_array_equal(
        ours.control["cmd_motor_speeds"], theirs["control"]["cmd_motor_speeds"]
    )
    # A bound on |x - x_d| ends the flight "diverged" at the first state past it.
    err = np.linalg.norm(ours.state["x"] - ours.flat["x"], axis=1)
    k = int(np.argmax(err > 0.5 * err.max()))
    lost = RP.fly(
        Multirotor(HUMMINGBIRD, initial_state=copy.deepcopy(start)),
        SE3Control(HUMMINGBIRD),
        traj,
        0.5,
        wind=wind,
        position_bound=0.5 * err.max(),
    )
    assert lost.status == "diverged" and lost.time.size == k + 1
    np.testing.assert_array_equal(lost.state["x"], ours.state["x"][: k + 1])


@pytest.mark.slow  # Lee's law compiles through four derivatives of the reference (~25 s)
def test_ambient_lee_flies_rotorpys_vehicle(hummingbird):
    quad, traj, ref = hummingbird
    J = float(np.max(np.diag(np.asarray(quad.inertia))))
    lee = Q.LeeController(
        ref, quad, k_R=544 * J, k_Omega=46.64 * J, check_ts=np.linspace(0, 2, 21)
    )
    flight = RP.fly(
        Multirotor(HUMMINGBIRD, initial_state=_start(HUMMINGBIRD, traj)),
        RP.RotorpyController(lee, HUMMINGBIRD),
        traj,
        1.0,
    )
    assert flight.status == "success"
    err = np.linalg.norm(flight.state["x"] - flight.flat["x"], axis=1)
    # From level at t = 0 (the circle asks for a tilt) SE3Control peaks at 4.5 cm too.
    assert err.max() < 0.1 and err[-1] < 0.06


def test_bad_input_is_refused_by_name(hummingbird):
    traj = hummingbird[1]
    p = copy.deepcopy(HUMMINGBIRD)
    del p["k_eta"]
    with pytest.raises(ambient.ArgumentError, match="k_eta"):
        RP.quadrotor_from_rotorpy(p)
    six = copy.deepcopy(HUMMINGBIRD)
    six["num_rotors"] = 6
    with pytest.raises(ambient.ArgumentError, match="four rotors"):
        RP.quadrotor_from_rotorpy(six)
    slow = dict(HUMMINGBIRD, rotor_speed_min=2000.0)
    with pytest.raises(ambient.ArgumentError, match="rotor_speed_min"):
        RP.quadrotor_from_rotorpy(slow)
    with pytest.raises(ambient.ArgumentTypeError, match="quad_params"):
        RP.quadrotor_from_rotorpy([1, 2, 3])
    with pytest.raises(ambient.ArgumentTypeError, match="AbstractController"):
        RP.RotorpyController(SE3Control(HUMMINGBIRD), HUMMINGBIRD)
    with pytest.raises(ambient.ArgumentError, match="keys"):
        RP.state_from_rotorpy({"x": np.zeros(3)})
    with pytest.raises(ambient.ShapeError, match=r"state\['q'\]"):
        RP.state_from_rotorpy(
            {"x": np.zeros(3), "v": np.zeros(3), "q": np.zeros(3), "w": np.zeros(3)}
        )
    with pytest.raises(ambient.ArgumentTypeError, match="update"):
        RP.reference_from_rotorpy(object(), Q.Quadrotor(), 1.0)
    with pytest.raises(ambient.ArgumentError, match="t_final"):
        RP.reference_from_rotorpy(traj, Q.Quadrotor(), -1.0)


@pytest.mark.slow  # designs and flies four controllers (about a minute on 2 cores)
def test_reproduce_rotorpy_writes_every_controller_row(tmp_path):
    from ambient.experiments.rotorpy import CONTROLLERS, CSV_HEADER
    from ambient.experiments.writers import reproduce_rotorpy

    csv, png = reproduce_rotorpy(
        tmp_path, vehicles=("hummingbird",), trajectories=("circle",), t_final=2.0
    )
    lines = csv.read_text().splitlines()
    assert lines[0] == CSV_HEADER
    rows = [dict(zip(CSV_HEADER.split(","), ln.split(","), strict=True)) for ln in lines[1:]]
    assert [(r["wind"], r["controller"]) for r in rows] == [
        (w, c) for w in ("none", "sinusoid") for c in CONTROLLERS
    ]
    for r in rows:
        assert r["status"] == "success" and r["vehicle"] == "hummingbird"
        rms, peak = float(r["rms_err_x"]), float(r["max_err_x"])
        assert 0 < rms <= peak < 0.5 and 0 <= float(r["saturated_fraction"]) <= 1
        assert 0 < float(r["rms_err_R_deg"]) < 20
    calm = {r["controller"]: float(r["max_err_x"]) for r in rows if r["wind"] == "none"}
    windy = {r["controller"]: float(r["max_err_x"]) for r in rows if r["wind"] != "none"}
    assert all(windy[c] != calm[c] for c in CONTROLLERS)  # the wind reaches the plant
    assert png.stat().st_size > 10_000


@pytest.mark.slow  # compiles the hover linearization of rotorpy's layout (~16 s under load)
def test_the_crazyflies_motor_lag_caps_the_designs_bandwidth_and_the_hummingbirds_does_not():
    # What the rotorpy study designs with (quad_params' tau_m): the Crazyflie's 72 ms motors
    # bring the hover LQR's fastest pole from about 126 rad/s to 1 / tau_m; the Hummingbird's
    # 5 ms motors (200 rad/s) are faster than its loop, so its weights stay as they were.
    for params, capped in ((CRAZYFLIE, True), (HUMMINGBIRD, False)):
        model = RP.quadrotor_from_rotorpy(params)
        Q0, R0 = Q.default_weights(model)
        Qw, Rw = Q.default_weights(model, motor_time_constant=params["tau_m"])
        free, cap = Q.hover_bandwidth(model, Q0, R0), 1.0 / params["tau_m"]
        np.testing.assert_array_equal(Qw, Q0)
        if capped:
            assert free > 100.0
            assert cap * (1 - 1e-6) <= Q.hover_bandwidth(model, Qw, Rw) <= cap * (1 + 1e-9)
        else:
            assert free < cap
            np.testing.assert_array_equal(Rw, R0)


class _FailingTrajectory:
    # A rotorpy trajectory whose flat outputs turn NaN from t = 0.5 (a planner that failed).
    def __init__(self, traj, key):
        self.traj, self.key = traj, key

    def update(self, t):
        out = dict(self.traj.update(t))
        if t >= 0.5:
            out[self.key] = np.full_like(np.asarray(out[self.key], dtype=float), np.nan)
        return out


@pytest.mark.parametrize("key", ["x", "x_ddddot", "yaw"])
def test_non_finite_flat_outputs_are_refused_by_name(hummingbird, key):
    bad = _FailingTrajectory(hummingbird[1], key)
    with pytest.raises(
        ambient.NonFiniteError, match=rf"flat output '{key}' is not finite at t = 0.5"
    ):
        RP.reference_from_rotorpy(bad, Q.Quadrotor(), 1.0)
