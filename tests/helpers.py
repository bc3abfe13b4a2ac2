"""What several test modules share: the controllers under test (from the registry, so a newly
registered controller is tested without edits), the nominal parameters and the camera."""

import numpy as np

from softwrist import WristParams
from softwrist.controllers import controller_names

#: every registered controller; `nn` is an alias of `nn_lm` and adds nothing to a test
CONTROLLERS = tuple(n for n in controller_names() if n != "nn")
#: the hand-designed baselines (no shipped weights)
BASELINES = ("pid", "smc", "mrac", "model")


def nominal_params() -> WristParams:
    return WristParams()


def camera_matrix() -> np.ndarray:
    """The HIL scene's 640x480 webcam (softwrist.hil.DEFAULT_INTRINSICS)."""
    from softwrist.hil import DEFAULT_INTRINSICS

    return DEFAULT_INTRINSICS[0].copy()
