"""A simulator we did not write: ``rotorpy``'s Crazyflie and Hummingbird, flown by
``rotorpy``'s own ``SE3Control`` as shipped, ambient's Lee controller and the ambient LQR and
TV-LQR designs, all designed from ``rotorpy``'s ``quad_params``
([``ambient.interop.rotorpy``][ambient.interop.rotorpy]).

The plant is ``rotorpy``'s: first-order motors, rotor drag, induced inflow, translational lift,
frame drag and (optionally) wind, none of which the design model
([``Quadrotor``][ambient.quadrotor.Quadrotor]) has. Every flight starts on its reference's flat
state at ``t = 0`` (position, velocity, attitude, rate) with the motors at the speeds of its
flat input, and runs ``rotorpy``'s own loop at 100 Hz
([``fly``][ambient.interop.rotorpy.fly]) for 5 s. Its status is ``diverged`` at one of
``rotorpy``'s safety exits (a velocity component above 20 m/s, a rate above 100 rad/s) or once
it is 1 m off its path, else ``success``
([``Flight``][ambient.interop.rotorpy.Flight] keeps which exit it was).

- Trajectories: ``rotorpy``'s circle (``ThreeDCircularTraj``, radius 1 m, 0.2 Hz, level), its
  Lissajous figure-eight (``TwoDLissajous``, 1 m by 1 m, 1 and 2 rad/s) and its minimum-snap
  path (``MinSnap``) through five waypoints of a 1 m box at 0.7 m/s (6.4 s).
- Wind: none, or ``rotorpy``'s ``SinusoidWind`` (gusts of 2, 1 and 0.5 m/s along ``x``, ``y``,
  ``z`` at 0.5, 0.3 and 0.7 Hz).
- Controllers: ``rotorpy_se3`` (``SE3Control(quad_params)``); ``ambient_lee``
  ([``LeeController``][ambient.quadrotor.LeeController] with ``SE3Control``'s attitude gains
  on the roll/pitch inertia, ``k_R = kp_att J_xx``, ``k_Omega = kd_att J_xx`` from
  ``quad_params`` (310 and 57 for the Crazyflie, 544 and 46.64 for the Hummingbird), and Lee's
  position gains ``16 m``, ``5.6 m``);
  ``ambient_lqr`` (the hover LQR gain of
  [``default_weights``][ambient.quadrotor.default_weights] along the flat reference,
  ``u = u_d(t) - K (x - x_d(t))``, with ``motor_time_constant = quad_params["tau_m"]``: the
  design model has no motor lag, so the weights cap the fastest closed-loop pole at
  ``1 / tau_m``, 14 rad/s for the Crazyflie's 72 ms motors, where it was 126 rad/s; the
  Hummingbird's 5 ms motors leave its weights as they were); ``ambient_tvlqr``
  ([``tracking_tvlqr``][ambient.quadrotor.tracking_tvlqr], same weights, horizon one second past
  the flight).
"""

from __future__ import annotations

import csv
import dataclasses
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._design.feedback import TimeVaryingStateFeedback
from .._design.linearize import linearize
from .._design.lqr import lqr
from .._manifolds import so3
from .._validate import check_choice, positive_number
from ..quadrotor._design import default_weights, tracking_tvlqr
from ..quadrotor._lee import LeeController
from ..quadrotor._model import hover_state

#: The columns of ``rotorpy.csv``.
CSV_HEADER = "vehicle,trajectory,wind,controller,rms_err_x,max_err_x,rms_err_R_deg,saturated_fraction,status"
VEHICLES = ("crazyflie", "hummingbird")
TRAJECTORIES = ("circle", "lissajous", "minsnap")
WINDS = ("none", "sinusoid")
CONTROLLERS = ("rotorpy_se3", "ambient_lee", "ambient_lqr", "ambient_tvlqr")
#: Flight length (s) and the simulator's rate (Hz, ``rotorpy``'s default).
T_FINAL = 5.0
SIM_RATE = 100.0
#: A flight farther than this from its path (m; the paths span 1 to 2 m) is lost: it stops
#: ``diverged``.
POSITION_BOUND = 1.0
#: How far past the flight the TV-LQR horizon (and the flat reference) reach, s.
HORIZON_EXTRA = 1.0
#: ``SE3Control``'s attitude gains per unit inertia (rad/s^2 per rad, per rad/s) when
#: ``quad_params`` gives none (``rotorpy`` 3.0's defaults).
KP_ATT, KD_ATT = 310.0, 57.0


