"""``ambient sweep``: the command line of [``ambient.experiments.run_sweep``][].

Options come from defaults, then a TOML file (``--config``), then command-line flags, each
overriding the one before.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ..experiments.sweep import OPTIONS, resolve_options, run_options


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``sweep`` subcommand to an ``argparse`` subparsers object."""
    p = subparsers.add_parser(
        "sweep",
        help="Monte-Carlo verification over random initial conditions",
        description="Simulate a closed loop from random initial conditions (attitudes "
        "uniform on SO(3), rates in a ball) and report the converged fraction with a "
        "confidence interval, the worst final error and the slowest convergence. Options "
        "come from --config FILE.toml (a flat table of the option names with underscores) "
        "and are overridden by flags.",
    )
    p.add_argument("--config", metavar="FILE.toml", help="TOML file of options")
    for key, opt in OPTIONS.items():
        flag = "--" + key.replace("_", "-")
        if opt.type is bool:
            p.add_argument(flag, dest=key, action="store_true", default=None, help=opt.help)
        else:
            p.add_argument(
                flag,
                dest=key,
                type=opt.type,
                default=None,
                choices=opt.choices,
                help=f"{opt.help} (default {opt.default!r})",
            )
    p.set_defaults(handler=handle)
    return p


def handle(args: argparse.Namespace) -> int:
    """Run ``ambient sweep`` from parsed arguments and print the report."""
    flags = {k: getattr(args, k) for k in OPTIONS if getattr(args, k) is not None}
    o = resolve_options(args.config, flags)
    report = run_options(o, None)
    print(report.summary())
    if o["out"]:
        out = Path(o["out"])
        print(f"wrote {out / 'report.json'} and {report.n} trajectories' chunks in {out}")
        if o["plot"]:
            print(f"wrote {out / 'sweep.png'}")
    return 0
