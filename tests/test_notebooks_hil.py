"""The notebooks that run the firmware in simavr (06, 07), executed and checked as the others
in tests/test_notebooks.py; a file of their own so that pytest-xdist's `--dist loadfile` can
run them beside the other notebooks on the second worker."""

import pytest
from test_notebooks import NEEDS_HIL, SLOW, check_notebook

pytest.importorskip("jupytext")
pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")

CASES = [pytest.param(n, marks=pytest.mark.slow) if n in SLOW else n for n in sorted(NEEDS_HIL)]


@pytest.mark.parametrize("name", CASES)
def test_hil_notebook_writes_what_it_promises(name, tmp_path, capsys, compilation_cache_env):
    check_notebook(name, tmp_path, capsys)
