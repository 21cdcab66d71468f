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
from . import reproduce as _reproduce_cli
from . import sweep as _sweep_cli


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, no usage dump
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="ambient", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    _reproduce_cli.add_parser(sub)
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