def _params(vehicle: str) -> dict:
    check_choice("vehicle", vehicle, VEHICLES)
    if vehicle == "crazyflie":
        from rotorpy.vehicles.crazyflie_params import quad_params
    else:
        from rotorpy.vehicles.hummingbird_params import quad_params
    return quad_params


def rotorpy_trajectory(name: str):
    """``rotorpy``'s circle, Lissajous curve or minimum-snap path (module docstring)."""
    check_choice("trajectory", name, TRAJECTORIES)
    if name == "circle":
        from rotorpy.trajectories.circular_traj import ThreeDCircularTraj

        return ThreeDCircularTraj(
            center=np.zeros(3), radius=np.array([1.0, 1.0, 0.0]), freq=np.array([0.2, 0.2, 0.0])
        )
    if name == "lissajous":
        from rotorpy.trajectories.lissajous_traj import TwoDLissajous

        return TwoDLissajous(A=1.0, B=1.0, a=1.0, b=2.0)
    from rotorpy.trajectories.minsnap import MinSnap

    points = np.array(
        [[0.0, 0.0, 0.0], [1.0, 0.0, 0.5], [1.0, 1.0, 1.0], [0.0, 1.0, 0.5], [0.0, 0.0, 0.0]]
    )
    # At 0.7 m/s the path lasts 6.4 s, past the flight and the TV-LQR horizon: MinSnap holds
    # its end point after that, and its snap jumps to zero there.
    return MinSnap(points, v_avg=0.7, verbose=False)


def rotorpy_wind(name: str):
    """``None`` or ``rotorpy``'s ``SinusoidWind`` of the module docstring."""
    check_choice("wind", name, WINDS)
    if name == "none":
        return None
    from rotorpy.wind.default_winds import SinusoidWind

    return SinusoidWind(
        amplitudes=np.array([2.0, 1.0, 0.5]), frequencies=np.array([0.5, 0.3, 0.7])
    )


class _ConstantGain(eqx.Module):
    K: jax.Array

    def __call__(self, t) -> jax.Array:
        return self.K


def rotorpy_designs(quad_params, reference, t_horizon: float) -> dict:
    """The three ambient controllers of the module docstring for ``quad_params``, tracking
    ``reference`` (a [``FlatReference``][ambient.quadrotor.FlatReference] of the design model),
    as ``{name: controller}``."""
    from ..interop.rotorpy import quadrotor_from_rotorpy

    limited = quadrotor_from_rotorpy(quad_params)  # its rotor headroom sizes the weights
    model = quadrotor_from_rotorpy(quad_params, rotor_limits=False)
    # The motors lag (quad_params' tau_m) where the design model has none: the weights cap the
    # loop's fastest pole at 1 / tau_m.
    Qw, Rw = default_weights(limited, motor_time_constant=quad_params.get("tau_m"))
    J = float(np.min(np.linalg.eigvalsh(np.asarray(model.inertia))))  # roll and pitch
    m = float(model.mass)
    k_R = quad_params.get("kp_att", KP_ATT) * J
    k_Omega = quad_params.get("kd_att", KD_ATT) * J
    lee = LeeController(
        reference, model, k_x=16.0 * m, k_v=5.6 * m, k_R=k_R, k_Omega=k_Omega,
        check_ts=np.linspace(0.0, t_horizon, 101),
    )  # fmt: skip
    K = lqr(linearize(model, hover_state(), model.hover_input()), Qw, Rw)
    lqr_along = TimeVaryingStateFeedback(
        reference.state, reference.u, _ConstantGain(jnp.asarray(K))
    )
    tv = tracking_tvlqr(
        model, reference, (0.0, t_horizon), Qw, Rw, num_points=501, check_points=501, tol=1e-8
    )
    return {"ambient_lee": lee, "ambient_lqr": lqr_along, "ambient_tvlqr": tv}


@dataclasses.dataclass(frozen=True)
class RotorpyRow:
    """One row of ``rotorpy.csv`` (``CSV_HEADER``) and the flight's error histories."""

    vehicle: str
    trajectory: str
    wind: str
    controller: str
    rms_err_x: float
    max_err_x: float
    rms_err_R_deg: float
    saturated_fraction: float
    status: str
    time: np.ndarray
    err_x: np.ndarray
    err_R_deg: np.ndarray

    def csv_row(self) -> list:
        return [
            self.vehicle, self.trajectory, self.wind, self.controller,
            f"{self.rms_err_x:.6g}", f"{self.max_err_x:.6g}", f"{self.rms_err_R_deg:.6g}",
            f"{self.saturated_fraction:.6g}", self.status,
        ]  # fmt: skip


