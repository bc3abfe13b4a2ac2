"""softwrist_rig.tracking on synthetic renders, and the marker-pose -> wrist-angle conversion."""

import math

import cv2
import numpy as np
import pytest

from softwrist_rig.kinematics import marker_pose_from_wrist
from softwrist_rig.scene import DEFAULT_INTRINSICS, MARKER_OFFSET_M
from softwrist_rig.synthetic import render_marker
from softwrist_rig.tracking import (
    DEFAULT_MARKER_TO_WRIST,
    MarkerTracker,
    Pose,
    WristPoseEstimator,
    record_zero,
    rotation_angle,
)

# A RealSense-like 640x480 colour camera (the paper's rig uses a depth camera) with mild
# distortion, so the tests exercise the distortion path of both renderer and tracker.
K, D = DEFAULT_INTRINSICS
L = 0.028  # marker side, m
MARKER_ID = 3
POS_TOL_M = 1e-3
ANG_TOL_DEG = 1.0


def rot(v):
    return cv2.Rodrigues(np.asarray(v, dtype=np.float64))[0]


def marker_poses(n, tilts_deg, seed, dist=(0.2, 0.45)):
    """Marker poses: centre at a random pixel of the central 60 % of the image, at a random
    distance in `dist`, face tilted by ``tilts_deg[i % len]`` from the line of sight about a random
    axis, random spin about its normal."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        d = rng.uniform(*dist)
        u, v = rng.uniform(0.2, 0.8) * 640, rng.uniform(0.2, 0.8) * 480
        ray = np.array([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], 1.0])
        ray /= np.linalg.norm(ray)
        z = -ray  # marker normal facing the camera
        x = np.cross([0.0, 1.0, 0.0], z)
        x /= np.linalg.norm(x)
        r0 = np.column_stack([x, np.cross(z, x), z])
        tilt = math.radians(tilts_deg[i % len(tilts_deg)])
        az, spin = rng.uniform(0, 2 * np.pi), rng.uniform(-np.pi, np.pi)
        r = r0 @ rot([math.cos(az) * tilt, math.sin(az) * tilt, 0.0]) @ rot([0.0, 0.0, spin])
        out.append((cv2.Rodrigues(r)[0].ravel(), ray * d))
    return out


def pose_errors(tracker, poses, seed):
    """(n, 2) array of position error (m) and rotation error (deg); inf where lost."""
    errs = []
    for i, (rv, tv) in enumerate(poses):
        img = render_marker(K, D, rv, tv, L, marker_id=MARKER_ID, rng=seed + i)
        est = tracker.estimate(img)
        if est is None:
            errs.append((np.inf, np.inf))
            continue
        errs.append(
            (
                np.linalg.norm(est.tvec - tv),
                math.degrees(rotation_angle(rot(rv).T @ est.rotation)),
            )
        )
    return np.array(errs)


@pytest.fixture(scope="module")
def tracker():
    return MarkerTracker(K, D, L, marker_id=MARKER_ID)


def test_oblique_accuracy(tracker):
    # Tilts 5..45 deg from the line of sight, 0.2-0.45 m: the rig's working range.
    poses = marker_poses(60, tilts_deg=list(range(5, 50, 5)), seed=11)
    e = pose_errors(tracker, poses, seed=1000)
    print(f"oblique worst: {e[:, 0].max() * 1e3:.3f} mm, {e[:, 1].max():.3f} deg")
    assert np.all(np.isfinite(e)), "marker lost in some frames"
    assert e[:, 0].max() < POS_TOL_M
    assert e[:, 1].max() < ANG_TOL_DEG


def face_on_wrist_views(n, seed):
    """Wrist states seen by a camera on the marker's normal at the straight pose (face-on):
    the straight wrist, bends within +-3 deg (still face-on) and bends within +-23 deg, as
    marker poses through the constant-curvature model; (angles, rvec, tvec) each."""
    zero = Pose(cv2.Rodrigues(rot([math.pi, 0.0, 0.0]))[0].ravel(), [0.01, 0.0, 0.33], MARKER_ID)
    truth = WristPoseEstimator(zero, marker_offset_m=MARKER_OFFSET_M)
    rng = np.random.default_rng(seed)
    views = []
    for i in range(n):
        a = np.zeros(2) if i == 0 else rng.uniform(-1, 1, 2) * (0.05 if i % 2 else 0.4)
        rv, tv = marker_pose_from_wrist(truth, a)
        views.append((a, rv, tv))
    return zero, views


def test_face_on_accuracy(tracker):
    """Face-on, the marker's tilt alone is off by up to ~1.5-2.3 deg (the IPPE ambiguity, see
    test_face_on_position_only); the constant-curvature fit of the whole pose brings every view
    within 1 mm and 1 deg (issue 11, item 5)."""
    zero, views = face_on_wrist_views(40, seed=7)
    est = WristPoseEstimator(
        zero, marker_offset_m=MARKER_OFFSET_M, angles_from="constant-curvature"
    )
    worst_mm = worst_deg = worst_angle = 0.0
    for i, (a, rv, tv) in enumerate(views):
        img = render_marker(K, D, rv, tv, L, marker_id=MARKER_ID, rng=3000 + i)
        pose = tracker.estimate(img)
        assert pose is not None, f"view {i} lost"
        fitted = est.estimate(pose).angles_rad
        rf, tf = marker_pose_from_wrist(est, fitted)
        worst_mm = max(worst_mm, 1e3 * float(np.linalg.norm(tf - tv)))
        worst_deg = max(worst_deg, math.degrees(rotation_angle(rot(rv).T @ rot(rf))))
        worst_angle = max(worst_angle, math.degrees(float(np.max(np.abs(fitted - a)))))
    print(
        f"face-on worst: {worst_mm:.3f} mm, {worst_deg:.3f} deg (bend angles {worst_angle:.3f} deg)"
    )
    assert worst_mm < POS_TOL_M * 1e3 and worst_deg < ANG_TOL_DEG and worst_angle < ANG_TOL_DEG


def test_face_on_position_only(tracker):
    # A free marker seen face-on (no wrist model): position stays within target; its tilt is
    # ill-conditioned there (measured worst 2.3 deg over these 20 frames, rig/TRACKING.md).
    poses = marker_poses(20, tilts_deg=[0.0, 2.0], seed=12)
    e = pose_errors(tracker, poses, seed=2000)
    assert np.all(np.isfinite(e))
    assert e[:, 0].max() < POS_TOL_M


@pytest.mark.slow
def test_oblique_accuracy_sweep():
    poses = marker_poses(200, tilts_deg=list(range(5, 50, 5)), seed=21)
    e = pose_errors(MarkerTracker(K, D, L, marker_id=MARKER_ID), poses, seed=5000)
    print(f"sweep worst: {e[:, 0].max() * 1e3:.3f} mm, {e[:, 1].max():.3f} deg")
    assert np.all(np.isfinite(e))
    assert e[:, 0].max() < POS_TOL_M
    assert e[:, 1].max() < ANG_TOL_DEG


def test_bgr_image_same_as_gray(tracker):
    rv, tv = marker_poses(1, [20.0], seed=3)[0]
    img = render_marker(K, D, rv, tv, L, marker_id=MARKER_ID, rng=0)
    a = tracker.estimate(img)
    b = tracker.estimate(cv2.cvtColor(img, cv2.COLOR_GRAY2BGR))
    assert a is not None and b is not None
    np.testing.assert_allclose(a.tvec, b.tvec, atol=1e-9)
    assert a.marker_id == MARKER_ID and a.corners_px.shape == (4, 2)
    assert 0 <= a.reprojection_error_px < 0.5


def test_lost_marker_returns_none(tracker):
    blank = np.full((480, 640), 110, np.uint8)
    assert tracker.estimate(blank) is None
    # Marker out of the field of view.
    rv, _ = marker_poses(1, [10.0], seed=4)[0]
    img = render_marker(K, D, rv, [1.0, 0.0, 0.3], L, marker_id=MARKER_ID, rng=0)
    assert tracker.estimate(img) is None
    # Back of the sheet facing the camera.
    img = render_marker(K, D, [0.0, 0.0, 0.0], [0.0, 0.0, 0.3], L, marker_id=MARKER_ID, rng=0)
    assert tracker.estimate(img) is None


def test_wrong_id_returns_none(tracker):
    rv, tv = marker_poses(1, [15.0], seed=5)[0]
    img = render_marker(K, D, rv, tv, L, marker_id=MARKER_ID + 1, rng=0)
    assert tracker.estimate(img) is None
    any_id = MarkerTracker(K, D, L, marker_id=None)
    pose = any_id.estimate(img)
    assert pose is not None and pose.marker_id == MARKER_ID + 1


def test_implausible_solutions_rejected():
    rv, tv = marker_poses(1, [15.0], seed=6)[0]
    img = render_marker(K, D, rv, tv, L, marker_id=MARKER_ID, rng=0)
    far_only = MarkerTracker(K, D, L, marker_id=MARKER_ID, distance_range_m=(1.0, 3.0))
    assert far_only.estimate(img) is None
    # Corners of no square at all reproject badly.
    t = MarkerTracker(K, D, L)
    junk = np.array([[100.0, 100.0], [300.0, 110.0], [120.0, 105.0], [110.0, 300.0]])
    assert t.pose_from_corners(junk) is None


@pytest.mark.parametrize("refinement", ["none", "subpix", "contour", "edges"])
def test_every_refinement_tracks(refinement):
    rv, tv = marker_poses(1, [25.0], seed=7)[0]
    img = render_marker(K, D, rv, tv, L, marker_id=MARKER_ID, rng=0)
    pose = MarkerTracker(K, D, L, marker_id=MARKER_ID, refinement=refinement).estimate(img)
    assert pose is not None
    assert np.linalg.norm(pose.tvec - tv) < 0.02


def test_bad_inputs_raise():
    with pytest.raises(ValueError, match="camera_matrix"):
        MarkerTracker(np.eye(2), D, L)
    with pytest.raises(ValueError, match="dist_coeffs"):
        MarkerTracker(K, np.zeros(3), L)
    with pytest.raises(ValueError, match="marker_length_m"):
        MarkerTracker(K, D, -0.01)
    with pytest.raises(ValueError, match="marker_length_m"):
        MarkerTracker(K, D, 0.0)
    with pytest.raises(ValueError, match="DICT_9X9_7"):
        MarkerTracker(K, D, L, dictionary="DICT_9X9_7")
    with pytest.raises(ValueError, match="refinement"):
        MarkerTracker(K, D, L, refinement="magic")
    with pytest.raises(ValueError, match="marker_id"):
        MarkerTracker(K, D, L, marker_id=50)
    t = MarkerTracker(K, D, L)
    with pytest.raises(ValueError, match="uint8"):
        t.estimate(np.zeros((480, 640), np.float32))
    with pytest.raises(ValueError, match="shape"):
        t.estimate(np.zeros((480, 640, 4), np.uint8))
    with pytest.raises(ValueError, match="rvec"):
        Pose(np.zeros(2), np.zeros(3))
    with pytest.raises(ValueError, match="finite"):
        Pose(np.zeros(3), [0.0, np.nan, 1.0])
    with pytest.raises(ValueError, match="marker_length_m"):
        render_marker(K, D, np.zeros(3), [0, 0, 0.3], -1.0)
    with pytest.raises(ValueError, match="marker_id"):
        render_marker(K, D, np.zeros(3), [0, 0, 0.3], L, marker_id=99)


def test_pose_is_frozen():
    p = Pose(np.zeros(3), np.ones(3))
    with pytest.raises((AttributeError, TypeError)):
        p.tvec = np.zeros(3)
    with pytest.raises(ValueError):
        p.tvec[0] = 5.0


# --------------------------------------------------------------------------------------------
# Marker pose -> wrist angles


def about(axis, angle):
    return rot(np.asarray(axis, dtype=np.float64) * angle)


def swing_to(direction):
    """Minimal rotation taking x to `direction`."""
    d = np.asarray(direction, dtype=np.float64) / np.linalg.norm(direction)
    axis = np.cross([1.0, 0.0, 0.0], d)
    s = np.linalg.norm(axis)
    return np.eye(3) if s < 1e-15 else rot(axis / s * math.atan2(s, d[0]))


# Camera looking down at the back of the hand from 0.35 m: wrist x (towards the hand) to the
# image right, wrist z (dorsal) towards the camera, with an arbitrary extra tilt.
R_CW = np.column_stack([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]]) @ np.diag([1, -1, 1])
R_CW = about([0.3, -0.5, 0.2], 0.4) @ R_CW
TIP0_CAM = np.array([0.02, -0.01, 0.35])
OFFSET = np.array([0.03, -0.004, 0.018])  # marker centre from disc-5 centre, wrist coords (m)


def marker_pose_for(r_rel, tip_disp, m=DEFAULT_MARKER_TO_WRIST, offset=OFFSET):
    """Camera-frame marker pose for a hand rotation `r_rel` and tip displacement (wrist coords)."""
    tip = TIP0_CAM + R_CW @ tip_disp
    hand = R_CW @ r_rel  # hand-attached wrist axes in the camera
    return Pose.from_matrix(hand @ m, tip + hand @ offset, MARKER_ID)


@pytest.fixture(scope="module")
def wrist():
    assert np.isclose(np.linalg.det(R_CW), 1.0)
    return WristPoseEstimator(marker_pose_for(np.eye(3), np.zeros(3)), marker_offset_m=OFFSET)


@pytest.mark.parametrize("angle", [-0.6, -0.2, 0.05, 0.3, 0.7])
def test_plane0_radial_ulnar(wrist, angle):
    disp = np.array([-0.004, 0.011, 0.0]) * np.sign(angle)
    st = wrist.estimate(marker_pose_for(about([0, 0, 1], angle), disp))
    np.testing.assert_allclose(st.angles_rad, [angle, 0.0], atol=1e-9)
    np.testing.assert_allclose(st.tip_displacement_m, disp, atol=1e-9)
    assert abs(st.twist_rad) < 1e-9


@pytest.mark.parametrize("angle", [-0.6, -0.2, 0.05, 0.3, 0.7])
def test_plane1_extension_flexion(wrist, angle):
    # Extension (+) turns the hand towards dorsal +z: a rotation about -y.
    disp = np.array([-0.003, 0.0, 0.012]) * np.sign(angle)
    st = wrist.estimate(marker_pose_for(about([0, -1, 0], angle), disp))
    np.testing.assert_allclose(st.angles_rad, [0.0, angle], atol=1e-9)
    np.testing.assert_allclose(st.tip_displacement_m, disp, atol=1e-9)
    assert st.tip_displacement_m[2] * angle >= 0


@pytest.mark.parametrize("a0, a1", [(0.3, 0.4), (-0.5, 0.2), (0.1, -0.6), (-0.4, -0.4)])
@pytest.mark.parametrize("twist", [0.0, 0.25])
def test_combined_bend_and_twist(wrist, a0, a1, twist):
    d = np.array([1.0, math.tan(a0), math.tan(a1)])
    r_rel = swing_to(d) @ about([1, 0, 0], twist)
    disp = np.array([-0.005, 0.008, -0.006])
    st = wrist.estimate(marker_pose_for(r_rel, disp))
    np.testing.assert_allclose(st.angles_rad, [a0, a1], atol=1e-9)
    np.testing.assert_allclose(st.tip_displacement_m, disp, atol=1e-9)
    assert st.twist_rad == pytest.approx(twist, abs=1e-9)


def test_custom_mounting(wrist):
    m = about([0.2, 0.9, -0.4], 1.3)
    zero = marker_pose_for(np.eye(3), np.zeros(3), m=m)
    est = WristPoseEstimator(zero, marker_to_wrist=m, marker_offset_m=OFFSET)
    st = est.estimate(marker_pose_for(about([0, 0, 1], 0.3), np.zeros(3), m=m))
    np.testing.assert_allclose(st.angles_rad, [0.3, 0.0], atol=1e-9)
    np.testing.assert_allclose(st.tip_displacement_m, 0.0, atol=1e-9)
    # Ignoring the lever arm would report a tip motion of |offset| * angle-ish.
    naive = WristPoseEstimator(zero, marker_to_wrist=m)
    moved = naive.estimate(marker_pose_for(about([0, 0, 1], 0.3), np.zeros(3), m=m))
    assert np.linalg.norm(moved.tip_displacement_m) > 5e-3


def test_record_zero_robust():
    rng = np.random.default_rng(0)
    truth = marker_pose_for(np.eye(3), np.zeros(3))
    poses = []
    for _i in range(30):
        r = rot(rng.normal(0.0, math.radians(0.2), 3)) @ truth.rotation
        t = truth.tvec + rng.normal(0.0, 2e-4, 3)
        poses.append(Pose.from_matrix(r, t, MARKER_ID))
    poses += [None, Pose.from_matrix(rot([0.5, 0, 0]) @ truth.rotation, truth.tvec + 0.05)] * 3
    mean = record_zero(poses)
    assert math.degrees(rotation_angle(truth.rotation.T @ mean.rotation)) < 0.15
    assert np.linalg.norm(mean.tvec - truth.tvec) < 2e-4
    assert mean.marker_id == MARKER_ID
    with pytest.raises(ValueError, match="at least one pose"):
        record_zero([None, None])


def test_wrist_estimator_bad_inputs():
    zero = Pose(np.zeros(3), [0, 0, 0.3])
    with pytest.raises(ValueError, match="marker_to_wrist"):
        WristPoseEstimator(zero, marker_to_wrist=np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(ValueError, match="marker_offset_m"):
        WristPoseEstimator(zero, marker_offset_m=[0.0, 0.0])
    with pytest.raises(ValueError, match="zero_pose"):
        WristPoseEstimator("straight")


def test_end_to_end_render_track_angles():
    """Images of the hand marker at known bends -> tracker -> wrist angles."""
    tracker = MarkerTracker(K, D, L, marker_id=MARKER_ID)
    # A view that sees the marker 30 deg off its normal even with the wrist straight.
    straight = marker_pose_for(np.eye(3), np.zeros(3), offset=np.zeros(3))
    zeros = []
    for i in range(5):
        img = render_marker(K, D, straight.rvec, straight.tvec, L, marker_id=MARKER_ID, rng=i)
        zeros.append(tracker.estimate(img))
    est = WristPoseEstimator.from_zero_poses(zeros)
    for a0, a1 in [(0.2, 0.0), (0.0, -0.25), (-0.15, 0.15)]:
        r_rel = swing_to([1.0, math.tan(a0), math.tan(a1)])
        p = marker_pose_for(r_rel, np.zeros(3), offset=np.zeros(3))
        img = render_marker(K, D, p.rvec, p.tvec, L, marker_id=MARKER_ID, rng=7)
        got = est.angles(tracker.estimate(img))
        np.testing.assert_allclose(got, [a0, a1], atol=math.radians(1.0))


def test_noise_bank_frames_are_fresh_draws_of_their_field():
    """`render_marker(noise_bank=...)` (the HIL camera's fast path) computes only the marker's
    box, yet gives the image of the noise-free render plus the picked field: exactly, with a
    bank of zero fields, and to the two roundings (1 grey level) with real ones, and exactly the
    bank's own frame away from the marker. The fields have the noise's standard deviation and
    differ; bad banks are refused."""
    from softwrist_rig.synthetic import BACKGROUND, NoiseBank

    rv, tv = np.array([math.pi, 0.0, 0.0]) + 0.2, np.array([0.01, -0.005, 0.3])
    clean = render_marker(K, D, rv, tv, L, marker_id=MARKER_ID, noise_std=0.0)
    assert np.count_nonzero(clean != BACKGROUND) > 1000  # the marker is in view
    bank = NoiseBank((640, 480), 2.0, 4, rng=0)
    assert len(bank) == 4 and bank.fields.shape == (4, 480, 640)
    np.testing.assert_allclose(bank.fields.std(axis=(1, 2)), 2.0, rtol=0.01)
    assert not np.array_equal(bank.fields[0], bank.fields[1])
    zero = NoiseBank((640, 480), 2.0, 2, rng=0)
    zero.fields = np.zeros_like(zero.fields)
    zero.frames = np.full_like(zero.frames, BACKGROUND)
    np.testing.assert_array_equal(
        render_marker(K, D, rv, tv, L, marker_id=MARKER_ID, rng=0, noise_bank=zero), clean
    )
    away = np.ones(clean.shape, bool)
    ys, xs = np.nonzero(clean != BACKGROUND)
    away[ys.min() - 8 : ys.max() + 9, xs.min() - 8 : xs.max() + 9] = False
    for seed in range(3):
        got = render_marker(K, D, rv, tv, L, marker_id=MARKER_ID, rng=seed, noise_bank=bank)
        j = int(np.random.default_rng(seed).integers(len(bank)))
        want = np.clip(clean.astype(np.float64) + bank.fields[j], 0, 255)
        assert np.max(np.abs(got - want)) <= 1.0
        np.testing.assert_array_equal(got[away], bank.frames[j][away])
    # and it tracks like a fresh frame
    est = MarkerTracker(K, D, L, marker_id=MARKER_ID).estimate(got)
    assert est is not None and np.linalg.norm(est.tvec - tv) < POS_TOL_M
    for bad, match in (
        (dict(frames=1), "frames"),
        (dict(noise_std=0.0), "noise_std"),
        (dict(image_size=(0, 480)), "image_size"),
    ):
        with pytest.raises(ValueError, match=match):
            NoiseBank(**{"image_size": (640, 480), "noise_std": 2.0, "frames": 4, **bad})
    with pytest.raises(ValueError, match="noise_bank is for"):
        render_marker(K, D, rv, tv, L, image_size=(320, 240), noise_bank=bank)
