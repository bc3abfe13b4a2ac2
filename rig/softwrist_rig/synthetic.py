"""Synthetic camera images of planar targets (ArUco markers, chessboards, ChArUco boards).

Used by the tests and by the hardware-in-the-loop simulation, which renders the hand marker at
the simulated wrist pose every control tick, so a frame must cost a few milliseconds.

How a frame is made (inverse mapping, so every pixel is exact under lens distortion):

1. For every pixel of the *distorted* image, the undistorted normalised ray ``(x, y)`` is computed
   once per set of intrinsics (``cv2.undistortPoints``, iterated to convergence) and cached.
2. The target plane ``z = 0`` of the target frame maps to normalised image coordinates by the
   homography ``H = [r1 r2 t]``; its inverse sends each ray to the plane point it sees, and a
   fixed affine map sends plane points to texel indices of the target's texture.
3. Only the bounding box of the target's projection is evaluated.  Each pixel integrates its
   area, as a sensor pixel does: texel boundaries become ramps one pixel wide (see ``_ramp``),
   or for fine textures ``supersample`` x ``supersample`` samples are averaged.  A plain regular
   sub-sample grid is not enough for tracking tests: along an edge parallel to the pixel rows its
   coverage error is the same in every pixel and biases the edge by up to 1/(2s) px.
4. Optical blur (Gaussian, ``blur_sigma`` px) and sensor noise (Gaussian, ``noise_std`` grey
   levels) are added and the result is quantised to ``uint8``.

Conventions: poses are OpenCV's (``rvec``, ``tvec`` take target-frame points to camera-frame
points, metres).  In the marker frame x points right, y up (towards the marker's top edge) and z
out of the printed face, the ArUco convention, with the origin at the marker centre.
"""

from __future__ import annotations

import functools
import math

import cv2
import numpy as np

from ._image import aruco_dictionary

__all__ = [
    "NoiseBank",
    "aruco_dictionary",
    "render_charuco",
    "render_chessboard",
    "render_marker",
    "render_planar",
]

# Grey levels of printed paper under room light seen by a typical auto-exposed camera: ink is not
# 0 and paper is not 255 (a full-range target would hide clipping problems).
INK = 25
PAPER = 225
BACKGROUND = 110


def _check_intrinsics(camera_matrix, dist_coeffs) -> tuple[np.ndarray, np.ndarray]:
    k = np.asarray(camera_matrix, dtype=np.float64)
    if k.shape != (3, 3) or not np.all(np.isfinite(k)):
        raise ValueError(f"camera_matrix must be a finite 3x3 array, got shape {k.shape}")
    if k[0, 0] <= 0 or k[1, 1] <= 0:
        raise ValueError(f"camera_matrix focal lengths must be positive, got {k[0, 0]}, {k[1, 1]}")
    d = np.asarray(dist_coeffs if dist_coeffs is not None else np.zeros(5), dtype=np.float64)
    d = d.reshape(-1)
    if d.size not in (4, 5, 8, 12, 14) or not np.all(np.isfinite(d)):
        raise ValueError(f"dist_coeffs must hold 4, 5, 8, 12 or 14 finite values, got {d.size}")
    return k, d


@functools.lru_cache(maxsize=8)
def _ray_map(k_bytes: bytes, d_bytes: bytes, width: int, height: int) -> np.ndarray:
    """Undistorted normalised coordinates of each pixel centre, (height, width, 2) float32."""
    k = np.frombuffer(k_bytes, dtype=np.float64).reshape(3, 3)
    d = np.frombuffer(d_bytes, dtype=np.float64)
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    pix = np.stack([u.ravel(), v.ravel()], axis=-1).reshape(-1, 1, 2)
    # The default 5 fixed-point iterations of undistortPoints leave ~0.1 px errors at the corners
    # of a lens with k1 ~ 0.1; iterate to convergence once, since the map is cached.
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)
    xy = cv2.undistortPoints(pix, k, d, criteria=crit)
    return xy.reshape(height, width, 2).astype(np.float32)


