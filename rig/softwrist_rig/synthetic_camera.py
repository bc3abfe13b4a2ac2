"""A ``cv2.VideoCapture``-like camera that renders the hand marker (tests, HIL simulation)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .synthetic import BACKGROUND, NoiseBank, render_marker
from .tracking import Pose

__all__ = ["SyntheticCamera"]


class SyntheticCamera:
    """A ``cv2.VideoCapture``-like camera that renders the hand marker at a supplied pose.

    **Arguments:**

    - `camera_matrix` (3, 3) px, `dist_coeffs`: intrinsics (as :class:`MarkerTracker`).
    - `marker_length_m`: side of the marker's black square, m.
    - `pose_fn`: called once per :meth:`read` with no arguments; returns ``(rvec, tvec)``
      (rad, m; marker -> camera) or a :class:`~softwrist_rig.tracking.Pose`, or ``None`` for
      "marker not in view" (an empty scene is rendered).  The hardware-in-the-loop simulation
      drives it from the plant, e.g. with :func:`marker_pose_from_wrist`.
    - `marker_id`, `dictionary`, `image_size` (w, h), `blur_sigma` px, `noise_std` grey levels,
      `seed`: rendering options of :func:`~softwrist_rig.synthetic.render_marker`.
    - `fail_fn`: optional ``() -> bool``; when it returns True, :meth:`read` returns
      ``(False, None)`` like a camera that dropped a frame.
    - `noise_frames`: 0 (default) draws fresh sensor noise for every frame; ``N >= 2`` draws
      `N` fields once (a :class:`~softwrist_rig.synthetic.NoiseBank`, from `seed`) and gives
      each frame one of them, so that a frame only computes the marker's box (the HIL camera:
      0.8 -> 0.4 ms a frame, see ``NoiseBank``).
    """

    def __init__(
        self,
        camera_matrix,
        dist_coeffs,
        marker_length_m: float,
        pose_fn: Callable[[], object],
        *,
        marker_id: int = 0,
        dictionary: str = "DICT_4X4_50",
        image_size: tuple[int, int] = (640, 480),
        blur_sigma: float = 0.7,
        noise_std: float = 2.0,
        seed: int = 0,
        fail_fn: Callable[[], bool] | None = None,
        noise_frames: int = 0,
    ):
        self.camera_matrix = np.asarray(camera_matrix, np.float64)
        self.dist_coeffs = None if dist_coeffs is None else np.asarray(dist_coeffs, np.float64)
        self.marker_length_m = float(marker_length_m)
        self.pose_fn = pose_fn
        self.marker_id = int(marker_id)
        self.dictionary = dictionary
        self.image_size = (int(image_size[0]), int(image_size[1]))
        self.blur_sigma = float(blur_sigma)
        self.noise_std = float(noise_std)
        self.fail_fn = fail_fn
        self._rng = np.random.default_rng(seed)
        if isinstance(noise_frames, bool) or not isinstance(noise_frames, int) or noise_frames < 0:
            raise ValueError(f"noise_frames must be 0 or an integer >= 2, got {noise_frames!r}")
        self.noise_bank = (
            NoiseBank(self.image_size, self.noise_std, noise_frames, rng=self._rng)
            if noise_frames and self.noise_std > 0
            else None
        )
        self.frames = 0
        self._open = True

    def isOpened(self) -> bool:
        return self._open

    def release(self) -> None:
        self._open = False

    def read(self) -> tuple[bool, np.ndarray | None]:
        """``(ok, (h, w) uint8 image)``; ``(False, None)`` when released or `fail_fn` says so."""
        if not self._open or (self.fail_fn is not None and self.fail_fn()):
            return False, None
        self.frames += 1
        pose = self.pose_fn()
        if pose is None and self.noise_bank is not None:
            return True, self.noise_bank.apply(np.zeros(0, np.float32), None, self._rng)
        if pose is None:
            w, h = self.image_size
            img = np.full((h, w), BACKGROUND, np.float64)
            img += self._rng.normal(0.0, self.noise_std, img.shape)
            return True, np.clip(np.rint(img), 0, 255).astype(np.uint8)
        if isinstance(pose, Pose):
            rvec, tvec = pose.rvec, pose.tvec
        else:
            rvec, tvec = pose  # type: ignore[misc]  # (rvec, tvec), as documented
        img = render_marker(
            self.camera_matrix,
            self.dist_coeffs,
            rvec,
            tvec,
            self.marker_length_m,
            marker_id=self.marker_id,
            dictionary=self.dictionary,
            image_size=self.image_size,
            blur_sigma=self.blur_sigma,
            noise_std=self.noise_std,
            rng=self._rng,
            noise_bank=self.noise_bank,
        )
        return True, img
