"""The simulated scene of the hardware-in-the-loop run: camera intrinsics, the marker on the hand
and the tracker factory.

**Camera** ([`DEFAULT_INTRINSICS`][]): a 640x480 webcam, fx = fy = 615 px (55 deg horizontal
field of view), principal point at the centre, mild barrel distortion (k1 0.08, k2 -0.15,
p1 0.001, p2 -0.0005, k3 0.05: the values of rig/TRACKING.md's tests); override with a
calibration JSON (`softwrist_rig.calibration`). The camera looks at the 28 mm marker on the
back of the hand from 0.33 m, 20 deg off its normal (TRACKING.md: oblique views avoid the IPPE
ambiguity); the marker centre is 30 mm distal and 18 mm dorsal of disc 5. The pose estimator's
zero pose is *recorded* from 20 rendered frames of the straight wrist, as on the rig.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from softwrist_rig.runtime import RoiTracker
from softwrist_rig.tracking import MarkerTracker, Pose, WristPoseEstimator

__all__ = [
    "DEFAULT_INTRINSICS",
    "MARKER_ID",
    "MARKER_LENGTH_M",
    "MARKER_OFFSET_M",
    "TRACKERS",
    "ZERO_FRAMES",
    "ZERO_POSE",
    "make_tracker",
    "scene",
]

#: 640x480 webcam intrinsics (module docstring): camera matrix (3, 3) px and distortion (5,).
DEFAULT_INTRINSICS = (
    np.array([[615.0, 0.0, 320.0], [0.0, 615.0, 240.0], [0.0, 0.0, 1.0]]),
    np.array([0.08, -0.15, 0.001, -0.0005, 0.05]),
)
MARKER_LENGTH_M = 0.028
MARKER_ID = 0
MARKER_OFFSET_M = (0.03, 0.0, 0.018)
_CAMERA_ROTATION = cv2.Rodrigues(np.array([math.pi, 0.0, 0.0]))[0] @ cv2.Rodrigues(np.array([0.35, 0.0, 0.0]))[0]
#: True marker pose (marker -> camera) with the wrist straight: 0.33 m away, 20 deg oblique.
ZERO_POSE = Pose(cv2.Rodrigues(_CAMERA_ROTATION)[0].ravel(), [0.01, 0.0, 0.33], MARKER_ID)
ZERO_FRAMES = 20
TRACKERS = ("default", "subpix", "roi", "roi-subpix")


def scene(calibration: str | None = None, tracker: str = "roi"):
    """Camera intrinsics, the true marker geometry and a tracker for the HIL.

    `calibration`: a `softwrist_rig.calibration` JSON, else [`DEFAULT_INTRINSICS`][].
    `tracker`: `"default"` (MarkerTracker, edge refinement), `"subpix"`, `"roi"` (RoiTracker
    + edges: the same poses, faster) or `"roi-subpix"`.
    **Returns** `(camera_matrix, dist_coeffs, true_estimator, tracker)`.
    """
    if calibration is None:
        k, d = DEFAULT_INTRINSICS
    else:
        from softwrist_rig.calibration import load_calibration

        cal = load_calibration(calibration)
        k, d = cal.camera_matrix, cal.dist_coeffs
    return k, d, WristPoseEstimator(ZERO_POSE, marker_offset_m=MARKER_OFFSET_M), make_tracker(k, d, tracker)


def make_tracker(k, d, kind: str, marker_length_m: float = MARKER_LENGTH_M, marker_id: int | None = MARKER_ID):
    """A tracker by name (see [`scene`][])."""
    if kind not in TRACKERS:
        raise ValueError(f"unknown tracker {kind!r}; choose from {', '.join(TRACKERS)}")
    refinement = "subpix" if kind.endswith("subpix") else "edges"
    if kind.startswith("roi"):
        return RoiTracker(k, d, marker_length_m, marker_id=marker_id, refinement=refinement)
    return MarkerTracker(k, d, marker_length_m, marker_id=marker_id, refinement=refinement)
