"""`softwrist rig run|calibrate|sim`: the physical rig, its camera calibration, and the
hardware-in-the-loop simulation (firmware in simavr around the JAX plant).

    softwrist rig run --weights weights.json --dry-run --camera synthetic --duration 1 --log run.npz
    softwrist rig run --port /dev/ttyACM0 --camera 0 --calibration cam.json --weights weights.json \
                      --reference step:radial:30 --duration 10 --log run.npz
    softwrist rig calibrate --images 'calib/*.png' --pattern chessboard --cols 9 --rows 6 \
                      --square 0.025 --out cam.json
    softwrist rig sim --duration 6 --angle 30 --direction radial --log hil.npz --json

Exit codes: 0 success; 1 the run stopped early (lost link, NAK, marker lost), the HIL loop diverged
or HIL is unavailable; 2 bad arguments (argparse) or unreadable input files; 130 Ctrl-C.
"""

from __future__ import annotations

import argparse
import glob
import json
import math
import sys
from typing import Any

import numpy as np

from .._conventions import DIRECTIONS as _PLANE
from ._common import CLIError, bounded, finite_positive, integer, writable_output

DIRECTION_NAMES = tuple(_PLANE)


# ------------------------------------------------------------------------------- parsing helpers
_positive = finite_positive


def _add_orientation_tau(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--orientation-tau", type=bounded("--orientation-tau", 0.0, 10.0), default=0.0,
        metavar="S", help="s, in [0, 10]: correct the deflection measurement by the marker's "
        "orientation, low-passed with this time constant, so the loop holds the target angle on "
        "springs unlike the model (softwrist_rig.runtime.RigRuntime's orientation_tau; default "
        "0: off)",
    )  # fmt: skip


def _camera(text):
    if text == "synthetic":
        return text
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--camera must be a cv2.VideoCapture index (0, 1, ...) or 'synthetic', got {text!r}"
        ) from None
    if n < 0:
        raise argparse.ArgumentTypeError(f"--camera index must be >= 0, got {n}")
    return n


def _marker_offset(text: str) -> tuple[float, float, float]:
    parts = text.split(",")
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(
            f"--marker-offset takes three comma-separated numbers DX,DY,DZ (m), got {text!r}"
        )
    each = bounded("--marker-offset", -0.2, 0.2)
    x, y, z = (each(v.strip()) for v in parts)
    return (x, y, z)


def parse_reference(text: str) -> dict[str, Any]:
    """`zero`, `step:DIRECTION:DEG` or `sine:DIRECTION:DEG:HZ` (amplitude DEG, frequency HZ)."""
    parts = text.split(":")
    kind = parts[0]
    usage = (
        "use zero, step:DIRECTION:DEG or sine:DIRECTION:DEG:HZ (DIRECTION one of "
        + ", ".join(DIRECTION_NAMES)
        + ")"
    )
    if kind == "zero" and len(parts) == 1:
        return {"kind": "zero"}
    if kind not in ("step", "sine") or len(parts) != (3 if kind == "step" else 4):
        raise argparse.ArgumentTypeError(f"bad --reference {text!r}: {usage}")
    if parts[1] not in _PLANE:
        raise argparse.ArgumentTypeError(
            f"bad --reference {text!r}: unknown direction {parts[1]!r}; {usage}"
        )
    try:
        nums = [float(p) for p in parts[2:]]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"bad --reference {text!r}: DEG and HZ must be numbers"
        ) from None
    if not all(math.isfinite(v) for v in nums) or not 0 <= nums[0] < 80:
        raise argparse.ArgumentTypeError(f"bad --reference {text!r}: DEG must lie in [0, 80)")
    if kind == "sine" and not 0 < nums[1] <= 20:
        raise argparse.ArgumentTypeError(
            f"bad --reference {text!r}: HZ must lie in (0, 20] (the wrist's bandwidth is a few Hz)"
        )
    out = {"kind": kind, "direction": parts[1], "angle_deg": nums[0]}
    if kind == "sine":
        out["frequency_hz"] = nums[1]
    return out