def render_planar(
    camera_matrix,
    dist_coeffs,
    rvec,
    tvec,
    texture: np.ndarray,
    texel_to_plane: np.ndarray,
    *,
    image_size: tuple[int, int] = (640, 480),
    background: float = BACKGROUND,
    blur_sigma: float = 0.7,
    noise_std: float = 2.0,
    supersample: int | None = None,
    rng: np.random.Generator | int | None = None,
    noise_bank: NoiseBank | None = None,
) -> np.ndarray:
    """Render a planar textured target at a pose.

    **Arguments:**

    - `camera_matrix`: (3, 3) intrinsics in pixels.
    - `dist_coeffs`: OpenCV distortion coefficients (4, 5, 8, 12 or 14 values) or ``None``.
    - `rvec`, `tvec`: (3,) pose of the target frame in the camera frame (rad, m).
    - `texture`: (rows, cols) uint8 image of the target, one value per texel.
    - `texel_to_plane`: (3, 3) affine map from continuous texel coordinates ``(col, row, 1)``
      (texel ``(i, j)`` covers ``[j, j+1) x [i, i+1)``) to plane coordinates ``(x, y, 1)`` in m.
    - `image_size`: ``(width, height)`` in pixels.
    - `background`: grey level outside the target.
    - `blur_sigma`: optical blur, Gaussian standard deviation in pixels (0: none).
    - `noise_std`: sensor noise, Gaussian standard deviation in grey levels (0: none).
    - `supersample`: ``None`` (default) box-filters each pixel analytically with one-pixel
      ramps at texel boundaries (fast and unbiased, needs texels larger than pixels, see
      ``_ramp``); an integer ``s`` instead averages ``s x s`` nearest-texel samples per pixel
      (for textures finer than the pixels, e.g. ChArUco boards).
    - `rng`: ``numpy.random.Generator`` or seed for the noise.
    - `noise_bank`: a :class:`NoiseBank` (its `image_size` and `background` must be these):
      the sensor noise is one of its fields, picked by `rng`, instead of a fresh draw, and
      only the target's box is computed per frame (`noise_std` is then the bank's). The
      image is then exactly the one a fresh draw equal to that field would give.

    **Returns:** (height, width) uint8 image.
    """
    k, d = _check_intrinsics(camera_matrix, dist_coeffs)
    width, height = (int(s) for s in image_size)
    if width <= 0 or height <= 0:
        raise ValueError(f"image_size must be positive (width, height), got {image_size}")
    rvec = np.asarray(rvec, dtype=np.float64).reshape(-1)
    tvec = np.asarray(tvec, dtype=np.float64).reshape(-1)
    if rvec.shape != (3,) or tvec.shape != (3,):
        raise ValueError(f"rvec and tvec must have 3 values, got {rvec.shape}, {tvec.shape}")
    texture = np.asarray(texture)
    if texture.ndim != 2 or texture.dtype != np.uint8:
        raise ValueError(f"texture must be a 2-D uint8 array, got {texture.dtype} {texture.shape}")
    a = np.asarray(texel_to_plane, dtype=np.float64)
    if a.shape != (3, 3):
        raise ValueError(f"texel_to_plane must be 3x3, got {a.shape}")
    s = None if supersample is None else int(supersample)
    if s is not None and s < 1:
        raise ValueError(f"supersample must be >= 1, got {supersample}")
    if blur_sigma < 0 or noise_std < 0:
        raise ValueError(f"blur_sigma and noise_std must be >= 0, got {blur_sigma}, {noise_std}")

    if noise_bank is not None and (
        noise_bank.image_size != (width, height) or noise_bank.background != float(background)
    ):
        raise ValueError(
            f"noise_bank is for image_size {noise_bank.image_size} and background "
            f"{noise_bank.background:g}, not {(width, height)} and {float(background):g}"
        )
    img = np.full((height, width), float(background), dtype=np.float32)
    box = None  # where img differs from the background
    rot, _ = cv2.Rodrigues(rvec)
    # The printed face is the side a reader of the texture (cols right, rows down) looks at; its
    # normal is -sign(det(a)) z in the plane frame.  A camera behind the sheet sees blank paper,
    # not a mirror image of the pattern that a detector might decode.
    if float(rot[:, 2] @ tvec) * np.sign(np.linalg.det(a[:2, :2])) < 0:
        texture = np.full_like(texture, texture.max())
    roi = _projected_bbox(k, d, rot, tvec, texture.shape, a, width, height)
    if roi is not None:
        x0, y0, x1, y1 = roi
        rays = _ray_map(k.tobytes(), d.tobytes(), width, height)
        homog = np.column_stack([rot[:, 0], rot[:, 1], tvec])  # plane (x, y, 1) -> ray
        g = (np.linalg.inv(a) @ np.linalg.inv(homog)).astype(np.float32)  # ray -> texel
        fill = round(background)
        if s is None:
            # One pixel of context each side for the texel-footprint differences.
            px0, py0 = max(x0 - 1, 0), max(y0 - 1, 0)
            px1, py1 = min(x1 + 1, width), min(y1 + 1, height)
            tu, tv, behind = _to_texels(g, rays[py0:py1, px0:px1])
            tu, tv = _ramp(tu, tv)
            tu[behind] = -10.0
            samples = cv2.remap(
                texture.astype(np.float32),
                tu,
                tv,
                interpolation=cv2.INTER_LINEAR,
                borderMode=cv2.BORDER_CONSTANT,
                borderValue=fill,
            )[y0 - py0 : y1 - py0, x0 - px0 : x1 - px0]
        else:
            # One pixel of context on each side so the interpolated sub-pixel rays at the ROI
            # border are interpolated, not clamped.
            px0, py0 = max(x0 - 1, 0), max(y0 - 1, 0)
            px1, py1 = min(x1 + 1, width), min(y1 + 1, height)
            patch = rays[py0:py1, px0:px1]
            # cv2.resize (INTER_LINEAR) samples the source at ((i + 0.5) / s - 0.5): the centres
            # of the s x s sub-pixels, exact enough since the ray map is smooth on a pixel scale.
            sub = cv2.resize(
                patch, ((px1 - px0) * s, (py1 - py0) * s), interpolation=cv2.INTER_LINEAR
            )
            sub = sub[(y0 - py0) * s : (y1 - py0) * s, (x0 - px0) * s : (x1 - px0) * s]
            tu, tv, behind = _to_texels(g, sub)
            tu[behind] = -10.0
            # remap's INTER_NEAREST rounds, so shift by half a texel: texel (i, j) covers
            # [j, j+1) x [i, i+1).
            samples = cv2.remap(
                texture,
                tu - 0.5,
                tv - 0.5,
                interpolation=cv2.INTER_NEAREST,
                borderMode=cv2.BORDER_CONSTANT,
                borderValue=fill,
            ).astype(np.float32)
            if s > 1:
                samples = cv2.resize(samples, (x1 - x0, y1 - y0), interpolation=cv2.INTER_AREA)
        img[y0:y1, x0:x1] = samples
        box = (x0, y0, x1, y1)
        if blur_sigma > 0:
            # Outside the target's box the image is constant, which blur leaves alone: blur only
            # the box plus the kernel's reach.
            r = int(np.ceil(4 * blur_sigma)) + 1
            bx0, by0 = max(x0 - r, 0), max(y0 - r, 0)
            bx1, by1 = min(x1 + r, width), min(y1 + r, height)
            img[by0:by1, bx0:bx1] = cv2.GaussianBlur(
                img[by0:by1, bx0:bx1], (0, 0), blur_sigma, borderType=cv2.BORDER_REPLICATE
            )
            box = (bx0, by0, bx1, by1)
    if noise_bank is not None:
        return noise_bank.apply(img, box, rng)
    if noise_std > 0:
        gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        img += _noise_field(gen, width, height, noise_std)
    np.clip(img, 0.0, 255.0, out=img)
    return cv2.convertScaleAbs(img)  # rounds to nearest, saturates to uint8


