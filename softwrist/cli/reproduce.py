"""`softwrist reproduce`: the main job on the built-in simulated wrist, in stages (PID data set,
LM, end to end, compare, sweep, identify, figures; `softwrist._reproduce`), regenerating the
paper's figures and tables into `--out` (default `paper_figs/`)."""

from __future__ import annotations

import argparse

from ._common import CLIError, writable_folder

__all__ = ["register", "run"]


def register(sub) -> argparse.ArgumentParser:
    from .._reproduce import STAGES

    p = sub.add_parser(
        "reproduce",
        help="the main job: simulate the built-in wrist and regenerate the paper's figures",
    )
    p.add_argument(
        "--out", default="paper_figs", help="folder for figures and results (default paper_figs)"
    )
    p.add_argument("--quick", action="store_true", help="small data, few epochs, short runs")
    p.add_argument(
        "--stages",
        metavar="STAGE[,STAGE...]",
        help=f"only these stages and their inputs ({', '.join(STAGES)}; default all)",
    )
    p.add_argument(
        "--parts",
        nargs="+",
        metavar="PART",
        help="deprecated: the former parts (plant, training, comparison, motions, "
        "stiffness_sweep), run as their stages plus figures",
    )
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    from .._reproduce import STAGES, reproduce

    stages = None
    if args.stages is not None:
        stages = [s.strip() for s in args.stages.split(",") if s.strip()]
        bad = [s for s in stages if s not in STAGES]
        if bad or not stages:
            raise CLIError(
                f"--stages: unknown stage {', '.join(bad) or repr(args.stages)}; "
                f"known: {', '.join(STAGES)}"
            )
    parts = getattr(args, "parts", None)
    if parts is not None:
        from .._reproduce import PARTS

        bad = [x for x in parts if x not in PARTS]
        if bad:
            raise CLIError(f"--parts: unknown part {', '.join(bad)}; known: {', '.join(PARTS)}")
    writable_folder(args.out, "--out")
    reproduce(args.out, quick=args.quick, stages=stages, parts=parts)
    return 0
