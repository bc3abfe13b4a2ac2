"""Constant-curvature kinematics of the wrist, as the rig sees it through the marker.

The model's own beam (``softwrist._beam``) is far richer; the rig needs only the
constant-curvature picture: the tip deflection that a bend angle asks for, and the marker pose
of a wrist state (the inverse of :class:`~softwrist_rig.tracking.WristPoseEstimator`).
"""

from __future__ import annotations

import math

import cv2
import numpy as np

__all__ = ["WRIST_LENGTH_M", "arc_tip_deflection", "marker_pose_from_wrist"]

#: Bending length of the wrist, m: 5 pitches of 12 mm (softwrist._params: 4 mm disc + 8 mm spring).
WRIST_LENGTH_M = 0.060


def arc_tip_deflection(angles, length_m: float = WRIST_LENGTH_M) -> np.ndarray:
    """Lateral tip deflection (m) of a constant-curvature bend: ``L (1 - cos a) / a`` per plane.

    `angles`: (2,) bend angles in rad.  Returns (2,) m, odd in the angle (sign kept).  Used to
    turn an angle reference into the deflection reference the controller's error needs.
    """
    a = np.asarray(angles, dtype=np.float64)
    small = np.abs(a) < 1e-6
    safe = np.where(small, 1.0, a)
    return np.where(small, length_m * a / 2.0, length_m * (1.0 - np.cos(a)) / safe)


def _rotation_x_to(d: np.ndarray) -> np.ndarray:
    """Minimal rotation taking +x to the unit vector d (zero twist about the hand axis)."""
    x = np.array([1.0, 0.0, 0.0])
    axis = np.cross(x, d)
    s, c = float(np.linalg.norm(axis)), float(d[0])
    if s < 1e-15:
        return np.eye(3)
    return cv2.Rodrigues(axis / s * math.atan2(s, c))[0]


def marker_pose_from_wrist(
    estimator, angles, tip_displacement_m=None
) -> tuple[np.ndarray, np.ndarray]:
    """Marker pose ``(rvec, tvec)`` in the camera for a wrist state: the inverse of
    :meth:`WristPoseEstimator.estimate` (zero twist).

    **Arguments:**

    - `estimator`: the :class:`~softwrist_rig.tracking.WristPoseEstimator` (zero pose, mounting).
    - `angles`: (2,) bend angles in rad, |angle| < pi/2 (plane 0 radial +, plane 1 extension +).
    - `tip_displacement_m`: (3,) disc-5 displacement in the wrist frame, m; default: a
      constant-curvature bend of :data:`WRIST_LENGTH_M` in each plane.
    """
    a = np.asarray(angles, np.float64)
    if a.shape != (2,) or np.any(np.abs(a) >= math.pi / 2):
        raise ValueError(f"angles must be (2,) with |angle| < pi/2 rad, got {a}")
    d = np.array([1.0, math.tan(a[0]), math.tan(a[1])])
    r_rel = _rotation_x_to(d / np.linalg.norm(d))
    if tip_displacement_m is None:
        lat = arc_tip_deflection(a)
        ax = sum(
            WRIST_LENGTH_M * (math.sin(v) / v if abs(v) > 1e-9 else 1.0) - WRIST_LENGTH_M for v in a
        )
        tip = np.array([ax, lat[0], lat[1]])
    else:
        tip = np.asarray(tip_displacement_m, np.float64).reshape(3)
    m = estimator.marker_to_wrist
    r0 = estimator.zero_pose.rotation
    p = estimator.marker_offset_m
    r = r0 @ m.T @ r_rel @ m
    c0 = estimator.zero_pose.tvec - r0 @ m.T @ p
    c = c0 + r0 @ m.T @ tip
    t = c + r @ m.T @ p
    return cv2.Rodrigues(r)[0].ravel(), t