def _noise_field(gen: np.random.Generator, width: int, height: int, noise_std: float):
    """One frame of sensor noise (grey levels, float32): uniform bytes through a table of normal
    quantiles, 10x faster than standard_normal for a full frame, Gaussian to within the
    256-level quantisation (tails cut at 2.9 sigma)."""
    u = np.frombuffer(gen.bytes(width * height), dtype=np.uint8).reshape(height, width)
    return cv2.LUT(u, _NORMAL_QUANTILES) * np.float32(noise_std)


class NoiseBank:
    """`frames` fields of sensor noise, drawn once, for a camera that must render fast (the
    hardware-in-the-loop run renders a frame every control tick: at 200 Hz a fresh 640x480
    draw and the full-frame arithmetic around it are ~0.4 ms of the host's 5 ms, measured on
    the 2-core CPU).

    Each frame takes one of the fields, picked at random; the image outside the target's box
    is the background plus that field, quantised once here, so a frame only computes the
    target's box. Every frame's noise has the distribution of a fresh draw (that of
    :func:`render_planar`); what differs is that two frames share their noise with probability
    1 / `frames`, a correlation the tracker cannot exploit (it would need the same field *and*
    the marker at the same pixels).

    **Arguments:** `image_size` ``(width, height)``; `noise_std` grey levels (> 0);
    `frames` (>= 2); `background` grey level; `rng` generator or seed for the fields.
    Memory: 5 bytes per pixel per field (1.5 MiB per 640x480 field).
    """

    def __init__(
        self,
        image_size: tuple[int, int] = (640, 480),
        noise_std: float = 2.0,
        frames: int = 16,
        *,
        background: float = BACKGROUND,
        rng: np.random.Generator | int | None = None,
    ):
        width, height = (int(v) for v in image_size)
        if width <= 0 or height <= 0:
            raise ValueError(f"image_size must be positive (width, height), got {image_size}")
        if not (math.isfinite(noise_std) and noise_std > 0):
            raise ValueError(f"noise_std must be > 0 grey levels, got {noise_std}")
        if isinstance(frames, bool) or not isinstance(frames, int) or frames < 2:
            raise ValueError(f"frames must be an integer >= 2, got {frames!r}")
        gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        self.image_size = (width, height)
        self.noise_std = float(noise_std)
        self.background = float(background)
        self.fields = np.stack(
            [_noise_field(gen, width, height, self.noise_std) for _ in range(frames)]
        )
        plain = np.clip(self.fields + np.float32(background), 0.0, 255.0)
        self.frames = np.stack([cv2.convertScaleAbs(f) for f in plain])
        self.fields.setflags(write=False)
        self.frames.setflags(write=False)

    def __len__(self) -> int:
        return self.fields.shape[0]

    def apply(self, img: np.ndarray, box, rng) -> np.ndarray:
        """The uint8 frame of the noise-free float image `img`, equal to the background outside
        `box` ``(x0, y0, x1, y1)`` (or everywhere, `box` None), with a field picked by `rng`."""
        gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        j = int(gen.integers(len(self)))
        out = self.frames[j].copy()
        if box is not None:
            x0, y0, x1, y1 = box
            patch = img[y0:y1, x0:x1] + self.fields[j, y0:y1, x0:x1]
            np.clip(patch, 0.0, 255.0, out=patch)
            out[y0:y1, x0:x1] = cv2.convertScaleAbs(patch)
        return out


