"""`softwrist design [--rate HZ] [--delay S] [--json]`: every baseline designed on the full modal
model, with the margins it reaches (Ms, gain and phase margin, delay margin, closed-loop poles);
see `softwrist._design`."""

from __future__ import annotations

import argparse

__all__ = ["register", "run"]


def register(sub) -> argparse.ArgumentParser:
    from .._design import add_design_arguments

    p = sub.add_parser("design", help="design every baseline on the full modal model, with margins")
    add_design_arguments(p)
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    from .._design import run_design

    return run_design(args)
