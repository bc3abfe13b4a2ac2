"""`softwrist figs [--quick] [--only NAME[,NAME...]] [--out DIR]`: execute the notebooks
(`notebooks/NN_name.py`, jupytext percent scripts) on a real Jupyter kernel, each writing the
figures and tables it promises (`softwrist.figures.NOTEBOOK_OUTPUTS`) into `--out` (default
`paper_figs/`), at full size or with `--quick` at the small size the tests use.

The notebooks live in the source checkout, beside the `softwrist` package; an installed
(non-editable) softwrist has none and the command says so. The kernel is the `python3` kernel
of ipykernel on this interpreter, with `SOFTWRIST_FIGS`, `SOFTWRIST_QUICK` and a `PYTHONPATH`
that imports the same `softwrist` (and `softwrist_rig`) as this process; its working folder is
`--out`. Needs jupytext, nbclient and ipykernel (`pip install -e ".[test]"`).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

from ._common import CLIError, writable_folder

__all__ = ["execute_notebook", "notebook_folder", "register", "run"]


def register(sub) -> argparse.ArgumentParser:
    p = sub.add_parser("figs", help="execute the notebooks: the paper's figures and tables")
    p.add_argument("--quick", action="store_true", help="small sizes (as the tests run them)")
    p.add_argument(
        "--only", metavar="NAME[,NAME...]", help="only these notebooks (e.g. 01_model; default all)"
    )
    p.add_argument(
        "--out", default="paper_figs", help="folder for the figures and tables (default paper_figs)"
    )
    p.set_defaults(func=run)
    return p


def notebook_folder() -> Path:
    """The `notebooks/` folder of the checkout this `softwrist` was imported from
    (`CLIError` if there is none: softwrist was installed without its sources)."""
    import softwrist

    root = Path(softwrist.__file__).resolve().parent.parent
    folder = root / "notebooks"
    if not folder.is_dir():
        raise CLIError(
            f"no notebooks/ folder next to the softwrist package ({root}): `softwrist figs` runs "
            "the notebooks of a source checkout (git clone the repository, then "
            "`pip install -e .` and run it there)",
            code=1,
        )
    return folder


def _selected(only: str | None) -> list[str]:
    from ..figures import NOTEBOOK_OUTPUTS

    known = list(NOTEBOOK_OUTPUTS)
    if only is None:
        return known
    names = [n.strip() for n in only.split(",") if n.strip()]
    bad = [n for n in names if n not in known]
    if bad or not names:
        raise CLIError(
            f"--only: unknown notebook {', '.join(bad) or repr(only)}; known: {', '.join(known)}"
        )
    return list(dict.fromkeys(names))


def _kernel_env(out: str, quick: bool) -> dict[str, str]:
    import importlib.util

    import softwrist

    paths = [str(Path(softwrist.__file__).resolve().parent.parent)]
    spec = importlib.util.find_spec("softwrist_rig")
    if spec is not None and spec.origin:
        paths.append(str(Path(spec.origin).resolve().parent.parent))
    old = os.environ.get("PYTHONPATH")
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([*dict.fromkeys(paths), *([old] if old else [])])
    env["SOFTWRIST_FIGS"] = out
    env["SOFTWRIST_QUICK"] = "1" if quick else "0"
    env["MPLBACKEND"] = "Agg"
    return env


def _imports():
    try:
        import jupytext
        import nbclient
        from nbclient.exceptions import CellExecutionError
    except ImportError as err:
        raise CLIError(
            f"softwrist figs needs jupytext, nbclient and ipykernel ({err}); install them with "
            '`pip install -e ".[test]"`',
            code=1,
        ) from None
    return jupytext, nbclient, CellExecutionError


def execute_notebook(
    path: str | os.PathLike[str], out: str, *, quick: bool, progress: bool = True,
    timeout: float = 1800.0,
) -> float:  # fmt: skip
    """Convert the jupytext script `path` and run it cell by cell on a fresh `python3` kernel
    (module docstring), with a tqdm bar over its code cells on stderr if `progress`.

    **Arguments:** `path`; `out` (the figures folder, absolute); `quick` (small sizes);
    `progress`; `timeout` (s per cell).

    **Returns:** the wall time (s). **Raises** `CLIError` (code 1) naming the cell and the
    error if a cell fails.
    """
    from tqdm import tqdm

    jupytext, nbclient, cell_error = _imports()
    nb = jupytext.read(os.fspath(path))
    name = Path(path).stem
    cells = [(i, c) for i, c in enumerate(nb.cells) if c.cell_type == "code"]
    client = nbclient.NotebookClient(
        nb, kernel_name="python3", timeout=int(timeout), resources={"metadata": {"path": out}}
    )
    t0 = time.perf_counter()
    bar = tqdm(total=len(cells), desc=name, unit="cell", disable=not progress, file=sys.stderr)
    try:
        # the kernel's own stderr (its start-up notes) is dropped: cell output, errors
        # included, comes back through the messages
        with client.setup_kernel(env=_kernel_env(out, quick), cwd=out, stderr=subprocess.DEVNULL):
            for i, cell in cells:
                try:
                    client.execute_cell(cell, i)
                except cell_error as err:
                    first = next((ln for ln in cell.source.splitlines() if ln.strip()), "")
                    ename = getattr(err, "ename", type(err).__name__)
                    evalue = str(getattr(err, "evalue", "")).splitlines()[:1]
                    raise CLIError(
                        f"notebook {name}: cell {i} ({first.strip()[:60]!r}) failed: {ename}: "
                        f"{evalue[0] if evalue else ''}",
                        code=1,
                    ) from err
                bar.update(1)
    finally:
        bar.close()
    return time.perf_counter() - t0


def run(args: argparse.Namespace) -> int:
    from ..figures import output_files

    names = _selected(args.only)
    folder = notebook_folder()
    missing = [n for n in names if not (folder / f"{n}.py").is_file()]
    if missing:
        raise CLIError(f"notebook file(s) missing in {folder}: {', '.join(missing)}", code=1)
    writable_folder(args.out, "--out")
    _imports()
    out = os.path.abspath(args.out)
    os.makedirs(out, exist_ok=True)
    rows = []
    for name in names:
        seconds = execute_notebook(folder / f"{name}.py", out, quick=args.quick)
        files = output_files(name)
        absent = [f for f in files if not os.path.isfile(os.path.join(out, f))]
        if absent:
            raise CLIError(f"notebook {name} did not write {', '.join(absent)}", code=1)
        rows.append((name, seconds, files))
    print(f"{'notebook':24s} {'time (s)':>9s}  files")
    for name, seconds, files in rows:
        print(f"{name:24s} {seconds:9.1f}  {len(files)}")
    print(f"written to {out}/:")
    for _, _, files in rows:
        for f in files:
            print(f"  {f}")
    return 0
