"""Camera intrinsics for the rig: calibrate from chessboard or ChArUco images, save/load JSON.

The JSON file holds ``camera_matrix`` (3x3, px), ``dist_coeffs`` (OpenCV order k1, k2, p1, p2,
k3, ...), ``image_size`` ([width, height], px), ``rms_error_px`` (RMS reprojection error of the
calibration) and ``pattern`` (a description of the target used).  It is written atomically (a
temporary file in the same directory, then ``os.replace``) so a crash never leaves a truncated
file where the tracker will look for one.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from ._atomic import atomic_open
from ._image import as_gray

__all__ = [
    "CameraCalibration",
    "calibrate_charuco",
    "calibrate_chessboard",
    "chessboard_object_points",
    "find_chessboard",
    "load_calibration",
    "save_calibration",
]

FORMAT_VERSION = 1


@dataclasses.dataclass(frozen=True, eq=False)
class CameraCalibration:
    """Pinhole intrinsics with OpenCV distortion.

    - `camera_matrix`: (3, 3) in px.
    - `dist_coeffs`: (n,) with n in 4, 5, 8, 12, 14.
    - `image_size`: ``(width, height)`` in px.
    - `rms_error_px`: RMS reprojection error of the calibration, px.
    - `pattern`: description of the calibration target (free-form JSON object).
    - `n_images`: number of images that contributed.
    """

    camera_matrix: np.ndarray
    dist_coeffs: np.ndarray
    image_size: tuple[int, int]
    rms_error_px: float
    pattern: dict
    n_images: int = 0

    def __post_init__(self):
        k = np.array(self.camera_matrix, dtype=np.float64)
        d = np.array(self.dist_coeffs, dtype=np.float64).reshape(-1)
        if k.shape != (3, 3):
            raise ValueError(f"camera_matrix must be 3x3, got shape {k.shape}")
        if not np.all(np.isfinite(k)) or not np.all(np.isfinite(d)):
            raise ValueError("camera_matrix and dist_coeffs must be finite (no NaN or inf)")
        if k[0, 0] <= 0 or k[1, 1] <= 0 or k[2, 2] != 1.0 or np.any(k[[1, 2, 2], [0, 0, 1]] != 0):
            raise ValueError(
                "camera_matrix must be [[fx, s, cx], [0, fy, cy], [0, 0, 1]] with fx, fy > 0, "
                f"got {k.tolist()}"
            )
        if d.size not in (4, 5, 8, 12, 14):
            raise ValueError(f"dist_coeffs must hold 4, 5, 8, 12 or 14 values, got {d.size}")
        size = _image_size(self.image_size)
        rms = float(self.rms_error_px)
        if not math.isfinite(rms) or rms < 0:
            raise ValueError(f"rms_error_px must be finite and >= 0, got {self.rms_error_px}")
        if not isinstance(self.pattern, dict):
            raise ValueError(f"pattern must be a dict, got {type(self.pattern).__name__}")
        k.setflags(write=False)
        d.setflags(write=False)
        object.__setattr__(self, "camera_matrix", k)
        object.__setattr__(self, "dist_coeffs", d)
        object.__setattr__(self, "image_size", size)
        object.__setattr__(self, "rms_error_px", rms)
        object.__setattr__(self, "n_images", int(self.n_images))


def _image_size(value) -> tuple[int, int]:
    """(width, height) as two positive integer pixel counts below 2^16; ``ValueError`` for
    anything else (1e400, 1.5, strings, a wrong length)."""
    try:
        w, h = value
    except (TypeError, ValueError):
        raise ValueError(f"image_size must be (width, height), got {value!r:.60}") from None
    out = []
    for v in (w, h):
        if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
            raise ValueError(f"image_size must hold two pixel counts, got {value!r:.60}")
        if not (math.isfinite(float(v)) and float(v) == round(float(v)) and 0 < v < 65536):
            raise ValueError(
                f"image_size must be whole pixel counts in 1..65535, got {value!r:.60}"
            )
        out.append(int(v))
    return out[0], out[1]


def chessboard_object_points(pattern_size: tuple[int, int], square_m: float) -> np.ndarray:
    """(cols * rows, 3) inner-corner positions in the board frame, m.

    Origin at the first inner corner, x along a row of corners, y down the columns, z into the
    board; the order is row by row, as ``cv2.findChessboardCorners`` returns them.
    """
    cols, rows = (int(v) for v in pattern_size)
    if cols < 2 or rows < 2:
        raise ValueError(f"pattern_size needs at least 2x2 inner corners, got {pattern_size}")
    if not math.isfinite(square_m) or square_m <= 0:
        raise ValueError(f"square_m must be positive, got {square_m}")
    jj, ii = np.meshgrid(np.arange(cols), np.arange(rows))
    pts = np.column_stack([jj.ravel() * square_m, ii.ravel() * square_m, np.zeros(cols * rows)])
    return pts.astype(np.float32)


def find_chessboard(image: np.ndarray, pattern_size: tuple[int, int]) -> np.ndarray | None:
    """(cols * rows, 2) sub-pixel inner corners in px, or ``None`` if the board is not found."""
    gray = as_gray(image)
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    found, corners = cv2.findChessboardCorners(
        gray, tuple(int(v) for v in pattern_size), flags=flags
    )
    if not found:
        return None
    # Chessboard corners are X junctions, where cornerSubPix is unbiased (unlike marker corners).
    crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 50, 1e-4)
    corners = cv2.cornerSubPix(gray, corners, (5, 5), (-1, -1), crit)
    return corners.reshape(-1, 2)


def _check_images(images: Sequence[np.ndarray]) -> tuple[int, int]:
    if len(images) == 0:
        raise ValueError("need at least one calibration image")
    shapes = {np.asarray(im).shape[:2] for im in images}
    if len(shapes) != 1:
        raise ValueError(f"all calibration images must have the same size, got {sorted(shapes)}")
    h, w = shapes.pop()
    return w, h


def _run_calibration(obj, img, size, flags, pattern, n_images) -> CameraCalibration:
    if len(obj) < 3:
        raise ValueError(
            f"calibration needs the pattern in at least 3 images, found it in {len(obj)}"
        )
    rms, k, d, _, _ = cv2.calibrateCamera(obj, img, size, None, None, flags=flags)
    return CameraCalibration(k, d.ravel(), size, rms, pattern, n_images)


def calibrate_chessboard(
    images: Sequence[np.ndarray],
    pattern_size: tuple[int, int],
    square_m: float,
    *,
    flags: int = 0,
) -> CameraCalibration:
    """Intrinsics from chessboard images.

    **Arguments:**

    - `images`: uint8 grayscale or BGR images, all the same size.
    - `pattern_size`: ``(cols, rows)`` inner corners.
    - `square_m`: side of a square in m (sets the scale of the extrinsics only).
    - `flags`: ``cv2.calibrateCamera`` flags (e.g. ``cv2.CALIB_FIX_K3``).

    Images in which the board is not found are skipped; at least 3 must remain.
    """
    size = _check_images(images)
    objp = chessboard_object_points(pattern_size, square_m)
    obj, img = [], []
    for im in images:
        c = find_chessboard(im, pattern_size)
        if c is not None:
            obj.append(objp)
            img.append(c.astype(np.float32))
    pattern = {
        "type": "chessboard",
        "inner_corners": [int(v) for v in pattern_size],
        "square_m": float(square_m),
    }
    return _run_calibration(obj, img, size, flags, pattern, len(obj))


def calibrate_charuco(
    images: Sequence[np.ndarray],
    board: cv2.aruco.CharucoBoard,
    *,
    flags: int = 0,
    min_corners: int = 6,
) -> CameraCalibration:
    """Intrinsics from ChArUco board images (OpenCV >= 4.7 ``CharucoDetector``).

    Images with fewer than `min_corners` ChArUco corners are skipped; at least 3 must remain.
    Works with partly occluded boards, unlike a chessboard.
    """
    size = _check_images(images)
    detector = cv2.aruco.CharucoDetector(board)
    obj, img = [], []
    for im in images:
        ch_corners, ch_ids, _, _ = detector.detectBoard(as_gray(im))
        if ch_ids is None or len(ch_ids) < min_corners:
            continue
        o, p = board.matchImagePoints(ch_corners, ch_ids)  # pyright: ignore[reportCallIssue, reportArgumentType]  # cv2 stubs want a corner list; one array is what OpenCV takes
        obj.append(o.astype(np.float32))
        img.append(p.astype(np.float32))
    sx, sy = board.getChessboardSize()
    pattern = {
        "type": "charuco",
        "squares": [int(sx), int(sy)],
        "square_m": float(board.getSquareLength()),
        "marker_m": float(board.getMarkerLength()),
    }
    return _run_calibration(obj, img, size, flags, pattern, len(obj))


def save_calibration(path: str | os.PathLike, calib: CameraCalibration) -> None:
    """Write `calib` to `path` as JSON atomically (temp file in the same folder, os.replace)."""
    path = Path(path)
    doc = {
        "format_version": FORMAT_VERSION,
        "camera_matrix": calib.camera_matrix.tolist(),
        "dist_coeffs": calib.dist_coeffs.tolist(),
        "image_size": list(calib.image_size),
        "rms_error_px": calib.rms_error_px,
        "n_images": calib.n_images,
        "pattern": calib.pattern,
    }
    text = json.dumps(doc, indent=2, allow_nan=False)
    with atomic_open(path, "w") as f:
        f.write(text)


def load_calibration(path: str | os.PathLike) -> CameraCalibration:
    """Read a calibration written by :func:`save_calibration`; validates shapes, refuses NaN."""
    path = Path(path)

    def refuse(token):
        raise ValueError(f"{path}: non-finite number {token} in calibration file")

    try:
        doc = json.loads(path.read_text(encoding="utf-8"), parse_constant=refuse)
    except json.JSONDecodeError as e:
        raise ValueError(f"{path}: not valid JSON ({e})") from None
    if not isinstance(doc, dict):
        raise ValueError(f"{path}: expected a JSON object")
    missing = [
        k for k in ("camera_matrix", "dist_coeffs", "image_size", "rms_error_px") if k not in doc
    ]
    if missing:
        raise ValueError(f"{path}: missing fields {missing}")
    if doc.get("format_version", FORMAT_VERSION) != FORMAT_VERSION:
        raise ValueError(f"{path}: unsupported format_version {doc['format_version']}")
    try:
        k = np.array(doc["camera_matrix"], dtype=np.float64)
        d = np.array(doc["dist_coeffs"], dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise ValueError(
            f"{path}: camera_matrix / dist_coeffs are not numeric arrays ({e})"
        ) from None
    if d.ndim != 1:
        raise ValueError(f"{path}: dist_coeffs must be a flat list, got shape {d.shape}")
    try:
        return CameraCalibration(
            k,
            d,
            tuple(doc["image_size"]),
            doc["rms_error_px"],
            doc.get("pattern", {}),
            doc.get("n_images", 0),
        )
    except (TypeError, ValueError, OverflowError) as e:
        raise ValueError(f"{path}: {e}") from None
