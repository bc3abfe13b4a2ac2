"""softwrist_rig.runtime: the fixed-rate loop in dry run and against the fake firmware, hold and
STOP rules, the synthetic camera, the ROI tracker; softwrist_rig.stepper: the tendon model."""

import json
import math
import time

import cv2
import numpy as np
import pytest

from softwrist_rig import protocol as P
from softwrist_rig.controller import ControllerState, MLPController, plane_to_motor, random_spec
from softwrist_rig.link import FakeFirmware, FakeFirmwarePort, RigLink
from softwrist_rig.runtime import (
    FLAG_CAMERA_FAILED,
    FLAG_MARKER_LOST,
    ORIENTATION_TRIM_BAND,
    ORIENTATION_TRIM_GAIN,
    ORIENTATION_TRIM_SHARE,
    NullLink,
    RigRuntime,
    RoiTracker,
    SyntheticCamera,
    arc_tip_deflection,
    benchmark_host_path,
    marker_pose_from_wrist,
)
from softwrist_rig.scene import DEFAULT_INTRINSICS
from softwrist_rig.stepper import TendonStepperMap, load_rig_config, save_rig_config
from softwrist_rig.tracking import MarkerTracker, Pose, WristPoseEstimator

K, D = DEFAULT_INTRINSICS
# Synthetic frames take tens of ms to render on a loaded machine: only the tests about slow
# cameras use the runtime's default camera timeout.
CAMERA_TIMEOUT_S = 1.0
L = 0.028
MID = 3
# Camera looking at the back of the hand from 0.33 m, 20 deg off the marker normal (TRACKING.md:
# oblique views avoid the face-on ambiguity).
R0 = cv2.Rodrigues(np.array([math.pi, 0.0, 0.0]))[0] @ cv2.Rodrigues(np.array([0.35, 0.0, 0.0]))[0]
ZERO = Pose(cv2.Rodrigues(R0)[0].ravel(), [0.01, 0.0, 0.33], MID)


@pytest.fixture(scope="module")
def estimator():
    return WristPoseEstimator(ZERO, marker_offset_m=(0.03, 0.0, 0.018))


@pytest.fixture(scope="module")
def tracker():
    return MarkerTracker(K, D, L, marker_id=MID)


@pytest.fixture(scope="module")
def spec():
    return random_spec(3, seed=21)


def camera_at(estimator, angles, hidden=(), fail=()):
    """SyntheticCamera at fixed wrist angles; frames (0-based) in `hidden` show no marker,
    frames in `fail` fail to read."""
    pose = marker_pose_from_wrist(estimator, angles)
    count = {"n": -1}

    def fail_fn():
        count["n"] += 1
        return count["n"] in fail

    def pose_fn():
        return None if count["n"] in hidden else pose

    return SyntheticCamera(K, D, L, pose_fn, marker_id=MID, fail_fn=fail_fn)


def replay(spec, errors, dts):
    """Plane commands recomputed from the logged errors and update intervals (s; NaN on the
    first update) by a fresh controller."""
    ctrl = MLPController(spec)
    state = ctrl.init()
    out = []
    for e, h in zip(errors, dts):
        u, state = ctrl.step(state, e, None if np.isnan(h) else h)
        out.append(u)
    return np.array(out)


def test_marker_pose_from_wrist_inverts_estimator(estimator):
    for angles in ([0.0, 0.0], [0.3, -0.2], [-0.5, 0.4]):
        rv, tv = marker_pose_from_wrist(estimator, angles)
        ws = estimator.estimate(Pose(rv, tv))
        np.testing.assert_allclose(ws.angles_rad, angles, atol=1e-12)
        np.testing.assert_allclose(
            ws.tip_displacement_m[1:], arc_tip_deflection(angles), atol=1e-12
        )
        assert abs(ws.twist_rad) < 1e-12


def test_dry_run_fixed_pose(estimator, tracker, spec):
    angles = np.array([0.2, -0.1])
    link = NullLink()
    rt = RigRuntime(
        link,
        camera_at(estimator, angles),
        tracker,
        estimator,
        MLPController(spec),
        reference=lambda t: np.array([0.3, 0.0]),
        camera_timeout_s=1.0,  # the first synthetic frame builds the renderer caches
    )
    arrays, header = rt.run(max_ticks=25)
    n = 25
    assert header["stop_reason"] == "max_ticks" and header["n_ticks"] == n
    assert header["dropped_frames"] == 0 and header["stop_sent"] and header["dry_run"]
    assert header["controller_sha256"] == spec.sha256
    json.dumps(header)  # the header is JSON-serialisable for the log writer
    shapes = {
        "time": (n,),
        "reference": (n, 2),
        "angles": (n, 2),
        "tip_deflection": (n, 2),
        "currents": (n, 4),
        "tensions": (n, 4),
        "targets": (n, 4),
        "flags": (n,),
    }
    for k, s in shapes.items():
        assert arrays[k].shape == s, k
    assert np.all(np.diff(arrays["time"]) > 0)
    np.testing.assert_allclose(arrays["angles"], np.tile(angles, (n, 1)), atol=np.radians(1.0))
    np.testing.assert_allclose(
        arrays["tip_deflection"], np.tile(arc_tip_deflection(angles), (n, 1)), atol=1e-3
    )
    # Commands are the controller's on the logged errors; targets follow the tendon model.
    np.testing.assert_allclose(
        arrays["plane_command"], replay(spec, arrays["error"], arrays["control_dt"]), rtol=1e-12
    )
    stepper = TendonStepperMap()
    for u, i, t, s in zip(
        arrays["plane_command"], arrays["currents"], arrays["tensions"], arrays["targets"]
    ):
        np.testing.assert_array_equal(i, plane_to_motor(u))
        steps, tension = stepper.current_to_steps(i)
        np.testing.assert_array_equal(s, steps)
        np.testing.assert_allclose(t, tension)
    sent = link.commands("SET_TARGETS")
    assert len(sent) == n
    assert sent[-1] == tuple(arrays["targets"][-1])
    assert link.sent[-1][1] == "STOP"
    (frame,) = P.Decoder().feed(link.sent[-1][3])  # the recorded wire bytes are a real frame
    assert frame.command == P.Command.STOP


