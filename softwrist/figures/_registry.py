"""What each notebook promises to write: the one list that the notebooks, their tests and
`softwrist figs` read.

Every figure is a `<stem>.png` with its plotted data in `<stem>.csv`; every table a `<stem>.md`
with `<stem>.csv`. A notebook asks for its paths with [`notebook_outputs`][], so it cannot write
a file that is not listed here.
"""

from __future__ import annotations

import os
from types import MappingProxyType

__all__ = [
    "NOTEBOOK_OUTPUTS",
    "figures_folder",
    "notebook_outputs",
    "output_files",
    "quick_mode",
]

#: notebook name (its file `notebooks/<name>.py`) -> {stem: kind}, kind `"figure"` or `"table"`.
NOTEBOOK_OUTPUTS: MappingProxyType[str, MappingProxyType[str, str]] = MappingProxyType(
    {
        name: MappingProxyType(stems)
        for name, stems in {
            "01_model": {
                "model_beam_checks": "figure",
                "model_motions": "figure",
                "model_output_zeros": "figure",
            },
            "02_pid_dataset_and_lm": {
                "training_regression": "figure",
                "training_state": "figure",
                "table1": "table",
            },
            "03_step_response": {
                "step_response": "figure",
            },
            "04_comparison": {
                "table2": "table",
                "table2_rates": "figure",
                "design_margins": "table",
                "table2_robust": "table",
            },
            "05_sweeps": {"sweep_global": "figure", "sweep_per_spring": "figure"},
            "06_identification": {
                "identify_global": "figure",
                "identify_per_spring": "figure",
                "identify_spectrum": "figure",
                "identify_hil": "figure",
                "identify_hil_fit": "figure",
            },
            "07_rig_hil": {
                "hil_motions": "figure",
                "hil_disturbance": "figure",
                "hil_timing": "figure",
            },
        }.items()
    }
)

_SUFFIXES = {"figure": (".png", ".csv"), "table": (".md", ".csv")}


def _entry(name: str) -> MappingProxyType[str, str]:
    try:
        return NOTEBOOK_OUTPUTS[name]
    except (KeyError, TypeError):
        raise ValueError(
            f"unknown notebook {name!r}; known: {', '.join(NOTEBOOK_OUTPUTS)}"
        ) from None


def output_files(name: str) -> tuple[str, ...]:
    """Every file name notebook `name` writes (PNG + CSV per figure, MD + CSV per table)."""
    return tuple(stem + s for stem, kind in _entry(name).items() for s in _SUFFIXES[kind])


def figures_folder(default: str = "paper_figs") -> str:
    """Where the notebooks write: `$SOFTWRIST_FIGS` if set, else `default`; created if missing."""
    out = os.environ.get("SOFTWRIST_FIGS") or default
    os.makedirs(out, exist_ok=True)
    return out


def quick_mode() -> bool:
    """The notebooks' size switch: `SOFTWRIST_QUICK=1` (small sizes, as the tests run them)."""
    return os.environ.get("SOFTWRIST_QUICK", "") not in ("", "0")


def notebook_outputs(name: str, folder: str | None = None) -> dict[str, str]:
    """`{stem: path without suffix}` for notebook `name`'s promised outputs in `folder`
    (default [`figures_folder`][]); pass the path to `save_figure` / `save_table`."""
    folder = figures_folder() if folder is None else folder
    return {stem: os.path.join(folder, stem) for stem in _entry(name)}
