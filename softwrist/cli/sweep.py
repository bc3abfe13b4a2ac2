"""`softwrist sweep CONFIG [--out DIR] [--json]`: a parameter study over the simulated wrist
(`sweeps/*.toml`), sharded, chunked and resumable; see `softwrist.sweep`."""

from __future__ import annotations

import argparse

__all__ = ["register", "run"]


def register(sub) -> argparse.ArgumentParser:
    from ..sweep import add_arguments

    p = sub.add_parser(
        "sweep", help="a parameter study (stiffness, payload, rate x delay) over every controller"
    )
    add_arguments(p)
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    from ..sweep import run as run_sweep

    return run_sweep(args)