def test_controller_state_starts_the_loop(estimator, tracker, spec):
    """`controller_state` (a bumpless start) is the state of the first tick: the commands are
    the controller's from that state, not from rest, and a wrong type is refused."""
    start = ControllerState(np.zeros(2), np.array([0.01, -0.02]), np.zeros(2), False)
    rt = RigRuntime(NullLink(), camera_at(estimator, np.array([0.1, 0.0])), tracker, estimator,
                    MLPController(spec), reference=lambda t: np.zeros(2), camera_timeout_s=1.0,
                    controller_state=start)  # fmt: skip
    arrays, _ = rt.run(max_ticks=5)
    ctrl, state, out = MLPController(spec), start, []
    for e, h in zip(arrays["error"], arrays["control_dt"]):
        u, state = ctrl.step(state, e, None if np.isnan(h) else h)
        out.append(u)
    np.testing.assert_allclose(arrays["plane_command"], np.array(out), rtol=1e-12)
    assert not np.allclose(
        arrays["plane_command"], replay(spec, arrays["error"], arrays["control_dt"])
    )
    with pytest.raises(ValueError, match="controller_state must be a ControllerState"):
        RigRuntime(NullLink(), None, tracker, estimator, MLPController(spec),
                   controller_state={"integral": 0.0})  # fmt: skip


def test_lost_marker_holds_and_counts(estimator, tracker, spec):
    link = NullLink()
    cam = camera_at(estimator, [0.1, 0.1], hidden={5, 6, 7}, fail={12})
    rt = RigRuntime(
        link,
        cam,
        tracker,
        estimator,
        MLPController(spec),
        max_consecutive_losses=4,
        camera_timeout_s=CAMERA_TIMEOUT_S,
    )
    arrays, header = rt.run(max_ticks=20)
    assert header["stop_reason"] == "max_ticks"
    assert header["dropped_frames"] == 4
    flags = arrays["flags"]
    assert [k for k in range(20) if flags[k] & FLAG_MARKER_LOST] == [5, 6, 7]
    assert [k for k in range(20) if flags[k] & FLAG_CAMERA_FAILED] == [12]
    held = (flags & (FLAG_MARKER_LOST | FLAG_CAMERA_FAILED)) != 0
    assert np.all(np.isnan(arrays["error"][held]))
    # No new targets on held ticks, and the held ticks keep the last command in the log.
    assert len(link.commands("SET_TARGETS")) == 16
    np.testing.assert_array_equal(arrays["targets"][5:8], np.tile(arrays["targets"][4], (3, 1)))
    # The controller state did not advance on held ticks (no command from stale data).
    ok = ~held
    np.testing.assert_allclose(
        arrays["plane_command"][ok],
        replay(spec, arrays["error"][ok], arrays["control_dt"][ok]),
        rtol=1e-12,
    )


def test_consecutive_losses_stop(estimator, tracker, spec):
    link = NullLink()
    cam = camera_at(estimator, [0.0, 0.0], hidden=set(range(6, 100)))
    rt = RigRuntime(
        link,
        cam,
        tracker,
        estimator,
        MLPController(spec),
        max_consecutive_losses=4,
        camera_timeout_s=CAMERA_TIMEOUT_S,
    )
    _arrays, header = rt.run(max_ticks=50)
    assert header["stop_reason"] == "marker_lost"
    assert header["n_ticks"] == 10 and header["dropped_frames"] == 4
    assert link.sent[-1][1] == "STOP" and header["stop_sent"]
    assert len(link.commands("SET_TARGETS")) == 6


class Boom(RuntimeError):
    pass


def test_interrupt_and_exception_stop(estimator, tracker, spec):
    base = camera_at(estimator, [0.0, 0.0])

    class Camera:
        def __init__(self, exc):
            self.exc, self.n = exc, 0

        def read(self):
            self.n += 1
            if self.n == 4:
                raise self.exc
            return base.read()

    link = NullLink()
    rt = RigRuntime(
        link,
        Camera(KeyboardInterrupt()),
        tracker,
        estimator,
        MLPController(spec),
        camera_timeout_s=CAMERA_TIMEOUT_S,
    )
    _arrays, header = rt.run(max_ticks=20)
    assert header["stop_reason"] == "interrupted" and header["n_ticks"] == 3
    assert link.sent[-1][1] == "STOP"

    link = NullLink()
    rt = RigRuntime(
        link,
        Camera(Boom("camera on fire")),
        tracker,
        estimator,
        MLPController(spec),
        camera_timeout_s=CAMERA_TIMEOUT_S,
    )
    with pytest.raises(Boom):
        rt.run(max_ticks=20)
    assert link.sent[-1][1] == "STOP"
    assert rt.last_result.header["stop_reason"] == "exception"
    assert "camera on fire" in rt.last_result.header["error"]
    assert rt.last_result.arrays["time"].shape == (3,)


def test_fake_firmware_end_to_end(estimator, tracker, spec):
    fw = FakeFirmware(max_steps_per_s=60000)
    port = FakeFirmwarePort(fw)
    link = RigLink(port, timeout=0.05, retries=1)
    link.handshake()
    rt = RigRuntime(
        link,
        camera_at(estimator, [0.0, 0.0]),
        tracker,
        estimator,
        MLPController(spec),
        reference=lambda t: np.array([0.4, -0.3]),
        zero_confirmed=True,
        camera_timeout_s=CAMERA_TIMEOUT_S,
    )
    arrays, header = rt.run(max_ticks=20)
    assert header["stop_reason"] == "max_ticks" and header["stop_sent"]
    assert header["firmware"]["board_id"] == "FAKE"
    assert fw.flags & P.StatusFlag.STOPPED
    assert fw.fault == P.FaultCode.NONE
    last = arrays["targets"][-1]
    assert np.any(last != 0)
    # After STOP the targets are where the motors were; they had time to reach the last targets.
    assert list(fw.targets) == [int(v) for v in last]

    # The firmware goes silent mid-run: the loop ends with link_lost and tries to STOP.
    fw2 = FakeFirmware()
    port2 = FakeFirmwarePort(fw2)
    link2 = RigLink(port2, timeout=0.03, retries=0, zero_on_handshake=True)
    link2.handshake()
    cam = camera_at(estimator, [0.0, 0.0])

    class Dying:
        n = 0

        def read(self):
            self.n += 1
            if self.n == 5:
                port2.drop_replies = True
            return cam.read()

    rt2 = RigRuntime(
        link2, Dying(), tracker, estimator, MLPController(spec), camera_timeout_s=CAMERA_TIMEOUT_S
    )
    _arrays2, header2 = rt2.run(max_ticks=50)
    assert header2["stop_reason"] == "link_lost"
    assert "RigTimeoutError" in header2["error"]
    assert header2["n_ticks"] == 4 and not header2["stop_sent"]
    assert bytes(port2.written).endswith(P.encode(P.stop(link2._seq)))  # STOP was attempted