def _to_texels(g: np.ndarray, rays: np.ndarray):
    """Continuous texel coordinates seen along ``rays`` (..., 2), and a behind-camera mask."""
    xs, ys = rays[..., 0], rays[..., 1]
    w = g[2, 0] * xs + g[2, 1] * ys + g[2, 2]
    # The texel map is affine, so w is 1/depth of the plane point the ray meets: a ray meeting
    # the plane behind the camera (w <= 0) must not see the target.
    behind = w <= 0
    w = np.where(behind, np.float32(1.0), w)
    tu = (g[0, 0] * xs + g[0, 1] * ys + g[0, 2]) / w
    tv = (g[1, 0] * xs + g[1, 1] * ys + g[1, 2]) / w
    return tu, tv, behind


def _ramp(tu: np.ndarray, tv: np.ndarray):
    """Bilinear lookup coordinates that box-filter a texel grid over one pixel.

    A regular sub-sample grid quantises the coverage of an edge that runs along a pixel row to
    1/s, the same error for the whole edge, which biases corner fits by ~0.1 px.  Instead each
    texel boundary becomes a linear ramp exactly one pixel wide (the coverage of a box pixel by
    a half plane, for an axis-aligned edge) and texel interiors stay flat: write the coordinate
    between neighbouring texel centres as ``i + f`` and replace ``f`` by
    ``clip((f - 1/2) / w + 1/2, 0, 1)``, with ``w`` the texels spanned by one pixel (from the
    local Jacobian).  Valid while texels are larger than pixels (``w < 1``).  The ramp is
    symmetric about each boundary, so edges stay where they are.  Inputs are (H, W) texel
    coordinates at pixel centres with one pixel of context on each side.
    """
    out = []
    for t in (tu, tv):
        gy, gx = np.gradient(t)
        w = np.maximum(np.abs(gx) + np.abs(gy), np.float32(1e-3))
        x = t - np.float32(0.5)  # texel centres at integers, as remap's bilinear lookup wants
        i = np.floor(x)
        f = np.clip((x - i - np.float32(0.5)) / w + np.float32(0.5), 0.0, 1.0)
        out.append((i + f).astype(np.float32))
    return out[0], out[1]


