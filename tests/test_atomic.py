"""The atomic writer shared by the package's outputs (and its copy in softwrist_rig)."""

import os

import pytest

import softwrist._atomic as pkg_atomic
import softwrist_rig._atomic as rig_atomic


@pytest.mark.parametrize("module", [pkg_atomic, rig_atomic], ids=["softwrist", "softwrist_rig"])
def test_atomic_open(module, tmp_path):
    path = tmp_path / "sub" / "out.json"
    with pytest.raises(OSError):  # no folder, and not asked to make one
        with module.atomic_open(path, "w") as f:
            f.write("old")
    with module.atomic_open(path, "w", make_parents=True) as f:
        f.write("old")
    os.chmod(path, 0o640)
    with pytest.raises(RuntimeError), module.atomic_open(path, "w") as f:
        f.write("partial")
        raise RuntimeError("killed mid-write")
    assert path.read_text() == "old"  # the failed write left the old file, and no temp file
    assert sorted(p.name for p in path.parent.iterdir()) == ["out.json"]
    with module.atomic_open(path) as f:
        f.write(b"new")
    assert path.read_bytes() == b"new"
    assert path.stat().st_mode & 0o777 == 0o640  # permissions of the replaced file are kept
    with pytest.raises(ValueError, match="mode"), module.atomic_open(path, "a"):
        pass
