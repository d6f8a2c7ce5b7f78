"""``screwsight experiment NAME``: the paper's experiments in the simulator.

Each experiment is a module ``screwsight.evaluate.<name>`` exposing
``add_arguments(parser)`` and ``run(args) -> int``; an experiment whose module
has not landed yet is not offered.
"""

from __future__ import annotations

import argparse
import importlib
from collections.abc import Callable

EXPERIMENTS = {
    "table1": "Table 1: LGS angle error under lighting cases A, B, C",
    "fig6": "Fig. 6: correlation values per lighting",
    "fig7": "Fig. 7: TP and FP rates against images per metre",
    "fig8": "Fig. 8: detections per screw over a 10-screw pass",
}


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("experiment", help="reproduce the paper's experiments in the simulator")
    exps = p.add_subparsers(dest="experiment", metavar="NAME")
    for name, help_text in EXPERIMENTS.items():
        try:
            mod = importlib.import_module(f"screwsight.evaluate.{name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"screwsight.evaluate.{name}":
                continue
            raise
        ep = exps.add_parser(name, help=help_text)
        mod.add_arguments(ep)
        ep.set_defaults(func=_out_checked_first(mod.run))
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])


def _out_checked_first(run: Callable[[argparse.Namespace], int]) -> Callable[[argparse.Namespace], int]:
    """``run``, after checking that its ``--out`` folder can be written: an experiment takes minutes, then writes."""
    def checked(args: argparse.Namespace) -> int:
        from ..fileio import check_output_dir

        if getattr(args, "out", None):
            check_output_dir(args.out)
        return run(args)
    return checked
