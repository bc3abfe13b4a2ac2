"""`softwrist reproduce`: the main job on the built-in simulated wrist, regenerating the paper's
figures and tables into `--out` (default `paper_figs/`)."""

from __future__ import annotations

import argparse

from ._common import writable_folder

__all__ = ["register", "run"]


def register(sub) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "reproduce",
        help="the main job: simulate the built-in wrist and regenerate the paper's figures",
    )
    p.add_argument(
        "--out", default="paper_figs", help="folder for figures and results (default paper_figs)"
    )
    p.add_argument("--quick", action="store_true", help="shorter runs (for smoke tests)")
    p.add_argument(
        "--parts",
        nargs="+",
        metavar="PART",
        help="only these parts (plant, comparison, motions, ...; default: all)",
    )
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    from .._reproduce import reproduce

    writable_folder(args.out, "--out")
    reproduce(args.out, quick=args.quick, parts=args.parts)
    return 0
