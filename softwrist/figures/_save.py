"""Writing figures and tables: PNG plus the plotted data as CSV, both atomically.

A figure's CSV is read back from the figure itself ([`figure_data`][]), so it holds exactly
what was drawn: one row per plotted point, in long form, with the panel (axes) it belongs to,
the series (the artist's label) and its `x`, `y` in the axes' own units.
"""

from __future__ import annotations

import csv
import io
import math
import os
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.collections import PathCollection
from matplotlib.container import BarContainer
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from .._atomic import atomic_open

__all__ = ["figure_data", "new_figure", "save_figure", "save_figure_with_data", "save_table"]

CSV_COLUMNS = ("panel", "series", "x", "y")


def new_figure(figsize: tuple[float, float] = (7.0, 4.0)) -> Figure:
    """A matplotlib `Figure` outside pyplot's global state (`figsize` in inches): nothing is
    kept alive or shown behind the caller's back, and it works with any backend."""
    return Figure(figsize=figsize, layout="constrained")


def _panel_name(ax: Axes, index: int) -> str:
    title = ax.get_title() or ax.get_title(loc="left") or ax.get_ylabel()
    return f"{index}: {title}" if title else str(index)


def _series_name(artist, k: int) -> str:
    label = str(artist.get_label() or "")
    return label if label and not label.startswith("_") else f"series {k}"


def _tick_names(ax: Axes) -> dict[float, str]:
    return {
        round(float(t), 9): lab.get_text()
        for t, lab in zip(ax.get_xticks(), ax.get_xticklabels())
        if lab.get_text()
    }


def figure_data(fig: Figure) -> list[tuple[str, str, Any, float]]:
    """The plotted data of `fig` as rows `(panel, series, x, y)`: every line (`Line2D`), every
    scatter (`PathCollection` offsets) and every bar (of a `BarContainer`: `x` is its category's
    tick label, or its centre, `y` its height; a NaN bar is a missing value) of every axes, in
    drawing order. Guide lines drawn with `axhline`/`axvline` are included (a reference value is
    data too)."""
    rows: list[tuple[str, str, Any, float]] = []
    for i, ax in enumerate(fig.axes):
        panel = _panel_name(ax, i)
        k = 0
        for line in ax.get_lines():
            x = np.asarray(line.get_xdata(), dtype=float).reshape(-1)
            y = np.asarray(line.get_ydata(), dtype=float).reshape(-1)
            name = _series_name(line, k)
            rows += [(panel, name, float(a), float(b)) for a, b in zip(x, y)]
            k += 1
        for coll in ax.collections:
            if isinstance(coll, PathCollection):
                xy = np.asarray(coll.get_offsets(), dtype=float).reshape(-1, 2)
                name = _series_name(coll, k)
                rows += [(panel, name, float(a), float(b)) for a, b in xy]
                k += 1
        ticks = _tick_names(ax)
        keys = sorted(ticks)
        half = 0.5 * min(np.diff(keys), default=np.inf)  # a bar belongs to the nearest category
        for cont in ax.containers:
            if not isinstance(cont, BarContainer):
                continue
            name = _series_name(cont, k)
            for p in cont.patches:
                assert isinstance(p, Rectangle)
                centre = p.get_x() + 0.5 * p.get_width()
                tick = min(ticks, key=lambda t: abs(t - centre), default=None)
                close = tick is not None and abs(tick - centre) < half
                rows.append((panel, name, ticks[tick] if close else centre, float(p.get_height())))
            k += 1
    return rows


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return "" if not math.isfinite(v) else repr(v)
    return "" if v is None else str(v)


def _csv_text(header: Sequence[str], rows) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for r in rows:
        w.writerow([_fmt(v) for v in r])
    return buf.getvalue()


def _stem(path: str | os.PathLike[str], suffix: str) -> str:
    path = os.fspath(path)
    root, ext = os.path.splitext(path)
    if ext not in ("", suffix):
        raise ValueError(f"{path!r}: expected a {suffix} file name (or no suffix)")
    return root


def save_figure(fig: Figure, path: str | os.PathLike[str], *, dpi: int = 130) -> tuple[str, str]:
    """Write `fig` as `<stem>.png` and its plotted data ([`figure_data`][]; NaN as an empty
    cell) as `<stem>.csv`, each atomically (temporary file, fsync, `os.replace`). The folder must
    exist. The figure stays open (a notebook may still show it).

    **Arguments:** `fig`; `path` (`<stem>.png` or `<stem>`); `dpi` (dots per inch).

    **Returns:** the two paths written, `(png, csv)`.
    """
    stem = _stem(path, ".png")
    png, csv_path = stem + ".png", stem + ".csv"
    with atomic_open(png) as f:
        fig.savefig(f, format="png", dpi=dpi)
    text = _csv_text(CSV_COLUMNS, figure_data(fig))
    with atomic_open(csv_path, "w") as f:
        f.write(text)
    return png, csv_path


def save_table(
    header: Sequence[str],
    rows: Sequence[Sequence[Any]],
    path: str | os.PathLike[str],
    *,
    title: str = "",
) -> tuple[str, str]:
    """Write a table as `<stem>.md` (a Markdown table, under `title` if given) and `<stem>.csv`,
    each atomically. Cells are written as given (`None` and non-finite floats as empty in the
    CSV, `-` in the Markdown).

    **Returns:** the two paths written, `(md, csv)`.
    """
    stem = _stem(path, ".md")
    md, csv_path = stem + ".md", stem + ".csv"
    with atomic_open(csv_path, "w") as f:
        f.write(_csv_text(header, rows))
    with atomic_open(md, "w") as f:
        f.write(markdown_table(header, rows, title=title) + "\n")
    return md, csv_path


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[Any]], *, title: str = "") -> str:
    """The Markdown text of a table (what [`save_table`][] writes as `.md`)."""

    def cell(v: Any) -> str:
        if isinstance(v, float):
            return "-" if not math.isfinite(v) else f"{v:.4g}"
        return "-" if v is None else str(v)

    lines = [f"### {title}", ""] if title else []
    lines.append("| " + " | ".join(map(str, header)) + " |")
    lines.append("|" + "---|" * len(header))
    lines += ["| " + " | ".join(cell(v) for v in r) + " |" for r in rows]
    return "\n".join(lines)


# ------------------------------------------------------------------------------------------
# explicit data columns (notebooks 05-07): the caller names the columns instead of the figure's
# artists being read back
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
