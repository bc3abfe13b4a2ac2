"""`softwrist identify LOG... [--per-spring] [--json]` (spring stiffness, damping and hand mass
from trajectory logs) and `softwrist excite` (an excitation plan that makes them identifiable);
see `softwrist.identify`."""

from __future__ import annotations

import argparse

__all__ = ["register", "run"]


def register(sub) -> argparse.ArgumentParser:
    from ..identify import add_arguments, add_excite_arguments, run_excite

    p = sub.add_parser(
        "identify", help="identify the wrist's stiffness (and damping, hand mass) from logs"
    )
    add_arguments(p)
    p.set_defaults(func=run)
    e = sub.add_parser(
        "excite", help="write an excitation plan that makes the stiffnesses identifiable"
    )
    add_excite_arguments(e)
    e.set_defaults(func=run_excite)
    return p


def run(args: argparse.Namespace) -> int:
    from ..identify import run as run_identify

    return run_identify(args)
