"""Region-of-interest marker tracking: search round the last detection first (host-path speed)."""

from __future__ import annotations

import math

import numpy as np

from .tracking import MarkerTracker, Pose

__all__ = ["RoiTracker"]


class RoiTracker:
    """A :class:`~softwrist_rig.tracking.MarkerTracker` that first searches a window round the
    previous detection, and the full frame only when that fails.

    The window is cut from the image and handed to a MarkerTracker whose principal point is
    shifted by the window's origin, which is exact (lens distortion acts on normalised
    coordinates, so the same pixels give the same rays): the pose, the refinement and the
    plausibility checks are those of the full-frame tracker.  ArUco detection on a 640x480
    frame is about half of the default ("edges") tracker's cost; on the window it is a tenth
    (measurements in rig/WEIGHTS.md, "Runtime timing").

    **Arguments:** those of MarkerTracker (`camera_matrix`, `dist_coeffs`, `marker_length_m`,
    keyword options), plus `roi_margin`: window = the previous corners' bounding box grown by
    this fraction of its larger side on every side; `roi_grid` px: window origins are snapped
    to this grid so a few shifted trackers are cached and reused.
    """

    def __init__(
        self,
        camera_matrix,
        dist_coeffs,
        marker_length_m: float,
        *,
        roi_margin: float = 0.6,
        roi_grid: int = 16,
        **tracker_kwargs,
    ):
        if not roi_margin > 0:
            raise ValueError(f"roi_margin must be > 0, got {roi_margin}")
        if int(roi_grid) < 1:
            raise ValueError(f"roi_grid must be >= 1 px, got {roi_grid}")
        self._cls = MarkerTracker
        self._args = (dist_coeffs, marker_length_m)
        self._kwargs = tracker_kwargs
        self.full = MarkerTracker(camera_matrix, dist_coeffs, marker_length_m, **tracker_kwargs)
        self.camera_matrix = self.full.camera_matrix
        self.roi_margin = float(roi_margin)
        self.roi_grid = int(roi_grid)
        self._shifted: dict[tuple[int, int], MarkerTracker] = {}
        self.roi_hits = 0
        self.full_searches = 0

    def _tracker_at(self, x0: int, y0: int):
        key = (x0, y0)
        tr = self._shifted.get(key)
        if tr is None:
            if len(self._shifted) >= 256:
                self._shifted.clear()
            k = self.camera_matrix.copy()
            k[0, 2] -= x0
            k[1, 2] -= y0
            tr = self._shifted[key] = self._cls(k, *self._args, **self._kwargs)
        return tr

    def estimate(self, image: np.ndarray, previous=None):
        """As :meth:`MarkerTracker.estimate`; corners are reported in full-image px."""
        corners = None if previous is None else previous.corners_px
        if corners is not None:
            h, w = image.shape[:2]
            lo, hi = corners.min(axis=0), corners.max(axis=0)
            pad = self.roi_margin * float(np.max(hi - lo))
            g = self.roi_grid
            x0 = max(0, int((lo[0] - pad) // g) * g)
            y0 = max(0, int((lo[1] - pad) // g) * g)
            x1 = min(w, math.ceil((hi[0] + pad) / g) * g)
            y1 = min(h, math.ceil((hi[1] + pad) / g) * g)
            if x1 - x0 >= 16 and y1 - y0 >= 16:
                pose = self._tracker_at(x0, y0).estimate(image[y0:y1, x0:x1], previous)
                if pose is not None and pose.corners_px is not None:
                    self.roi_hits += 1
                    return Pose(
                        pose.rvec,
                        pose.tvec,
                        pose.marker_id,
                        pose.reprojection_error_px,
                        pose.corners_px + np.array([x0, y0], np.float64),
                    )
        self.full_searches += 1
        return self.full.estimate(image, previous)