def _normal_quantiles(n: int = 256) -> np.ndarray:
    """Standard-normal quantiles at ``(i + 0.5) / n``, by bisection on ``math.erf``."""
    p = (np.arange(n) + 0.5) / n
    lo, hi = np.full(n, -10.0), np.full(n, 10.0)
    erf = np.vectorize(math.erf)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        below = 0.5 * (1.0 + erf(mid / math.sqrt(2.0))) < p
        lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
    q = 0.5 * (lo + hi)
    # Rescale so the discrete distribution has unit variance exactly.
    return (q / q.std()).astype(np.float32)


_NORMAL_QUANTILES = _normal_quantiles()


def _projected_bbox(k, d, rot, tvec, tex_shape, a, width, height):
    """Pixel bounding box ``(x0, y0, x1, y1)`` (exclusive end) of the target, or ``None``."""
    rows, cols = tex_shape
    # Points along the outline, not just the corners: distortion bends straight edges outward.
    t = np.linspace(0.0, 1.0, 9)
    outline = np.concatenate(
        [
            np.column_stack([t * cols, np.zeros_like(t)]),
            np.column_stack([np.full_like(t, cols), t * rows]),
            np.column_stack([t * cols, np.full_like(t, rows)]),
            np.column_stack([np.zeros_like(t), t * rows]),
        ]
    )
    plane = (a @ np.column_stack([outline, np.ones(len(outline))]).T).T
    plane = plane[:, :2] / plane[:, 2:3]
    pts = np.column_stack([plane, np.zeros(len(plane))])
    cam = pts @ rot.T + tvec
    if np.any(cam[:, 2] <= 1e-6):
        # Part of the target is behind the camera: evaluate the whole frame (rare, never in the
        # rig's geometry) and let the per-pixel test sort it out.
        return 0, 0, width, height
    proj, _ = cv2.projectPoints(pts, cv2.Rodrigues(rot)[0], tvec, k, d)
    proj = proj.reshape(-1, 2)
    if not np.all(np.isfinite(proj)):
        return 0, 0, width, height
    pad = 2
    x0 = int(np.floor(proj[:, 0].min())) - pad
    y0 = int(np.floor(proj[:, 1].min())) - pad
    x1 = int(np.ceil(proj[:, 0].max())) + pad + 1
    y1 = int(np.ceil(proj[:, 1].max())) + pad + 1
    x0, y0 = max(x0, 0), max(y0, 0)
    x1, y1 = min(x1, width), min(y1, height)
    if x1 <= x0 or y1 <= y0:
        return None
    return x0, y0, x1, y1