def test_runtime_refuses_wrong_dt(estimator, tracker, spec):
    with pytest.raises(ValueError, match="trained for dt"):
        RigRuntime(
            NullLink(),
            None,
            tracker,
            estimator,
            MLPController(spec),
            rate_hz=50,
            camera_timeout_s=CAMERA_TIMEOUT_S,
        )
    with pytest.raises(ValueError, match="duration_s or max_ticks"):
        RigRuntime(
            NullLink(),
            None,
            tracker,
            estimator,
            MLPController(spec),
            camera_timeout_s=CAMERA_TIMEOUT_S,
        ).run()


def test_roi_tracker_matches_full_frame(estimator, tracker):
    roi = RoiTracker(K, D, L, marker_id=MID)
    prev_full = prev_roi = None
    for i in range(12):
        a = 0.4 * np.array([math.sin(0.3 * i), math.cos(0.2 * i)])
        rv, tv = marker_pose_from_wrist(estimator, a)
        img = SyntheticCamera(K, D, L, lambda rv=rv, tv=tv: (rv, tv), marker_id=MID, seed=i).read()[
            1
        ]
        full, fast = tracker.estimate(img, prev_full), roi.estimate(img, prev_roi)
        np.testing.assert_allclose(fast.tvec, full.tvec, atol=1e-5)  # same algorithm: ~1e-6 m
        np.testing.assert_allclose(fast.corners_px, full.corners_px, atol=1e-2)
        prev_full, prev_roi = full, fast
    assert roi.roi_hits == 11 and roi.full_searches == 1
    # A jump out of the window falls back to the full frame.
    shifted = np.asarray(prev_roi.corners_px) + np.array([250.0, 180.0])  # the marker moved far
    far = Pose(prev_roi.rvec, prev_roi.tvec, MID, 0.0, shifted)
    rv, tv = marker_pose_from_wrist(estimator, [0.0, 0.0])
    img = SyntheticCamera(K, D, L, lambda: (rv, tv), marker_id=MID).read()[1]
    assert roi.estimate(img, far) is not None and roi.full_searches == 2


def test_host_path_benchmark_runs(estimator, tracker, spec):
    rv, tv = marker_pose_from_wrist(estimator, [0.1, 0.2])
    img = SyntheticCamera(K, D, L, lambda: (rv, tv), marker_id=MID).read()[1]
    cost = benchmark_host_path(
        tracker, estimator, MLPController(spec), TendonStepperMap(), [img], 20
    )
    assert cost.shape == (20,) and np.all(cost > 0)
    print(
        f"host path (edges): median {1e3 * np.median(cost):.2f} ms, max {1e3 * cost.max():.2f} ms"
    )


def test_stepper_model_and_config(tmp_path):
    m = TendonStepperMap(direction=(1, -1, 1, 1), zero_steps=(10, 20, 0, -5))
    steps, t = m.current_to_steps(np.array([0.0, 0.75, 3.0, -1.0]))
    np.testing.assert_allclose(t, [0.0, 0.25 * 0.75 / 0.006, 62.5, 0.0])
    disp = np.rint(m.steps_per_mm * (0.5 + t / 5.0)).astype(int)
    np.testing.assert_array_equal(steps, [10 + disp[0], 20 - disp[1], disp[2], -5 + disp[3]])
    assert m.saturated([0, 0, 3.0, 0]) and not m.saturated([0, 0, 1.5, 0])
    path = save_rig_config(tmp_path / "rig.json", m, camera={"index": 0})
    assert load_rig_config(path) == m
    doc = json.loads(path.read_text())
    doc["tendon_stepper"]["stifness"] = 3
    path.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match="unknown tendon_stepper field"):
        load_rig_config(path)
    # positions -> tension inverts the map to within half a step, for any leading shape
    t_all = np.array([[0.0, 10.0, 30.0, 62.5], [5.0, 0.0, 1.0, 40.0]])
    steps_all = np.array([m.steps_from_tension(t) for t in t_all])
    np.testing.assert_allclose(
        m.tension_from_steps(steps_all), t_all, atol=0.5 * m.tendon_stiffness / m.steps_per_mm
    )
    assert m.tension_from_steps(np.full(4, -(10**6))).tolist() == [0.0, 62.5, 0.0, 0.0]
    with pytest.raises(ValueError, match=r"shape \(\.\.\., 4\)"):
        m.tension_from_steps(np.zeros(3))
    assert TendonStepperMap.from_dict(m.to_dict()) == m
    with pytest.raises(ValueError, match="^log: unknown tendon_stepper field"):
        TendonStepperMap.from_dict({**m.to_dict(), "gear": 2}, "log")
    with pytest.raises(ValueError, match="^log: tendon_stiffness must be"):
        TendonStepperMap.from_dict({**m.to_dict(), "tendon_stiffness": -1}, "log")
    with pytest.raises(ValueError, match="JSON object"):
        TendonStepperMap.from_dict([1, 2], "log")
    with pytest.raises(ValueError, match="beyond max_abs_steps"):
        TendonStepperMap(tendon_stiffness=0.001)
    with pytest.raises(ValueError, match="direction"):
        TendonStepperMap(direction=(1, 0, 1, 1))


