"""softwrist_rig.calibration: intrinsics from synthetic chessboard / ChArUco renders, JSON I/O."""

import json
import os

import cv2
import numpy as np
import pytest

from softwrist_rig.calibration import (
    CameraCalibration,
    calibrate_charuco,
    calibrate_chessboard,
    load_calibration,
    save_calibration,
)
from softwrist_rig.synthetic import render_charuco, render_chessboard

# Deliberately fx != fy and an off-centre principal point, so swapped or defaulted values fail.
K = np.array([[615.0, 0.0, 322.0], [0.0, 612.0, 238.0], [0.0, 0.0, 1.0]])
D = np.array([0.08, -0.15, 0.001, -0.0005, 0.05])


def board_views(n, centre, seed, dist=(0.35, 0.55)):
    """Random board poses: tilted up to ~30 deg per axis, centred near the optical axis."""
    rng = np.random.default_rng(seed)
    for _ in range(n):
        r = cv2.Rodrigues(rng.uniform(-0.5, 0.5, 3))[0]
        t = np.array([rng.uniform(-0.06, 0.06), rng.uniform(-0.04, 0.04), rng.uniform(*dist)])
        yield cv2.Rodrigues(r)[0].ravel(), t - r @ centre


def test_chessboard_recovers_intrinsics():
    pattern, sq = (9, 6), 0.025
    centre = np.array([4 * sq, 2.5 * sq, 0.0])
    imgs = [
        render_chessboard(K, D, rv, tv, pattern, sq, rng=i)
        for i, (rv, tv) in enumerate(board_views(14, centre, seed=0))
    ]
    cal = calibrate_chessboard(imgs, pattern, sq)
    # Measured: fx, fy within 0.2 px, cx, cy within 0.3 px, RMS 0.04 px.
    assert cal.n_images >= 12
    assert abs(cal.camera_matrix[0, 0] - K[0, 0]) < 1.0
    assert abs(cal.camera_matrix[1, 1] - K[1, 1]) < 1.0
    assert abs(cal.camera_matrix[0, 2] - K[0, 2]) < 1.0
    assert abs(cal.camera_matrix[1, 2] - K[1, 2]) < 1.0
    assert abs(cal.dist_coeffs[0] - D[0]) < 0.01
    assert cal.rms_error_px < 0.2
    assert cal.image_size == (640, 480)
    assert cal.pattern["type"] == "chessboard"


def test_charuco_recovers_intrinsics():
    board = cv2.aruco.CharucoBoard(
        (7, 5), 0.03, 0.0225, cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
    )
    centre = np.array([3.5 * 0.03, 2.5 * 0.03, 0.0])
    imgs = [
        render_charuco(K, D, rv, tv, board, rng=i)
        for i, (rv, tv) in enumerate(board_views(14, centre, seed=1, dist=(0.35, 0.5)))
    ]
    cal = calibrate_charuco(imgs, board)
    # Measured: fx, fy within 0.9 px, cx, cy within 1.3 px, RMS 0.05 px (ChArUco corners come
    # from fewer, smaller squares than the chessboard's, hence the wider bound).
    assert cal.n_images >= 12
    assert abs(cal.camera_matrix[0, 0] - K[0, 0]) < 1.5
    assert abs(cal.camera_matrix[1, 1] - K[1, 1]) < 1.5
    assert abs(cal.camera_matrix[0, 2] - K[0, 2]) < 1.5
    assert abs(cal.camera_matrix[1, 2] - K[1, 2]) < 1.5
    assert cal.pattern["type"] == "charuco"


def test_calibration_needs_three_views():
    img = np.full((480, 640), 110, np.uint8)
    with pytest.raises(ValueError, match="at least 3"):
        calibrate_chessboard([img] * 4, (9, 6), 0.025)
    with pytest.raises(ValueError, match="at least one"):
        calibrate_chessboard([], (9, 6), 0.025)
    with pytest.raises(ValueError, match="same size"):
        calibrate_chessboard([img, img[:100]], (9, 6), 0.025)


def make_calib():
    return CameraCalibration(K, D, (640, 480), 0.05, {"type": "chessboard"}, 12)


def test_save_load_round_trip(tmp_path):
    path = tmp_path / "cam.json"
    save_calibration(path, make_calib())
    got = load_calibration(path)
    np.testing.assert_array_equal(got.camera_matrix, K)
    np.testing.assert_array_equal(got.dist_coeffs, D)
    assert got.image_size == (640, 480)
    assert got.rms_error_px == 0.05 and got.n_images == 12
    assert got.pattern == {"type": "chessboard"}
    # Atomic write leaves no temporary files behind, and overwriting works.
    save_calibration(path, make_calib())
    assert os.listdir(tmp_path) == ["cam.json"]


def test_load_rejects_bad_files(tmp_path):
    path = tmp_path / "cam.json"
    save_calibration(path, make_calib())
    good = json.loads(path.read_text())

    def write(doc_text):
        path.write_text(doc_text)
        return path

    bad = dict(good, camera_matrix=[[615.0, 0.0], [0.0, 612.0]])
    with pytest.raises(ValueError, match="camera_matrix"):
        load_calibration(write(json.dumps(bad)))
    bad = dict(good, dist_coeffs=[0.1, 0.2, 0.3])
    with pytest.raises(ValueError, match="dist_coeffs"):
        load_calibration(write(json.dumps(bad)))
    text = json.dumps(good).replace("0.08", "NaN", 1)
    with pytest.raises(ValueError, match="NaN"):
        load_calibration(write(text))
    bad = {k: v for k, v in good.items() if k != "image_size"}
    with pytest.raises(ValueError, match="image_size"):
        load_calibration(write(json.dumps(bad)))
    with pytest.raises(ValueError, match="JSON"):
        load_calibration(write("{not json"))


def test_calibration_validates():
    with pytest.raises(ValueError, match="finite"):
        CameraCalibration(np.full((3, 3), np.nan), D, (640, 480), 0.1, {})
    with pytest.raises(ValueError, match="image_size"):
        CameraCalibration(K, D, (640, 0), 0.1, {})
    with pytest.raises(OSError):
        save_calibration("/nonexistent-dir/cam.json", make_calib())
