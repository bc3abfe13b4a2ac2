"""ArUco marker tracking for the rig: camera image -> marker pose -> wrist bending angles.

The hand carries one ArUco marker (paper, section 5.3).  :class:`MarkerTracker` finds it and
solves its pose with ``cv2.solvePnP(..., SOLVEPNP_IPPE_SQUARE)``; :class:`WristPoseEstimator` turns
marker poses into the two bending angles of the wrist and the displacement of the tip (disc 5
centre), relative to a recorded straight-wrist pose.  See ``rig/TRACKING.md`` for the conventions
and the measurements behind the defaults.

Frames:

- camera: OpenCV's (x right, y down, z along the optical axis), metres.
- marker: ArUco's (x right, y towards the marker's top edge, z out of the printed face), origin at
  the marker centre.  Corners in detection order are top-left, top-right, bottom-right,
  bottom-left, at ``(-L/2, L/2)``, ``(L/2, L/2)``, ``(L/2, -L/2)``, ``(-L/2, -L/2)``.
- wrist (fixed by the plant): x along the wrist axis from the base towards the hand, y towards the
  radial side, z towards the dorsal side.  Plane 0: radial (+) / ulnar (-) deviation, a positive
  angle turns the hand towards +y (about +z).  Plane 1: extension (+) / flexion (-), a positive
  angle turns the hand towards +z (about -y).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Sequence

import cv2
import numpy as np

from ._image import aruco_dictionary, as_gray

__all__ = [
    "DEFAULT_MARKER_TO_WRIST",
    "DEFAULT_REFINEMENT",
    "REFINEMENTS",
    "MarkerTracker",
    "Pose",
    "WristPoseEstimator",
    "WristState",
    "record_zero",
    "rotation_angle",
]


def _frozen_array(x, shape: tuple[int, ...], name: str) -> np.ndarray:
    a = np.array(x, dtype=np.float64).reshape(-1) if len(shape) == 1 else np.array(x, np.float64)
    if a.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {np.shape(x)}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite, got {a}")
    a.setflags(write=False)
    return a


@dataclasses.dataclass(frozen=True, eq=False)
class Pose:
    """Pose of the marker frame in the camera frame.

    - `rvec`: (3,) rotation vector (axis times angle, rad), marker -> camera.
    - `tvec`: (3,) position of the marker centre in the camera frame, m.
    - `marker_id`: id of the marker in its dictionary.
    - `reprojection_error_px`: RMS distance between detected and reprojected corners, px
      (``nan`` when the pose did not come from an image).
    - `corners_px`: (4, 2) detected corners (TL, TR, BR, BL), px, or ``None``.
    """

    rvec: np.ndarray
    tvec: np.ndarray
    marker_id: int = -1
    reprojection_error_px: float = math.nan
    corners_px: np.ndarray | None = None

    def __post_init__(self):
        object.__setattr__(self, "rvec", _frozen_array(self.rvec, (3,), "rvec"))
        object.__setattr__(self, "tvec", _frozen_array(self.tvec, (3,), "tvec"))
        object.__setattr__(self, "marker_id", int(self.marker_id))
        object.__setattr__(self, "reprojection_error_px", float(self.reprojection_error_px))
        if self.corners_px is not None:
            object.__setattr__(
                self, "corners_px", _frozen_array(self.corners_px, (4, 2), "corners_px")
            )

    @property
    def rotation(self) -> np.ndarray:
        """(3, 3) rotation matrix, marker -> camera."""
        return cv2.Rodrigues(self.rvec)[0]

    @classmethod
    def from_matrix(cls, rotation, tvec, marker_id: int = -1) -> Pose:
        """Pose from a (3, 3) rotation matrix and a (3,) translation in m."""
        r = _frozen_array(rotation, (3, 3), "rotation")
        if not np.allclose(r.T @ r, np.eye(3), atol=1e-6) or np.linalg.det(r) <= 0:
            raise ValueError("rotation must be a proper rotation matrix (orthonormal, det +1)")
        return cls(cv2.Rodrigues(r)[0].ravel(), tvec, marker_id)


def rotation_angle(r: np.ndarray) -> float:
    """Angle in rad of a (3, 3) rotation matrix (geodesic distance from the identity)."""
    c = (np.trace(r) - 1.0) / 2.0
    # arccos is ill-conditioned near 0; the sine from the skew part keeps small angles accurate.
    s = np.linalg.norm([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]]) / 2.0
    return float(math.atan2(s, c))


#: Corner refinement methods of the ArUco detector, by name.
REFINEMENTS = {
    "none": cv2.aruco.CORNER_REFINE_NONE,
    "subpix": cv2.aruco.CORNER_REFINE_SUBPIX,
    "contour": cv2.aruco.CORNER_REFINE_CONTOUR,
    "apriltag": cv2.aruco.CORNER_REFINE_APRILTAG,
    # Ours: the detector's corners (cornerSubPix) seed a sub-pixel fit of the four outer edges of
    # the black square, in undistorted coordinates; the corners are the lines' intersections.
    "edges": cv2.aruco.CORNER_REFINE_SUBPIX,
}

#: Default refinement, chosen from the measurements in rig/TRACKING.md.
DEFAULT_REFINEMENT = "edges"


class MarkerTracker:
    """Detects one ArUco marker and estimates its pose.

    **Arguments:**

    - `camera_matrix`: (3, 3) intrinsics in px.
    - `dist_coeffs`: OpenCV distortion coefficients (4, 5, 8, 12 or 14), or ``None`` for none.
    - `marker_length_m`: side of the marker's black square in m.
    - `dictionary`: OpenCV predefined dictionary name, e.g. ``"DICT_4X4_50"``.
    - `marker_id`: id to track; ``None`` tracks the largest marker in view.
    - `refinement`: corner refinement, one of :data:`REFINEMENTS`.
    - `subpix_win_size`: half-size in px of the ``cornerSubPix`` window used by ``"subpix"``
      (OpenCV's ``cornerRefinementWinSize``); the detector shrinks it for small markers.
    - `max_reprojection_error_px`: poses whose RMS corner reprojection error is larger are
      rejected as implausible.
    - `distance_range_m`: ``(min, max)`` plausible distance of the marker from the camera, m.
    - `detector_parameters`: optional ``cv2.aruco.DetectorParameters`` for full control; the
      refinement arguments above are applied on top of a copy.
    """

    def __init__(
        self,
        camera_matrix,
        dist_coeffs,
        marker_length_m: float,
        dictionary: str = "DICT_4X4_50",
        marker_id: int | None = None,
        refinement: str = DEFAULT_REFINEMENT,
        *,
        subpix_win_size: int = 5,
        max_reprojection_error_px: float = 2.0,
        distance_range_m: tuple[float, float] = (0.02, 5.0),
        detector_parameters: cv2.aruco.DetectorParameters | None = None,
    ):
        k = np.asarray(camera_matrix, dtype=np.float64)
        if k.shape != (3, 3) or not np.all(np.isfinite(k)):
            raise ValueError(f"camera_matrix must be a finite 3x3 array, got shape {k.shape}")
        if k[0, 0] <= 0 or k[1, 1] <= 0 or k[2, 2] != 1.0:
            raise ValueError(f"camera_matrix must have fx, fy > 0 and K[2, 2] == 1, got {k}")
        d = np.zeros(5) if dist_coeffs is None else np.asarray(dist_coeffs, np.float64).ravel()
        if d.size not in (4, 5, 8, 12, 14) or not np.all(np.isfinite(d)):
            raise ValueError(f"dist_coeffs must hold 4, 5, 8, 12 or 14 finite values, got {d.size}")
        length = float(marker_length_m)
        if not math.isfinite(length) or length <= 0:
            raise ValueError(f"marker_length_m must be positive, got {marker_length_m}")
        dic = aruco_dictionary(dictionary)
        if marker_id is not None:
            n_ids = dic.bytesList.shape[0]
            if not 0 <= int(marker_id) < n_ids:
                raise ValueError(
                    f"marker_id {marker_id} out of range for {dictionary} (0..{n_ids - 1})"
                )
        if refinement not in REFINEMENTS:
            raise ValueError(
                f"unknown refinement {refinement!r}; choose from {sorted(REFINEMENTS)}"
            )
        if int(subpix_win_size) < 1:
            raise ValueError(f"subpix_win_size must be >= 1, got {subpix_win_size}")
        if not max_reprojection_error_px > 0:
            raise ValueError(
                f"max_reprojection_error_px must be > 0, got {max_reprojection_error_px}"
            )
        dmin, dmax = (float(v) for v in distance_range_m)
        if not 0 <= dmin < dmax:
            raise ValueError(
                f"distance_range_m must be (min, max) with 0 <= min < max, got {distance_range_m}"
            )

        if detector_parameters is None:
            params = cv2.aruco.DetectorParameters()
        else:
            # Copy through the FileStorage round trip so the caller's object is left untouched.
            fs = cv2.FileStorage("", cv2.FILE_STORAGE_WRITE | cv2.FILE_STORAGE_MEMORY)
            detector_parameters.writeDetectorParameters(fs)
            text = fs.releaseAndGetString()
            params = cv2.aruco.DetectorParameters()
            fs = cv2.FileStorage(text, cv2.FILE_STORAGE_READ | cv2.FILE_STORAGE_MEMORY)
            params.readDetectorParameters(fs.root())
        params.cornerRefinementMethod = REFINEMENTS[refinement]
        params.cornerRefinementWinSize = int(subpix_win_size)

        self.camera_matrix = k
        self.dist_coeffs = d
        self.marker_length_m = length
        self.dictionary = dictionary
        self.marker_id = None if marker_id is None else int(marker_id)
        self.refinement = refinement
        self.max_reprojection_error_px = float(max_reprojection_error_px)
        self.distance_range_m = (dmin, dmax)
        self._detector = cv2.aruco.ArucoDetector(dic, params)
        self._cells = dic.markerSize + 2  # bits across the marker, border included
        h = length / 2.0
        # Same order as the detector's corners: TL, TR, BR, BL in the marker's x-right, y-up frame.
        self._object_points = np.array(
            [[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]], dtype=np.float64
        )

    def detect(self, image: np.ndarray) -> tuple[np.ndarray, int] | None:
        """Corners ``(4, 2)`` in px (TL, TR, BR, BL) and id of the tracked marker, or ``None``."""
        gray = as_gray(image)
        corners, ids, _ = self._detector.detectMarkers(gray)
        if ids is None or len(ids) == 0:
            return None
        ids = ids.ravel()
        best, best_perimeter = None, -1.0
        for c, i in zip(corners, ids):
            if self.marker_id is not None and int(i) != self.marker_id:
                continue
            c = c.reshape(4, 2).astype(np.float64)
            perimeter = float(np.sum(np.linalg.norm(c - np.roll(c, 1, axis=0), axis=1)))
            if perimeter > best_perimeter:
                best, best_perimeter = (c, int(i)), perimeter
        return best

    def estimate(self, image: np.ndarray, previous: Pose | None = None) -> Pose | None:
        """Pose of the tracked marker in ``image``, or ``None`` if it is not found or implausible.

        **Arguments:**

        - `image`: (H, W) grayscale or (H, W, 3) BGR uint8 image.
        - `previous`: optional earlier pose.  A square seen nearly face-on has two poses that
          reproject almost equally well (the IPPE ambiguity); when their errors are within a
          factor 2 the one closer in rotation to `previous` is returned instead of the one with
          the smaller error.

        **Returns:** :class:`Pose` or ``None``.
        """
        found = self.detect(image)
        if found is None:
            return None
        corners, marker_id = found
        if self.refinement == "edges":
            gray = as_gray(image)
            und = _refine_edges(gray, corners, self.camera_matrix, self.dist_coeffs, self._cells)
            if und is not None:
                return self._solve(und, None, marker_id, previous)
        return self.pose_from_corners(corners, marker_id, previous)

    def pose_from_corners(
        self, corners: np.ndarray, marker_id: int = -1, previous: Pose | None = None
    ) -> Pose | None:
        """Pose from (4, 2) image corners in px (TL, TR, BR, BL); ``None`` if implausible."""
        corners = np.asarray(corners, dtype=np.float64).reshape(4, 2)
        return self._solve(corners, self.dist_coeffs, marker_id, previous)

    def _solve(self, corners, dist, marker_id, previous) -> Pose | None:
        # dist is None when the corners are already undistorted (pixel units of camera_matrix).
        n, rvecs, tvecs, errs = cv2.solvePnPGeneric(
            self._object_points,
            corners,
            self.camera_matrix,
            dist,
            flags=cv2.SOLVEPNP_IPPE_SQUARE,
        )
        if n == 0:
            return None
        errs = np.asarray(errs, dtype=np.float64).ravel()
        order = np.argsort(errs)
        pick = int(order[0])
        if previous is not None and n > 1 and errs[order[1]] <= 2.0 * max(errs[order[0]], 1e-9):
            r_prev = previous.rotation
            dists = [rotation_angle(r_prev.T @ cv2.Rodrigues(rv)[0]) for rv in rvecs]
            pick = int(np.argmin(dists))
        rvec = np.asarray(rvecs[pick], dtype=np.float64).ravel()
        tvec = np.asarray(tvecs[pick], dtype=np.float64).ravel()
        err = float(errs[pick])
        if not self._plausible(rvec, tvec, err):
            return None
        if dist is None:
            # Report image (distorted) corners, whatever space the solve ran in.
            k_inv = np.linalg.inv(self.camera_matrix)
            rays = np.column_stack([corners, np.ones(4)]) @ k_inv.T
            corners = cv2.projectPoints(
                rays, np.zeros(3), np.zeros(3), self.camera_matrix, self.dist_coeffs
            )[0].reshape(4, 2)
        return Pose(rvec, tvec, marker_id, err, corners)

    def _plausible(self, rvec: np.ndarray, tvec: np.ndarray, err: float) -> bool:
        if not (np.all(np.isfinite(rvec)) and np.all(np.isfinite(tvec)) and math.isfinite(err)):
            return False
        if err > self.max_reprojection_error_px:
            return False
        dist = float(np.linalg.norm(tvec))
        if tvec[2] <= 0 or not self.distance_range_m[0] <= dist <= self.distance_range_m[1]:
            return False
        # The printed face (+z of the marker) must face the camera: a solution showing its back
        # cannot have produced a decodable image.
        normal = cv2.Rodrigues(rvec)[0][:, 2]
        return float(normal @ tvec) < 0


def _refine_edges(
    gray: np.ndarray, corners: np.ndarray, k: np.ndarray, d: np.ndarray, cells: int
) -> np.ndarray | None:
    """Corners from line fits to the marker's four outer edges, in *undistorted* px.

    cornerSubPix is exact for X junctions (chessboards) but an L corner rounded by blur pulls it
    ~0.1 px into the square (measured, rig/TRACKING.md), which at 0.4 m is a millimetre of depth
    and a degree of tilt.  A straight edge blurred by a symmetric kernel still crosses the mid
    grey level exactly on the edge and keeps the area under its profile, so we locate the edge
    by that area on profiles across each edge, undistort those points (edges are straight only
    after undistortion), fit a line per side and intersect neighbouring lines.  Returns ``None``
    when the fit is not trustworthy (low contrast, too few points, or a jump from the seed
    corners), and the caller falls back to the detector's corners.
    """
    c = np.asarray(corners, np.float64).reshape(4, 2)
    centre = c.mean(axis=0)
    nxt = np.roll(c, -1, axis=0)  # side i runs from corner i to corner i + 1
    side_len = np.linalg.norm(nxt - c, axis=1)
    if float(side_len.min()) / cells < 2.0:
        return None
    n_half = 12  # samples each side of the seed edge
    n_off = 2 * n_half + 1
    e = (nxt - c) / side_len[:, None]
    nrm = np.stack([e[:, 1], -e[:, 0]], axis=1)
    # outward, towards the white margin
    nrm *= np.where(np.sum(nrm * ((c + nxt) / 2 - centre), axis=1) < 0, -1.0, 1.0)[:, None]
    # Profiles reach half a cell each way: past the blur, short of the next edge (the inner
    # edge of the black border one cell in, the paper margin's edge at least one cell out).
    # A cell across side i is measured along the neighbouring sides, which foreshortening
    # may have shortened more than side i itself.
    side_reach = 0.5 * np.minimum(np.roll(side_len, 1), np.roll(side_len, -1)) / cells
    m = np.clip(side_len / 1.5, 8, 60).astype(int)
    owner = np.repeat(np.arange(4), m)
    # Stay clear of the corners, where the perpendicular edge's blur bends the profiles:
    # m points from 0.15 to 0.85 of each side (np.linspace's spacing, side by side)
    first = np.concatenate([[0], np.cumsum(m)[:-1]])
    frac = 0.15 + 0.7 * (np.arange(owner.size) - first[owner]) / (m[owner] - 1)
    base = c[owner] + (frac * side_len[owner])[:, None] * e[owner]
    reach = side_reach[owner]
    unit = np.linspace(-1.0, 1.0, n_off)
    grid = base[:, None, :] + (reach[:, None] * unit[None, :])[:, :, None] * nrm[owner][:, None, :]
    prof = cv2.remap(
        gray,
        grid[..., 0].astype(np.float32),
        grid[..., 1].astype(np.float32),
        interpolation=cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_REPLICATE,
    ).astype(np.float64)
    ends = max(2, n_off // 5)
    dark = prof[:, :ends].mean(axis=1)
    light = prof[:, -ends:].mean(axis=1)
    ok = light - dark > 20.0  # grey levels: below this the profile is noise
    # Edge position from the area under the normalised profile: for a step blurred by any
    # symmetric kernel, and box-integrated by the pixels, the area of (p - dark) / (light - dark)
    # over a window whose ends are flat is (window end - edge) exactly.  Reading off the
    # mid-level crossing instead is biased by up to ~0.08 px, because linear interpolation
    # between pixel samples misplaces it depending on the sub-pixel phase of the edge.
    norm = (prof - dark[:, None]) / np.maximum(light - dark, 1e-9)[:, None]
    step = 2.0 * reach / (n_off - 1)
    area = step * (norm[:, 1:] + norm[:, :-1]).sum(axis=1) / 2.0
    off = reach - area
    ok &= np.abs(off) < reach - 1.0
    # Back to image coordinates: along the outward normal from the profile's inner end.
    inner, outer = grid[:, 0, :], grid[:, -1, :]
    base = inner + (outer - inner) * ((off + reach) / (2.0 * reach))[:, None]
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-10)
    # the edge points and the seed corners undistorted in one call
    pts = np.concatenate([base[ok], c]).reshape(-1, 1, 2)
    und = cv2.undistortPoints(pts, k, d, P=k, criteria=crit).reshape(-1, 2)
    und, seed = und[:-4], und[-4:]
    lines = _fit_lines(und, owner[ok])
    if lines is None:
        return None
    p_l, d_l = lines
    # corner i where side i - 1 meets side i: p_a + s d_a = p_b + t d_b
    p_a, d_a, p_b, d_b = np.roll(p_l, 1, axis=0), np.roll(d_l, 1, axis=0), p_l, d_l
    det = d_b[:, 0] * d_a[:, 1] - d_a[:, 0] * d_b[:, 1]
    if np.any(np.abs(det) < 1e-6):
        return None
    rhs = p_b - p_a
    s_ab = (d_b[:, 0] * rhs[:, 1] - d_b[:, 1] * rhs[:, 0]) / det
    out = p_a + s_ab[:, None] * d_a
    if np.max(np.linalg.norm(out - seed, axis=1)) > 1.5:
        return None
    return out


def _group_median(values: np.ndarray, group: np.ndarray, n_groups: int) -> np.ndarray:
    """`np.median` of `values` within each group `0 .. n_groups - 1` (every group non-empty)."""
    order = np.lexsort((values, group))
    v = values[order]
    counts = np.bincount(group, minlength=n_groups)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    return 0.5 * (v[starts + (counts - 1) // 2] + v[starts + counts // 2])


def _fit_lines(
    q: np.ndarray, group: np.ndarray, n_groups: int = 4
) -> tuple[np.ndarray, np.ndarray] | None:
    """A total-least-squares line (point, unit direction) per group of the points `q` (N, 2)
    (`group` (N,) in `0 .. n_groups - 1`), each with one pass of outlier rejection: fit, keep
    the points within `max(3 MAD, 0.1 px)` of the line, fit again. The principal direction of
    each group's scatter comes in closed form, `0.5 atan2(2 S_xy, S_xx - S_yy)`. `None` when a
    group has fewer than 5 points, at the start or after a rejection."""
    keep = np.ones(len(q), bool)
    if np.any(np.bincount(group, minlength=n_groups) < 5):
        return None
    mu = direction = np.zeros((n_groups, 2))
    for _ in range(2):
        g, qk = group[keep], q[keep]
        n = np.bincount(g, minlength=n_groups).astype(np.float64)
        mu = (
            np.stack(
                [np.bincount(g, qk[:, 0], n_groups), np.bincount(g, qk[:, 1], n_groups)], axis=1
            )
            / n[:, None]
        )
        x = qk - mu[g]
        sxx = np.bincount(g, x[:, 0] * x[:, 0], n_groups)
        syy = np.bincount(g, x[:, 1] * x[:, 1], n_groups)
        sxy = np.bincount(g, x[:, 0] * x[:, 1], n_groups)
        th = 0.5 * np.arctan2(2.0 * sxy, sxx - syy)
        direction = np.stack([np.cos(th), np.sin(th)], axis=1)
        normal = np.stack([-direction[:, 1], direction[:, 0]], axis=1)
        res = np.abs(np.sum((q - mu[group]) * normal[group], axis=1))
        mad = 1.4826 * _group_median(res[keep], g, n_groups)
        keep = res <= np.maximum(3.0 * mad, 0.1)[group]
        if np.any(np.bincount(group[keep], minlength=n_groups) < 5):
            return None
    return mu, direction


# --------------------------------------------------------------------------------------------
# Marker pose -> wrist angles

#: Default mounting: the marker lies on the back (dorsal side) of the hand, printed face dorsal
#: (marker z = wrist +z), its top edge pointing distally along the hand (marker y = wrist +x), so
#: its x axis points to the ulnar side (marker x = wrist -y).  Columns are the marker axes in
#: wrist coordinates, i.e. ``v_wrist = DEFAULT_MARKER_TO_WRIST @ v_marker``.
DEFAULT_MARKER_TO_WRIST = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
DEFAULT_MARKER_TO_WRIST.setflags(write=False)


@dataclasses.dataclass(frozen=True, eq=False)
class WristState:
    """Wrist configuration measured from one marker pose.

    - `angles_rad`: (2,) bending angles in rad, ``[plane 0 (radial +), plane 1 (extension +)]``.
    - `tip_displacement_m`: (3,) displacement of the disc-5 centre from its straight-wrist
      position, wrist coordinates, m.
    - `twist_rad`: rotation of the hand about its own axis (not actuated; a diagnostic of
      marker slip or a wrong mounting rotation), rad.
    """

    angles_rad: np.ndarray
    tip_displacement_m: np.ndarray
    twist_rad: float


def _quaternion_mean(rotations: Sequence[np.ndarray], weights: np.ndarray) -> np.ndarray:
    """Weighted chordal mean of rotations (Markley et al. 2007, eigenvector of sum w q q^T)."""
    acc = np.zeros((4, 4))
    for r, w in zip(rotations, weights):
        q = _matrix_to_quaternion(r)
        acc += w * np.outer(q, q)
    _, vecs = np.linalg.eigh(acc)
    return _quaternion_to_matrix(vecs[:, -1])


def _matrix_to_quaternion(r: np.ndarray) -> np.ndarray:
    rvec = cv2.Rodrigues(np.asarray(r, np.float64))[0].ravel()
    angle = float(np.linalg.norm(rvec))
    if angle < 1e-12:
        return np.array([1.0, 0.0, 0.0, 0.0])
    axis = rvec / angle
    return np.concatenate([[math.cos(angle / 2)], math.sin(angle / 2) * axis])


def _quaternion_to_matrix(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def record_zero(
    poses: Iterable[Pose | None],
    *,
    outlier_mads: float = 3.0,
    min_angle_rad: float = math.radians(0.2),
    min_distance_m: float = 0.5e-3,
) -> Pose:
    """Robust average of marker poses taken with the wrist held straight.

    ``None`` entries (frames where the marker was lost) are skipped.  A first estimate (chordal
    mean rotation, per-axis median position) ranks the poses; poses further than ``outlier_mads``
    scaled median absolute deviations from it, in angle or in distance, are dropped (the
    ``min_*`` floors stop a tight cluster from rejecting ordinary noise); the rest are averaged.

    **Returns:** the mean :class:`Pose` (its id is the most common id).
    """
    ps = [p for p in poses if p is not None]
    if not ps:
        raise ValueError("record_zero needs at least one pose; all frames were empty")
    rots = [p.rotation for p in ps]
    ts = np.stack([p.tvec for p in ps])
    r0 = _quaternion_mean(rots, np.ones(len(ps)))
    t0 = np.median(ts, axis=0)
    ang = np.array([rotation_angle(r0.T @ r) for r in rots])
    dist = np.linalg.norm(ts - t0, axis=1)

    def keep(x, floor):
        mad = 1.4826 * np.median(np.abs(x - np.median(x)))
        return x <= np.median(x) + max(outlier_mads * mad, floor)

    inl = keep(ang, min_angle_rad) & keep(dist, min_distance_m)
    r = _quaternion_mean([rots[i] for i in np.flatnonzero(inl)], np.ones(int(inl.sum())))
    t = ts[inl].mean(axis=0)
    ids, counts = np.unique([p.marker_id for p in ps], return_counts=True)
    return Pose.from_matrix(r, t, int(ids[np.argmax(counts)]))


class WristPoseEstimator:
    """Converts marker poses into wrist bending angles and tip displacement.

    **Arguments:**

    - `zero_pose`: marker pose with the wrist straight (see :func:`record_zero`).
    - `marker_to_wrist`: (3, 3) rotation taking marker-frame vectors to wrist-frame vectors,
      for the hand at the straight pose (default :data:`DEFAULT_MARKER_TO_WRIST`).
    - `marker_offset_m`: (3,) position of the marker centre relative to the disc-5 centre, in
      wrist coordinates at the straight pose (fixed to the hand), m.
    - `angles_from`: ``"rotation"`` (default: the marker's own rotation, below) or
      ``"constant-curvature"``: the angles whose constant-curvature marker pose best explains
      the whole measured pose, position included
      (:func:`softwrist_rig.kinematics.fit_wrist_angles`).  Use it when the camera may see the
      marker face-on, where the marker's tilt alone is ill-conditioned (rig/TRACKING.md).

    The hand's rotation relative to the straight pose, in wrist coordinates, is
    ``R_rel = M R0^T R M^T`` (``R0``, ``R``: zero and current marker rotations in the camera,
    ``M``: `marker_to_wrist`).  With ``d = R_rel x`` the direction of the hand axis:

    - ``angle_0 = atan2(d_y, d_x)`` and ``angle_1 = atan2(d_z, d_x)``: the projections of the
      hand axis onto the radial-ulnar (x-y) and flexion-extension (x-z) planes, the angles a
      goniometer reads in each plane.  They treat both planes alike (an Euler sequence would
      not), reduce to the planar bend angle for a bend in one plane, and ignore twist about the
      hand axis.
    - ``twist`` = the rotation about the hand axis left after the minimal rotation from x to d.
    - tip: ``c = t - R M^T p`` is the disc-5 centre in the camera (``p``: offset); its
      displacement ``M R0^T (c - c0)`` is expressed in the wrist frame, free of the lever arm.
    """

    def __init__(
        self,
        zero_pose: Pose,
        marker_to_wrist=DEFAULT_MARKER_TO_WRIST,
        marker_offset_m=(0.0, 0.0, 0.0),
        angles_from: str = "rotation",
    ):
        if angles_from not in ("rotation", "constant-curvature"):
            raise ValueError(
                f"angles_from must be 'rotation' or 'constant-curvature', got {angles_from!r}"
            )
        self.angles_from = angles_from
        if not isinstance(zero_pose, Pose):
            raise ValueError(f"zero_pose must be a Pose, got {type(zero_pose).__name__}")
        m = _frozen_array(marker_to_wrist, (3, 3), "marker_to_wrist")
        if not np.allclose(m.T @ m, np.eye(3), atol=1e-6) or np.linalg.det(m) <= 0:
            raise ValueError(
                "marker_to_wrist must be a proper rotation matrix (orthonormal, det +1)"
            )
        self.zero_pose = zero_pose
        self.marker_to_wrist = m
        self.marker_offset_m = _frozen_array(marker_offset_m, (3,), "marker_offset_m")
        r0 = zero_pose.rotation
        # Wrist-frame axes in camera coordinates, and the straight-wrist tip position.
        self._cam_to_wrist = m @ r0.T
        self._tip0 = zero_pose.tvec - r0 @ m.T @ self.marker_offset_m

    @classmethod
    def from_zero_poses(cls, poses: Iterable[Pose | None], **kwargs) -> WristPoseEstimator:
        """Build from several straight-wrist poses, averaged by :func:`record_zero`."""
        return cls(record_zero(poses), **kwargs)

    def relative_rotation(self, pose: Pose) -> np.ndarray:
        """(3, 3) hand rotation relative to the straight pose, wrist coordinates."""
        return self._cam_to_wrist @ pose.rotation @ self.marker_to_wrist.T

    def estimate(self, pose: Pose) -> WristState:
        """Bending angles (rad), tip displacement (m, wrist frame) and twist for one pose."""
        r_rel = self.relative_rotation(pose)
        d = r_rel[:, 0]
        angles = np.array([math.atan2(d[1], d[0]), math.atan2(d[2], d[0])])
        if self.angles_from == "constant-curvature":
            from .kinematics import fit_wrist_angles  # kinematics builds on this module

            angles = fit_wrist_angles(self, pose, angles)
        twist = _twist_about_x(r_rel)
        tip = pose.tvec - pose.rotation @ self.marker_to_wrist.T @ self.marker_offset_m
        disp = self._cam_to_wrist @ (tip - self._tip0)
        return WristState(angles, disp, twist)

    def angles(self, pose: Pose) -> np.ndarray:
        """(2,) bending angles in rad, ``[radial(+)/ulnar(-), extension(+)/flexion(-)]``."""
        return self.estimate(pose).angles_rad


def _twist_about_x(r_rel: np.ndarray) -> float:
    """Angle of ``S^T R_rel`` about x, where S is the minimal rotation taking x to ``R_rel x``."""
    d = r_rel[:, 0]
    x = np.array([1.0, 0.0, 0.0])
    axis = np.cross(x, d)
    s, c = float(np.linalg.norm(axis)), float(d[0])
    if s < 1e-12:
        swing = np.eye(3) if c > 0 else np.diag([-1.0, -1.0, 1.0])
    else:
        swing = cv2.Rodrigues(axis / s * math.atan2(s, c))[0]
    rest = swing.T @ r_rel  # a rotation about x
    return float(math.atan2(rest[2, 1], rest[1, 1]))