def test_dropout_passes_the_measured_interval(estimator, tracker, spec):
    """After N held ticks the runtime hands the controller the measured time since its last
    update, about (N + 1) dt (issue 11, item 4)."""
    cam = camera_at(estimator, [0.2, -0.1], hidden=set(range(5, 10)))
    now = {"t": 0.0}  # a clock that only sleeping advances: ticks take no time

    def sleep(w):
        now["t"] += w

    rt = RigRuntime(
        NullLink(clock=lambda: now["t"]), cam, tracker, estimator, MLPController(spec),
        max_consecutive_losses=20, clock=lambda: now["t"], sleep=sleep, camera_timeout_s=CAMERA_TIMEOUT_S)  # fmt: skip
    arrays, _ = rt.run(max_ticks=14)
    dts, ok = arrays["control_dt"], ~np.isnan(arrays["error"][:, 0])
    assert np.isnan(dts[0]) and np.all(np.isnan(dts[~ok]))
    np.testing.assert_allclose(dts[10], 6 * rt.dt, rtol=1e-9)  # first tick after the dropout
    np.testing.assert_allclose(dts[1:5], rt.dt, rtol=1e-9)


def test_measured_interval_keeps_the_derivative_a_slope(spec):
    """A ramp error sampled before and after a 5-tick gap: the unfiltered derivative is the
    ramp's slope with the measured interval, six times it with the nominal one."""
    ctrl = MLPController(spec.replace(tau_d=1e-9))  # a = exp(-dt/tau_d) = 0: D is the slope
    slope, dt = 0.05, spec.dt  # m/s, s
    st = ctrl.init()
    _, st = ctrl.step(st, np.zeros(2))
    _, st = ctrl.step(st, np.full(2, slope * dt))
    _, measured = ctrl.step(st, np.full(2, slope * 7 * dt), 6 * dt)
    _, nominal = ctrl.step(st, np.full(2, slope * 7 * dt))
    np.testing.assert_allclose(measured.deriv, slope, rtol=1e-9)
    np.testing.assert_allclose(nominal.deriv, 6 * slope, rtol=1e-9)
    np.testing.assert_allclose(measured.integral - st.integral, slope * 7 * dt * 6 * dt, rtol=1e-9)
    with pytest.raises(ValueError, match="dt must be"):
        ctrl.step(st, np.zeros(2), float("nan"))


def test_start_refused_without_zero_and_after_a_trip(estimator, tracker, spec):
    """A firmware without a zero (reset when the port opened) refuses the start unless the user
    confirmed the zero; a latched trip refuses it until an explicit re-arm."""
    fw = FakeFirmware(max_steps_per_s=60000)
    link = RigLink(FakeFirmwarePort(fw), timeout=0.05, retries=1)
    link.handshake()

    def runtime(**kw):
        cam = camera_at(estimator, [0.0, 0.0])
        return RigRuntime(
            link,
            cam,
            tracker,
            estimator,
            MLPController(spec),
            **kw,
            camera_timeout_s=CAMERA_TIMEOUT_S,
        )

    _, header = runtime().run(max_ticks=5)
    assert header["stop_reason"] == "not_zeroed" and header["n_ticks"] == 0
    assert "zero_confirmed" in header["error"] and not fw.zeroed
    # limits come from the tendon map, with the stated margin
    lo, hi = TendonStepperMap().position_window()
    assert fw.limits == (lo, hi) and max(hi) < 1.2 * TendonStepperMap().max_displacement_steps
    _, header = runtime(zero_confirmed=True).run(max_ticks=3)
    assert header["stop_reason"] == "max_ticks" and fw.zeroed
    fw.flags |= P.StatusFlag.WATCHDOG
    fw.fault = P.FaultCode.WATCHDOG
    _, header = runtime().run(max_ticks=3)
    assert header["stop_reason"] == "tripped_before_start"
    link.rearm()
    _, header = runtime().run(max_ticks=3)
    assert header["stop_reason"] == "max_ticks"


def test_watchdog_trip_ends_the_run(estimator, tracker, spec):
    """The loop stalls (the reference function blocks 0.3 s): nothing feeds the watchdog, the
    firmware trips, and the next tick's status ends the run as watchdog_tripped."""
    fw = FakeFirmware(max_steps_per_s=3000)
    link = RigLink(FakeFirmwarePort(fw), timeout=0.05, retries=1, zero_on_handshake=True)
    link.handshake()
    link.start_heartbeat()  # a set-up phase may use the thread; the run must stop it
    calls = {"n": 0}

    def reference(t):
        calls["n"] += 1
        if calls["n"] == 8:
            time.sleep(0.3)
        return np.array([0.4, 0.0])

    cam = camera_at(estimator, [0.0, 0.0])
    rt = RigRuntime(
        link,
        cam,
        tracker,
        estimator,
        MLPController(spec),
        reference=reference,
        camera_timeout_s=CAMERA_TIMEOUT_S,
    )
    arrays, header = rt.run(max_ticks=40)
    assert header["stop_reason"] == "watchdog_tripped" and header["n_ticks"] == 8
    assert arrays["firmware_flags"][-1] & P.StatusFlag.WATCHDOG
    assert fw.fault == P.FaultCode.WATCHDOG
    for key in ("tick_cost_p50_s", "tick_cost_p99_s", "tick_cost_max_s", "tick_period_p99_s"):
        assert header[key] is not None


def test_host_refuses_targets_outside_the_window(estimator, tracker, spec):
    """A tendon map whose targets leave the window it sent (here: a window shrunk after the
    fact) is stopped by the host before anything is sent."""

    class Narrow(TendonStepperMap):
        def within_window(self, targets):
            return False

    link = NullLink()
    rt = RigRuntime(link, camera_at(estimator, [0.1, 0.0]), tracker, estimator,
                    MLPController(spec), Narrow(), camera_timeout_s=1.0)  # fmt: skip
    _, header = rt.run(max_ticks=5)
    assert header["stop_reason"] == "position_limit" and header["n_ticks"] == 0
    assert link.commands("SET_TARGETS") == []


