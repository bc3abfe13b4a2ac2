"""The one place the sweep and identification packages reach controllers and episode metrics:
the controller registry and the one step-metric function."""

from __future__ import annotations

from .._episode import METRIC_KEYS as METRIC_KEYS
from .._episode import episode_metrics as episode_metrics
from ..controllers import CONTROLLER_NAMES as CONTROLLER_NAMES
from ..controllers import make_controller as make_controller

#: Controllers whose shipped weights are fitted at 1 kHz and run at no other rate.
FIXED_RATE_CONTROLLERS = ("nn", "nn_lm", "nn_e2e", "nn_ff", "nn_adaptive")
