"""The training figure (Fig. 4: regression and per-epoch gradient, mu, validation checks)."""

from __future__ import annotations

import os

import numpy as np

from .._atomic import atomic_open
from ._history import AdamHistory, LMHistory


def plot_training(history: LMHistory | AdamHistory, path: str | os.PathLike) -> None:
    """Fig. 4-like training figure, saved atomically (temporary file, then `os.replace`).

    (a) Regression of outputs against targets for training, validation, test and all data, with
    the least-squares fit line and `R` in each title. (b) Training state per epoch: gradient norm
    (log), μ (log, LM only), validation checks, and the train/validation/test MSE (log).

    **Arguments:**

    - `history`: an `LMHistory` or `AdamHistory`.
    - `path`: output file; the format follows its suffix (e.g. `.png`, `.pdf`).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = os.fspath(path)
    fig = plt.figure(figsize=(13, 7))
    grid = fig.add_gridspec(4, 4, wspace=0.45, hspace=0.7)
    names = ["Training", "Validation", "Test", "All"]
    rs = [history.r_train, history.r_val, history.r_test, history.r_all]
    colours = ["tab:blue", "tab:green", "tab:red", "black"]
    for k in range(4):
        ax = fig.add_subplot(grid[2 * (k // 2) : 2 * (k // 2) + 2, k % 2])
        m = np.ones_like(history.subset, dtype=bool) if k == 3 else history.subset == k
        t, o = history.targets[m].reshape(-1), history.outputs[m].reshape(-1)
        ax.scatter(t, o, s=4, alpha=0.4, color=colours[k], label="data")
        if t.size > 1 and np.ptp(t) > 0:
            slope, icpt = np.polyfit(t, o, 1)
            lims = np.array([t.min(), t.max()])
            ax.plot(lims, slope * lims + icpt, color=colours[k], lw=1.5,
                    label=f"fit: {slope:.2f}·T + {icpt:.2g}")  # fmt: skip
            ax.plot(lims, lims, "k:", lw=1, label="Y = T")
        ax.set_title(f"{names[k]}: R = {rs[k]:.4f}", fontsize=10)
        ax.set_xlabel("target")
        ax.set_ylabel("output")
        ax.legend(fontsize=6, loc="upper left")
    epochs = np.arange(len(history.train_mse))
    is_lm = isinstance(history, LMHistory)
    panels = [("gradient", history.grad_norm, True)]
    if is_lm:
        panels.append(("mu", history.mu, True))
    panels.append(("val fail", history.val_fail, False))
    for i, (label, values, log) in enumerate(panels):
        ax = fig.add_subplot(grid[i, 2:])
        ax.plot(epochs, values, marker="." if len(epochs) < 60 else None)
        if log:
            ax.set_yscale("log")
        ax.set_ylabel(label)
        last = values[-1]
        ax.set_title(f"{label} = {last:.3g} at epoch {epochs[-1]}", fontsize=9)
    ax = fig.add_subplot(grid[len(panels) :, 2:])
    for name, v, c in (("train", history.train_mse, "tab:blue"),
                       ("validation", history.val_mse, "tab:green"),
                       ("test", history.test_mse, "tab:red")):  # fmt: skip
        ax.semilogy(epochs, v, color=c, label=name)
    ax.axvline(history.best_epoch, color="k", ls=":", lw=1, label=f"best ({history.best_epoch})")
    ax.set_xlabel("epoch")
    ax.set_ylabel("MSE")
    ax.legend(fontsize=7)
    fig.suptitle(f"{'Levenberg–Marquardt' if is_lm else 'Adam'}: stop = {history.stop_reason}")
    suffix = os.path.splitext(os.fspath(path))[1] or ".png"
    try:
        with atomic_open(path) as fh:
            fig.savefig(fh, format=suffix.lstrip("."), dpi=120)
    finally:
        plt.close(fig)