def reference_function(ref: dict[str, Any]):
    """`t (s) -> (2,)` target angles in rad for a parsed `--reference`."""
    if ref["kind"] == "zero":
        return lambda t: np.zeros(2)
    plane, sign = _PLANE[ref["direction"]]
    a = sign * math.radians(ref["angle_deg"])
    unit = np.zeros(2)
    unit[plane] = 1.0
    if ref["kind"] == "step":
        return lambda t: a * unit
    w = 2 * math.pi * ref["frequency_hz"]
    return lambda t: a * math.sin(w * t) * unit


def _reference_deflection():
    """The nominal plant's static tip deflection per target angles (the controllers' reference,
    `softwrist._simulate.reference_deflection`), jitted once and cached per angle pair."""
    import jax
    import jax.numpy as jnp

    from .._params import WristParams
    from .._simulate import reference_deflection

    params = WristParams()
    fn = jax.jit(lambda a: reference_deflection(params, a))
    cache: dict[tuple[float, float], np.ndarray] = {}

    def ref_defl(angles):
        key = (float(angles[0]), float(angles[1]))
        if key not in cache:
            if len(cache) > 4096:
                cache.clear()
            cache[key] = np.asarray(fn(jnp.asarray(key)))
        return cache[key]

    ref_defl(np.zeros(2))  # compile now, not in the first tick
    return ref_defl


def _fail(prog: str, message: str, code: int = 2) -> int:
    del prog  # main() names the command
    raise CLIError(message, code)


