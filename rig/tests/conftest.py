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
