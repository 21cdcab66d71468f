"""The rigid-body Monte-Carlo verification of ``ambient sweep``, from named controllers.

Options come from defaults, then a TOML file (``--config``, read with ``tomllib``), then
command-line flags, each overriding the one before. The TOML file is a flat table whose keys are
the option names below (``chunk_size``, not ``chunk-size``). [``run_sweep``][ambient.experiments.run_sweep]
is the same thing as a Python function.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .._errors import ArgumentError, ArgumentTypeError, FileAccessError
from .._files import writing
from .._validate import require
from ..rigid_body import _control as rb
from ..rigid_body._model import RigidBody
from ..rigid_body._reference import paper_reference
from ..rigid_body._sampling import sample_initial_state

_PAPER_R0 = np.diag([-1.0, -1.0, 1.0])


@dataclasses.dataclass(frozen=True)
class _Law:
    """A named controller of the rigid body: the paper's label and how to build it."""

    label: str
    build: Any  # (options, R0, reference) -> controller
    tracking: bool


#: The controllers of ``ambient sweep --controller``, by name.
CONTROLLERS: dict[str, _Law] = {
    "pd": _Law(
        "linear:control:rigid", lambda o, R0, ref: rb.PDStabilizer(R0, o["K_P"], o["K_D"]), False
    ),
    "pid": _Law(
        "PID:rigid",
        lambda o, R0, ref: rb.PIDStabilizer(R0, o["K_P"], o["K_I"], o["K_D"]),
        False,
    ),
    "tracking_compensated_pd": _Law(
        "Delta:u:rigid", lambda o, R0, ref: rb.TrackingCompensatedPD(ref, o["K_P"], o["K_D"]), True
    ),
    "tracking_compensated_pid": _Law(
        "Delta:u:rigid:PID",
        lambda o, R0, ref: rb.TrackingCompensatedPID(ref, o["K_P"], o["K_I"], o["K_D"]),
        True,
    ),
    "tracking_pd": _Law(
        "delta:u:kpd", lambda o, R0, ref: rb.TrackingPD(ref, o["K_P"], o["K_D"]), True
    ),
    "tracking_pd_cross": _Law(
        "delta:u:kpd:Omega0",
        lambda o, R0, ref: rb.TrackingPDCrossTerm(ref, o["K_P"], o["K_D"], o["eps"]),
        True,
    ),
}


@dataclasses.dataclass(frozen=True)
class _Option:
    type: type
    default: Any
    help: str
    choices: tuple[str, ...] | None = None


OPTIONS: dict[str, _Option] = {
    "model": _Option(str, "rigid_body", "the model", ("rigid_body",)),
    "controller": _Option(
        str,
        "pd",
        ", ".join(f"{name} ({law.label})" for name, law in CONTROLLERS.items()),
        tuple(CONTROLLERS),
    ),
    "target": _Option(
        str,
        "paper",
        "the rest attitude stabilized (paper: diag(-1,-1,1), or identity); the tracking laws "
        "track the paper's reference trajectory, or rest at this attitude with --reference rest",
        ("paper", "identity"),
    ),
    "reference": _Option(
        str, "paper", "tracking laws: the paper's reference trajectory or rest", ("paper", "rest")
    ),
    "k_e": _Option(float, 1.0, "constraint gain of (rigid:tilde:eq)"),
    "K_P": _Option(float, 4.0, "proportional gain (times I; k_P for the tracking PD laws)"),
    "K_D": _Option(float, 2.0, "derivative gain (times I)"),
    "K_I": _Option(float, 1.0, "integral gain (times I), PID laws"),
    "eps": _Option(float, 1.0, "epsilon of (delta:u:kpd:Omega0)"),
    "n": _Option(int, 1000, "number of random initial conditions"),
    "seed": _Option(int, 0, "seed of the samplers"),
    "rate_radius": _Option(float, 1.0, "initial rates uniform in the ball of this radius"),
    "t1": _Option(float, 10.0, "final time (the run spans [0, t1])"),
    "dt": _Option(float, 0.01, "fixed step of RK4 (ignored by tsit5)"),
    "solver": _Option(str, "rk4", "rk4 (fixed step dt) or tsit5 (adaptive)", ("rk4", "tsit5")),
    "rtol": _Option(float, 1e-8, "relative tolerance of tsit5"),
    "atol": _Option(float, 1e-10, "absolute tolerance of tsit5"),
    "n_save": _Option(int, 101, "save points on [0, t1]; convergence times resolve to these"),
    "threshold": _Option(float, 1e-2, "converged when every error stays <= this"),
    "chunk_size": _Option(int, 1024, "trajectories per chunk (bounds memory)"),
    "confidence": _Option(float, 0.95, "level of the interval on the converged fraction"),
    "ci_method": _Option(
        str, "wilson", "interval on the converged fraction", ("wilson", "clopper-pearson")
    ),
    "out": _Option(str, "", "folder for chunk files (resumable), report.json and sweep.png"),
    "dask": _Option(str, "", "address of a dask.distributed scheduler to run the chunks on"),
    "plot": _Option(bool, False, "write sweep.png into --out"),
}