# -------------------------------------------------------------------------------------- rig
def register(sub) -> argparse.ArgumentParser:
    """`softwrist rig {run, calibrate, sim}`."""
    rig = sub.add_parser(
        "rig", help="run the physical rig, calibrate its camera, or simulate it (HIL)"
    )
    rs = rig.add_subparsers(dest="rig_command", metavar="RIG_COMMAND")
    rig.set_defaults(func=lambda a: (rig.print_help(), 2)[1])

    p = rs.add_parser(
        "run", help="closed loop on the rig: camera -> marker -> MLP -> stepper targets",
        description="Run the rig's fixed-rate loop (softwrist_rig.runtime.RigRuntime). STOP is sent "
        "on Ctrl-C, a lost link, a lost marker (10 ticks), any error, and at the end.",
    )  # fmt: skip
    p.add_argument(
        "--weights", metavar="FILE", help="softwrist-mlp file (json, npz or .h); or --plan"
    )
    p.add_argument(
        "--plan", metavar="FILE",
        help="run an excitation plan open loop instead of a controller (softwrist excite --dt "
        "0.01 writes one for the 100 Hz loop): its plane currents are sent every tick, the "
        "marker is logged for softwrist identify; --duration defaults to the plan's length",
    )  # fmt: skip
    p.add_argument("--port", help="serial port of the rig (required unless --dry-run)")
    p.add_argument(
        "--dry-run", action="store_true", help="no serial port: record what would be sent"
    )
    p.add_argument(
        "--camera", type=_camera, default=0, help="cv2.VideoCapture index, or 'synthetic'"
    )
    p.add_argument(
        "--calibration", metavar="FILE", help="camera intrinsics JSON (required with a real camera)"
    )
    p.add_argument(
        "--rate",
        type=bounded("--rate", 0.0, 2000.0, lo_open=True),
        help="loop rate, Hz, in (0, 2000] (default 1 / the weights' dt)",
    )
    p.add_argument("--reference", type=parse_reference, default=parse_reference("zero"),
                   help="zero | step:DIRECTION:DEG | sine:DIRECTION:DEG:HZ (default zero)")  # fmt: skip
    p.add_argument(
        "--duration",
        type=bounded("--duration", 0.0, 3600.0, lo_open=True),
        default=None,
        help="s, in (0, 3600] (default 5, or the --plan's length)",
    )
    p.add_argument("--log", metavar="FILE", help="write the trajectory log (.npz, source 'rig')")
    p.add_argument("--rig-config", metavar="FILE", help="rig config JSON (tendon_stepper section)")
    p.add_argument(
        "--marker-length",
        type=bounded("--marker-length", 0.0, 1.0, lo_open=True),
        default=0.028,
        help="m (default 0.028)",
    )
    p.add_argument(
        "--marker-id",
        type=integer("--marker-id", 0, 249),
        default=0,
        help="ArUco id, 0-249 (default 0)",
    )
    p.add_argument(
        "--marker-offset",
        type=_marker_offset,
        default=None,
        metavar="DX,DY,DZ",
        help="marker centre relative to the disc-5 centre, wrist frame (distal, radial, dorsal), "
        "m, each in [-0.2, 0.2] (default the rig's mount, softwrist_rig.scene.MARKER_OFFSET_M: "
        "30 mm distal, 18 mm dorsal; rig/TRACKING.md: a wrong offset biases the tip)",
    )
    p.add_argument("--tracker", choices=("default", "subpix", "roi", "roi-subpix"), default="roi",
                   help="roi = window round the last detection, same poses (default)")  # fmt: skip
    p.add_argument(
        "--zero-frames",
        type=integer("--zero-frames", 1, 10000),
        default=30,
        help="frames averaged for the straight pose",
    )
    p.add_argument("--confirm-zero", action="store_true",
                   help="confirm that every tendon is just slack now: the firmware takes this pose as "
                   "its zero (without it, a rig that has not been zeroed since reset refuses to start)")  # fmt: skip
    _add_orientation_tau(p)
    p.add_argument("--pipeline", action="store_true",
                   help="take the round trip off the loop's critical path: each tick sends its "
                   "targets without waiting and collects the reply before the next send; the "
                   "status it checks is then one tick old (softwrist_rig.runtime.RigRuntime's "
                   "pipeline; for a slow link, e.g. 115200 baud)")  # fmt: skip
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run_rig_run)

    c = rs.add_parser("calibrate", help="camera intrinsics from chessboard or ChArUco images")
    c.add_argument(
        "--images", metavar="GLOB", required=True, help="image files, e.g. 'calib/*.png'"
    )
    c.add_argument("--pattern", choices=("chessboard", "charuco"), required=True)
    c.add_argument(
        "--cols",
        type=integer("--cols", 2, 1000),
        required=True,
        help="chessboard: inner corners across; charuco: squares across",
    )
    c.add_argument(
        "--rows",
        type=integer("--rows", 2, 1000),
        required=True,
        help="chessboard: inner corners down; charuco: squares down",
    )
    c.add_argument("--square", type=_positive("--square"), required=True, help="square side, m")
    c.add_argument("--marker", type=_positive("--marker"), help="charuco: marker side, m")
    c.add_argument("--dictionary", default="DICT_4X4_50", help="charuco: ArUco dictionary")
    c.add_argument("--out", metavar="FILE", required=True, help="calibration JSON to write")
    c.set_defaults(func=run_rig_calibrate)

    s = rs.add_parser(
        "sim", help="hardware-in-the-loop: JAX plant + synthetic camera + real firmware in simavr",
        description="Closed-loop step through the rig's host software and the real firmware in "
        "simavr around the JAX plant (softwrist.hil); prints HIL and pure-simulation metrics.",
    )  # fmt: skip
    s.add_argument(
        "--duration",
        type=bounded("--duration", 0.0, 120.0, lo_open=True),
        default=6.0,
        help="s after the pre-roll, in (0, 120] (default 6: the default controller settles a "
        "30 deg step in ~4.5 s)",
    )
    s.add_argument(
        "--angle",
        type=bounded("--angle", 0.0, 80.0, hi_open=True),
        default=30.0,
        help="step size, deg, in [0, 80) (default 30)",
    )
    s.add_argument("--direction", choices=DIRECTION_NAMES, default="radial")
    s.add_argument(
        "--weights",
        metavar="FILE",
        help="softwrist-mlp file (default: the tanh-PID of the loop-shaped HIL design for --rate: "
        "100 or 200 Hz)",
    )
    s.add_argument(
        "--plan", metavar="FILE",
        help="run an excitation plan open loop after the held pre-roll instead of a controller "
        "(softwrist excite --dt 0.01 for the 100 Hz loop); --duration is the plan's length; the "
        "--log is for softwrist identify",
    )  # fmt: skip
    s.add_argument(
        "--rate",
        type=bounded("--rate", 0.0, 1000.0, lo_open=True),
        default=None,
        help="Hz, in (0, 1000] (default 100, softwrist.hil.HIL_RATE_HZ; 200 Hz has a design of "
        "its own; see softwrist.hil)",
    )
    s.add_argument(
        "--hold",
        type=bounded("--hold", 0.0, 30.0),
        default=None,
        help="s of held pre-roll before the step, in [0, 30] (default 1, softwrist.hil.HIL_HOLD_S)",
    )
    s.add_argument(
        "--baud",
        type=int,
        choices=(115200, 1000000),
        default=1000000,
        help="the firmware's UART rate (default 1000000)",
    )
    s.add_argument(
        "--calibration", metavar="FILE", help="camera intrinsics JSON (default: built-in)"
    )
    s.add_argument("--tracker", choices=("default", "subpix", "roi", "roi-subpix"), default="roi")
    s.add_argument("--log", metavar="FILE", help="write the trajectory log (.npz, source 'hil')")
    s.add_argument("--no-compare", action="store_true", help="skip the pure simulation")
    _add_orientation_tau(s)
    s.add_argument("--no-pipeline", action="store_true",
                   help="wait for each tick's reply in the tick (default: pipelined, the reply "
                   "collected before the next send; softwrist_rig.runtime.RigRuntime's pipeline)")  # fmt: skip
    s.add_argument("--json", action="store_true", help="print one JSON object")
    s.set_defaults(func=run_rig_sim)
    return rig


