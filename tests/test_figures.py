"""`softwrist.figures`: the PNG + CSV writer reads back exactly what was plotted, tables go to
Markdown + CSV, the notebook registry names every file once; all without JAX work."""

import csv
import os

import numpy as np
import pytest

import softwrist as sw
from softwrist.figures import (
    NOTEBOOK_OUTPUTS,
    figure_data,
    new_figure,
    notebook_outputs,
    output_files,
    save_figure,
    save_table,
)


def _read(path):
    with open(path, encoding="utf-8", newline="") as f:
        return list(csv.reader(f))


def test_save_figure_writes_png_and_the_plotted_data(tmp_path):
    fig = new_figure()
    ax1, ax2 = fig.subplots(1, 2)
    x = np.linspace(0.0, 1.0, 7)
    ax1.plot(x, x**2, label="square")
    ax1.set_title("left")
    ax2.scatter([1.0, 2.0], [3.0, np.nan], label="points")
    ax2.bar([0, 1], [5.0, 6.0], label="bars")
    ax2.set_xticks([0, 1], ["a", "b"])
    png, csv_path = save_figure(fig, tmp_path / "demo.png")
    assert png == os.fspath(tmp_path / "demo.png") and csv_path == os.fspath(tmp_path / "demo.csv")
    assert (tmp_path / "demo.png").read_bytes()[:4] == b"\x89PNG"
    assert sorted(os.listdir(tmp_path)) == ["demo.csv", "demo.png"]  # no temporary left
    rows = _read(csv_path)
    assert rows[0] == ["panel", "series", "x", "y"]
    square = [r for r in rows[1:] if r[1] == "square"]
    assert [float(r[2]) for r in square] == pytest.approx(x)
    assert [float(r[3]) for r in square] == pytest.approx(x**2)
    assert {r[0] for r in square} == {"0: left"}
    points = [r for r in rows[1:] if r[1] == "points"]
    assert points[1][3] == ""  # NaN is an empty cell, not a number
    bars = [(r[2], float(r[3])) for r in rows[1:] if r[1] == "bars"]
    assert bars == [("a", 5.0), ("b", 6.0)]
    assert len(figure_data(fig)) == len(rows) - 1


def test_save_figure_refuses_another_suffix_and_keeps_the_old_files(tmp_path):
    fig = new_figure()
    fig.subplots().plot([0, 1], [0, 1])
    with pytest.raises(ValueError, match=r"\.png"):
        save_figure(fig, tmp_path / "demo.pdf")
    save_figure(fig, tmp_path / "demo")  # a bare stem is fine
    assert sorted(os.listdir(tmp_path)) == ["demo.csv", "demo.png"]


def test_save_table_markdown_and_csv(tmp_path):
    md, csv_path = save_table(["name", "value"], [["a", 1.5], ["b", None], ["c", float("nan")]],
                              tmp_path / "t", title="demo")  # fmt: skip
    with open(md, encoding="utf-8") as f:
        text = f.read()
    assert text.startswith("### demo") and "| a | 1.5 |" in text and "| b | - |" in text
    assert _read(csv_path) == [["name", "value"], ["a", "1.5"], ["b", ""], ["c", ""]]


def test_registry_names_each_file_once(tmp_path, monkeypatch):
    every = [f for name in NOTEBOOK_OUTPUTS for f in output_files(name)]
    assert len(every) == len(set(every))
    assert all(f.endswith((".png", ".csv", ".md")) for f in every)
    monkeypatch.setenv("SOFTWRIST_FIGS", str(tmp_path / "figs"))
    paths = notebook_outputs("01_model")
    assert set(paths) == set(NOTEBOOK_OUTPUTS["01_model"])
    assert all(os.path.dirname(p) == str(tmp_path / "figs") for p in paths.values())
    assert (tmp_path / "figs").is_dir()
    with pytest.raises(ValueError, match="01_model"):
        output_files("no_such_notebook")


def test_quick_mode_switch(monkeypatch):
    monkeypatch.delenv("SOFTWRIST_QUICK", raising=False)
    assert not sw.figures.quick_mode()
    monkeypatch.setenv("SOFTWRIST_QUICK", "0")
    assert not sw.figures.quick_mode()
    monkeypatch.setenv("SOFTWRIST_QUICK", "1")
    assert sw.figures.quick_mode()