@functools.lru_cache(maxsize=64)
def _marker_texture(dictionary: str, marker_id: int, margin_cells: int) -> np.ndarray:
    dic = aruco_dictionary(dictionary)
    n_ids = dic.bytesList.shape[0]
    if not 0 <= marker_id < n_ids:
        raise ValueError(f"marker_id {marker_id} out of range for {dictionary} (0..{n_ids - 1})")
    cells = dic.markerSize + 2  # data bits plus the one-bit black border
    bits = cv2.aruco.generateImageMarker(dic, marker_id, cells, borderBits=1)
    tex = np.where(bits > 127, PAPER, INK).astype(np.uint8)
    tex = np.pad(tex, margin_cells, constant_values=PAPER)
    tex.setflags(write=False)
    return tex


def render_marker(
    camera_matrix,
    dist_coeffs,
    rvec,
    tvec,
    marker_length_m: float,
    marker_id: int = 0,
    dictionary: str = "DICT_4X4_50",
    image_size: tuple[int, int] = (640, 480),
    blur_sigma: float = 0.7,
    noise_std: float = 2.0,
    rng: np.random.Generator | int | None = None,
    *,
    margin_cells: int = 1,
    background: float = BACKGROUND,
    supersample: int | None = None,
    noise_bank: NoiseBank | None = None,
) -> np.ndarray:
    """Synthetic camera image of a printed ArUco marker with a white quiet zone.

    **Arguments:**

    - `camera_matrix`: (3, 3) intrinsics in pixels; `dist_coeffs`: OpenCV distortion or ``None``.
    - `rvec`, `tvec`: (3,) marker pose in the camera frame (rad, m); marker frame x right, y up,
      z out of the face, origin at the marker centre.
    - `marker_length_m`: side of the black square (the ArUco marker length) in m.
    - `marker_id`, `dictionary`: which marker.
    - `image_size`: ``(width, height)`` in pixels.
    - `blur_sigma`: Gaussian optical blur in pixels; `noise_std`: sensor noise in grey levels.
    - `rng`: generator or seed for the noise.
    - `margin_cells`: width of the white margin round the black border, in marker cells.
    - `background`: grey level of the scene behind the paper.
    - `supersample`: pixel integration, see :func:`render_planar` (``None``: analytic ramps).
    - `noise_bank`: sensor noise from a :class:`NoiseBank`, see :func:`render_planar`.

    **Returns:** (height, width) uint8 grayscale image.
    """
    if not np.isfinite(marker_length_m) or marker_length_m <= 0:
        raise ValueError(f"marker_length_m must be positive, got {marker_length_m}")
    if int(margin_cells) < 0:
        raise ValueError(f"margin_cells must be >= 0, got {margin_cells}")
    tex = _marker_texture(dictionary, int(marker_id), int(margin_cells))
    cells = aruco_dictionary(dictionary).markerSize + 2
    cell = marker_length_m / cells
    half = marker_length_m / 2 + margin_cells * cell
    # texel (col, row) -> plane: x = -half + col * cell, y = +half - row * cell (rows go down).
    a = np.array([[cell, 0.0, -half], [0.0, -cell, half], [0.0, 0.0, 1.0]])
    return render_planar(
        camera_matrix,
        dist_coeffs,
        rvec,
        tvec,
        tex,
        a,
        image_size=image_size,
        background=background,
        blur_sigma=blur_sigma,
        noise_std=noise_std,
        supersample=supersample,
        rng=rng,
        noise_bank=noise_bank,
    )


