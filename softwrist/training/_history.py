"""Per-epoch training records of the supervised trainers (Fig. 4b) and time-to-R."""

from __future__ import annotations

import time
from typing import final

import equinox as eqx
import jax
import numpy as np

from ._scaling import MinMaxScaling


@final
class LMHistory(eqx.Module):
    """Per-epoch record of `train_lm` (MATLAB's `tr`), entry 0 is the initial network.

    **Fields** (NumPy arrays of shape `(n_epochs + 1,)` unless stated):

    - `train_mse`, `val_mse`, `test_mse`: MSE in physical target units² (NaN for an empty set).
    - `grad_norm`: `‖Jᵀr‖₂` on the training set, normalised residuals.
    - `mu`: μ after the epoch (entry 0: the initial μ).
    - `val_fail`: validation-failure count after the epoch.
    - `n_rejected`: rejected trial steps in the epoch's inner μ loop.
    - `r_all_epoch`: regression R on all data after the epoch.
    - `wall_time`: seconds since the start of the call (includes compilation on a cold call).
    - `r_train`, `r_val`, `r_test`, `r_all`: regression R of the returned (best) model (floats).
    - `best_epoch`: epoch of the returned model; `stop_reason`: one of `goal`, `max_epochs`,
        `min_grad`, `mu_max`, `max_fail`.
    - `targets`, `outputs`: `(n_samples, n_out)` physical targets and best-model outputs;
        `subset`: `(n_samples,)` 0 = train, 1 = validation, 2 = test (for `plot_training`).
    - `scaling`: the `MinMaxScaling` constants.
    """

    train_mse: np.ndarray
    val_mse: np.ndarray
    test_mse: np.ndarray
    grad_norm: np.ndarray
    mu: np.ndarray
    val_fail: np.ndarray
    n_rejected: np.ndarray
    r_all_epoch: np.ndarray
    wall_time: np.ndarray
    r_train: float
    r_val: float
    r_test: float
    r_all: float
    best_epoch: int
    stop_reason: str
    targets: np.ndarray
    outputs: np.ndarray
    subset: np.ndarray
    scaling: MinMaxScaling

    @property
    def n_epochs(self) -> int:
        return len(self.train_mse) - 1


@final
class AdamHistory(eqx.Module):
    """Per-epoch record of `train_adam`; the same fields as `LMHistory` where meaningful.

    `grad_norm` is `‖∇ MSE_train‖₂` (normalised units) before the epoch's last update; there is
    no μ and no rejected-step count.
    """

    train_mse: np.ndarray
    val_mse: np.ndarray
    test_mse: np.ndarray
    grad_norm: np.ndarray
    val_fail: np.ndarray
    r_all_epoch: np.ndarray
    wall_time: np.ndarray
    r_train: float
    r_val: float
    r_test: float
    r_all: float
    best_epoch: int
    stop_reason: str
    targets: np.ndarray
    outputs: np.ndarray
    subset: np.ndarray
    scaling: MinMaxScaling

    @property
    def n_epochs(self) -> int:
        return len(self.train_mse) - 1


def time_to_r(history: LMHistory | AdamHistory, target: float = 0.98) -> tuple[float, int]:
    """Wall time and epoch at which `R_all ≥ target` first holds.

    **Arguments:**

    - `history`: a training history.
    - `target`: the regression threshold.

    **Returns:** `(seconds, epoch)`, or `(inf, -1)` if never reached.
    """
    hit = np.nonzero(history.r_all_epoch >= target)[0]
    if hit.size == 0:
        return float("inf"), -1
    return float(history.wall_time[hit[0]]), int(hit[0])


class EpochLog:
    """What both trainers keep per epoch: the recorded values (`train_mse`, `val_mse`,
    `test_mse`, `r_all`, `val_fail`, `wall_time` and the trainer's extras) and the
    best-validation model under MATLAB's rule (a failure is an epoch whose validation MSE exceeds
    the best so far; a new best resets the count; without a validation set the last model is
    the best)."""

    _BASE = ("train_mse", "val_mse", "test_mse", "r_all", "val_fail", "wall_time")

    def __init__(self, extras: tuple[str, ...], model, has_val: bool):
        self.t0 = time.perf_counter()
        self.rec: dict[str, list] = {k: [] for k in (*self._BASE, *extras)}
        self.best, self.best_val, self.best_epoch, self.fails = model, None, 0, 0
        self.has_val = has_val

    def consider(self, model, epoch: int, val: float) -> None:
        """Track the best-validation model after `epoch` (call before `record`)."""
        if not self.has_val:
            self.best, self.best_epoch = model, epoch
        elif self.best_val is None or val < self.best_val:
            self.best, self.best_val, self.best_epoch, self.fails = model, val, epoch, 0
        elif val > self.best_val:
            self.fails += 1

    def record(self, metrics, **extras: float) -> dict[str, float]:
        """Append one epoch's values; returns them (for the progress callback)."""
        m = jax.device_get(metrics)
        vals = {k: float(m[k]) for k in ("train_mse", "val_mse", "test_mse", "r_all")}
        vals.update(extras, val_fail=self.fails, wall_time=time.perf_counter() - self.t0)
        for k in self.rec:
            self.rec[k].append(vals[k])
        if self.best_val is None:
            self.best_val = vals["val_mse"]
        return vals

    def arrays(self) -> dict[str, np.ndarray]:
        """The records as arrays, named as the history fields (`r_all` -> `r_all_epoch`)."""
        return {("r_all_epoch" if k == "r_all" else k): np.asarray(v) for k, v in self.rec.items()}