def _save_rig_log(path, arrays, header, meta) -> None:
    from .._trajlog import Trajectory, save_trajectory

    record = Trajectory.from_rig_run(arrays, header, source="rig", metadata=meta)
    # angles/tip are NaN on ticks where the marker was lost; the header lists them
    save_trajectory(path, record, allow_nonfinite=True)


def run_rig_run(args) -> int:
    prog = "softwrist rig run"
    writable_output(args.log, "--log")
    if not args.dry_run and not args.port:
        return _fail(prog, "give --port PORT (the rig's serial port) or --dry-run")
    if args.dry_run and args.port:
        return _fail(prog, "--port and --dry-run exclude each other")
    if args.camera != "synthetic" and not args.calibration:
        return _fail(
            prog,
            "--calibration FILE is required with a real camera (softwrist rig calibrate writes one)",
        )
    if args.zero_frames < 1:
        return _fail(prog, f"--zero-frames must be >= 1, got {args.zero_frames}")
    if (args.weights is None) == (args.plan is None):
        return _fail(
            prog, "give --weights FILE (closed loop) or --plan FILE (open loop), one of them"
        )
    import cv2

    from softwrist_rig.controller import MLPController, load_weights
    from softwrist_rig.plan import load_plan
    from softwrist_rig.runtime import NullLink, RigRuntime, SyntheticCamera
    from softwrist_rig.scene import DEFAULT_INTRINSICS, MARKER_OFFSET_M, ZERO_POSE, make_tracker
    from softwrist_rig.stepper import TendonStepperMap, load_rig_config
    from softwrist_rig.tracking import WristPoseEstimator

    spec = plan = None
    try:
        stepper = load_rig_config(args.rig_config) if args.rig_config else TendonStepperMap()
        if args.plan is not None:
            plan = load_plan(args.plan, dt=None if args.rate is None else 1.0 / args.rate,
                             current_limit=stepper.current_limit)  # fmt: skip
        else:
            spec = load_weights(args.weights)
        if args.calibration:
            from softwrist_rig.calibration import load_calibration

            cal = load_calibration(args.calibration)
            k, d = cal.camera_matrix, cal.dist_coeffs
        else:
            k, d = DEFAULT_INTRINSICS
    except (OSError, ValueError) as e:
        return _fail(prog, str(e))
    period = plan.dt if plan is not None else spec.dt  # pyright: ignore[reportOptionalMemberAccess]
    rate = 1.0 / period if args.rate is None else args.rate
    if spec is not None and abs(spec.dt * rate - 1.0) > 1e-9:
        return _fail(prog, f"--rate {rate:g} Hz does not match the weights' dt = {spec.dt:g} s "
                     f"({1 / spec.dt:g} Hz); re-export them with softwrist export --dt {1 / rate:g}")  # fmt: skip
    duration = args.duration
    if duration is None:
        duration = plan.duration_s if plan is not None else 5.0
    tracker = make_tracker(k, d, args.tracker, args.marker_length, args.marker_id)
    if args.camera == "synthetic":
        fixed = (ZERO_POSE.rvec, ZERO_POSE.tvec)  # a straight wrist that never moves
        camera = SyntheticCamera(k, d, args.marker_length, lambda: fixed, marker_id=args.marker_id)
    else:
        camera = cv2.VideoCapture(args.camera)
        if not camera.isOpened():
            return _fail(prog, f"cannot open camera {args.camera} (cv2.VideoCapture)", 1)
    ref = reference_function(args.reference)
    ref_defl = _reference_deflection()
    link = None
    try:
        zero = [
            tracker.estimate(img) if ok else None
            for ok, img in (camera.read() for _ in range(args.zero_frames))
        ]
        if all(z is None for z in zero):
            return _fail(
                prog,
                f"no marker (id {args.marker_id}) in {args.zero_frames} frames for the straight pose",
                1,
            )
        # the synthetic scene's marker sits at the rig's mount; a real marker where the user says
        offset = tuple(MARKER_OFFSET_M) if args.marker_offset is None else args.marker_offset
        estimator = WristPoseEstimator.from_zero_poses(zero, marker_offset_m=offset)
        if args.dry_run:
            link = NullLink()
        else:
            from softwrist_rig.link import RigError, RigLink

            try:
                link = RigLink.open(args.port)
            except (RigError, OSError) as e:
                return _fail(prog, f"cannot talk to the rig on {args.port}: {e}", 1)
            link.start_heartbeat()  # keeps the watchdog fed during the (short) set-up gaps
        runtime = RigRuntime(
            link, camera, tracker, estimator, None if spec is None else MLPController(spec),
            stepper, rate_hz=rate, reference=ref, reference_deflection=ref_defl,
            zero_confirmed=args.confirm_zero, orientation_tau=args.orientation_tau, plan=plan,
            pipeline=args.pipeline,
        )  # fmt: skip
        try:
            arrays, header = runtime.run(duration_s=duration)
        except BaseException:
            if args.log and runtime.last_result is not None:  # the partial record, for post-mortems
                _save_rig_log(args.log, *runtime.last_result, _run_meta(args, spec, offset))
            raise
    finally:
        if link is not None:
            link.close()  # STOP again, best effort (RigRuntime already sent one)
        if hasattr(camera, "release"):
            camera.release()
    if args.log:
        _save_rig_log(args.log, arrays, header, _run_meta(args, spec, offset))
    summary = {k: header[k] for k in ("n_ticks", "stop_reason", "error", "dropped_frames", "overruns",
                                       "tick_cost_median_s", "tick_cost_p99_s", "tick_cost_max_s",
                                       "tick_period_p99_s", "stop_sent", "dry_run", "pipelined")}  # fmt: skip
    summary["log"] = args.log
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"{summary['n_ticks']} ticks at {rate:g} Hz, stop: {summary['stop_reason']}, dropped "
              f"{summary['dropped_frames']}, overruns {summary['overruns']}, median tick "
              f"{1e3 * (summary['tick_cost_median_s'] or 0):.2f} ms" + (f" -> {args.log}" if args.log else ""))  # fmt: skip
        if header["error"]:
            print(f"error: {header['error']}", file=sys.stderr)
    return {"duration": 0, "max_ticks": 0, "interrupted": 130}.get(header["stop_reason"], 1)


