"""Supervised training of the neuro-controller on the PID data set (Levenberg-Marquardt or Adam).

**Supervised** ([`fit_lm`][], [`fit_adam`][]). The network is the [`NeuroController`][]'s own MLP
(`TanhMLP`, `n_in -> 5 -> 7 -> 10 -> 1`, tanh, output `current_limit * tanh`), trained with
`train_lm` / `train_adam` (trainlm schedule, 70/15/15 `dividerand` split,
`max_fail = 6`) on the [`PIDDataset`][] pairs. Instead of MATLAB's `mapminmax` we use the
controller's fixed physical scales (inputs divided by `scales`, targets by `current_limit`,
`normalise=False`): the trained layers then *are* the controller's layers, with no scaling to fold
in, and the output `tanh` keeps the command inside the motor rating. The recorded MSEs are
therefore in units of `(u / current_limit)^2`; the regression R is scale-free. With the default
`"pid"` inputs the PID's targets are a clipped *linear* function of the inputs
(`u = sat(Kp e + Ki I + Kd D)`), so R close to 1 is guaranteed by construction: it says the
network can represent the PID, not that it controls well. The paper's error-only input
(`features="error"`) cannot represent the integral action and reaches R = 0.498 on closed-loop
data (`benchmarks/training.md`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import equinox as eqx
import jax
import numpy as np

from .._params import WristParams
from ..controllers import NeuroController
from ..controllers._neuro import FEATURES
from ._adam import train_adam
from ._dataset import PIDDataset
from ._history import AdamHistory, LMHistory
from ._lm import train_lm

#: Targets at the current limit are fitted at this fraction of it (`_supervised_setup`).
SATURATED_TARGET = 0.999


def _supervised_setup(dataset, features, seed, params, dt):
    if not isinstance(dataset, PIDDataset):
        raise ValueError(f"dataset must be a PIDDataset, got {type(dataset).__name__}")
    if features not in FEATURES:
        raise ValueError(f"features must be one of {sorted(FEATURES)}, got {features!r}")
    pid = dataset.meta["pid"]
    params = WristParams() if params is None else params
    if dt is None:
        dt = float(dataset.meta["settings"]["dt_s"])
    ctrl = NeuroController(
        jax.random.PRNGKey(seed),
        params,
        dt=dt,
        features=features,
        tau_d=pid["tau_d"],
        i_max=pid["i_max"],
        # the point the data's PID regulated (0: disc 5; data sets before it were all disc 5)
        offset=float(dataset.meta["settings"].get("offset_m", 0.0)),
    )
    x = dataset.inputs(features) / np.asarray(ctrl.scales)[None, :]
    y = dataset.y[:, None] / float(ctrl.current_limit)
    if np.any(np.abs(y) > 1.0 + 1e-12):
        raise ValueError("targets exceed the current limit; the tanh output cannot fit them")
    # samples where the PID itself saturated (it catches the hand under gravity at the start of
    # an episode) sit exactly at the limit, which tanh reaches only at infinite weights: fit
    # them at 99.9 % of it
    y = np.clip(y, -SATURATED_TARGET, SATURATED_TARGET)
    return ctrl, ctrl.mlp, x, y


def _fit(trainer, dataset, features, seed, params, dt, progress, kwargs):
    ctrl, net, x, y = _supervised_setup(dataset, features, seed, params, dt)
    best, hist = trainer(
        net, x, y, key=jax.random.PRNGKey(seed + 1), normalise=False, progress=progress, **kwargs
    )
    return eqx.tree_at(lambda c: c.mlp, ctrl, best.model), hist


def fit_lm(
    dataset: PIDDataset,
    *,
    features: str = "pid",
    seed: int = 0,
    params: WristParams | None = None,
    dt: float | None = None,
    progress: Callable[[dict[str, float]], None] | None = None,
    **lm_kwargs: Any,
) -> tuple[NeuroController, LMHistory]:
    """Fit a [`NeuroController`][] to the PID pairs with the trainlm-like LM (module docstring).

    **Arguments:** `dataset`; `features` (`"error"`, paper-faithful, or `"pid"`); `seed` (weight
    initialisation `PRNGKey(seed)` and the division `PRNGKey(seed + 1)`); `params` (for
    `current_limit`); `dt` (s, default the data set's); `progress` (per-epoch callback);
    further keywords go to `train_lm` (`mu`, `max_epochs`, `max_fail`, `split`, ...).

    **Returns:** `(controller, history)`; `history.r_all` etc. are the regression R of the
    controller's network on the data set (best-validation epoch).
    """
    return _fit(train_lm, dataset, features, seed, params, dt, progress, lm_kwargs)


def fit_adam(
    dataset: PIDDataset,
    *,
    features: str = "pid",
    seed: int = 0,
    params: WristParams | None = None,
    dt: float | None = None,
    progress: Callable[[dict[str, float]], None] | None = None,
    **adam_kwargs: Any,
) -> tuple[NeuroController, AdamHistory]:
    """[`fit_lm`][] with the optax Adam baseline (`train_adam`; same division for the same
    `seed`). Keywords go to `train_adam` (`learning_rate`, `epochs`, `batch_size`, `max_fail`)."""
    return _fit(train_adam, dataset, features, seed, params, dt, progress, adam_kwargs)
