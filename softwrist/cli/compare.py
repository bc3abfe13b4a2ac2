"""`softwrist compare`: every controller on the Table-2 scenarios (nominal, springs -30 %,
push), printed as Markdown tables or JSON (`{scenario: {controller: {metric: value}}}`)."""

from __future__ import annotations

import argparse
import sys

from ._common import print_json
from .simulate import add_episode_arguments

__all__ = ["register", "run"]


def register(sub) -> argparse.ArgumentParser:
    p = sub.add_parser("compare", help="run all controllers on the Table-2 scenarios")
    add_episode_arguments(p)
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    from .._compare import format_table, run_comparison

    results = run_comparison(
        args.direction, args.angle, stiffness_scale=args.stiffness_scale,
        duration=args.duration, progress=not args.json and sys.stderr.isatty(),
    )  # fmt: skip
    if args.json:
        print_json(results)
    else:
        print(
            format_table(
                results,
                title=f"{args.direction} {args.angle:g} deg step, stiffness x{args.stiffness_scale:g}",
            )
        )
    return 0
