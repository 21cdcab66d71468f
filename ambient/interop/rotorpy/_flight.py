"""The loop: ``rotorpy``'s own simulation loop, flying any ``rotorpy`` controller, with
its exits told in the library's one status vocabulary."""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Mapping, Sequence

import numpy as np

from ..._simulation.status import Status
from ..._validate import positive_number
from ._frames import require_rotorpy


@dataclasses.dataclass(frozen=True)
class Flight:
    """One flight of [``fly``][]: ``time`` (shape ``(N,)``), ``state``, ``control`` and
    ``flat`` (dicts of arrays with a leading axis of ``N``, as ``rotorpy.simulate`` returns
    them), ``status``, a [``Status``][ambient.Status] of the library's one vocabulary:
    ``"success"`` (ran to ``t_final``), ``"diverged"`` (the vehicle left its bounds: farther
    than ``position_bound`` from the trajectory, or one of ``rotorpy``'s safety exits) or
    ``"non_finite"`` (a command was NaN or infinite), and ``reason``, which exit ended it in
    words (``""`` on success): ``rotorpy``'s ``over_speed`` (a velocity component above
    20 m/s) and ``over_spin`` (a rate above 100 rad/s) are both ``diverged``, told apart here."""

    time: np.ndarray
    state: dict[str, np.ndarray]
    control: dict[str, np.ndarray]
    flat: dict[str, np.ndarray]
    status: Status
    reason: str = ""


def _merge(dicts: Sequence[Mapping]) -> dict[str, np.ndarray]:
    return {k: np.array([d[k] for d in dicts]) for k in dicts[0]}


def _exit(
    state: Mapping, control: Mapping, flat: Mapping, bound: float | None
) -> tuple[Status, str] | None:
    """``(status, reason)`` of the exit a flight takes at this step, ``None`` for none."""
    if not all(np.all(np.isfinite(np.asarray(v, dtype=np.float64))) for v in control.values()):
        return Status.NON_FINITE, "a command was NaN or infinite"
    if bound is not None and not np.linalg.norm(state["x"] - flat["x"]) <= bound:
        return Status.DIVERGED, f"farther than position_bound = {bound:g} m from the trajectory"
    if np.any(np.abs(state["v"]) > 20):  # rotorpy.simulate.safety_exit's thresholds
        return Status.DIVERGED, "over_speed: a velocity component above 20 m/s"
    if np.any(np.abs(state["w"]) > 100):
        return Status.DIVERGED, "over_spin: a body rate above 100 rad/s"
    return None


def fly(
    vehicle,
    controller,
    trajectory,
    t_final: float,
    *,
    wind=None,
    sim_rate: float = 100.0,
    position_bound: float | None = None,
) -> Flight:
    """Fly ``controller`` on ``rotorpy``'s ``vehicle`` along ``trajectory`` with ``rotorpy``'s
    own loop (module docstring): the harness ambient's comparisons use.

    **Arguments:** ``vehicle``, a ``rotorpy.vehicles.multirotor.Multirotor`` (its
    ``initial_state`` is the start); ``controller``, anything with ``rotorpy``'s
    ``update(t, state, flat_output)`` (``SE3Control``, a [``RotorpyController``][]);
    ``trajectory``, a ``rotorpy`` trajectory; ``t_final`` (s); ``wind``, a ``rotorpy`` wind
    profile (default none); ``sim_rate`` (Hz, default 100, as ``Environment``'s);
    ``position_bound`` (m): stop ``"diverged"`` once ``|x - x_d|`` exceeds it (default
    ``None``: only ``rotorpy``'s own exits, so the loop is ``Environment.run``'s).

    **Returns:** a [``Flight``][].
    """
    t_final = positive_number("t_final", t_final)
    dt = 1.0 / positive_number("sim_rate", sim_rate)
    bound = positive_number("position_bound", position_bound, allow_none=True)
    if wind is None:
        require_rotorpy()  # names the extra to install when rotorpy is missing
        from rotorpy.wind.default_winds import NoWind

        wind = NoWind()
    time = [0]
    state = [copy.deepcopy({k: np.array(v) for k, v in vehicle.initial_state.items()})]
    state[0]["wind"] = wind.update(0, state[0]["x"])
    flat = [trajectory.update(time[-1])]
    control = [controller.update(time[-1], state[-1], flat[-1])]
    exit_ = None
    while True:
        exit_ = exit_ or _exit(state[-1], control[-1], flat[-1], bound)
        if exit_ or time[-1] >= t_final:
            break
        time.append(time[-1] + dt)
        state[-1]["wind"] = wind.update(time[-1], state[-1]["x"])
        state.append(vehicle.step(state[-1], control[-1], dt))
        flat.append(trajectory.update(time[-1]))
        control.append(controller.update(time[-1], state[-1], flat[-1]))
    return Flight(
        np.array(time, dtype=float),
        _merge(state),
        _merge(control),
        _merge(flat),
        *((Status.SUCCESS, "") if exit_ is None else exit_),
    )
