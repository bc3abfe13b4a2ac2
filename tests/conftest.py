"""Test configuration: float64, strict rank promotion and strict dtype promotion everywhere
(STYLE.md, practice 9; diffrax's test conftest does the same)."""

import gc

import jax
import pytest

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_rank_promotion", "raise")
jax.config.update("jax_numpy_dtype_promotion", "strict")


# --- memory maps -----------------------------------------------------------------------------
# Every executable that XLA:CPU compiles is loaded by LLVM's JIT into its own mmap'd sections,
# and jax keeps every executable of the session in its caches. The whole suite in one process
# compiles enough of them to reach the kernel's limit on memory maps per process
# (`vm.max_map_count`, 65530 by default): LLVM's next `mmap` then fails ("Unable to allocate
# section memory!") and the process aborts or segfaults inside a compile, though RSS is ~5 GB.
# After a test module whose process holds more than half the limit, the caches are cleared (the
# next modules recompile what they use).
_MAPS_FILE = "/proc/self/maps"
_MAX_MAPS_FILE = "/proc/sys/vm/max_map_count"


def _count_maps() -> int | None:
    try:
        with open(_MAPS_FILE, "rb") as f:
            return sum(1 for _ in f)
    except OSError:  # not Linux
        return None


def _max_maps() -> int:
    try:
        with open(_MAX_MAPS_FILE) as f:
            return int(f.read())
    except (OSError, ValueError):
        return 65530


@pytest.fixture(autouse=True, scope="module")
def _release_compiled_executables():
    yield
    n = _count_maps()
    if n is not None and n > _max_maps() // 2:
        jax.clear_caches()
        gc.collect()
