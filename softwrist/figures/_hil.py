"""Figures of hardware-in-the-loop runs (`softwrist rig sim`): each motion's response against its
reference with its error, and the loop-timing histograms.

The functions take plain arrays (angles in deg, times in s) and return a matplotlib `Figure`;
they write nothing.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

__all__ = ["hil_motions_figure", "loop_timing_figure"]


def hil_motions_figure(runs: Sequence[Mapping], *, columns: int = 4, title: str = ""):
    """Each run's bending angle in its motion's plane against the reference, and its error.

    **Arguments:**

    - `runs`: one mapping per run with `label` (str), `time` (T,) s, `reference` (T,) deg,
      `camera` (T,) deg (the tracked marker's angle, NaN where lost), `plant` (T,) deg (the
      emulated wrist's own angle); optional `push` (T,) bool (a disturbance acts), `note`
      (str, e.g. why a run stopped) and `simulation_time` (S,) s with `simulation` (S,) deg (the
      same controller in the pure simulation, drawn dotted). A run without samples (e.g. one that diverged and left no
      record) is drawn as an empty panel carrying its note.
    - `columns`: runs per figure row.
    - `title`: figure title.

    **Returns** a `Figure`: per run a response panel (reference, camera, plant) above an error
    panel (reference - camera, deg), the disturbance window shaded, the error RMS in the legend.
    """
    import matplotlib.pyplot as plt

    n = max(len(runs), 1)
    cols = min(columns, n)
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(
        2 * rows, cols, figsize=(3.6 * cols, 4.4 * rows), squeeze=False,
        gridspec_kw={"height_ratios": [2, 1] * rows},
    )  # fmt: skip
    for i in range(rows * cols):
        ax, axe = axes[2 * (i // cols), i % cols], axes[2 * (i // cols) + 1, i % cols]
        if i >= len(runs):
            ax.set_visible(False)
            axe.set_visible(False)
            continue
        run = runs[i]
        t = np.asarray(run.get("time", []), float)
        ax.set_title(run["label"], fontsize=9)
        if t.size == 0:
            ax.text(0.5, 0.5, run.get("note", "no record"), ha="center", va="center",
                    transform=ax.transAxes, fontsize=8, wrap=True)  # fmt: skip
            axe.set_visible(False)
            continue
        ref = np.asarray(run["reference"], float)
        cam = np.asarray(run["camera"], float)
        err = ref - cam
        push = np.asarray(run.get("push", np.zeros(t.size, bool)), bool)
        for a in (ax, axe):
            if np.any(push):
                a.fill_between(t, 0, 1, where=push, color="C3", alpha=0.15, lw=0,
                               transform=a.get_xaxis_transform(), label="push" if a is ax else None)  # fmt: skip
            a.grid(alpha=0.3)
        ax.plot(t, ref, "k--", lw=1, label="reference")
        ax.plot(t, cam, "-", color="C0", lw=1.2, label="camera")
        ax.plot(
            t, np.asarray(run["plant"], float), "-", color="C1", lw=0.8, alpha=0.8, label="plant"
        )
        if "simulation" in run:
            ax.plot(np.asarray(run["simulation_time"], float), np.asarray(run["simulation"], float),
                    ":", color="0.3", lw=1.2, label="pure simulation")  # fmt: skip
        rms = float(np.sqrt(np.nanmean(err**2))) if np.any(np.isfinite(err)) else math.nan
        axe.plot(t, err, "-", color="C2", lw=1, label=f"error, RMS {rms:.2g} deg")
        axe.axhline(0, color="k", lw=0.5)
        if "note" in run:
            ax.text(0.02, 0.02, run["note"], transform=ax.transAxes, fontsize=7, va="bottom")
        ax.legend(fontsize=6, loc="best")
        axe.legend(fontsize=6, loc="best")
        if i % cols == 0:
            ax.set_ylabel("angle (deg)")
            axe.set_ylabel("error (deg)")
        axe.set_xlabel("time (s)")
    fig.suptitle(title or "hardware in the loop: responses and errors")
    fig.tight_layout()
    return fig


def loop_timing_figure(
    intervals: Mapping[str, Sequence[float] | np.ndarray],
    *,
    period_s: float,
    title: str = "",
):
    """Histograms of loop-timing series (s), one panel each, with the nominal period.

    **Arguments:** `intervals` `{label: values (s)}` (e.g. the controller's tick interval, the
    firmware clock between status reads, the host's work per tick); NaNs are dropped;
    `period_s` the nominal control period (s). **Returns** a `Figure` whose panel titles give
    each series' median, 99th percentile and the fraction above the period (in ms)."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(intervals), figsize=(4.2 * len(intervals), 3.4), squeeze=False)
    for ax, (label, v) in zip(axes[0], intervals.items()):
        v = np.asarray(v, float)
        v = v[np.isfinite(v)]
        ax.axvline(
            1e3 * period_s, color="k", ls="--", lw=0.8, label=f"period {1e3 * period_s:g} ms"
        )
        if v.size:
            ax.hist(1e3 * v, bins=40, color="C0", alpha=0.8)
            late = float(np.mean(v > period_s * (1 + 1e-9)))
            ax.set_title(f"{label}\nmedian {1e3 * np.median(v):.1f} ms, p99 "
                         f"{1e3 * np.percentile(v, 99):.1f} ms, {late:.0%} above the period",
                         fontsize=8)  # fmt: skip
        else:
            ax.set_title(f"{label}: no samples", fontsize=8)
        ax.set_xlabel("ms")
        ax.set_ylabel("ticks")
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    fig.suptitle(title or "loop timing")
    fig.tight_layout()
    return fig
