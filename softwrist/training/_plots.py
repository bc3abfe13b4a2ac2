"""The training figure (Fig. 4: regression and per-epoch gradient, mu, validation checks), drawn
by `softwrist.figures.training_figure` (the one drawing code path)."""

from __future__ import annotations

import os

from ._history import AdamHistory, LMHistory


def plot_training(history: LMHistory | AdamHistory, path: str | os.PathLike) -> None:
    """Save `softwrist.figures.training_figure(history)` atomically.

    (a) Regression of outputs against targets for training, validation, test and all data, with
    the least-squares fit line and `R` in each title. (b) Training state per epoch: gradient norm
    (log), μ (log, LM only), validation checks, and the train/validation/test MSE (log).

    **Arguments:**

    - `history`: an `LMHistory` or `AdamHistory`.
    - `path`: output file; the format follows its suffix (e.g. `.png`, `.pdf`). Only that file
      is written (`softwrist.figures.save_figure` adds the plotted data as CSV).
    """
    from .._atomic import atomic_open
    from ..figures import training_figure  # the figures stand a floor above

    path = os.fspath(path)
    fig = training_figure(history)
    suffix = os.path.splitext(path)[1].lower() or ".png"
    with atomic_open(path) as fh:
        fig.savefig(fh, format=suffix.lstrip("."), dpi=120)