def _run_meta(args, spec, marker_offset) -> dict:
    return {
        "command": "softwrist rig run", "weights": args.weights, "plan": args.plan,
        "controller_sha256": None if spec is None else spec.sha256,
        "camera": str(args.camera), "calibration": args.calibration, "reference": args.reference,
        "port": args.port, "tracker": args.tracker, "marker_offset_m": list(marker_offset),
    }  # fmt: skip


def run_rig_calibrate(args) -> int:
    prog = "softwrist rig calibrate"
    writable_output(args.out, "--out")
    import cv2

    from softwrist_rig.calibration import calibrate_charuco, calibrate_chessboard, save_calibration

    files = sorted(glob.glob(args.images))
    if len(files) < 3:
        return _fail(
            prog,
            f"--images {args.images!r} matches {len(files)} file(s); calibration needs at least 3",
        )
    if args.cols < 2 or args.rows < 2:
        return _fail(prog, "--cols and --rows must be >= 2")
    images = []
    for f in files:
        im = cv2.imread(f, cv2.IMREAD_GRAYSCALE)
        if im is None:
            return _fail(prog, f"cannot read image {f}")
        images.append(im)
    try:
        if args.pattern == "chessboard":
            cal = calibrate_chessboard(images, (args.cols, args.rows), args.square)
        else:
            if args.marker is None or not args.marker < args.square:
                return _fail(prog, "--pattern charuco needs --marker M smaller than --square")
            dic = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, args.dictionary))
            board = cv2.aruco.CharucoBoard((args.cols, args.rows), args.square, args.marker, dic)
            cal = calibrate_charuco(images, board)
        save_calibration(args.out, cal)
    except (ValueError, cv2.error, AttributeError) as e:
        return _fail(prog, str(e), 1)
    print(
        f"{cal.n_images}/{len(files)} images used, RMS reprojection error {cal.rms_error_px:.3f} px -> {args.out}"
    )
    return 0