def test_slow_camera_read_is_a_lost_frame(estimator, tracker, spec):
    """A read slower than camera_timeout_s (default 80 % of the watchdog) returns a frame that
    is dropped, flagged and counted."""
    from softwrist_rig.runtime import FLAG_CAMERA_TIMEOUT

    inner = camera_at(estimator, [0.1, 0.0])
    n = {"k": 0}

    class Slow:
        def read(self):
            n["k"] += 1
            if n["k"] == 4:
                time.sleep(0.2)
            return inner.read()

    rt = RigRuntime(
        NullLink(), Slow(), tracker, estimator, MLPController(spec), camera_timeout_s=0.1
    )
    arrays, header = rt.run(max_ticks=6)
    assert [k for k in range(6) if arrays["flags"][k] & FLAG_CAMERA_TIMEOUT] == [3]
    assert header["dropped_frames"] == 1 and np.isnan(arrays["error"][3, 0])


def test_the_loop_runs_with_the_heap_frozen_out_of_the_cycle_collector(estimator, tracker, spec):
    """A full collection would traverse every object of the host process with the GIL held
    (longer than the watchdog in a large one): the run freezes what existed before it, still
    collects the cycles it makes itself, and hands the objects back after, also when the run
    raises; a caller's own freeze is left in place."""
    import gc

    assert gc.get_freeze_count() == 0
    before = len(gc.get_objects())
    seen = []
    inner = camera_at(estimator, [0.1, 0.0])

    class Probe:
        def __init__(self, boom_at=None):
            self.k, self.boom_at = 0, boom_at

        def read(self):
            self.k += 1
            cycle = [None]
            cycle[0] = cycle  # garbage made by the loop itself
            del cycle
            seen.append((gc.get_freeze_count(), gc.collect()))
            if self.k == self.boom_at:
                raise Boom("camera exploded")
            return inner.read()

    def runtime(camera):
        return RigRuntime(NullLink(), camera, tracker, estimator, MLPController(spec),
                          camera_timeout_s=CAMERA_TIMEOUT_S)  # fmt: skip

    runtime(Probe()).run(max_ticks=3)
    assert len(seen) == 3 and all(frozen >= 0.9 * before for frozen, _ in seen)
    assert all(collected >= 1 for _, collected in seen)  # the run's own cycles still go
    assert gc.get_freeze_count() == 0
    with pytest.raises(Boom):
        runtime(Probe(boom_at=2)).run(max_ticks=3)
    assert gc.get_freeze_count() == 0
    gc.freeze()
    try:
        mine = gc.get_freeze_count()
        runtime(Probe()).run(max_ticks=2)
        assert gc.get_freeze_count() >= 0.9 * mine  # still frozen (a few died by refcount)
    finally:
        gc.unfreeze()


def test_orientation_correction_trim_integrates_only_near_the_target(estimator, tracker, spec):
    """The correction's trim: with the orientation seen within `ORIENTATION_TRIM_BAND` of the
    target, the low-pass's lag and (`ORIENTATION_TRIM_SHARE`) the orientation error through the
    map's Jacobian are integrated at `ORIENTATION_TRIM_GAIN` times the low-pass's blend and
    taken off the correction (replayed tick by tick); seen outside the band (the test above:
    0.05 rad off) it holds at zero."""
    bias = np.array([2e-3, -1e-3])
    biased = lambda a: arc_tip_deflection(a) + bias
    ref = np.array([0.2, -0.1])
    seen = ref + np.array([0.5, -0.3]) * ORIENTATION_TRIM_BAND  # inside the band
    rt = RigRuntime(NullLink(), camera_at(estimator, seen), tracker, estimator,
                    MLPController(spec), reference=lambda t: ref, reference_deflection=biased,
                    camera_timeout_s=CAMERA_TIMEOUT_S, orientation_tau=0.05)  # fmt: skip
    arrays, _ = rt.run(max_ticks=6)
    eps = 1e-4
    jac = np.stack([(biased(ref + e) - biased(ref - e)) / (2 * eps) for e in np.eye(2) * eps], 1)
    tip, ang, rd = arrays["tip_deflection"], arrays["angles"], arrays["reference_deflection"]
    corr, h = arrays["orientation_correction"], arrays["control_dt"]
    assert np.all(np.max(np.abs(ang - ref), axis=1) < ORIENTATION_TRIM_BAND)
    err = (ang - ref) @ jac.T
    mismatch = tip - rd - err
    low, trim = mismatch[0], np.zeros(2)
    share = ORIENTATION_TRIM_SHARE
    for k in range(6):
        if k:
            blend = 1 - math.exp(-h[k] / 0.05)
            low = low + blend * (mismatch[k] - low)
            lag = (1 - share) * (low - mismatch[k] - trim) + share * err[k]
            trim = trim + ORIENTATION_TRIM_GAIN * blend * lag
        np.testing.assert_allclose(corr[k], low - trim, rtol=0, atol=1e-15)
    assert np.all(np.abs(trim) > 0)  # it acted


