"""The PyPI package ``rotorpy`` (a multirotor simulator with motor dynamics, rotor drag and
aerodynamics, none of which ambient's quadrotor model has), as a plant for ambient's
quadrotor designs and as a source of vehicles and trajectories.

``rotorpy`` is optional (``pip install "ambient-control[rotorpy]"``); it is imported only
when a function here that needs it is called. Its single-vehicle path is NumPy and SciPy, one
step at a time, so a flight here is one Python loop on NumPy arrays.

**The conversions** (read from ``rotorpy`` 3.0's source):

- **Frames.** ``rotorpy``'s world and body frames both have ``z`` up, thrust along ``+b3``
  and gravity along ``-z``; Lee's (ambient's quadrotor) have ``e3`` down, thrust along
  ``-R e3`` and gravity along ``+e3``. The conversion is the rotation by pi about ``x``,
  ``P = diag(1, -1, -1)`` (``P = P^T = P^-1``, ``det P = 1``), applied to world and body
  alike: ``x = P x_r``, ``v = P v_r``, ``R = P R_r P``, ``Omega = P omega_r``, torque
  ``M = P M_r``, inertia ``J = P J_r P`` (``Ixy`` and ``Ixz`` change sign), rotor positions
  ``r_i = P r_i,r``. The thrust ``f >= 0`` is the same number in both. Because ``P`` is a
  rotation, ``P (a x b) = P a x P b`` and the equations of motion map onto each other term
  by term. A heading ``(cos psi, sin psi, 0)`` in ``rotorpy``'s world is
  ``(cos psi, -sin psi, 0)`` in Lee's.
- **Quaternions.** ``rotorpy``'s ``q`` is ``[x, y, z, w]`` (scalar last, SciPy's
  ``Rotation.from_quat`` order), mapping body to world as ``R_r``.
- **Rotors.** Rotor ``i`` gives thrust ``k_eta w_i^2`` along ``+b3`` and reaction torque
  ``d_i k_m w_i^2`` about ``+b3`` (``d_i = rotor_directions[i]``), so about Lee's ``e3`` it
  is ``c s_i f_i`` with ``c = k_m / k_eta`` and ``s_i = -d_i``. Motor speeds clip to
  ``[rotor_speed_min, rotor_speed_max]``: thrusts to ``[k_eta w_min^2, k_eta w_max^2]``.
  A thrust becomes a speed as ``rotorpy``'s own controller does it:
  ``sign(f_i) sqrt(|f_i| / k_eta)``.
- **Trajectories.** A ``rotorpy`` trajectory's ``update(t)`` gives the flat outputs ``x``
  and its first four derivatives, ``yaw``, ``yaw_dot`` (and ``yaw_ddot`` in 3.0). Ambient's
  [``FlatReference``][ambient.quadrotor.FlatReference] differentiates its position and
  heading functions by autodiff, so they are rebuilt as piecewise polynomials that match
  every sampled derivative at knots every 0.1 s: degree 9 for the position (``C^4``),
  degree 5 (or 3 without ``yaw_ddot``) for the yaw. Sampled derivatives that are not each
  other's derivatives are refused: ``rotorpy`` 3.0's ``ThreeDCircularTraj`` gives the jerk
  of its ``z = r sin(w t)`` with the wrong sign, so only its level circles pass.
- **The loop.** [``fly``][] runs ``rotorpy``'s own simulation loop (``rotorpy.simulate``):
  at ``t_k = t_{k-1} + 1/sim_rate`` the wind is updated, the vehicle steps with the
  previous command held, the trajectory and then the controller are evaluated at the new
  state; it stops at ``t_final`` or on ``rotorpy``'s safety exits (a speed component above
  20 m/s, a rate above 100 rad/s). It leaves out the motion-capture, IMU and estimator
  models, which feed nothing back unless a controller reads them.
"""

from ._controller import RotorpyController as RotorpyController
from ._flight import Flight as Flight
from ._flight import fly as fly
from ._frames import PARAM_KEYS as PARAM_KEYS
from ._frames import P as P
from ._frames import input_from_rotorpy as input_from_rotorpy
from ._frames import quadrotor_from_rotorpy as quadrotor_from_rotorpy
from ._frames import require_rotorpy as require_rotorpy
from ._frames import rotorpy_inertia as rotorpy_inertia
from ._frames import rotorpy_rotor_positions as rotorpy_rotor_positions
from ._frames import state_from_rotorpy as state_from_rotorpy
from ._frames import state_to_rotorpy as state_to_rotorpy
from ._reference import DERIVATIVE_TOL as DERIVATIVE_TOL
from ._reference import check_derivatives as check_derivatives
from ._reference import reference_from_rotorpy as reference_from_rotorpy
from ._reference import sample_flat_outputs as sample_flat_outputs
from ._spline import PiecewisePolynomial as PiecewisePolynomial
from ._spline import hermite as hermite