def run_rig_sim(args) -> int:
    from ..hil import HIL_HOLD_S, HIL_RATE_HZ, run_hil

    writable_output(args.log, "--log")
    rate = HIL_RATE_HZ if args.rate is None else args.rate
    hold = HIL_HOLD_S if args.hold is None else args.hold
    plan = None
    if args.plan is not None:
        if args.weights is not None:
            return _fail("softwrist rig sim", "give --weights or --plan, not both")
        from softwrist_rig.plan import load_plan

        try:
            plan = load_plan(args.plan, dt=1.0 / rate)  # run_hil checks it against the plant
        except (OSError, ValueError) as e:
            return _fail("softwrist rig sim", f"--plan: {e}")
    try:
        report = run_hil(
            duration=args.duration, angle_deg=args.angle, direction=args.direction,
            weights=args.weights, rate_hz=rate, calibration=args.calibration,
            tracker=args.tracker, log=args.log, compare=not args.no_compare, hold=hold,
            baud=args.baud, orientation_tau=args.orientation_tau, plan=plan,
            pipeline=not args.no_pipeline,
        )  # fmt: skip
    except RuntimeError as e:  # HILUnavailable, HILDiverged, and a run cut short
        return _fail("softwrist rig sim", str(e), 1)
    except (OSError, ValueError) as e:
        return _fail("softwrist rig sim", str(e))
    if args.json:
        print(json.dumps(report, default=str))
        return 0
    rt = report["runtime"]
    if plan is not None:
        print(f"HIL excitation plan, {plan.duration_s:g} s at {rate:g} Hz after a {hold:g} s held "
              f"pre-roll (stop: {rt['stop_reason']}, {rt['dropped_frames']} frames lost, "
              f"{rt['overruns']} of {rt['n_ticks']} ticks overran, wall {report['wall_s']:.1f} s)"
              + (f"; log for softwrist identify: {args.log}" if args.log else ""))  # fmt: skip
        return 0 if rt["stop_reason"] == "duration" else 1
    print(f"HIL step {args.angle:g} deg {args.direction}, {args.duration:g} s at {rate:g} Hz after a "
          f"{hold:g} s held pre-roll (stop: {rt['stop_reason']}, tick cost p50/p99/max "
          f"{1e3 * (rt['tick_cost_p50_s'] or 0):.1f}/{1e3 * (rt['tick_cost_p99_s'] or 0):.1f}/"
          f"{1e3 * (rt['tick_cost_max_s'] or 0):.1f} ms, {rt['overruns']} of {rt['n_ticks']} ticks "
          f"overran, wall {report['wall_s']:.1f} s)")  # fmt: skip
    rows = [("hil", report["hil"])] + (
        [("simulation", report["simulation"])] if "simulation" in report else []
    )
    keys = ("rmse_m", "settling_time_s", "rise_time_s", "overshoot_pct", "steady_state_error_m",
            "steady_state_error_rad", "final_angle_deg")  # fmt: skip
    print("| run | " + " | ".join(keys) + " |")
    print("|---" * (len(keys) + 1) + "|")
    for name, m in rows:
        print(
            f"| {name} | " + " | ".join("-" if m[k] is None else f"{m[k]:.4g}" for k in keys) + " |"
        )
    if args.log:
        print(f"trajectory written to {args.log}")
    return 0 if report["runtime"]["stop_reason"] == "duration" else 1
