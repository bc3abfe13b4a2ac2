"""The float64 guard of the library's numeric entry points."""

from __future__ import annotations


def require_float64() -> None:
    """Raise `ValueError` unless `jax_enable_x64` is on. The library never flips it (the
    `softwrist` command does): in float32 the fits, studies and margins move in their third
    digit or worse, so the entry points that report them refuse instead."""
    import jax

    if not jax.config.read("jax_enable_x64"):
        raise ValueError("float64 is off: call jax.config.update('jax_enable_x64', True) first")
