"""The one XLA:CPU option the library sets: small loops compiled as one function.

XLA:CPU runs a compiled program as a sequence of "thunks", one per kernel, and a `while` loop
(every `lax.scan` and `fori_loop`) runs its body's thunks one after another on every
iteration. A tick of this wrist is 20-35 kernels of a few dozen numbers each, so the dispatch,
not the arithmetic, sets the speed of an episode. XLA:CPU has a pass for exactly that case: a
loop whose body touches fewer bytes than a threshold (XLA's cost analysis, per iteration;
XLA's default is 1024 bytes) is compiled as a single function, with no dispatch between its
kernels. The option is `xla_cpu_small_while_loop_byte_threshold` of
`--xla_backend_extra_options`; it cannot be given per `jax.jit` (its `compiler_options` take no
map-valued option), only through `XLA_FLAGS` before JAX starts its CPU backend.

`import softwrist` appends it to `XLA_FLAGS` with `SMALL_LOOP_BYTES`, unless:
- `XLA_FLAGS` already has `--xla_backend_extra_options` (the user's own choice stands), or
- `SOFTWRIST_XLA_SMALL_LOOPS=0` is set.

It changes how loops are compiled, not what they compute (the suite passes with it at its
tolerances, 1e-12 between code paths). It takes effect only where JAX's backend has not started
yet: import softwrist before your first JAX computation, or set the flag yourself.

Measured on the 2-core CPU (2026-12-24 evening, one run per setting, `softwrist bench`): the 5 s
closed-loop episode 21.0 ms -> 8.9 ms, the scan of the plant's `step` 9.2 ms -> 1.4 ms, the
sequential open-loop episode 3.1 ms -> 1.8 ms. With thresholds of 1e5, 1e7 and 1e9 bytes the
closed loop took 11.9, 8.9 and 10.7 ms; 1e7 is the value kept.
"""

from __future__ import annotations

import os
import warnings

#: bytes a loop body may touch per iteration and still be compiled as one function (module
#: docstring); every loop of one episode (a few kB) and of a sweep chunk (~1 MB) is under it.
SMALL_LOOP_BYTES = 10_000_000
OPTION = "xla_cpu_small_while_loop_byte_threshold"
#: set to "0" to leave `XLA_FLAGS` untouched
OPT_OUT = "SOFTWRIST_XLA_SMALL_LOOPS"


def small_loop_flag(flags: str, environ_opt_out: str | None) -> str | None:
    """The `XLA_FLAGS` value with the small-loop option appended, or None where it is left
    alone (the user's own `--xla_backend_extra_options`, or the opt-out set to "0")."""
    if environ_opt_out is not None and environ_opt_out.strip() == "0":
        return None
    if "xla_backend_extra_options" in flags:
        return None
    return f"{flags} --xla_backend_extra_options={OPTION}={SMALL_LOOP_BYTES}".strip()


def _backend_started() -> bool:
    """Whether JAX has started a backend in this process (jax's private check; False where it
    is not there)."""
    try:
        from jax._src import xla_bridge
    except ImportError:  # pragma: no cover - another jax layout
        return False
    check = getattr(xla_bridge, "backends_are_initialized", None)
    return bool(check()) if callable(check) else False


def apply_small_loop_flag() -> bool:
    """Append the option to `os.environ["XLA_FLAGS"]` (see `small_loop_flag`); True where it
    was appended. Warns where JAX's backend already started: XLA read its flags then, so this
    process keeps XLA's default (its subprocesses get the option)."""
    new = small_loop_flag(os.environ.get("XLA_FLAGS", ""), os.environ.get(OPT_OUT))
    if new is None:
        return False
    os.environ["XLA_FLAGS"] = new
    if _backend_started():
        warnings.warn(
            "softwrist was imported after JAX's first computation, so XLA's small-loop option "
            f"({OPTION}) does not apply in this process and episodes run up to 7x slower: import "
            f"softwrist first, or set {OPT_OUT}=0 to silence this",
            RuntimeWarning,
            stacklevel=3,
        )
    return True


def small_loop_flag_active() -> bool:
    """Whether `XLA_FLAGS` carries the option (as the library set it, or the user did)."""
    return OPTION in os.environ.get("XLA_FLAGS", "")


# on import: this module is the first that `softwrist/__init__.py` imports
apply_small_loop_flag()
