"""Test configuration: float64, strict rank promotion and strict dtype promotion everywhere
(STYLE.md, practice 9; diffrax's test conftest does the same)."""

import gc
import os
import shutil
import tempfile

import jax
import pytest

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_rank_promotion", "raise")
jax.config.update("jax_numpy_dtype_promotion", "strict")

# --- one compilation cache for the session ---------------------------------------------------
# Most of the suite's time is XLA compiling. jax's persistent compilation cache, in a folder of
# this session's own (empty at the start, removed at the end: every run compiles from scratch
# once), lets what one test compiled serve the others where the compiled program is the same:
# after the cache clearing below, for closures built anew by each call, and in the notebooks'
# kernels (tests/test_notebooks.py hands them the folder through `JAX_COMPILATION_CACHE_DIR`),
# which run the library at the sizes the tests already compiled. Results are unchanged: a cache
# entry is the executable XLA built for the same program, options and backend. A folder the
# caller set with `JAX_COMPILATION_CACHE_DIR` is used as it is.
# The folder goes into the environment, so that pytest-xdist's workers (started after this
# file is read) and every subprocess share it; only the process that made it removes it.
_OWN_CACHE = os.environ.get("JAX_COMPILATION_CACHE_DIR") is None
if _OWN_CACHE:
    os.environ["JAX_COMPILATION_CACHE_DIR"] = tempfile.mkdtemp(prefix="softwrist-tests-jax-cache-")
COMPILATION_CACHE_DIR = os.environ["JAX_COMPILATION_CACHE_DIR"]
#: every compiled program is kept (the default keeps those that took over 1 s to compile)
COMPILATION_CACHE_MIN_SECS = "0"
jax.config.update("jax_compilation_cache_dir", COMPILATION_CACHE_DIR)
jax.config.update("jax_persistent_cache_min_compile_time_secs", float(COMPILATION_CACHE_MIN_SECS))


# matplotlib's configuration and font cache likewise in a folder of the session's own (the
# notebooks' kernels and the CLI's subprocesses inherit it), not in ~/.cache/matplotlib: the
# suite writes nothing outside the repo and its temporary folders, and a font cache that another
# (since deleted) environment left there cannot make every figure warn of missing fonts.
_OWN_MPL = os.environ.get("MPLCONFIGDIR") is None
if _OWN_MPL:
    os.environ["MPLCONFIGDIR"] = tempfile.mkdtemp(prefix="softwrist-tests-matplotlib-")


def pytest_unconfigure(config):
    if _OWN_CACHE:
        shutil.rmtree(COMPILATION_CACHE_DIR, ignore_errors=True)
    if _OWN_MPL:
        shutil.rmtree(os.environ["MPLCONFIGDIR"], ignore_errors=True)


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


@pytest.fixture
def compilation_cache_env(monkeypatch):
    """This session's compilation cache for the subprocesses a test starts (the notebooks'
    kernels), through the environment they inherit."""
    monkeypatch.setenv("JAX_COMPILATION_CACHE_DIR", COMPILATION_CACHE_DIR)
    monkeypatch.setenv("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", COMPILATION_CACHE_MIN_SECS)
