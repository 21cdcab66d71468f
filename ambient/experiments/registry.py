"""The experiments of ``ambient reproduce``, by name: one list for the parser's choices, its
help, the option checks and the runs.

Each [``Experiment``][ambient.experiments.Experiment] carries its name, a one-line
description, the options it takes with their defaults, and its writer (``writers.py``: what it
computes and the files it writes). The command line loops over
[``EXPERIMENTS``][ambient.experiments.EXPERIMENTS] and holds no list of its own.
"""

from __future__ import annotations

import dataclasses
import functools
import os
import types
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, final

from .._errors import ArgumentError
from .._files import make_directory
from .._validate import lookup, positive_int, random_key
from . import writers
from .output_feedback import QUAD_N

_OPTIONS = ("n", "seed")


@final
@dataclasses.dataclass(frozen=True)
class Experiment:
    """One experiment of ``ambient reproduce``.

    **Arguments:**

    - `name`: the name on the command line (``ambient reproduce NAME``).
    - `description`: one line, for ``--help``.
    - `write`: ``write(out, **options) -> list[Path]``: computes the experiment and writes its
      files into the existing folder ``out``; returns the paths, in the order printed.
    - `n`: the default of ``--n``; ``None``: the experiment takes no ``--n``.
    - `n_counts`: what ``n`` counts, for ``--help`` (``"runs per estimator and scenario"``);
      given exactly when ``n`` is.
    - `seed`: the default of ``--seed``; ``None``: the experiment takes no ``--seed``.
    - `default`: run by ``ambient reproduce`` with no name (``all``).

    **Raises:** [``ArgumentError``][ambient.ArgumentError] at construction for a default ``n``
    that is not a positive count, or ``n_counts`` without ``n`` (or ``n`` without it).
    """

    name: str
    description: str
    write: Callable[..., list[Path]]
    n: int | None = None
    n_counts: str = ""
    seed: int | None = None
    default: bool = False

    def __post_init__(self):
        if self.n is not None:
            positive_int(f"Experiment {self.name!r}'s default n", self.n)
        if (self.n is None) != (not self.n_counts):
            raise ArgumentError(
                f"Experiment {self.name!r} has n={self.n!r} and n_counts={self.n_counts!r}; "
                "give n_counts (what n counts) exactly when the experiment takes n."
            )

    @property
    def takes(self) -> tuple[str, ...]:
        """The options of ``ambient reproduce`` this experiment takes, of ``("n", "seed")``."""
        return tuple(o for o in _OPTIONS if getattr(self, o) is not None)

    def options(self, *, n: int | None = None, seed: int | None = None) -> dict[str, int]:
        """The keyword options of ``write``: each option the experiment takes, as given or its
        default; ``None`` means not given.

        **Raises:** [``ArgumentError``][ambient.ArgumentError] for an option given that the
        experiment does not take (it would be ignored), naming the experiments that take it;
        for ``n`` not a positive count; [``ArgumentTypeError``][ambient.ArgumentTypeError] or
        [``ArgumentError``][ambient.ArgumentError] for ``seed`` not an int seed."""
        given = {"n": n, "seed": seed}
        for name, value in given.items():
            if value is not None and name not in self.takes:
                takers = ", ".join(e.name for e in EXPERIMENTS.values() if name in e.takes)
                raise ArgumentError(
                    f"experiment {self.name!r} takes no --{name} (it would be ignored); drop "
                    f"it, or run one of the experiments that take it: {takers}."
                )
        if n is not None:
            positive_int("--n", n)
        if seed is not None:
            random_key(seed, "--seed")
        chosen = {"n": self.n if n is None else n, "seed": self.seed if seed is None else seed}
        return {o: v for o, v in chosen.items() if v is not None}  # what it takes: not None

    def run(
        self, out: str | os.PathLike, *, n: int | None = None, seed: int | None = None, **kw: Any
    ) -> list[Path]:
        """Check the options (``options``), make the folder ``out`` and write the experiment's
        files there; ``kw`` go to ``write`` as they are (a study's own options, for a smaller
        run). Returns the paths written.

        **Raises:** what ``options`` raises, before anything runs;
        [``OutputPathError``][ambient.OutputPathError] when ``out`` cannot be made."""
        options = self.options(n=n, seed=seed)
        return self.write(make_directory(out), **options, **kw)


def _table(*experiments: Experiment) -> Mapping[str, Experiment]:
    return types.MappingProxyType({e.name: e for e in experiments})


#: Every experiment of ``ambient reproduce``, by name, in the order of ``--help`` (read-only).
EXPERIMENTS: Mapping[str, Experiment] = _table(
    Experiment(
        "stabilization",
        "Fig. 1 of Chang (CDC 2017), PD stabilization of the rigid body",
        writers.reproduce_stabilization,
        default=True,
    ),
    Experiment(
        "tracking",
        "Fig. 2, tracking the paper's reference",
        writers.reproduce_tracking,
        default=True,
    ),
    Experiment("drift", "compares k_e = 1 with k_e = 0 under RK4", writers.reproduce_drift),
    Experiment(
        "quadrotor",
        "flies Lee 2010's two cases with Lee's controller and the ambient designs",
        writers.reproduce_quadrotor,
    ),
    Experiment(
        "quadrotor-montecarlo",
        "compares them from uniform attitudes (heavy: minutes)",
        writers.reproduce_quadrotor_monte_carlo,
        n=500,
        n_counts="trajectories per controller and scenario",
        seed=0,
    ),
    Experiment(
        "estimation",
        "runs the attitude-estimation study (heavy: tens of minutes at n = 1000)",
        # the ahrs filters' Python loops, one process per core
        functools.partial(writers.reproduce_estimation, ahrs_workers=os.cpu_count() or 1),
        n=1000,
        n_counts="runs per estimator and scenario",
        seed=0,
    ),
    Experiment(
        "output-feedback",
        "closes Fig. 1's PD law on the ambient EKF and observer, and Lee's cases on the "
        "navigation EKF (heavy)",
        writers.reproduce_output_feedback,
        n=1000,
        n_counts=f"random attitudes per loop (the quadrotor rows: at most {QUAD_N} noise seeds)",
        seed=0,
    ),
    Experiment(
        "rotorpy",
        "flies rotorpy's vehicles with rotorpy's SE3Control and the ambient designs (needs "
        "the rotorpy extra; minutes)",
        writers.reproduce_rotorpy,
    ),
)


def experiment(name: str) -> Experiment:
    """The experiment called ``name`` in [``EXPERIMENTS``][ambient.experiments.EXPERIMENTS].

    **Raises:** [``UnknownKeyError``][ambient.UnknownKeyError] listing the names."""
    return lookup("experiment", EXPERIMENTS, name)