@eqx.filter_jit
def _desired_attitudes(reference, ts):
    return jax.vmap(reference.attitude)(ts)


@jax.jit
def _angles(R_d, R):
    return jax.vmap(so3.geodesic_distance)(R_d, R)


def _start(quad_params, reference) -> dict:
    # On the flat state at t = 0, motors at the speeds of the flat input u_d(0).
    from ..interop.rotorpy import quadrotor_from_rotorpy, state_to_rotorpy

    model = quadrotor_from_rotorpy(quad_params, rotor_limits=False)
    thrusts = np.asarray(model.rotor_thrusts(reference.u(0.0)))
    speeds = np.sqrt(np.maximum(thrusts, 0.0) / quad_params["k_eta"])
    return state_to_rotorpy(np.asarray(reference.state(0.0)), rotor_speeds=speeds)


def _row(names, flight, reference, quad_params) -> RotorpyRow:
    from scipy.spatial.transform import Rotation

    from ..interop.rotorpy import P

    err_x = np.linalg.norm(flight.state["x"] - flight.flat["x"], axis=1)
    R_d = P @ np.asarray(_desired_attitudes(reference, jnp.asarray(flight.time))) @ P
    R = Rotation.from_quat(flight.state["q"]).as_matrix()
    err_R = np.degrees(np.asarray(_angles(jnp.asarray(R_d), jnp.asarray(R))))
    speeds = flight.control["cmd_motor_speeds"]
    lo, hi = quad_params["rotor_speed_min"], quad_params["rotor_speed_max"]
    saturated = np.any((speeds < lo) | (speeds > hi), axis=1)
    vehicle, trajectory, wind, controller = names
    return RotorpyRow(
        vehicle,
        trajectory,
        wind,
        controller,
        rms_err_x=float(np.sqrt(np.mean(err_x**2))),
        max_err_x=float(np.max(err_x)),
        rms_err_R_deg=float(np.sqrt(np.mean(err_R**2))),
        saturated_fraction=float(np.mean(saturated)),
        status=str(flight.status),
        time=flight.time,
        err_x=err_x,
        err_R_deg=err_R,
    )


def run_rotorpy_comparison(
    *,
    vehicles=VEHICLES,
    trajectories=TRAJECTORIES,
    winds=WINDS,
    t_final: float = T_FINAL,
    progress=print,
) -> list[RotorpyRow]:
    """Fly every controller on every vehicle, trajectory and wind (module docstring) and
    return the rows of ``rotorpy.csv``, in that order."""
    from rotorpy.controllers.quadrotor_control import SE3Control
    from rotorpy.vehicles.multirotor import Multirotor

    from ..interop.rotorpy import (
        RotorpyController,
        fly,
        quadrotor_from_rotorpy,
        reference_from_rotorpy,
    )

    t_final = positive_number("t_final", t_final)
    horizon = t_final + HORIZON_EXTRA
    rows = []
    for vehicle in vehicles:
        params = _params(vehicle)
        model = quadrotor_from_rotorpy(params, rotor_limits=False)
        for name in trajectories:
            traj = rotorpy_trajectory(name)
            reference = reference_from_rotorpy(traj, model, horizon)
            controllers = {"rotorpy_se3": SE3Control(params)}
            ambient = rotorpy_designs(params, reference, horizon)
            controllers.update({k: RotorpyController(c, params) for k, c in ambient.items()})
            for wind in winds:
                for key in CONTROLLERS:
                    flight = fly(
                        Multirotor(params, initial_state=_start(params, reference)),
                        controllers[key],
                        traj,
                        t_final,
                        wind=rotorpy_wind(wind),
                        sim_rate=SIM_RATE,
                        position_bound=POSITION_BOUND,
                    )
                    row = _row((vehicle, name, wind, key), flight, reference, params)
                    rows.append(row)
                    if progress is not None:
                        progress(",".join(map(str, row.csv_row())))
    return rows


def write_rotorpy_csv(rows, path) -> Path:
    """``rows`` as ``rotorpy.csv`` (header ``CSV_HEADER``)."""
    path = Path(path)
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(CSV_HEADER.split(","))
        for r in rows:
            w.writerow(r.csv_row())
    return path
