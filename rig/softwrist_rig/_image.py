"""Image helpers shared by tracking, calibration and the renderer (no rendering here)."""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["aruco_dictionary", "as_gray"]


def as_gray(image: np.ndarray) -> np.ndarray:
    """(H, W) uint8 view of a grayscale, (H, W, 1) or (H, W, 3) BGR uint8 image."""
    img = np.asarray(image)
    if img.dtype != np.uint8:
        raise ValueError(f"image must be uint8, got {img.dtype}")
    if img.ndim == 2:
        return img
    if img.ndim == 3 and img.shape[2] == 1:
        return img[:, :, 0]
    if img.ndim == 3 and img.shape[2] == 3:
        return cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    raise ValueError(f"image must be (H, W) grayscale or (H, W, 3) BGR, got shape {img.shape}")


def aruco_dictionary(name: str) -> cv2.aruco.Dictionary:
    """Predefined ArUco dictionary by its OpenCV name, e.g. ``"DICT_4X4_50"``.

    Raises ``ValueError`` naming the unknown dictionary.
    """
    if not isinstance(name, str) or not name.startswith("DICT_") or not hasattr(cv2.aruco, name):
        known = sorted(n for n in dir(cv2.aruco) if n.startswith("DICT_"))
        raise ValueError(f"unknown ArUco dictionary {name!r}; known: {', '.join(known)}")
    return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, name))
