"""``ambient reproduce``: a loop over [``ambient.experiments.EXPERIMENTS``][], the registry of
the paper's figures and the studies (what each computes and writes lives there).

This module parses the arguments, checks every selected experiment's options before the first
one runs, runs them in turn and prints what each wrote.
"""

from __future__ import annotations

import argparse

from ..experiments import EXPERIMENTS, Experiment, experiment

#: The name that runs the experiments marked ``default`` (the paper's two figures).
ALL = "all"


def _defaults() -> list[str]:
    return [e.name for e in EXPERIMENTS.values() if e.default]


def _option_help(option: str, what: str) -> str:
    takers = [e for e in EXPERIMENTS.values() if option in e.takes]
    if option == "n":
        each = "; ".join(f"{e.name}: {e.n_counts}, default {e.n}" for e in takers)
    else:
        each = "; ".join(f"{e.name}, default {e.seed}" for e in takers)
    return f"{what} ({each})"


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``reproduce`` subcommand, built from the registry, to an ``argparse``
    subparsers object."""
    listing = "; ".join(f"'{e.name}' {e.description}" for e in EXPERIMENTS.values())
    p = subparsers.add_parser(
        "reproduce",
        help="regenerate the paper's figures (and the drift comparison)",
        description="Regenerate the paper's figures and the studies as PNG, CSV and JSON "
        f"files. The experiments: {listing}.",
    )
    p.add_argument(
        "experiment",
        nargs="?",
        default=ALL,
        choices=[ALL, *EXPERIMENTS],
        help=f"which experiment (default: {ALL} = {' and '.join(_defaults())})",
    )
    p.add_argument("--out", default="figures", help="output folder (default: figures)")
    p.add_argument("--n", type=int, default=None, help=_option_help("n", "the size of the study"))
    p.add_argument(
        "--seed",
        type=int,
        default=None,
        help=_option_help("seed", "seed of the initial states and noise"),
    )
    p.set_defaults(handler=handle)
    return p


def selected(name: str) -> list[Experiment]:
    """The experiments that ``ambient reproduce NAME`` runs, in order."""
    return [experiment(n) for n in (_defaults() if name == ALL else [name])]


def handle(args: argparse.Namespace) -> int:
    """Run ``ambient reproduce`` from parsed arguments: every selected experiment's options
    are checked before the first one runs; then each runs and its files are printed."""
    runs = [(e, e.options(n=args.n, seed=args.seed)) for e in selected(args.experiment)]
    for e, options in runs:
        for path in e.run(args.out, **options):
            print(f"wrote {path}")
    return 0