def test_orientation_correction_trim_takes_the_whole_error_once_the_target_has_stood():
    """Once the target has stood for `ORIENTATION_TRIM_WINDOW` s the trim integrates the
    orientation error alone (share 1); a new target starts the window again. The correction
    fed directly, 100 Hz, constant shape within the band, replayed tick by tick."""
    from softwrist_rig.runtime import ORIENTATION_TRIM_WINDOW, _OrientationCorrection

    bias = np.array([2e-3, -1e-3])
    biased = lambda a: arc_tip_deflection(a) + bias
    corr = _OrientationCorrection(biased, tau=0.5)
    eps = 1e-4
    h = 0.01
    low = trim = None
    shares = []
    for k in range(2 * round(ORIENTATION_TRIM_WINDOW / h)):
        ref = np.array([0.2, -0.1]) if k < 350 else np.array([0.25, -0.1])
        seen = ref + np.array([0.5, -0.3]) * ORIENTATION_TRIM_BAND
        jac = np.stack(
            [(biased(ref + e) - biased(ref - e)) / (2 * eps) for e in np.eye(2) * eps], 1
        )
        rd = biased(ref)
        tip = arc_tip_deflection(seen)  # the shape seen: off the biased map
        out = corr.corrected(tip, seen, ref, rd, None if k == 0 else h)
        err = jac @ (seen - ref)
        mismatch = tip - rd - err
        if k == 0:
            low, trim, stood = mismatch, np.zeros(2), 0.0
        else:
            stood = 0.0 if k == 350 else stood + h
            share = 1.0 if stood >= ORIENTATION_TRIM_WINDOW else ORIENTATION_TRIM_SHARE
            shares.append(share)
            blend = 1 - math.exp(-h / 0.5)
            low = low + blend * (mismatch - low)
            trim = trim + ORIENTATION_TRIM_GAIN * blend * ((1 - share) * (low - mismatch - trim)
                                                         + share * err)  # fmt: skip
        np.testing.assert_allclose(out, tip - (low - trim), rtol=0, atol=1e-12)
    # ticks 300 (301: 300 sums of 0.01 fall just short of 3.0) to 349 only, then the new
    # target at 350 restarted the window
    assert shares.count(1.0) in (49, 50)
    assert shares[348] == 1.0 and shares[349:] == [ORIENTATION_TRIM_SHARE] * len(shares[349:])


def test_orientation_correction_replays_and_removes_a_biased_reference_map(
    estimator, tracker, spec
):
    """`orientation_tau`: the deflection given to the controller is the camera's, corrected by
    the low-passed mismatch against the reference map's deflection of the orientation seen
    (first order about the target). Replayed from the log tick by tick, and with a reference
    map biased by 2 mm the controller's error no longer holds the bias: it is the orientation
    error through the map's Jacobian (the loop then holds the angle, not the biased
    deflection). Off (the default), the error is the plain deflection error, bias included."""
    bias = np.array([2e-3, -1e-3])
    biased = lambda a: arc_tip_deflection(a) + bias
    ref = np.array([0.2, -0.1])
    seen = np.array([0.15, -0.05])  # the wrist is elsewhere: a non-zero orientation error

    def run(tau):
        rt = RigRuntime(NullLink(), camera_at(estimator, seen), tracker, estimator,
                        MLPController(spec), reference=lambda t: ref, reference_deflection=biased,
                        camera_timeout_s=CAMERA_TIMEOUT_S, orientation_tau=tau)  # fmt: skip
        return rt.run(max_ticks=6)

    arrays, header = run(0.05)
    assert header["orientation_tau_s"] == 0.05
    eps = 1e-4
    jac = np.stack([(biased(ref + e) - biased(ref - e)) / (2 * eps) for e in np.eye(2) * eps], 1)
    tip, ang, rd = arrays["tip_deflection"], arrays["angles"], arrays["reference_deflection"]
    corr, h = arrays["orientation_correction"], arrays["control_dt"]
    mismatch = tip - rd - (ang - ref) @ jac.T
    want = mismatch[0].copy()
    for k in range(6):
        if k:
            want = want + (1 - math.exp(-h[k] / 0.05)) * (mismatch[k] - want)
        np.testing.assert_allclose(corr[k], want, rtol=0, atol=1e-15)
        np.testing.assert_allclose(arrays["error"][k], rd[k] - (tip[k] - corr[k]), atol=1e-15)
    # the first tick starts settled: its error is the orientation error through the Jacobian
    np.testing.assert_allclose(arrays["error"][0], jac @ (ref - ang[0]), atol=1e-12)
    off, header_off = run(0.0)
    assert header_off["orientation_tau_s"] == 0.0 and np.all(off["orientation_correction"] == 0)
    np.testing.assert_allclose(off["error"], off["reference_deflection"] - off["tip_deflection"])
    for bad in (-1.0, float("nan"), True):
        with pytest.raises(ValueError, match="orientation_tau must be a finite number"):
            RigRuntime(NullLink(), None, tracker, estimator, MLPController(spec),
                       orientation_tau=bad)  # fmt: skip


def _plan_file(path, u, dt=0.01, **header):
    head = {"format": "softwrist-excitation", "version": 1, "dt": dt, **header}
    text = json.dumps(head).encode()
    n = len(u)
    np.savez(path, time=dt * np.arange(n), plane_current=np.asarray(u, float),
             currents=np.zeros((n, 4)), segment=np.zeros(n, np.int64),
             header=np.frombuffer(text, np.uint8))  # fmt: skip


def test_open_loop_plan_is_sent_on_every_tick_lost_marker_or_not(estimator, tracker, tmp_path):
    """`RigRuntime(plan=...)`: the schedule's plane currents go out on every tick (a lost frame
    does not hold them: they are the identification's known input), no controller is needed,
    the marker is still logged, and losses still stop the run."""
    from softwrist_rig.plan import load_plan

    n = 12
    u = np.stack([0.05 * np.arange(n), -0.02 * np.ones(n)], 1)  # plane currents, A
    _plan_file(tmp_path / "plan.npz", u)
    plan = load_plan(tmp_path / "plan.npz", dt=0.01, current_limit=1.5)
    assert plan.duration_s == pytest.approx(0.12)
    link = NullLink()
    cam = camera_at(estimator, [0.1, 0.0], hidden={3, 4})
    stepper = TendonStepperMap()
    rt = RigRuntime(link, cam, tracker, estimator, None, stepper, plan=plan,
                    camera_timeout_s=CAMERA_TIMEOUT_S, sleep=lambda s: None,
                    clock=iter(np.arange(0.0, 100.0, 0.0025)).__next__)  # fmt: skip
    arrays, header = rt.run(max_ticks=n)
    assert header["stop_reason"] == "max_ticks" and header["open_loop_plan"] is True
    assert header["controller_sha256"] is None
    sent = link.commands("SET_TARGETS")
    assert len(sent) == n  # the two lost frames sent their schedule too
    t = arrays["time"]
    want = np.array([plan(tk) for tk in t])
    np.testing.assert_array_equal(arrays["plane_command"], want)
    for k in range(n):
        steps, _ = stepper.current_to_steps(plane_to_motor(want[k]))
        np.testing.assert_array_equal(arrays["targets"][k], steps)
    lost = (arrays["flags"] & FLAG_MARKER_LOST) != 0
    assert list(np.flatnonzero(lost)) == [3, 4]
    assert np.all(np.isnan(arrays["tip_deflection"][lost]))
    assert np.all(np.isfinite(arrays["tip_deflection"][~lost]))
    # and many losses in a row still STOP it
    cam = camera_at(estimator, [0.1, 0.0], hidden=set(range(2, 100)))
    rt = RigRuntime(link, cam, tracker, estimator, None, plan=plan, max_consecutive_losses=3,
                    camera_timeout_s=CAMERA_TIMEOUT_S)  # fmt: skip
    assert rt.run(max_ticks=n).header["stop_reason"] == "marker_lost"
    with pytest.raises(ValueError, match="controller .* or a plan"):
        RigRuntime(link, cam, tracker, estimator, None)


