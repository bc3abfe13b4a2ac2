"""The one place the sweep and identification packages reach controllers and episode metrics.

Controllers are built by name and episodes scored through `softwrist._compare` today; when the
controller registry (`make_controller(name, params, dt=...)`) lands elsewhere, re-point these
imports and nothing else changes.
"""

from __future__ import annotations

from .._compare import CONTROLLER_NAMES as CONTROLLER_NAMES
from .._compare import METRIC_KEYS as METRIC_KEYS
from .._compare import episode_metrics as episode_metrics
from .._compare import make_controller as make_controller

#: Controllers whose shipped weights are fitted at 1 kHz and run at no other rate.
FIXED_RATE_CONTROLLERS = ("nn", "nn_lm", "nn_e2e", "nn_adaptive")
