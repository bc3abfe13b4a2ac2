"""`softwrist simulate`: one episode of the built-in wrist, open loop (`--current`) or closed loop
(`--controller`), printing its metrics; `--save` writes the trajectory log.

`--json` prints the metric keys of `softwrist.METRIC_KEYS` (closed loop; never-settled times are
JSON `null`, never NaN) or the final pose (open loop). `--disturbance N` is the amplitude (N) of
a force pulse on the hand, against the motion, 0.3 s long from t = 2 s (`softwrist.pulse_wrench`);
0 (the default) means none. Actuation: the paper's current-driven motors (`WristParams`).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from ._common import CLIError, bounded, finite, integer, print_json, writable_output

__all__ = ["register", "run"]

#: longest episode a command accepts (s): 10 min of 1 kHz ticks, a few hundred MB of record
MAX_DURATION_S = 600.0


def add_episode_arguments(p: argparse.ArgumentParser) -> None:
    """The arguments `simulate` and `compare` share."""
    from .._conventions import DIRECTIONS

    p.add_argument(
        "--direction",
        choices=sorted(DIRECTIONS),
        default="ulnar",
        help="direction of motion (default ulnar)",
    )
    p.add_argument("--angle", type=bounded("--angle", 0.0, 80.0, hi_open=True), default=30.0,
                   help="target bending angle, deg, in [0, 80) (default 30)")  # fmt: skip
    p.add_argument("--stiffness-scale", type=bounded("--stiffness-scale", 0.0, 100.0, lo_open=True), default=1.0,
                   help="factor on every spring's stiffness, in (0, 100] (default 1)")  # fmt: skip
    p.add_argument("--duration", type=bounded("--duration", 0.0, MAX_DURATION_S, lo_open=True), default=5.0,
                   help=f"episode length, s, in (0, {MAX_DURATION_S:g}] (default 5)")  # fmt: skip
    p.add_argument("--orientation-tau", type=bounded("--orientation-tau", 0.0, 10.0), default=0.0, metavar="S",
                   help="the loop corrects its deflection measurement by the marker's orientation, "
                   "low-passed with this time constant, s, in [0, 10] (softwrist.Scenario's "
                   "orientation_tau; default 0: off, the paper's deflection loop)")  # fmt: skip
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")


def register(sub) -> argparse.ArgumentParser:
    from .._simulate import MOTIONS
    from ..controllers import CONTROLLER_NAMES

    p = sub.add_parser(
        "simulate",
        help="simulate the wrist (open loop with --current, else closed loop)",
        description="Simulate the built-in wrist. With --current: open loop, a held current on "
        "one tendon pair. Otherwise closed loop with --controller, printing step metrics.",
    )
    add_episode_arguments(p)
    p.add_argument(
        "--current", type=finite("--current"), default=None,
        help="open loop: hold this current (A) on each motor of the direction's tendon pair "
        "(given: open loop; absent: closed loop with --controller)",
    )  # fmt: skip
    p.add_argument(
        "--controller", choices=CONTROLLER_NAMES, default="pid", help="controller (default pid)"
    )
    p.add_argument("--disturbance", type=bounded("--disturbance", -50.0, 50.0), default=0.0, metavar="N",
                   help="force pulse on the hand against the motion, N, 0.3 s from t = 2 s (default 0: none)")  # fmt: skip
    p.add_argument(
        "--motion",
        choices=MOTIONS,
        default=None,
        help="one of the paper's eight motions instead of a step",
    )
    p.add_argument(
        "--payload",
        type=bounded("--payload", 0.0, 5.0),
        default=0.0,
        help="mass added to the hand, kg (default 0)",
    )
    p.add_argument(
        "--rig", action="store_true", help="rig-like loop: 100 Hz, 30 ms delay, 0.2 mm noise"
    )
    p.add_argument(
        "--prefilter", action="store_true", help="feed the controller the reference-model output"
    )
    p.add_argument(
        "--feedforward",
        action="store_true",
        help="two degrees of freedom: the controller follows its own 10 rad/s, zeta 0.9 "
        "trajectory to the target with the nominal model's feed-forward current added "
        "(softwrist.controllers.SmoothedReference; chosen at 1 kHz); the metrics' reference "
        "model is that trajectory",
    )
    p.add_argument(
        "--retarget",
        action="store_true",
        help="nn_adaptive only: aim the deflection at the one that holds the target angle on "
        "the estimated springs (AdaptiveFeedforward.with_retarget; off by default: it gains on "
        "uniformly scaled springs and loses on uneven ones, benchmarks/retarget-2026-12-24.md)",
    )
    p.add_argument(
        "--seed", type=integer("--seed", 0, 2**32 - 1), default=0, help="noise seed (default 0)"
    )
    p.add_argument(
        "--save", metavar="FILE", default=None, help="write the trajectory log (npz + JSON header)"
    )
    p.add_argument("--noise-std", type=bounded("--noise-std", 0.0, 0.1), default=None, metavar="M",
                   help="with --save (closed loop): log the marker signal as a camera would see it, with white "
                   "noise of M metres (for softwrist identify); the loop itself runs on the true signal")  # fmt: skip
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    writable_output(args.save, "--save")
    if args.noise_std is not None and (args.save is None or args.current is not None):
        raise CLIError(
            "--noise-std goes with --save on a closed-loop run (it shapes the log, not the loop)"
        )
    if args.current is not None:
        return _run_open_loop(args)
    return _run_closed_loop(args)


def _run_open_loop(args) -> int:
    from .._params import WristParams
    from .._simulate import simulate_open_loop
    from .._trajlog import Trajectory, save_trajectory

    t0 = time.perf_counter()
    base = WristParams()
    params = base.replace(spring_stiffness=np.asarray(base.spring_stiffness) * args.stiffness_scale)
    rec = simulate_open_loop(params, args.direction, args.current, args.duration)
    result = {
        "mode": "open_loop",
        "direction": args.direction,
        "current_A": args.current,
        "duration_s": args.duration,
        "stiffness_scale": args.stiffness_scale,
        "final_angles_rad": rec["angles"][-1].tolist(),
        "final_angles_deg": np.rad2deg(rec["angles"][-1]).tolist(),
        "final_tip_deflection_m": rec["tip_deflection"][-1].tolist(),
        "seconds": time.perf_counter() - t0,
    }
    if args.save:
        meta = {k: v for k, v in result.items() if k != "seconds"}
        save_trajectory(args.save, Trajectory.from_open_loop(rec, metadata=meta))
        result["saved"] = args.save
    if args.json:
        print_json(result, indent=None)
        return 0
    a, d = result["final_angles_deg"], result["final_tip_deflection_m"]
    print(f"open loop, {args.current:g} A on the {args.direction} pair for {args.duration:g} s")
    print(
        f"final bending angle: plane 0 (radial+) {a[0]:+.3f} deg, plane 1 (extension+) {a[1]:+.3f} deg"
    )
    print(f"final tip deflection: y {d[0] * 1e3:+.3f} mm, z {d[1] * 1e3:+.3f} mm")
    if args.save:
        print(f"trajectory written to {args.save}")
    return 0


def _run_closed_loop(args) -> int:
    from .._compare import episode_metrics
    from .._conventions import DIRECTIONS, OPPOSITE_DIRECTIONS
    from .._params import WristParams
    from .._simulate import (
        RIG_DELAY_TICKS,
        RIG_DT,
        RIG_NOISE_STD,
        make_scenario,
        motion_reference,
        pulse_wrench,
        simulate,
        step_reference,
    )
    from .._trajlog import Trajectory, save_trajectory
    from ..controllers import (
        FEEDFORWARD_REFERENCE,
        AdaptiveFeedforward,
        SmoothedReference,
        make_controller,
    )

    params = WristParams()
    dt = RIG_DT if args.rig else 1e-3
    if args.motion is not None:
        ref = motion_reference(args.motion, args.angle, duration=args.duration, dt=dt)
        direction = args.motion.split("-")[0].lower()
    else:
        ref = step_reference(args.direction, args.angle, duration=args.duration, dt=dt)
        direction = args.direction
    plane = DIRECTIONS[direction][0]
    n = ref.shape[0]
    push = OPPOSITE_DIRECTIONS[direction]
    wrench = (
        pulse_wrench(n, dt, force=args.disturbance, direction=push) if args.disturbance else None
    )
    if args.feedforward and args.prefilter:
        raise CLIError("--feedforward and --prefilter both filter the reference: give one of them")
    reference_model = {}
    if args.feedforward:
        reference_model = {
            "prefilter_omega": FEEDFORWARD_REFERENCE["omega"],
            "prefilter_zeta": FEEDFORWARD_REFERENCE["zeta"],
        }
    scen = make_scenario(
        ref, wrench=wrench, stiffness_scale=args.stiffness_scale, payload=args.payload,
        noise_std=RIG_NOISE_STD if args.rig else 0.0, delay=RIG_DELAY_TICKS if args.rig else 0,
        prefilter=args.prefilter, seed=args.seed, orientation_tau=args.orientation_tau,
        **reference_model,
    )  # fmt: skip
    try:
        ctrl = make_controller(args.controller, params, dt=dt)
    except ValueError as err:  # e.g. a network shipped for another loop
        raise CLIError(str(err)) from None
    if args.retarget:
        if not (isinstance(ctrl, AdaptiveFeedforward) and ctrl.adapt):
            raise CLIError(
                f"--retarget needs a controller that estimates its springs (nn_adaptive), not "
                f"{args.controller}"
            )
        if args.orientation_tau > 0:
            raise CLIError(
                "--retarget and --orientation-tau both bring the angle to target (the marker's "
                "orientation would undo the retargeting): give one of them"
            )
        ctrl = ctrl.with_retarget(params)
    if args.feedforward:
        if isinstance(ctrl, AdaptiveFeedforward):
            raise CLIError(
                f"--feedforward: {args.controller} already follows its own trajectory with a "
                "feed-forward; leave --feedforward out"
            )
        ctrl = SmoothedReference(ctrl, feedforward=params, **FEEDFORWARD_REFERENCE)
    res = simulate(params, ctrl, scen, throw=False)
    metrics = episode_metrics(res, plane)
    if args.save and args.noise_std is not None:
        from ..identify import save_measured_log

        meta = {"controller": args.controller, "direction": direction, "angle_deg": args.angle, "motion": args.motion,
                "stiffness_scale": args.stiffness_scale, "dt_s": dt, "feedforward": args.feedforward,
                "retarget": args.retarget, "orientation_tau_s": args.orientation_tau, "metrics": metrics}  # fmt: skip
        save_measured_log(args.save, res, args.noise_std, args.seed, params=params, metadata=meta)
    elif args.save:
        meta = {
            "controller": args.controller, "direction": direction, "angle_deg": args.angle,
            "motion": args.motion, "stiffness_scale": args.stiffness_scale,
            "disturbance_N": args.disturbance, "payload_kg": args.payload, "rig": args.rig,
            "prefilter": args.prefilter, "feedforward": args.feedforward, "seed": args.seed,
            "retarget": args.retarget,
            "dt_s": dt,
            "orientation_tau_s": args.orientation_tau, "metrics": metrics,
        }  # fmt: skip
        save_trajectory(
            args.save, Trajectory.from_simulation(res, metadata=meta), allow_nonfinite=True
        )
    if args.json:
        print_json(metrics)
    else:
        print(f"controller {args.controller}, {direction} {args.angle:g} deg, {args.duration:g} s")
        for k, v in metrics.items():
            shown = (
                v
                if isinstance(v, str)
                else ("never" if k.endswith("_time_s") else "n/a")
                if v is None
                else f"{v:.4g}"
            )
            print(f"  {k:24s} {shown}")
    return 0
