"""The notebooks (jupytext percent scripts) run on a real Jupyter kernel, at the small size, and
write every figure (PNG + CSV) and table (Markdown + CSV) they promise, and nothing else.

Each runs through `softwrist figs --quick --only NAME`: jupytext converts the script, nbclient
executes it cell by cell on ipykernel's `python3` kernel started on this interpreter, with a
`PYTHONPATH` that imports this checkout's `softwrist`.
"""

import csv
import pathlib

import pytest

from softwrist.cli import main
from softwrist.figures import NOTEBOOK_OUTPUTS, output_files

pytest.importorskip("jupytext")
pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")

NOTEBOOK_DIR = pathlib.Path(__file__).parent.parent / "notebooks"
SCRIPTS = sorted(p.stem for p in NOTEBOOK_DIR.glob("[0-9][0-9]_*.py"))


def test_every_notebook_script_is_registered():
    # the registry and the folder agree in both directions (figs runs what is registered)
    mine = [n for n in SCRIPTS if n[:2] in {k[:2] for k in NOTEBOOK_OUTPUTS}]
    assert set(mine) <= set(NOTEBOOK_OUTPUTS), set(mine) - set(NOTEBOOK_OUTPUTS)
    assert set(NOTEBOOK_OUTPUTS) <= set(SCRIPTS), set(NOTEBOOK_OUTPUTS) - set(SCRIPTS)


# the small size on 2 shared cores (2026-12-15): 04_comparison ~45 s (its held-out set reuses
# Table 2's compiled closed loops), 07_rig_hil ~35 s (two 3 s runs of the firmware in simavr).
# 06_identification ~67 s (2026-12-23; 95 s before the fits' Jacobian was materialised by
# forward mode): three least-squares fits of different shapes (one global factor, five
# springs, a HIL log) compile ~10-20 s each. None is slow any more.
SLOW: set[str] = set()
# the notebooks that run the firmware in simavr (skipped where it is absent, as the other
# firmware tests are)
NEEDS_HIL = {"06_identification", "07_rig_hil"}
# The HIL notebooks run from tests/test_notebooks_hil.py: pytest-xdist's `--dist loadfile`
# gives a file to one worker, and the seven notebooks in one file were ~230 s on one worker
# (2026-12-23) while the other had finished.
CASES = [
    pytest.param(n, marks=pytest.mark.slow) if n in SLOW else n
    for n in NOTEBOOK_OUTPUTS
    if n not in NEEDS_HIL
]


@pytest.mark.parametrize("name", CASES)
def test_notebook_writes_what_it_promises(name, tmp_path, capsys, compilation_cache_env):
    check_notebook(name, tmp_path, capsys)


def check_notebook(name, tmp_path, capsys):
    """Run notebook `name` through `softwrist figs --quick --only` and check its files."""
    if name in NEEDS_HIL:
        from softwrist.hil import hil_available

        why = hil_available()
        if why is not None:
            pytest.skip(f"{name} needs the firmware emulator: {why}")
    out = tmp_path / "figs"
    assert main(["figs", "--quick", "--only", name, "--out", str(out)]) == 0
    promised = set(output_files(name))
    written = {p.name for p in out.iterdir() if p.suffix in (".png", ".csv", ".md")}
    assert written == promised, f"unpromised {written - promised}, missing {promised - written}"
    for f in promised:
        path = out / f
        assert path.stat().st_size > 0, f
        if path.suffix == ".png":
            assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
            assert path.stat().st_size > 5_000, f"{f} looks empty"
        if path.suffix == ".csv":
            rows = list(csv.reader(path.open(encoding="utf-8")))
            assert len(rows) >= 2, f"{f} has a header and no data"
            assert all(len(r) == len(rows[0]) for r in rows), f
    if name == "07_rig_hil":  # the pure simulation drawn dotted is in the CSV too
        for stem in ("hil_motions", "hil_disturbance"):
            rows = list(csv.DictReader((out / f"{stem}.csv").open(encoding="utf-8")))
            sim = [r for r in rows if r["simulation_deg"] != ""]
            if any(r["run"] for r in rows):  # a run that did not diverge has its simulation
                assert sim and all(r["simulation_run"] and r["simulation_time_s"] for r in sim)
    if name == "06_identification":  # the identified factors, not only files (quick size)
        glob = list(csv.DictReader((out / "identify_global.csv").open(encoding="utf-8")))
        assert glob and all(abs(float(r["relative_error"])) < 1e-2 for r in glob)
        hil_fits = list(csv.DictReader((out / "identify_hil.csv").open(encoding="utf-8")))
        for r in hil_fits:  # the camera within 2 % (measured 6e-4), the plant's own to 1e-6
            assert abs(float(r["hil_relative_error"])) < 2e-2, r
            assert abs(float(r["hil_truth_estimate"]) / float(r["hil_true"]) - 1) < 1e-6, r
    summary = capsys.readouterr().out
    assert name in summary and str(out) in summary


def test_every_notebook_is_executed_by_one_test():
    # the cases of this file and of tests/test_notebooks_hil.py cover the registry once
    from test_notebooks_hil import CASES as HIL_CASES

    names = [c if isinstance(c, str) else c.values[0] for c in [*CASES, *HIL_CASES]]
    assert sorted(names) == sorted(NOTEBOOK_OUTPUTS)
