"""Constant-curvature kinematics of the wrist, as the rig sees it through the marker.

The model's own beam (``softwrist._beam``) is far richer; the rig needs only the
constant-curvature picture: the tip deflection that a bend angle asks for, and the marker pose
of a wrist state (the inverse of :class:`~softwrist_rig.tracking.WristPoseEstimator`).
"""

from __future__ import annotations

import math

import cv2
import numpy as np

__all__ = ["WRIST_LENGTH_M", "arc_tip_deflection", "fit_wrist_angles", "marker_pose_from_wrist"]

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


# ---------------------------------------------------------------------------------------------
# Face-on pose: the wrist model resolves what one small square cannot


#: One-sigma noise of a 28 mm marker's pose from edge-refined corners at 0.2-0.45 m, measured
#: on the synthetic renders of rig/tests/test_tracking.py (blur 0.7 px, noise 2 grey levels):
#: position across the line of sight, position along it, rotation about it (spin) and about
#: an axis across it (tilt; face-on this is the ill-conditioned part, rig/TRACKING.md).
SIGMA_LATERAL_M = 5e-5
SIGMA_DEPTH_M = 6e-4
SIGMA_SPIN_RAD = math.radians(0.2)
SIGMA_TILT_RAD = math.radians(1.5)


def _residual(estimator, rotation, tvec, ray, basis, angles) -> np.ndarray:
    """Weighted (6,) misfit between a measured marker pose and the one of `angles`."""
    rv, t = marker_pose_from_wrist(estimator, angles)
    w = cv2.Rodrigues(rotation @ cv2.Rodrigues(rv)[0].T)[0].ravel()  # camera frame, rad
    dp = tvec - t
    return np.array(
        [
            (dp @ ray) / SIGMA_DEPTH_M,
            (dp @ basis[0]) / SIGMA_LATERAL_M,
            (dp @ basis[1]) / SIGMA_LATERAL_M,
            (w @ ray) / SIGMA_SPIN_RAD,
            (w @ basis[0]) / SIGMA_TILT_RAD,
            (w @ basis[1]) / SIGMA_TILT_RAD,
        ]
    )


def fit_wrist_angles(estimator, pose, initial=None, *, iterations: int = 10) -> np.ndarray:
    """Bend angles (2,) rad whose constant-curvature marker pose best explains `pose`.

    A marker seen face-on gives its position well (across the line of sight to ~0.05 mm) but
    its tilt poorly (~1.5 deg, the IPPE ambiguity), and the two IPPE solutions differ only in
    that tilt.  The wrist cannot take an arbitrary pose: its marker pose is a function of the
    two bend angles (:func:`marker_pose_from_wrist`).  This fits the angles to the measured pose
    by Gauss-Newton, each of the six pose components weighted by its measured noise
    (``SIGMA_*``), so the well-measured position carries the tilt that the square alone cannot
    (rig/TRACKING.md, "Face-on views").

    **Arguments:** `estimator` (:class:`~softwrist_rig.tracking.WristPoseEstimator`), `pose`
    (:class:`~softwrist_rig.tracking.Pose`), `initial` (2,) rad: the previous frame's angles,
    default the angles from the marker's own rotation (``estimator.estimate``).

    **Returns:** (2,) rad, ``[radial(+)/ulnar(-), extension(+)/flexion(-)]``.
    """
    rotation, tvec = pose.rotation, np.asarray(pose.tvec, np.float64)
    ray = tvec / np.linalg.norm(tvec)
    e1 = np.cross(ray, [0.0, 1.0, 0.0] if abs(ray[1]) < 0.9 else [1.0, 0.0, 0.0])
    e1 /= np.linalg.norm(e1)
    basis = (e1, np.cross(ray, e1))
    if initial is None:
        r_rel = estimator.relative_rotation(pose)
        initial = [math.atan2(r_rel[1, 0], r_rel[0, 0]), math.atan2(r_rel[2, 0], r_rel[0, 0])]
    a = np.asarray(initial, np.float64)
    limit = math.pi / 2 - 1e-3
    h = 1e-6
    for _ in range(int(iterations)):
        a = np.clip(a, -limit, limit)
        r = _residual(estimator, rotation, tvec, ray, basis, a)
        jac = np.column_stack(
            [
                (_residual(estimator, rotation, tvec, ray, basis, a + h * np.eye(2)[j]) - r) / h
                for j in range(2)
            ]
        )
        step = np.linalg.lstsq(jac, -r, rcond=None)[0]
        a = a + step
        if np.max(np.abs(step)) < 1e-9:
            break
    return np.clip(a, -limit, limit)
