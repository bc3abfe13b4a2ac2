"""Figures of the supervised training (the paper's Fig. 4): regression of outputs against
targets (4a) and the per-epoch training state, gradient, μ and validation checks (4b)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from ..training._history import AdamHistory, LMHistory
from ._save import new_figure

__all__ = [
    "PAPER_TABLE1",
    "regression_figure",
    "table1_rows",
    "training_figure",
    "training_state_figure",
]

#: the seed paper's Table 1 (on its own model and data), as printed.
PAPER_TABLE1 = {
    "hidden layers": "3", "gradient": "2.68e-12", "mu": "1e-9", "learning rate": "0.0001",
    "accuracy (R all)": "0.98", "training loss": "0.15", "validation loss": "0.13",
}  # fmt: skip

History = LMHistory | AdamHistory
SUBSETS = ("Training", "Validation", "Test", "All")
_COLOURS = ("tab:blue", "tab:green", "tab:red", "black")


def _r_values(h: History) -> tuple[float, float, float, float]:
    return (h.r_train, h.r_val, h.r_test, h.r_all)


def _draw_regression(ax: Axes, h: History, k: int, prefix: str = "") -> None:
    m = np.ones_like(h.subset, dtype=bool) if k == 3 else h.subset == k
    t, o = np.asarray(h.targets)[m].reshape(-1), np.asarray(h.outputs)[m].reshape(-1)
    ax.scatter(t, o, s=4, alpha=0.4, color=_COLOURS[k], label="data")
    if t.size > 1 and np.ptp(t) > 0:
        slope, icpt = np.polyfit(t, o, 1)
        lims = np.array([t.min(), t.max()])
        ax.plot(lims, slope * lims + icpt, color=_COLOURS[k], lw=1.5,
                label=f"fit: {slope:.2f}·T + {icpt:.2g}")  # fmt: skip
        ax.plot(lims, lims, "k:", lw=1, label="Y = T")
    ax.set_title(f"{prefix}{SUBSETS[k]}: R = {_r_values(h)[k]:.4f}", fontsize=9)
    ax.set_xlabel("target (u / I_lim)", fontsize=8)
    ax.set_ylabel("output (u / I_lim)", fontsize=8)
    ax.legend(fontsize=6, loc="upper left")


def _state_panels(h: History) -> list[tuple[str, np.ndarray, bool]]:
    panels = [("gradient", np.asarray(h.grad_norm), True)]
    if isinstance(h, LMHistory):
        panels.append(("mu", np.asarray(h.mu), True))
    panels.append(("val fail", np.asarray(h.val_fail), False))
    return panels


def _draw_state(ax: Axes, label: str, values: np.ndarray, log: bool, prefix: str = "") -> None:
    epochs = np.arange(values.size)
    ax.plot(epochs, values, marker="." if values.size < 60 else None, label=label)
    if log:
        ax.set_yscale("log")
    ax.set_ylabel(label, fontsize=8)
    ax.set_title(f"{prefix}{label} = {values[-1]:.3g} at epoch {epochs[-1]}", fontsize=9)


def _draw_mse(ax: Axes, h: History, prefix: str = "") -> None:
    epochs = np.arange(len(h.train_mse))
    for name, v, c in (("train", h.train_mse, "tab:blue"), ("validation", h.val_mse, "tab:green"),
                       ("test", h.test_mse, "tab:red")):  # fmt: skip
        ax.semilogy(epochs, np.asarray(v), color=c, label=name)
    ax.axvline(h.best_epoch, color="k", ls=":", lw=1, label=f"best ({h.best_epoch})")
    ax.set_xlabel("epoch")
    ax.set_ylabel("MSE ((u / I_lim)^2)", fontsize=8)
    ax.set_title(f"{prefix}performance, stop = {h.stop_reason}", fontsize=9)
    ax.legend(fontsize=7)


def regression_figure(histories: Mapping[str, History]) -> Figure:
    """Fig. 4a: outputs against targets for the training, validation, test and all samples,
    with the least-squares line and R in each title; one row per history (e.g. per feature
    set: `{"error": h1, "pid": h2}`)."""
    fig = new_figure((13.0, 3.2 * len(histories)))
    axes = np.asarray(fig.subplots(len(histories), 4, squeeze=False))
    for row, (name, h) in enumerate(histories.items()):
        for k in range(4):
            _draw_regression(axes[row, k], h, k, prefix=f"{name} / ")
    return fig


def training_state_figure(histories: Mapping[str, History]) -> Figure:
    """Fig. 4b: per epoch the gradient norm (log), μ (log, LM only), the validation-failure
    count and the train/validation/test MSE; one column per history."""
    n_rows = max(len(_state_panels(h)) for h in histories.values()) + 1
    fig = new_figure((6.0 * len(histories), 2.2 * n_rows))
    axes = np.asarray(fig.subplots(n_rows, len(histories), squeeze=False))
    for col, (name, h) in enumerate(histories.items()):
        panels = _state_panels(h)
        for i, (label, values, log) in enumerate(panels):
            _draw_state(axes[i, col], label, values, log, prefix=f"{name}: ")
        for i in range(len(panels), n_rows - 1):
            axes[i, col].set_visible(False)
        _draw_mse(axes[-1, col], h, prefix=f"{name}: ")
    return fig


def training_figure(history: History) -> Figure:
    """One history's Fig. 4 in one figure: the four regression panels (left) and the training
    state per epoch (right); what `softwrist.training.plot_training` saves."""
    fig = Figure(figsize=(13.0, 7.0))
    grid = fig.add_gridspec(4, 4, wspace=0.45, hspace=0.8)
    for k in range(4):
        _draw_regression(fig.add_subplot(grid[2 * (k // 2) : 2 * (k // 2) + 2, k % 2]), history, k)
    panels = _state_panels(history)
    for i, (label, values, log) in enumerate(panels):
        _draw_state(fig.add_subplot(grid[i, 2:]), label, values, log)
    _draw_mse(fig.add_subplot(grid[len(panels) :, 2:]), history)
    kind = "Levenberg–Marquardt" if isinstance(history, LMHistory) else "Adam"
    fig.suptitle(f"{kind}: stop = {history.stop_reason}")
    return fig


def table1_rows(
    histories: Mapping[str, History], networks: Mapping[str, Any]
) -> tuple[list[str], list[list[str]]]:
    """Table 1: the paper's column beside ours, one column per history.

    **Arguments:** `histories`: feature set -> its LM history; `networks`: feature set -> the
    fitted `NeuroController` (for its layer sizes).

    Ours: the final gradient norm and μ, R on all samples as "accuracy", the losses as the MSE
    of the best-validation network (units `(u / current_limit)²`); LM has no learning rate.
    **Returns** `(header, rows)` for `save_table`.
    """

    def ours(h: History, c: Any) -> dict[str, str]:
        best = h.best_epoch
        mu = f"{float(h.mu[-1]):.3g}" if isinstance(h, LMHistory) else "n/a (Adam)"
        return {
            "hidden layers": str(len(c.mlp.layers) - 1),
            "hidden sizes": "-".join(str(lin.out_features) for lin in c.mlp.layers[:-1]),
            "gradient": f"{float(h.grad_norm[-1]):.3g}",
            "mu": mu,
            "learning rate": "n/a (LM)" if isinstance(h, LMHistory) else "see Adam",
            "accuracy (R all)": f"{h.r_all:.4f}",
            "training loss": f"{float(h.train_mse[best]):.3g}",
            "validation loss": f"{float(h.val_mse[best]):.3g}",
            "epochs": str(h.n_epochs),
            "stop": str(h.stop_reason),
        }

    cols = {f: ours(h, networks[f]) for f, h in histories.items()}
    keys = list(dict.fromkeys([*PAPER_TABLE1, *(k for c in cols.values() for k in c)]))
    header = ["parameter", "paper", *(f"ours: {f}" for f in cols)]
    rows = [[k, PAPER_TABLE1.get(k, "-"), *(c.get(k, "-") for c in cols.values())] for k in keys]
    return header, rows
