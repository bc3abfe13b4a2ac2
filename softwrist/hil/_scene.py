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

from softwrist_rig.scene import (
    DEFAULT_INTRINSICS,
    MARKER_ID,
    MARKER_LENGTH_M,
    MARKER_OFFSET_M,
    TRACKERS,
    ZERO_FRAMES,
    ZERO_POSE,
    make_tracker,
)
from softwrist_rig.tracking import WristPoseEstimator

# the constants live in the rig package (what `softwrist rig run` on hardware needs must not
# come from the simulator); the HIL scene re-exports them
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
    return (
        k,
        d,
        WristPoseEstimator(ZERO_POSE, marker_offset_m=MARKER_OFFSET_M),
        make_tracker(k, d, tracker),
    )
