"""The ``ambient`` command line: a thin layer over the public API.

Bad arguments and failed runs end with a one-line message and a non-zero exit, never a
traceback.
"""

from __future__ import annotations

import argparse
import os
import sys
import warnings

from .._errors import AmbientError, AmbientWarning
from . import sweep as _sweep_cli
from .choices import EXPERIMENTS


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, no usage dump
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _reproduce(args) -> int:
    from .reproduce import check_options, reproduce

    which = ["stabilization", "tracking"] if args.experiment == "all" else [args.experiment]
    for name in which:  # every experiment's options checked before the first one runs
        check_options(name, n=args.n, seed=args.seed)
    for name in which:
        for path in reproduce(name, args.out, n=args.n, seed=args.seed):
            print(f"wrote {path}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="ambient", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    rep = sub.add_parser(
        "reproduce",
        help="regenerate the paper's figures (and the drift comparison)",
        description="Regenerate Fig. 1 (stabilization) and Fig. 2 (tracking) of Chang (CDC "
        "2017) as PNG and CSV files; 'drift' compares k_e = 1 with k_e = 0; 'quadrotor' flies "
        "Lee 2010's two cases with Lee's controller and the ambient designs; "
        "'quadrotor-montecarlo' compares them from uniform attitudes (heavy: minutes); "
        "'estimation' runs the attitude-estimation study (heavy: tens of minutes at n = 1000); "
        "'output-feedback' closes Fig. 1's PD law on the ambient EKF and observer, and Lee's "
        "cases on the navigation EKF (heavy); "
        "'rotorpy' flies rotorpy's vehicles with rotorpy's SE3Control and the ambient designs "
        "(needs the rotorpy extra; minutes).",
    )
    rep.add_argument(
        "experiment",
        nargs="?",
        default="all",
        choices=["all", *EXPERIMENTS],
        help="which figure (default: all = stabilization and tracking)",
    )
    rep.add_argument("--out", default="figures", help="output folder (default: figures)")
    rep.add_argument(
        "--n",
        type=int,
        default=None,
        help="trajectories per controller and scenario (quadrotor-montecarlo, default 500; "
        "output-feedback, default 1000) or runs per estimator and scenario (estimation, "
        "default 1000)",
    )
    rep.add_argument(
        "--seed",
        type=int,
        default=None,
        help="seed of the initial states and noise (quadrotor-montecarlo, estimation, "
        "output-feedback; default 0)",
    )
    rep.set_defaults(handler=_reproduce)
    _sweep_cli.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        with warnings.catch_warnings():  # restores showwarning on the way out
            shown = warnings.showwarning

            def show(message, category, *rest, **kw):
                if issubclass(category, AmbientWarning):  # chunks recomputed, waiting, ...
                    print(f"ambient: warning: {message}", file=sys.stderr)
                else:
                    shown(message, category, *rest, **kw)

            warnings.simplefilter("always", AmbientWarning)
            warnings.showwarning = show
            return args.handler(args)
    except (AmbientError, ValueError, OSError) as e:
        print(f"ambient: error: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("ambient: interrupted", file=sys.stderr)
        return 130


def entry() -> None:
    """The ``ambient`` program: ``main`` in a process of its own, which may opt in to
    XLA's process-wide multi-output fusion for the fast batch path (``AMBIENT_XLA_FUSION=0``:
    do not) and keeps compiled programs in JAX's persistent cache, in a per-user folder
    (``AMBIENT_CACHE=0``: do not; ``AMBIENT_CACHE_DIR``: another folder)."""
    if os.environ.get("AMBIENT_XLA_FUSION", "1") != "0":
        from .._simulation.scalarize import enable_multi_output_fusion

        enable_multi_output_fusion(quiet=True)
    _enable_cache()
    sys.exit(main())


def _enable_cache() -> None:
    from .._cache import CACHE_SWITCH_VARIABLE, enable_compilation_cache

    if os.environ.get(CACHE_SWITCH_VARIABLE, "1") == "0":
        return
    try:
        enable_compilation_cache()
    # An unwritable home, or a folder others can write (UnsafeCacheError), must not stop the
    # program: it runs uncached, only slower, and says why.
    except AmbientError as e:
        print(f"ambient: warning: compilation cache off: {e}", file=sys.stderr)


if __name__ == "__main__":
    entry()
