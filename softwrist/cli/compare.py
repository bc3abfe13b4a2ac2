"""`softwrist compare`: every controller on the Table-2 scenarios (nominal, springs -30 %,
push), printed as Markdown tables or JSON (`{scenario: {controller: {metric: value}}}`).

`softwrist compare --robust` runs every controller on the held-out set of `softwrist._robust`
(cases the training never saw) at both loops (1 kHz; the rig's 100 Hz, 30 ms, 0.2 mm) and
prints the worst and median settling time, steady-state error and RMSE per controller; `--json`
gives `{"summary": ..., "episodes": ...}`."""

from __future__ import annotations

import argparse
import sys

from ._common import print_json
from .simulate import add_episode_arguments

__all__ = ["register", "run"]


def register(sub) -> argparse.ArgumentParser:
    p = sub.add_parser("compare", help="run all controllers on the Table-2 scenarios")
    add_episode_arguments(p)
    p.add_argument(
        "--robust",
        action="store_true",
        help="the held-out robustness set at both loop rates instead of the Table-2 scenarios "
        "(--direction/--angle/--stiffness-scale do not apply)",
    )
    p.add_argument(
        "--loop",
        choices=("1kHz", "rig", "both"),
        default="both",
        help="with --robust: which loop (default both)",
    )
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    from .._compare import format_table, run_comparison

    if args.robust:
        return _run_robust(args)
    results = run_comparison(
        args.direction, args.angle, stiffness_scale=args.stiffness_scale,
        duration=args.duration, progress=not args.json and sys.stderr.isatty(),
        orientation_tau=args.orientation_tau,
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


def _run_robust(args: argparse.Namespace) -> int:
    from .._robust import (
        ROBUST_LOOPS,
        adaptation_effect,
        format_adaptation,
        format_robust,
        robust_summary,
        run_robust,
    )

    loops = tuple(ROBUST_LOOPS) if args.loop == "both" else (args.loop,)
    results = run_robust(
        loops=loops, duration=args.duration, progress=not args.json and sys.stderr.isatty(),
        orientation_tau=args.orientation_tau,
    )  # fmt: skip
    summary = robust_summary(results)
    effect = adaptation_effect(results)
    if args.json:
        print_json({"orientation_tau_s": args.orientation_tau, "summary": summary,
                    "adaptation": effect, "episodes": results})  # fmt: skip
    else:
        if args.orientation_tau > 0:
            print(f"Every loop corrects its measurement by the marker's orientation "
                  f"(orientation_tau = {args.orientation_tau:g} s).\n")  # fmt: skip
        print(format_robust(summary))
        print(format_adaptation(effect))
    return 0