def test_plan_loader_refuses_bad_files(tmp_path):
    from softwrist_rig.plan import load_plan

    good = np.zeros((5, 2))
    _plan_file(tmp_path / "a.npz", good, dt=0.001)
    with pytest.raises(ValueError, match="softwrist excite --dt 0.01"):
        load_plan(tmp_path / "a.npz", dt=0.01)
    _plan_file(tmp_path / "b.npz", good + 2.0)
    with pytest.raises(ValueError, match="current limit"):
        load_plan(tmp_path / "b.npz", current_limit=1.5)
    # 1 A in each plane is 2 A on the motor both planes pull (plane_to_motor)
    _plan_file(tmp_path / "b2.npz", good + 1.0)
    with pytest.raises(ValueError, match="motor current of 2 A"):
        load_plan(tmp_path / "b2.npz", current_limit=1.5)
    _plan_file(tmp_path / "c.npz", np.full((5, 2), np.nan))
    with pytest.raises(ValueError, match="NaN"):
        load_plan(tmp_path / "c.npz")
    _plan_file(tmp_path / "d.npz", good, format="softwrist-other")
    with pytest.raises(ValueError, match="header"):
        load_plan(tmp_path / "d.npz")
    _plan_file(tmp_path / "e.npz", good, dt=-1.0)
    with pytest.raises(ValueError, match="dt"):
        load_plan(tmp_path / "e.npz")
    raw = (tmp_path / "a.npz").read_bytes()
    rng = np.random.default_rng(0)
    for _i in range(300):  # corrupted bytes: a ValueError naming the file, nothing else
        b = bytearray(raw)
        for j in rng.integers(0, len(b), size=int(rng.integers(1, 8))):
            b[j] = int(rng.integers(0, 256))
        (tmp_path / "m.npz").write_bytes(bytes(b[: int(rng.integers(len(b) // 2, len(b) + 1))]))
        try:
            load_plan(tmp_path / "m.npz")
        except ValueError as e:
            assert "m.npz" in str(e)


def test_pipelined_link_collects_each_reply_once():
    """`RigLink.send_targets` returns at once; `poll` hands out the reply once it is there
    (never waiting), `collect` returns it (or waits for it), and only one request may be in
    flight. A refusal surfaces at `collect`."""
    from softwrist_rig.link import RigError, RigNakError

    fw = FakeFirmware(max_steps_per_s=60000)
    link = RigLink(FakeFirmwarePort(fw), timeout=0.05, retries=1, zero_on_handshake=True)
    link.handshake()
    lo, hi = TendonStepperMap().position_window()
    link.set_limits(lo, hi)
    assert link.collect() is None and link.poll() is None and not link.pending
    link.send_targets([10, 20, 30, 40])
    assert link.pending and list(fw.targets) == [10, 20, 30, 40]  # on the wire already
    with pytest.raises(RigError, match="still pending"):
        link.send_targets([0, 0, 0, 0])
    got = link.poll()  # the fake answers at once
    assert got is not None and link.last_status is got and link.pending
    assert link.poll() is got
    assert link.collect() is got and not link.pending and link.collect() is None
    # without a poll: collect reads the reply itself; a status request works the same way
    link.send_status_request()
    st = link.collect()
    assert st is not None and link.last_status is st
    # a refused request (outside the window) raises at collect, as set_targets would at once
    link.send_targets([int(hi[0]) + 10, 0, 0, 0])
    with pytest.raises(RigNakError):
        link.collect()
    assert not link.pending


def test_pipelined_run_sends_the_same_targets_and_sees_a_trip_one_tick_later(
    estimator, tracker, spec
):
    """`RigRuntime(pipeline=True)`: against the fake firmware, the same camera and controller
    give the same errors as the unpipelined loop and the controller's own commands, each tick
    records the status that answered
    the previous tick's targets, and a stall (0.3 s in the 8th tick's reference) trips the
    watchdog, which the pipelined loop sees at the 9th tick instead of the 8th."""

    def run(pipeline: bool, stall_at: int | None = None, ticks: int = 20):
        fw = FakeFirmware(max_steps_per_s=60000)
        link = RigLink(FakeFirmwarePort(fw), timeout=0.05, retries=1, zero_on_handshake=True)
        link.handshake()
        calls = {"n": 0}

        def reference(t):
            calls["n"] += 1
            if calls["n"] == stall_at:
                time.sleep(0.3)
            return np.array([0.4, -0.3])

        rt = RigRuntime(link, camera_at(estimator, [0.0, 0.0]), tracker, estimator,
                        MLPController(spec), reference=reference,
                        camera_timeout_s=CAMERA_TIMEOUT_S, pipeline=pipeline)  # fmt: skip
        arrays, header = rt.run(max_ticks=ticks)
        return arrays, header, fw, link

    a0, h0, _, _ = run(False)
    a1, h1, fw1, link1 = run(True)
    assert h0["stop_reason"] == h1["stop_reason"] == "max_ticks" and h1["stop_sent"]
    assert h1["pipelined"] and not h0["pipelined"]
    # the same frames give the same errors, and the commands are the controller's own from
    # them and the measured intervals (which differ from run to run by the clock's jitter)
    np.testing.assert_array_equal(a0["error"], a1["error"])
    np.testing.assert_allclose(
        replay(spec, a1["error"], a1["control_dt"]), a1["plane_command"], rtol=1e-12, atol=1e-15
    )
    assert not link1.pending and link1.stale_replies == 0  # the last reply collected before STOP
    assert list(fw1.targets) == [int(v) for v in a1["targets"][-1]]

    _, h_trip0, _, _ = run(False, stall_at=8, ticks=40)
    _, h_trip1, fw_trip, _ = run(True, stall_at=8, ticks=40)
    assert h_trip0["stop_reason"] == h_trip1["stop_reason"] == "watchdog_tripped"
    assert (h_trip0["n_ticks"], h_trip1["n_ticks"]) == (8, 9)
    assert fw_trip.fault == P.FaultCode.WATCHDOG


def test_pipelined_dry_run(estimator, tracker, spec):
    """The dry-run link pipelines too: every tick's frame is recorded when it is sent, and tick
    k records the status that answered tick k - 1's targets (the dry run's motors stand at the
    targets last sent), where the unpipelined loop records its own tick's."""
    records = {}
    for pipeline in (False, True):
        link = NullLink()
        rt = RigRuntime(link, camera_at(estimator, [0.1, 0.0]), tracker, estimator,
                        MLPController(spec), zero_confirmed=True,
                        camera_timeout_s=CAMERA_TIMEOUT_S, pipeline=pipeline)  # fmt: skip
        arrays, header = rt.run(max_ticks=6)
        assert header["stop_reason"] == "max_ticks" and not link.pending
        sent = [tuple(t) for t in link.commands("SET_TARGETS")]
        assert sent == [tuple(int(v) for v in t) for t in arrays["targets"]]
        records[pipeline] = arrays
    np.testing.assert_array_equal(records[False]["positions"], records[False]["targets"])
    np.testing.assert_array_equal(records[True]["positions"][1:], records[True]["targets"][:-1])
    np.testing.assert_array_equal(records[True]["positions"][0], 0)  # the first tick's status
    for arrays in records.values():  # the replies' clock, kept for identification
        assert arrays["uptime_ms"].dtype == np.int64 and np.all(np.diff(arrays["uptime_ms"]) >= 0)
    with pytest.raises(ValueError, match="pipeline"):
        RigRuntime(link, None, tracker, estimator, MLPController(spec), pipeline=1)  # type: ignore[arg-type]


def test_point_network_is_given_the_points_error(estimator, tracker, spec):
    """A spec with point_offset a > 0 regulates the point a beyond disc 5 on the hand's axis:
    the error given to the controller is `(ref_defl - corrected) + a (ref - angles)`, checked
    from the log's own fields, with the orientation correction off (corrected = tip) and on,
    and replayed through a fresh controller (the logged error is the one it was given). The
    same network at a = 0 is given the disc-5 error alone."""
    a = 0.09
    point = spec.replace(point_offset=a)
    bias = np.array([2e-3, -1e-3])
    biased = lambda ang: arc_tip_deflection(ang) + bias
    ref = np.array([0.2, -0.1])
    seen = np.array([0.15, -0.05])  # 0.05 rad off the target in both planes

    def run(s, tau, ticks=5):
        rt = RigRuntime(NullLink(), camera_at(estimator, seen), tracker, estimator,
                        MLPController(s), reference=lambda t: ref, reference_deflection=biased,
                        camera_timeout_s=CAMERA_TIMEOUT_S, orientation_tau=tau)  # fmt: skip
        return rt.run(max_ticks=ticks)

    for tau in (0.0, 0.05):
        arrays, header = run(point, tau)
        assert header["controller_point_offset_m"] == a
        assert header["controller_sha256"] == point.sha256 != spec.sha256
        json.dumps(header)
        rd, tip, ang = arrays["reference_deflection"], arrays["tip_deflection"], arrays["angles"]
        r, corr = arrays["reference"], arrays["orientation_correction"]
        np.testing.assert_array_equal(r, np.tile(ref, (5, 1)))
        if tau == 0:
            assert np.all(corr == 0)
        else:
            assert np.all(np.abs(corr[1:]) > 1e-4)  # the correction acts
        point_part = a * (r - ang)
        assert np.all(np.abs(point_part) > 3e-3)  # far above the atol below
        np.testing.assert_allclose(arrays["error"], (rd - (tip - corr)) + point_part,
                                   rtol=0, atol=1e-15)  # fmt: skip
        np.testing.assert_allclose(
            arrays["plane_command"],
            replay(point, arrays["error"], arrays["control_dt"]),
            rtol=1e-12,
        )
    disc5, header5 = run(spec, 0.0, ticks=2)
    assert header5["controller_point_offset_m"] == 0.0
    np.testing.assert_array_equal(
        disc5["error"], disc5["reference_deflection"] - disc5["tip_deflection"]
    )


def test_host_path_benchmark_forms_the_points_error(estimator, tracker, spec):
    """benchmark_host_path times the runtime's arithmetic: with a point spec the controller is
    given `-tip - a angles` (zero reference), not `-tip`."""
    a = 0.09

    class Recording(MLPController):
        def step(self, state, error, dt=None):
            self.seen.append(np.array(error, np.float64))
            return super().step(state, error, dt)

    ctrl = Recording(spec.replace(point_offset=a))
    ctrl.seen = []
    rv, tv = marker_pose_from_wrist(estimator, [0.1, 0.2])
    img = SyntheticCamera(K, D, L, lambda: (rv, tv), marker_id=MID).read()[1]
    benchmark_host_path(tracker, estimator, ctrl, TendonStepperMap(), [img], 1)
    ws = estimator.estimate(tracker.estimate(img, None))
    tip, ang = np.asarray(ws.tip_displacement_m)[1:3], np.asarray(ws.angles_rad)
    assert len(ctrl.seen) == 1 and np.all(np.abs(a * ang) > 5e-3)
    np.testing.assert_allclose(ctrl.seen[0], -tip - a * ang, rtol=0, atol=1e-15)