_TYPE_NAMES = {int: "an integer", float: "a number", str: "a string", bool: "true or false"}


def _coerce(key: str, value, source: str):
    opt = OPTIONS[key]
    ok = isinstance(value, opt.type) and not (opt.type is int and isinstance(value, bool))
    if opt.type is float and isinstance(value, int) and not isinstance(value, bool):
        value, ok = float(value), True
    if not ok:
        raise ArgumentTypeError(
            f"{source}: '{key}' must be {_TYPE_NAMES[opt.type]}, got "
            f"{type(value).__name__} {value!r}."
        )
    if opt.choices is not None and value not in opt.choices:
        raise ArgumentError(
            f"{source}: '{key}' must be one of {list(opt.choices)}, got {value!r}."
        )
    return value


def load_config(path: str | Path) -> dict[str, Any]:
    """Read a sweep configuration from a TOML file: a flat table of known option names.

    **Raises:** [``ArgumentError``][ambient.ArgumentError] with a one-line message for a syntax
    error, an unknown key or a value of the wrong type;
    [``FileAccessError``][ambient.FileAccessError] (an ``OSError``) when the file cannot be read.
    """
    path = Path(path)
    try:
        with path.open("rb") as f:
            data = tomllib.load(f)
    except tomllib.TOMLDecodeError as e:
        raise ArgumentError(f"{path}: invalid TOML: {e}") from None
    except OSError as e:
        raise FileAccessError(f"cannot read the config file {path}: {e.strerror}") from None
    unknown = sorted(set(data) - set(OPTIONS))
    if unknown:
        raise ArgumentError(
            f"{path}: unknown key{'s' if len(unknown) > 1 else ''} "
            f"{', '.join(repr(k) for k in unknown)}; known keys: {', '.join(OPTIONS)}."
        )
    return {k: _coerce(k, v, str(path)) for k, v in data.items()}


def _options(overrides: Mapping[str, Any], source: str) -> dict[str, Any]:
    unknown = sorted(set(overrides) - set(OPTIONS))
    if unknown:
        raise ArgumentError(f"{source}: unknown options {unknown}; known: {list(OPTIONS)}.")
    options = {k: o.default for k, o in OPTIONS.items()}
    options.update({k: _coerce(k, v, source) for k, v in overrides.items()})
    return options


def _build(o: Mapping[str, Any]):
    """The system and controller named by the options."""
    R0 = _PAPER_R0 if o["target"] == "paper" else np.eye(3)
    law = CONTROLLERS[o["controller"]]
    ref = paper_reference() if law.tracking and o["reference"] == "paper" else R0
    return RigidBody(k_e=o["k_e"]), law.build(o, R0, ref)


