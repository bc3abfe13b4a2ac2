"""Test configuration of the rig package: numpy, OpenCV and pyserial only, never JAX.

- Markers (declared in rig/pyproject.toml and the root pyproject.toml): ``slow`` (long fuzz
  runs; deselect with ``-m "not slow"``) and ``firmware`` (needs the AVR toolchain and simavr,
  rig/install-system-deps.sh; skipped here, with the reason, when they are absent).
- ``firmware_binaries``: the firmware ELF and the simavr runner, built once per session.
- ``scene_intrinsics``: the default 640x480 camera (``softwrist_rig.scene``) that the
  tracking, runtime and HIL tests share.
"""

from __future__ import annotations

import pytest

from softwrist_rig.emulator import build, missing_tools

_MISSING = missing_tools()


def pytest_collection_modifyitems(config, items):
    if not _MISSING:
        return
    skip = pytest.mark.skip(
        reason="firmware tests need the AVR toolchain and simavr (rig/install-system-deps.sh); "
        "missing: " + "; ".join(_MISSING)
    )
    for item in items:
        if "firmware" in item.keywords:
            item.add_marker(skip)


@pytest.fixture(scope="session")
def firmware_binaries():
    """(firmware ELF, runner binary), built with make once per session."""
    return build()


@pytest.fixture(scope="session")
def scene_intrinsics():
    """(camera matrix (3, 3) px, distortion (5,)) of the default scene camera."""
    from softwrist_rig.scene import DEFAULT_INTRINSICS

    return DEFAULT_INTRINSICS


def _mutations(data: bytes, n: int, seed: int):
    """`n` corrupted copies of `data`: bit flips, byte overwrites, truncations, insertions,
    deletions, duplicated or swapped chunks, and numbers replaced by extreme values (1e400,
    -1, 0, NaN, huge ints) where the file is text."""
    import random

    rng = random.Random(seed)
    extreme = [b"1e400", b"-1e400", b"-1", b"0", b"NaN", b"1e-300", b"99999999999999999999", b"[]",
               b"{}", b'"x"', b"null", b"true"]  # fmt: skip
    numbers = None
    for _ in range(n):
        d = bytearray(data)
        kind = rng.randrange(8)
        if kind == 0:
            for _ in range(rng.randint(1, 4)):
                i = rng.randrange(len(d))
                d[i] ^= 1 << rng.randrange(8)
        elif kind == 1:
            i = rng.randrange(len(d))
            d[i] = rng.randrange(256)
        elif kind == 2:
            del d[rng.randrange(len(d)) :]
        elif kind == 3:
            i = rng.randrange(len(d) + 1)
            d[i:i] = bytes(rng.randrange(256) for _ in range(rng.randint(1, 8)))
        elif kind == 4:
            i = rng.randrange(len(d))
            del d[i : i + rng.randint(1, 16)]
        elif kind == 5:
            i, j = sorted(rng.randrange(len(d)) for _ in range(2))
            d[j:j] = d[i : i + rng.randint(1, 32)]
        else:
            import re

            if numbers is None:
                numbers = [m.span() for m in re.finditer(rb"-?\d+(\.\d+)?([eE][-+]?\d+)?", data)]
            if numbers:
                a, b = numbers[rng.randrange(len(numbers))]
                d = bytearray(data[:a] + rng.choice(extreme) + data[b:])
            else:
                d[rng.randrange(len(d))] = rng.randrange(256)
        yield bytes(d)


@pytest.fixture
def fuzz_loader(tmp_path):
    """``fuzz_loader(load, data, suffix, n, seed)``: write `n` mutations of `data` and call
    `load(path)` on each; returns (accepted, refused) counts and raises on the first exception
    that is not a ``ValueError`` (an escape), naming the mutation."""

    def run(load, data: bytes, suffix: str, n: int = 2000, seed: int = 0):
        path = tmp_path / f"fuzz{suffix}"
        accepted = refused = 0
        for k, m in enumerate(_mutations(data, n, seed)):
            path.write_bytes(m)
            try:
                load(path)
                accepted += 1
            except ValueError:
                refused += 1
            except Exception as e:  # an escape is the failure being tested
                raise AssertionError(
                    f"mutation {k} escaped as {type(e).__name__}: {e}; bytes {m[:120]!r}..."
                ) from e
        return accepted, refused

    return run
