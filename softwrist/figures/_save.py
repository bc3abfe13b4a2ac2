"""Writing a figure together with the numbers it plots.

[`save_figure_with_data`][] writes `STEM.png` (the figure) and `STEM.csv` (its plotted data, one
column per key, so a reader can re-plot or check a figure without re-running the notebook), both
atomically (`softwrist._atomic.atomic_open`: a reader sees the old file or the new one, never a
partial one).
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Mapping, Sequence

import numpy as np

from .._atomic import atomic_open

__all__ = ["save_figure_with_data"]


def _cell(value) -> str:
    """One CSV cell: numbers with full precision, missing values (None, NaN) as an empty cell."""
    if value is None:
        return ""
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        return "" if not math.isfinite(float(value)) else repr(float(value))
    return str(value)


def _columns(data: Mapping[str, Sequence | np.ndarray]) -> tuple[list[str], list[list[str]]]:
    names, cols = [], []
    for name, values in data.items():
        a = np.atleast_1d(np.asarray(values))
        if a.ndim == 1:
            names.append(name)
            cols.append([_cell(v) for v in a.tolist()])
        elif a.ndim == 2:  # a (T, k) array becomes columns name_0 ... name_{k-1}
            for j in range(int(np.shape(a)[-1])):
                names.append(f"{name}_{j}")
                cols.append([_cell(v) for v in a[:, j].tolist()])
        else:
            raise ValueError(f"{name}: plotted data must be 1-D or 2-D, got shape {a.shape}")
    return names, cols


def save_figure_with_data(
    fig,
    data: Mapping[str, Sequence | np.ndarray],
    path_stem: str | os.PathLike,
    *,
    dpi: int = 130,
) -> list[str]:
    """Write `fig` to `path_stem + ".png"` and `data` to `path_stem + ".csv"`, atomically.

    **Arguments:**

    - `fig`: a matplotlib `Figure` (closed after saving).
    - `data`: the plotted numbers, `{column name: values}`; 1-D sequences become one column, a
      `(T, k)` array becomes `name_0 ... name_{k-1}`; columns of different lengths are padded
      with empty cells; `None` and NaN are written as empty cells (missing, not a number).
      Put the unit in the column name (`settling_time_s`, `angle_deg`).
    - `path_stem`: the path without extension; missing folders are created.
    - `dpi`: PNG resolution.

    **Returns** the two paths written, `[png, csv]`.
    """
    import matplotlib.pyplot as plt

    stem = os.fspath(path_stem)
    names, cols = _columns(data)
    if not names:
        raise ValueError("data: give at least one plotted column")
    rows = max(len(c) for c in cols)
    png, csv_path = stem + ".png", stem + ".csv"
    with atomic_open(png, "wb", make_parents=True) as f:
        fig.savefig(f, format="png", dpi=dpi, bbox_inches="tight")
    plt.close(fig)
    with atomic_open(csv_path, "w", make_parents=True) as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(names)
        for i in range(rows):
            w.writerow([c[i] if i < len(c) else "" for c in cols])
    return [png, csv_path]