def run_sweep(config: str | Path | None = None, *, progress: bool | None = None, **options):
    """Run a named Monte-Carlo verification, as ``ambient sweep`` does.

    Initial attitudes are uniform on SO(3) and rates uniform in a ball, row ``i`` drawn by
    ``sample_initial_state`` from ``jax.random.fold_in(PRNGKey(seed), i)``
    ([``SampledStates``][ambient.SampledStates]), so memory is bounded by ``chunk_size`` for any
    ``n`` and the draws do not depend on ``chunk_size``. Every option is checked before anything
    runs.

    **Arguments:** ``config``, an optional TOML file; ``options``, the options of
    ``ambient sweep --help`` by name (``n=1000, controller="pid", ...``), overriding the
    file; ``progress`` as for [``simulate_batch``][ambient.simulate_batch].

    **Returns:** the [``VerificationReport``][ambient.VerificationReport]. With ``out``, the chunks
    go to ``out/`` (rerunning resumes) and the numbers to ``out/report.json``.
    """
    return run_options(resolve_options(config, options), progress)


# Options that do not change the simulated numbers, so a rerun with new values resumes.
_NOT_IN_MANIFEST = ("out", "dask", "plot", "confidence", "ci_method")


def resolve_options(config, overrides: Mapping[str, Any]) -> dict[str, Any]:
    """The options, every one checked (so a bad one fails before the sweep runs)."""
    base = load_config(config) if config is not None else {}
    o = _options(base | dict(overrides), "options")
    for key, least in (("n", 1), ("n_save", 2), ("chunk_size", 1)):
        if o[key] < least:
            raise ArgumentError(f"'{key}' must be >= {least}, got {o[key]}.")
    for key in ("t1", "dt", "threshold"):
        if not (np.isfinite(o[key]) and o[key] > 0):
            raise ArgumentError(f"'{key}' must be a positive number, got {o[key]!r}.")
    for key in ("rate_radius", "k_e"):
        if not (np.isfinite(o[key]) and o[key] >= 0):
            raise ArgumentError(f"'{key}' must be a number >= 0, got {o[key]!r}.")
    if not 0.0 < o["confidence"] < 1.0:
        raise ArgumentError(
            f"'confidence' must lie strictly between 0 and 1, got {o['confidence']!r}."
        )
    if o["plot"] and not o["out"]:
        raise ArgumentError("'plot' writes sweep.png into the 'out' folder: give --out DIR too.")
    _solve_options(o)  # dt, rtol, atol and the step count against the span
    return o


def _solve_options(o: Mapping[str, Any]):
    import diffrax

    from .._simulation.options import SolveOptions
    from .._simulation.solvers import RK4

    fixed = o["solver"] == "rk4"
    try:
        opts = SolveOptions(
            solver=RK4() if fixed else diffrax.Tsit5(),
            dt=o["dt"] if fixed else None,
            rtol=o["rtol"],
            atol=o["atol"],
        )
        return opts, opts.check_span(np.linspace(0.0, o["t1"], o["n_save"]))
    except ArgumentError as e:  # name the flag, not the Python argument
        raise ArgumentError(f"options: {e}") from None


def run_options(o: Mapping[str, Any], progress: bool | None):
    from .._batch.states import SampledStates
    from .._batch.sweep import simulate_batch

    opts, ts = _solve_options(o)
    if o["dask"]:
        require("dask.distributed", "dask", by="'dask'")
    system, controller = _build(o)
    sample = functools.partial(sample_initial_state, rate_radius=float(o["rate_radius"]))
    x0s = SampledStates(sample, o["seed"], o["n"])
    out = Path(o["out"]) if o["out"] else None
    result = simulate_batch(
        system,
        controller,
        x0s,
        ts,
        options=opts,
        threshold=o["threshold"],
        chunk_size=o["chunk_size"],
        directory=out,
        metadata={"options": {k: v for k, v in o.items() if k not in _NOT_IN_MANIFEST}},
        client=o["dask"] or None,
        progress=progress,
    )
    report = result.report(confidence=o["confidence"], method=o["ci_method"])
    if out is not None:
        text = json.dumps({"options": dict(o), "report": report.to_dict()}, indent=1) + "\n"
        with writing(out / "report.json", "report") as path:
            path.write_text(text)
        if o["plot"]:
            from .. import plot

            plot.save(report.plot(title=f"{o['controller']} on {o['model']}"), out / "sweep.png")
    return report
