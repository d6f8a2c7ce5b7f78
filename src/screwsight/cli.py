"""The ``screwsight`` command.

Each subcommand lives in its own module under :mod:`screwsight.commands` and
exposes ``add_parser(subparsers)``; heavy imports happen inside the command so
that ``screwsight --help`` stays fast.

Exit codes: 0 success; 2 bad input (one line on stderr naming the culprit);
3 nothing found (e.g. no LGS member in view; the reason is on stderr and in
the result JSON).
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence

from . import __version__
from .errors import ScrewsightError

__all__ = ["main", "build_parser", "EXIT_OK", "EXIT_BAD_INPUT", "EXIT_NOT_FOUND"]

EXIT_OK = 0
EXIT_BAD_INPUT = 2
EXIT_NOT_FOUND = 3

#: Subcommand modules in the order ``--help`` lists them. A module that is not
#: there yet (a feature still to land) is simply not offered.
COMMAND_MODULES = (
    "demo",
    "info",
    "calibrate",
    "simulate",
    "render",
    "locate",
    "plan",
    "run",
    "experiment",
    "import_bag",
    "export_bag",
)


class _Parser(argparse.ArgumentParser):
    """argparse with its usage errors as one line (the bad-input rule), exit code 2."""

    def error(self, message: str):  # type: ignore[override]
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message} (see: {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="screwsight",
        description="Find the LGS member, plan a pass under it, detect and map the screws.",
    )
    parser.add_argument("--version", action="version", version=f"screwsight {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        try:
            mod = importlib.import_module(f".commands.{name}", __package__)
        except ModuleNotFoundError as exc:
            if exc.name == f"{__package__}.commands.{name}":
                continue
            raise
        mod.add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help(sys.stderr)
        return EXIT_BAD_INPUT
    from .runtime import keep_freed_memory

    keep_freed_memory()  # the command's own process: see screwsight.runtime
    try:
        return int(args.func(args) or EXIT_OK)
    except ScrewsightError as exc:
        print(f"screwsight {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as exc:
        # A file operation no screwsight check caught (most are: reads and atomic
        # writes raise ScrewsightError): still one line naming the file.
        if isinstance(exc, BrokenPipeError):
            return _broken_pipe()
        names = " -> ".join(str(f) for f in (exc.filename, exc.filename2) if f is not None)
        print(f"screwsight {args.command}: error: {names or 'file'}: {exc.strerror or exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"screwsight {args.command}: interrupted", file=sys.stderr)
        return 130


def _broken_pipe() -> int:
    """Output piped into e.g. `head`: stop quietly, as Unix tools do."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())
    return 141


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
