"""What every command module shares: argument parsers that range-check before any work, the
one-line error, the JAX set-up, output-path checks and JSON printing."""

from __future__ import annotations

import argparse
import math


def _number(text: str, name: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None


def finite(name: str = "value"):
    """An argparse `type=` accepting finite floats; errors name the option."""

    def parse(text: str) -> float:
        value = _number(text, name)
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"{name} must be finite, got {text!r}")
        return value

    return parse


def finite_positive(name: str = "value"):
    """An argparse `type=` accepting finite floats > 0; errors name the option."""

    def parse(text: str) -> float:
        value = _number(text, name)
        if not math.isfinite(value) or value <= 0:
            raise argparse.ArgumentTypeError(f"{name} must be finite and > 0, got {text!r}")
        return value

    return parse


def bounded(name: str, lo: float, hi: float, *, lo_open: bool = False, hi_open: bool = False):
    """An argparse `type=` accepting finite floats in `[lo, hi]` (open ends if asked)."""

    def parse(text: str) -> float:
        value = _number(text, name)
        ok = (
            math.isfinite(value)
            and (value > lo if lo_open else value >= lo)
            and (value < hi if hi_open else value <= hi)
        )
        if not ok:
            left, right = "(" if lo_open else "[", ")" if hi_open else "]"
            raise argparse.ArgumentTypeError(
                f"{name} must lie in {left}{lo:g}, {hi:g}{right}, got {text!r}"
            )
        return value

    return parse


def integer(name: str, lo: int, hi: int):
    """An argparse `type=` accepting integers in `[lo, hi]`."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be an integer, got {text!r}") from None
        if not lo <= value <= hi:
            raise argparse.ArgumentTypeError(f"{name} must lie in [{lo}, {hi}], got {value}")
        return value

    return parse


class CLIError(Exception):
    """A user error: `softwrist.cli.main` prints `softwrist <command>: error: <message>` and exits
    with `code` (2: bad input, 1: the run could not be done)."""

    def __init__(self, message: str, code: int = 2):
        super().__init__(message)
        self.code = code


def setup_jax() -> None:
    """The CLI's one global JAX setting: float64 everywhere (the library never flips it)."""
    import jax

    jax.config.update("jax_enable_x64", True)


def writable_output(path: str | None, option: str) -> None:
    """Check, before any work, that `path`'s folder exists and is writable (`CLIError` naming
    `option` otherwise); `None` passes."""
    if path is None:
        return
    import os

    folder = os.path.dirname(os.path.abspath(path)) or "."
    if os.path.isdir(path):
        raise CLIError(f"{option} {path!r} is a folder; give a file name")
    if not os.path.isdir(folder):
        raise CLIError(f"{option} {path!r}: folder {folder!r} does not exist")
    if not os.access(folder, os.W_OK):
        raise CLIError(f"{option} {path!r}: folder {folder!r} is not writable")


def writable_folder(path: str, option: str) -> None:
    """Like `writable_output` for an output folder, which may not exist yet (it is created by the
    command), but whose nearest existing parent must be a writable folder."""
    import os

    p = os.path.abspath(path)
    if os.path.exists(p) and not os.path.isdir(p):
        raise CLIError(f"{option} {path!r} exists and is not a folder")
    while not os.path.exists(p):
        p = os.path.dirname(p)
    if not os.access(p, os.W_OK):
        raise CLIError(f"{option} {path!r}: {p!r} is not writable")


def print_json(obj, *, indent: int | None = 2) -> None:
    """Strict JSON (NaN/inf refused) on stdout."""
    import json

    print(json.dumps(obj, indent=indent, allow_nan=False))
