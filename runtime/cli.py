"""The ``slungload`` command line: one sub-command per module in :mod:`slungload.commands`."""

from __future__ import annotations

import argparse
import errno
import importlib
import os
import sys
import warnings

from slungload import __version__, feedback
from slungload.derive.errors import UserError

# Each module has ``add_parser(subparsers)`` and ``run(args) -> int``.
COMMANDS = ("derive", "simulate", "plan", "gains", "linearize", "bench", "sweep")


def build_parser() -> argparse.ArgumentParser:
    """Build the argument parser with every available sub-command."""
    parser = argparse.ArgumentParser(
        prog="slungload",
        description="Derive, generate and fly models of quadrotor formations with a slung load.",
    )
    parser.add_argument("--version", action="version", version=f"slungload {__version__}")
    parser.add_argument("--quiet", "-q", action="store_true",
                        help="no stage lines or progress bars on stderr (results still print)")
    sub = parser.add_subparsers(dest="command", required=True)
    for name in COMMANDS:
        try:
            module = importlib.import_module(f"slungload.commands.{name}")
        except ModuleNotFoundError as exc:
            if exc.name != f"slungload.commands.{name}":
                raise
            continue
        module.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the command line; user mistakes print one line and exit with status 2."""
    args = build_parser().parse_args(argv)
    feedback.set_quiet(args.quiet)
    warnings.showwarning = feedback.warning_line
    try:
        return int(args.run(args) or 0)
    except UserError as exc:
        print(f"slungload: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # an OSError too: caught before the one below
        # The reader went away (`slungload ... | head`): not an error of ours, so no traceback.
        # Point stdout at devnull so that the interpreter's final flush does not raise again.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    except OSError as exc:
        if exc.errno != errno.ENAMETOOLONG:
            raise
        # The checks name the option or file first; this is the net for any path they missed.
        print(f"slungload: error: {exc.filename}: the name is too long for the file system "
              "(File name too long)", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("slungload: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