def render_chessboard(
    camera_matrix, dist_coeffs, rvec, tvec, pattern_size: tuple[int, int], square_m: float,
    **render_options,
) -> np.ndarray:  # fmt: skip
    """Synthetic image of a chessboard with ``pattern_size = (cols, rows)`` inner corners.

    The board frame is the one ``calibration.chessboard_object_points`` uses: origin at the first
    inner corner, x along a row of corners, y down the columns, z into the board (so a board facing
    the camera has ``rvec ~ 0``).  The board has ``cols + 1`` by ``rows + 1`` squares of
    ``square_m`` metres and a white margin of one square.  `render_options` go to
    :func:`render_planar` (``image_size``, ``blur_sigma``, ``noise_std``, ``rng``,
    ``supersample``).  Returns a (height, width) uint8 image.
    """
    cols, rows = (int(v) for v in pattern_size)
    if cols < 2 or rows < 2:
        raise ValueError(f"pattern_size needs at least 2x2 inner corners, got {pattern_size}")
    if not np.isfinite(square_m) or square_m <= 0:
        raise ValueError(f"square_m must be positive, got {square_m}")
    ii, jj = np.meshgrid(np.arange(rows + 1), np.arange(cols + 1), indexing="ij")
    board = np.where((ii + jj) % 2 == 0, INK, PAPER).astype(np.uint8)
    tex = np.pad(board, 1, constant_values=PAPER)
    # texel (col, row) -> plane: the first inner corner is at texel (2, 2).
    a = np.array([[square_m, 0.0, -2 * square_m], [0.0, square_m, -2 * square_m], [0, 0, 1.0]])
    return render_planar(camera_matrix, dist_coeffs, rvec, tvec, tex, a, **render_options)


def render_charuco(
    camera_matrix, dist_coeffs, rvec, tvec, board: cv2.aruco.CharucoBoard, *,
    texels_per_square: int = 8, **render_options,
) -> np.ndarray:  # fmt: skip
    """Synthetic image of a ChArUco board, in the board frame of ``board.getObjPoints``.

    That frame has its origin at the board's outer top-left corner, x along the squares of the
    first row, y down, z into the board.  A white margin of one square surrounds the board.
    The texture has ``texels_per_square`` texels per square; markers and their margins must
    land on whole texels, one texel per marker cell for the default ramp filtering (e.g. a 4x4
    marker of 0.75 squares with 8 texels per square), otherwise ``ValueError``.
    `render_options` go to :func:`render_planar`, as for :func:`render_chessboard`.
    """
    sx, sy = board.getChessboardSize()
    sq = board.getSquareLength()
    t = int(texels_per_square)
    marker_texels = board.getMarkerLength() / sq * t
    cells = board.getDictionary().markerSize + 2
    if abs(marker_texels - round(marker_texels)) > 1e-6 or (t - round(marker_texels)) % 2:
        raise ValueError(
            f"texels_per_square={t} puts the {board.getMarkerLength()} m markers of the "
            f"{sq} m squares off the texel grid"
        )
    if render_options.get("supersample") is None and round(marker_texels) % cells:
        raise ValueError(
            f"ramp filtering needs whole texels per marker cell: {marker_texels:g} texels for "
            f"{cells} cells; pass supersample=3 or another texels_per_square"
        )
    img = board.generateImage((sx * t, sy * t), marginSize=0, borderBits=1)
    tex = np.where(img > 127, PAPER, INK).astype(np.uint8)
    tex = np.pad(tex, t, constant_values=PAPER)
    texel = sq / t
    a = np.array([[texel, 0.0, -sq], [0.0, texel, -sq], [0.0, 0.0, 1.0]])
    return render_planar(camera_matrix, dist_coeffs, rvec, tvec, tex, a, **render_options)
