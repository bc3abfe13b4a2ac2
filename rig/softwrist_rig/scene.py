"""The rig's default scene: camera intrinsics, marker geometry and the tracker factory.

What ``softwrist rig run`` needs on hardware lives here, in the rig package, so the hardware
path imports no simulator; the hardware-in-the-loop simulation (``softwrist.hil``) uses the
same values.

- :data:`DEFAULT_INTRINSICS`: a 640x480 webcam, fx = fy = 615 px (55 deg horizontal field of
  view), principal point at the centre, mild barrel distortion (k1 0.08, k2 -0.15, p1 0.001,
  p2 -0.0005, k3 0.05: the values of rig/TRACKING.md's tests).  A real camera is calibrated
  instead (``softwrist rig calibrate``, :mod:`softwrist_rig.calibration`).
- :data:`MARKER_LENGTH_M` 28 mm ArUco marker (``DICT_4X4_50`` id :data:`MARKER_ID` 0) on the
  back of the hand, its centre :data:`MARKER_OFFSET_M` = 30 mm distal and 18 mm dorsal of
  disc 5 (wrist frame, m).
- :data:`ZERO_POSE`: the true marker pose (marker -> camera) with the wrist straight in the
  simulated scene: 0.33 m away, 20 deg off the marker normal (oblique views avoid the IPPE
  ambiguity, rig/TRACKING.md).
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from .roi_tracker import RoiTracker
from .tracking import MarkerTracker, Pose

__all__ = [
    "DEFAULT_INTRINSICS",
    "MARKER_ID",
    "MARKER_LENGTH_M",
    "MARKER_OFFSET_M",
    "TRACKERS",
    "ZERO_FRAMES",
    "ZERO_POSE",
    "make_tracker",
]

#: Camera matrix (3, 3) px and distortion (5,) of the default 640x480 webcam (module docstring).
DEFAULT_INTRINSICS = (
    np.array([[615.0, 0.0, 320.0], [0.0, 615.0, 240.0], [0.0, 0.0, 1.0]]),
    np.array([0.08, -0.15, 0.001, -0.0005, 0.05]),
)
for _a in DEFAULT_INTRINSICS:
    _a.setflags(write=False)
#: Side of the marker's black square, m.
MARKER_LENGTH_M = 0.028
#: ArUco id of the hand marker (DICT_4X4_50).
MARKER_ID = 0
#: Marker centre in the wrist frame relative to disc 5, m: (distal, radial, dorsal).
MARKER_OFFSET_M = (0.03, 0.0, 0.018)
_CAMERA_ROTATION = (
    cv2.Rodrigues(np.array([math.pi, 0.0, 0.0]))[0] @ cv2.Rodrigues(np.array([0.35, 0.0, 0.0]))[0]
)
#: True marker pose (marker -> camera) of the straight wrist in the simulated scene.
ZERO_POSE = Pose(cv2.Rodrigues(_CAMERA_ROTATION)[0].ravel(), np.array([0.01, 0.0, 0.33]), MARKER_ID)
#: Frames averaged for the straight-wrist zero pose.
ZERO_FRAMES = 20
#: Tracker names of :func:`make_tracker`.
TRACKERS = ("default", "subpix", "roi", "roi-subpix")


def make_tracker(
    camera_matrix,
    dist_coeffs,
    kind: str,
    marker_length_m: float = MARKER_LENGTH_M,
    marker_id: int | None = MARKER_ID,
):
    """A marker tracker by name.

    `kind`: ``"default"`` (:class:`~softwrist_rig.tracking.MarkerTracker`, edge refinement),
    ``"subpix"`` (OpenCV sub-pixel corners), ``"roi"`` (:class:`RoiTracker` + edges: the same
    poses, faster) or ``"roi-subpix"``.  `marker_length_m` m; `marker_id` (``None``: any; out of the
    dictionary's range: ``ValueError``).
    """
    if kind not in TRACKERS:
        raise ValueError(f"unknown tracker {kind!r}; choose from {', '.join(TRACKERS)}")
    refinement = "subpix" if kind.endswith("subpix") else "edges"
    cls = RoiTracker if kind.startswith("roi") else MarkerTracker
    return cls(
        camera_matrix, dist_coeffs, marker_length_m, marker_id=marker_id, refinement=refinement
    )
