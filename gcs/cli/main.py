"""``gcs`` command line: one sub-command per module, imported only when used.

Every sub-command module exposes ``add_parser(subparsers)`` and ``run(args) -> int``.
Errors of the GcsError hierarchy are printed as one line and exit with code 2 (bad input)
or 1 (a failure in flight); no traceback reaches the user.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence

from gcs.arg_parser import OneLineArgumentParser
from gcs.errors import GcsError, MissionError

_COMMANDS = {
    "plan": "gcs.cli.plan",
    "assign": "gcs.cli.assign",
    "fly": "gcs.cli.fly",
    "export": "gcs.cli.export",
    "tui": "gcs.cli.tui",
}
_HELP = {
    "plan": "cost matrix (D*+), assignment (Hungarian) and paths of a mission",
    "assign": "solve the assignment of a given cost matrix (CSV)",
    "fly": "plan, upload and fly a mission on simulated or real vehicles",
    "export": "write each vehicle's mission as a QGroundControl .plan or WPL 110 file",
    "tui": "the operator console (Textual)",
}


def build_parser(argv: Sequence[str]) -> argparse.ArgumentParser:
    """The top-level parser, with only the sub-command that argv names loaded."""
    parser = OneLineArgumentParser(
        prog="gcs",
        description="Fleet ground station: plan (D*+ and Hungarian), upload and fly UAV missions.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    positional = [a for a in argv if not a.startswith("-")][:1]
    for name in _COMMANDS:
        if name in positional:
            importlib.import_module(_COMMANDS[name]).add_parser(sub)
        else:
            sub.add_parser(name, help=_HELP[name])
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``gcs`` console script."""
    args_list = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(args_list)
    args = parser.parse_args(args_list)
    if not args.command:
        parser.print_help()
        return 2
    module = importlib.import_module(_COMMANDS[args.command])
    try:
        return int(module.run(args))
    except MissionError as exc:
        print(f"gcs: error: {exc}", file=sys.stderr)
        return 2
    except GcsError as exc:
        print(f"gcs: error: {exc}", file=sys.stderr)
        return 2 if getattr(exc, "exit_code", 2) == 2 else 1
    except KeyboardInterrupt:
        print("gcs: interrupted", file=sys.stderr)
        return 130
    except OSError as exc:
        print(f"gcs: error: {exc}", file=sys.stderr)
        return 2
    except Exception as exc:  # last resort: one line, never a traceback (GCS_DEBUG=1 shows it)
        if os.environ.get("GCS_DEBUG"):
            raise
        print(f"gcs: internal error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
