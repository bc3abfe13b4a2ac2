"""Notebooks 05-07 (jupytext percent scripts) execute on a real Jupyter kernel at their small size
and write every file their `OUTPUTS` promise (non-empty).

Each notebook is converted with jupytext and run by nbclient with `SOFTWRIST_FIGS` pointing at a
temporary folder and `SOFTWRIST_QUICK=1`; the kernel inherits this process's environment (so it
imports the same `softwrist`). The HIL notebooks (06, 07) need simavr and avr-gcc and are skipped,
with the reason, only where those are missing.
"""

from __future__ import annotations

import ast
import os
import pathlib

import pytest

jupytext = pytest.importorskip("jupytext")
nbclient = pytest.importorskip("nbclient")

NOTEBOOKS = pathlib.Path(__file__).resolve().parent.parent / "notebooks"
NAMES = ["05_sweeps", "06_identification", "07_rig_hil"]
NEEDS_HIL = {"06_identification", "07_rig_hil"}
# seconds per notebook on a loaded 2-core CPU (measured: dominated by compilation, see the report)
TIMEOUT_S = 900


def promised_outputs(path: pathlib.Path) -> list[str]:
    """The notebook's module-level `OUTPUTS = [...]` (a literal list of file names)."""
    for node in ast.parse(path.read_text()).body:
        if isinstance(node, ast.Assign) and any(
            isinstance(t, ast.Name) and t.id == "OUTPUTS" for t in node.targets
        ):
            names = ast.literal_eval(node.value)
            assert isinstance(names, list) and names and all(isinstance(n, str) for n in names)
            return names
    raise AssertionError(f"{path.name}: no module-level OUTPUTS = [...]")


@pytest.mark.parametrize("name", NAMES)
def test_outputs_are_declared(name):
    names = promised_outputs(NOTEBOOKS / f"{name}.py")
    assert len(set(names)) == len(names)
    assert all(n.endswith((".png", ".csv")) for n in names)
    # every figure comes with its plotted data
    assert {n[:-4] for n in names if n.endswith(".png")} == {
        n[:-4] for n in names if n.endswith(".csv")
    }


@pytest.mark.slow
@pytest.mark.parametrize("name", NAMES)
def test_notebook_executes_and_writes_its_outputs(name, tmp_path, monkeypatch):
    if name in NEEDS_HIL:
        from softwrist.hil import hil_available

        why = hil_available()
        if why is not None:
            pytest.skip(f"{name} needs the firmware emulator: {why}")
    path = NOTEBOOKS / f"{name}.py"
    monkeypatch.setenv("SOFTWRIST_FIGS", str(tmp_path))
    monkeypatch.setenv("SOFTWRIST_QUICK", "1")
    monkeypatch.setenv("MPLBACKEND", "Agg")
    nb = jupytext.read(path)
    client = nbclient.NotebookClient(
        nb,
        timeout=TIMEOUT_S,
        kernel_name="python3",
        resources={"metadata": {"path": str(tmp_path)}},
    )
    client.execute()
    for out in promised_outputs(path):
        p = tmp_path / out
        assert p.is_file(), f"{name} did not write {out}"
        assert os.path.getsize(p) > 0, f"{name} wrote an empty {out}"
    printed = "".join(
        o.get("text", "") for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
    )
    assert f"notebook {name[:2]} (quick)" in printed  # it ran to its last cell
