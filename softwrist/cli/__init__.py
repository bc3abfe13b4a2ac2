"""The `softwrist` command line: one module per command, each parsing and printing only.

Every command module has `register(subparsers)` (adds its parser and sets `func`) and
`run(args) -> int`. `main` turns a `CLIError`, `ValueError` or missing/unreadable file raised by a command into one line on
stderr, `softwrist <command>: error: <message>`, with exit code 2 (bad input) or the error's own
code; a traceback means a bug. float64 is switched on here, once, for every command.
"""

from __future__ import annotations

import argparse
import sys

from . import (
    bench,
    compare,
    design,
    export,
    figs,
    identify,
    reproduce,
    rig,
    simulate,
    sweep,
    train,
)
from ._common import CLIError

__all__ = ["build_parser", "main"]

#: the command modules, in `softwrist --help` order.
COMMANDS = (simulate, compare, design, sweep, identify, bench, reproduce, figs, train, export, rig)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="softwrist",
        description="Tendon-driven soft continuum wrist: simulation, control, training, benchmarks, rig.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module in COMMANDS:
        module.register(sub)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 0
    prog = "softwrist " + " ".join(
        x for x in (args.command, getattr(args, "rig_command", None)) if x
    )
    from ._common import setup_jax

    setup_jax()
    try:
        return int(args.func(args) or 0)
    except CLIError as err:
        print(f"{prog}: error: {err}", file=sys.stderr)
        return err.code
    except (ValueError, FileNotFoundError, PermissionError, IsADirectoryError) as err:
        print(f"{prog}: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
