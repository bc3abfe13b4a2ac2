"""Hardware-in-the-loop simulation: the rig's host software and real firmware around the JAX plant.

One control tick (default 100 Hz, see "Rate" below), with the pieces that run on the rig in
**bold**::

    last reply       -> step counts p_k (4,), uptime (ms)   (the status that answered the
                                                             previous tick's SET_TARGETS)
    p_{k-1} -> p_k   -> tendon model -> tensions (4,) N, linear in time over the tick
    JAX WristPlant   <- those tensions, held per 1 ms substep, for uptime_k - uptime_{k-1} ms
    plant state      -> disc-5 angles + position -> marker pose (marker_pose_from_wrist)
    SyntheticCamera  -> 640x480 frame with the default (or given) intrinsics
    **MarkerTracker -> WristPoseEstimator -> MLPController -> plane_to_motor -> TendonStepperMap**
    **RigLink.set_targets -> the Arduino firmware in simavr (accel/speed-limited steppers),
      answered with its status (protocol v2: one round trip per tick)**

The host side is `softwrist_rig.runtime.RigRuntime` unchanged: this module only supplies a
camera whose `read()` advances the plant to the firmware's present and renders it.

**Tendon model** (step counts -> tension): see `softwrist.hil._bridge`. HIL differs from the
pure simulation by the camera (rendering, detection, pose noise), the stepper's rate limits and
step quantisation, the serial transport (one tick of delay between a frame and its targets; the
plant sees the positions only at each reply) and real-time jitter.

**Rate.** One round trip per tick (SET_TARGETS + its status reply, 53 wire bytes; rig/PROTOCOL.md
section 8: 1.2 ms at 1 Mbaud, 6.1 ms at 115200 baud in simulated time). On top of it the HIL
tick advances the plant, renders the frame and tracks the marker. The loop is pipelined by
default (`pipeline`; `softwrist_rig.runtime.RigRuntime(pipeline=True)`): each tick sends its
targets without waiting and collects the reply just before the next send, and the camera
advances the plant to the newest reply that has arrived (`EmulatedCamera`), so the period is
bounded by the tick's work or the round trip, whichever is longer, not by their sum. Measured
2026-12-20 on the 2-core CPU, `softwrist rig sim` runs (1 s hold + the step), tick cost = the
runtime's work per tick (`runtime.tick_cost_*`):

| rate, firmware UART, loop | tick cost p50 / p99 / max | overruns | 30 deg step settles |
|---|---|---|---|
| **200 Hz, 1 Mbaud, pipelined** (`--rate 200`) | 2.8-4.6 / 5.0-6.6 / 7.9-11.4 ms | 0-19 of 1000-1400 | 2.44-2.91 s (pure simulation 2.42 s) |
| **100 Hz, 1 Mbaud, pipelined** (default) | 4.7-5.1 / 6.0-9.5 / 8.7-14.9 ms | 0 of 700 | 4.29-4.76 s (pure simulation 4.36 s) |
| 100 Hz, 1 Mbaud, `--no-pipeline` | 7.0 / 11.5 / 15.3 ms | 0 of 700 | 3.80 s |
| **100 Hz, 115200 baud, pipelined** | 5.0 / 9.1 / 12.9 ms | 1 of 700 | 4.80 s |
| 100 Hz, 115200 baud, `--no-pipeline` | 10.7 / 14.1 / 17.8 ms | 68 of 700 | 4.49 s |

What made 200 Hz reach (it overran 204 of 341 ticks and diverged on 2026-12-15, ~7 ms of work
in a 5 ms period; phases then: round trip 1.5, plant 1.0, render 1.7, track 2.0 ms): the
plant's advance in one compiled program with flat vectors (`EmulatedWrist.step`: 1.45 -> ~0.5
ms beside simavr), the camera's noise from a bank drawn before the clock runs
(`HIL_NOISE_FRAMES` fields, `softwrist_rig.synthetic.NoiseBank`: a frame computes only
the marker's box, 1.07 -> 0.44 ms alone), OpenCV on one thread while the loop runs (simavr
holds the other core; a two-thread `parallel_for` waits for the preempted worker), and the
pipelined round trip; then the tracker's edge refinement vectorised over the four sides (0.65
ms instead of 1.1 ms a call). The tracker (detection on the window round the last marker, then
the refinement) is still the largest share, ~1.2-1.4 ms alone (`softwrist bench
rig_host_path`). Between runs on the same machine the tick's median varies 2.8-4.6 ms with
what else the host does.

The controller must have been made for the rate: the default is the tanh-PID of the
loop-shaped HIL design for the rate (`softwrist.controllers._designs.HIL_PID_DESIGNS`: 100 Hz
for 2 ticks of delay, 200 Hz for 4); a NeuroController fitted at 1 kHz and re-timed is not
stable. At 200 Hz a pipelined tick whose work and round trip together pass the period sees its
targets' effect a tick later, and the steppers' acceleration limit (20000 steps/s^2) lags a
command that reverses: the 2-tick 200 Hz design (kd 1.61 A s/m) overshot 27-75 % and diverged
in 2 of 6 HIL runs, so the shipped one is designed for 4 ticks.

**Held start.** The run starts with the wrist held straight, not dropped: before the loop the
firmware moves the steppers to the positions of the plant's straight-pose holding currents
(`currents_for(params, 0)`: pretension plus gravity compensation, 0.455 A on the extension
tendons of the credible wrist), the plant starts at rest in the equilibrium of the tension those
positions give (`EmulatedWrist.init`), and the controller's integral starts where its command
is that holding current ([`holding_integral`][]: a bumpless start, as a controller that has
been holding the wrist would be; `RigRuntime(controller_state=...)`). The firmware's own
safety is unchanged: the link zeroes the just-slack tendons at the handshake, the position
window is sent (SET_LIMITS) before the first move and again by the runtime, and the runtime
still refuses a start without a zero. Then the runtime holds the straight reference for
`hold` s ([`HIL_HOLD_S`][], 1 s; not scored) before the step at t = 0, and the metrics are
taken from the step's first tick on. The pure simulation ([`_pure_simulation`][]) does the
same: its plant starts in the same equilibrium (`softwrist.simulate`), its controller from the
same integral, with the same pre-roll.

**Controller** (`softwrist.hil._controllers`): default the 100 Hz tanh-PID with the
loop-shaped HIL design. **Scene** (`softwrist.hil._scene`): the camera, the marker and the
tracker. **Metrics**: the run becomes one record (`Trajectory.from_rig_run`, the plant's truth
in the core columns) and `softwrist.episode_metrics` measures its scored part exactly as
`softwrist compare` measures a simulation. Measured (2026-12-15, defaults: 30 deg radial step,
6 s after the 1 s hold, two runs with at most one overrun): HIL settling 4.29 and 4.65 s,
steady-state error 0.16 and 0.17 mm (0.22 deg), the wrist within 0.2 deg of straight through
the pre-roll; pure simulation 4.37 s, 0.14 mm (0.20 deg). On a loaded host (13 % of the ticks
overran, the firmware at 72 % of real time) the same run overshot 3 % and had not settled in
the 2 % band by the end.
"""

from __future__ import annotations

import contextlib
import math
import time
from pathlib import Path
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from softwrist_rig.controller import (
    ControllerState,
    MLPController,
    MLPSpec,
    load_weights,
    plane_to_motor,
)
from softwrist_rig.link import DEFAULT_BAUDRATE
from softwrist_rig.runtime import SyntheticCamera, marker_pose_from_wrist
from softwrist_rig.stepper import TendonStepperMap
from softwrist_rig.tracking import WristPoseEstimator

from .._conventions import OPPOSITE_DIRECTIONS, direction_plane
from .._episode import episode_metrics
from .._params import WristParams
from .._plant import currents_for
from .._simulate import (
    DIVERGED_ANGLE_RAD,
    MOTIONS,
    make_scenario,
    motion_reference,
    pulse_wrench,
    reference_deflection,
    simulate,
    step_reference,
)
from .._trajlog import Trajectory, save_trajectory
from ..controllers.base import plane_commands_from_motor
from ._bridge import PLANT_DT, EmulatedCamera, EmulatedWrist, tension_from_steps
from ._controllers import HIL_RATE_HZ, SpecController, holding_integral, tanh_pid_spec
from ._scene import MARKER_ID, MARKER_LENGTH_M, MARKER_OFFSET_M, ZERO_FRAMES, scene

__all__ = ["HIL_HOLD_S", "HILDiverged", "HILUnavailable", "hil_available", "run_hil"]

#: Default held pre-roll (s) before the step (module docstring, "Held start"): the HIL's
#: [`softwrist.HOLD_S`][]-like hold, shorter since the run starts held (1 s of camera noise
#: and step quantisation on the held wrist before the scored step).
HIL_HOLD_S = 1.0


class HILUnavailable(RuntimeError):
    """simavr / avr-gcc / the rig sources are missing, so the firmware cannot be emulated."""


class HILDiverged(RuntimeError):
    """The simulated wrist bent past 80 deg: the loop went unstable. `overruns` counts the ticks
    that started a whole period late; on an overloaded host (simavr itself needs a core to keep
    real time) these add delay the controller was not designed for."""

    def __init__(self, message: str, overruns: int, n_ticks: int):
        super().__init__(message)
        self.overruns = overruns
        self.n_ticks = n_ticks


#: Sensor-noise fields of the HIL camera, drawn before the clock runs and picked at random per
#: frame (`softwrist_rig.synthetic.NoiseBank`): a frame then computes the marker's box only.
HIL_NOISE_FRAMES = 16

#: the same bending limit as `softwrist.DIVERGED_ANGLE_RAD`
DIVERGED_RAD = DIVERGED_ANGLE_RAD


def hil_available() -> str | None:
    """`None` if the emulator can be built and run here, else the reason (human-readable)."""
    try:
        from softwrist_rig.emulator import EmulatorError, missing_tools, rig_dir
    except ImportError as e:  # pragma: no cover - pyserial missing
        return f"softwrist_rig.emulator cannot be imported: {e}"
    missing = missing_tools()
    if missing:
        return "missing " + "; ".join(missing) + " (run rig/install-system-deps.sh)"
    try:
        rig_dir()
    except EmulatorError as e:
        return str(e)
    return None


def run_hil(
    *,
    duration: float = 6.0,
    angle_deg: float = 30.0,
    direction: str = "radial",
    spec: MLPSpec | None = None,
    weights: str | None = None,
    rate_hz: float = HIL_RATE_HZ,
    calibration: str | None = None,
    tracker: str = "roi",
    log: str | None = None,
    params: WristParams | None = None,
    seed: int = 0,
    compare: bool = True,
    motion: str | None = None,
    push_force: float = 0.0,
    hold: float = HIL_HOLD_S,
    baud: int = DEFAULT_BAUDRATE,
    orientation_tau: float = 0.0,
    plan=None,
    pipeline: bool = True,
) -> dict[str, Any]:
    """Closed-loop step (or one of the paper's motions) in hardware-in-the-loop (module
    docstring), and the same controller and reference in the pure JAX simulation
    (`softwrist._simulate.simulate`, 1 ms substeps).

    **Arguments:** `duration` s (scored, after the pre-roll); `angle_deg` and `direction`
    (`radial`, `ulnar`, `extension`, `flexion`): a step at t = 0; `motion`: instead of the step,
    one of `softwrist.MOTIONS` (`"Radial-1"` ... `"Extension-2"`, `softwrist.motion_reference`
    of `angle_deg`; its direction replaces `direction`); `push_force` (N, >= 0): the paper's
    push by a hand, `softwrist.pulse_wrench` (2 s, 0.3 s) against the motion, applied to the
    plant per 1 ms substep (and to the pure simulation per control tick), its times counted
    from t = 0; `spec` or `weights` (a softwrist-mlp file; default [`tanh_pid_spec`][] for
    `rate_hz`); `rate_hz` (must equal 1 / the spec's dt); `calibration` JSON; `tracker` (see
    [`scene`][]); `log`: write a trajectory log (source "hil", the pre-roll included: the step
    is at `hold` s there); `params`: the plant; `seed`: camera noise; `compare`: also run the
    pure simulation; `hold` (s, >= 0): the held pre-roll before t = 0 (module docstring, "Held
    start"); `baud`: the firmware's UART rate (default 1 Mbaud; `115200` builds the slow link);
    `orientation_tau` (s; 0 = off): the runtime corrects its deflection measurement by the
    marker's orientation (`softwrist_rig.runtime.RigRuntime`), and the pure simulation alike
    (`Scenario.orientation_tau`); `plan`: an excitation plan (`softwrist_rig.plan.PlanSchedule`,
    made by `softwrist excite --dt` for this loop's period) run open loop after the held
    pre-roll instead of the controller (the runtime's `plan`; the pre-roll sends its first
    sample, the straight pose's holding current it rides on); `duration` is then the plan's
    length, and no step metrics or pure simulation are made: the log is for `softwrist
    identify` (`softwrist.identify.hil_log_data`).

    **Returns** a JSON-able dict: `hil` and `simulation` metrics of the scored part (the docs'
    [metrics of a run][step_metrics]: `softwrist.episode_metrics` plus `final_angle_deg`),
    `held_start` (the held plane currents, the controller's starting integral, the
    bend at t = 0), `runtime` (stop reason, dropped frames, overruns, tick cost and period
    p50/p99/max, plant time), `wall_s`, `log`.

    **Raises** [`HILUnavailable`][] when simavr/avr-gcc are missing, [`HILDiverged`][] when the
    wrist bends past 80 deg, `ValueError` for bad arguments.
    """
    why = hil_available()
    if why is not None:
        raise HILUnavailable(f"softwrist rig sim needs the firmware emulator: {why}")
    from softwrist_rig.emulator import Emulator, EmulatorError, build
    from softwrist_rig.runtime import RigRuntime

    wall0 = time.perf_counter()
    if motion is not None:
        if motion not in MOTIONS:
            raise ValueError(f"motion must be one of {', '.join(MOTIONS)}, got {motion!r}")
        direction = motion.split("-")[0].lower()
    plane, _ = direction_plane(direction)
    if not (math.isfinite(duration) and 0 < duration <= 120):
        raise ValueError(f"duration must be in (0, 120] s, got {duration}")
    if not (math.isfinite(push_force) and push_force >= 0):
        raise ValueError(f"push_force must be a finite number >= 0 N, got {push_force}")
    if isinstance(hold, bool) or not (isinstance(hold, (int, float)) and 0 <= hold <= 30):
        raise ValueError(f"hold must be a number of seconds in [0, 30], got {hold!r}")
    if isinstance(baud, bool) or not isinstance(baud, int) or not 9600 <= baud <= 2_000_000:
        raise ValueError(f"baud must be an integer in [9600, 2000000], got {baud!r}")
    params = WristParams() if params is None else params
    if plan is not None:
        if abs(plan.dt * rate_hz - 1.0) > 1e-9:
            raise ValueError(
                f"the plan is sampled every {plan.dt:g} s but the HIL runs at {rate_hz:g} Hz "
                f"(make it with softwrist excite --dt {1 / rate_hz:g})"
            )
        peak = float(np.max(np.sum(np.abs(plan.plane_current), axis=1)))  # busiest motor
        if peak > float(params.current_limit):
            raise ValueError(
                f"the plan asks a motor for {peak:.3g} A, over the current limit "
                f"{float(params.current_limit):g} A"
            )
        duration, compare = plan.duration_s, False
    if spec is None:
        spec = (
            load_weights(weights) if weights is not None else tanh_pid_spec(params, 1.0 / rate_hz)
        )
    dt = 1.0 / rate_hz
    if abs(spec.dt - dt) > 1e-9 * dt:
        raise ValueError(
            f"the controller was made for dt = {spec.dt} s but the HIL runs at {rate_hz} Hz; "
            f"export it for this rate (softwrist export --dt {dt:g}) or pass --rate {1 / spec.dt:g}"
        )
    if plan is not None:  # open loop: no target; the log's reference is the straight pose
        ref_angles = np.zeros((max(round(duration / dt), 1), 2))
    elif motion is None:
        ref_angles = step_reference(direction, angle_deg, duration=duration, dt=dt)  # (T, 2)
    else:
        ref_angles = motion_reference(motion, angle_deg, duration=duration, dt=dt)
    # every reference row's tip deflection, computed before the clock runs (a lookup per tick)
    # (+ 0.0 turns -0.0 into 0.0, so that equal angles have equal bytes)
    rows = np.unique(np.concatenate([ref_angles, np.zeros((1, 2))]), axis=0) + 0.0
    defl = np.asarray(jax.vmap(lambda a: reference_deflection(params, a))(jnp.asarray(rows)))
    ref_defl_table = {r.tobytes(): d for r, d in zip(rows, defl)}
    # and its Jacobian there, for the orientation correction (a lookup too: computed per tick,
    # the map's eager JAX would stall the loop past the watchdog)
    ref_jac = jax.jacfwd(lambda a: reference_deflection(params, a))
    jac_table = {}
    if orientation_tau > 0:
        jac = np.asarray(jax.vmap(ref_jac)(jnp.asarray(rows)))
        jac_table = {r.tobytes(): j for r, j in zip(rows, jac)}

    def ref_fn(t: float) -> np.ndarray:
        # the straight pose during the pre-roll, then the reference of the control tick that
        # t - hold (s since the step) falls in
        if t < hold:
            return np.zeros(2)
        return ref_angles[min(int((t - hold) / dt), len(ref_angles) - 1)]

    def ref_defl_fn(angles: np.ndarray) -> np.ndarray:
        hit = ref_defl_table.get((np.asarray(angles, np.float64) + 0.0).tobytes())
        if hit is not None:
            return hit
        return np.asarray(reference_deflection(params, jnp.asarray(angles)))  # not expected

    def ref_jac_fn(angles: np.ndarray) -> np.ndarray:
        hit = jac_table.get((np.asarray(angles, np.float64) + 0.0).tobytes())
        if hit is not None:
            return hit
        return np.asarray(ref_jac(jnp.asarray(angles)))  # not expected

    k, d, truth, trk = scene(calibration, tracker)
    push = OPPOSITE_DIRECTIONS[direction]
    # the plant may run ahead of the host's clock; the push's times count from the step
    n_plant = math.ceil((hold + duration) / PLANT_DT) + 1000
    plant_wrench = None
    if push_force > 0:
        n_hold = round(hold / PLANT_DT)
        w = pulse_wrench(n_plant - n_hold, PLANT_DT, force=push_force, direction=push)
        plant_wrench = np.concatenate([np.zeros((n_hold, 4)), w])
    wrist = EmulatedWrist(params, wrench=plant_wrench)
    wrist.warm_up()  # compile before the clock runs
    state0 = wrist.plant.init()
    straight = wrist.plant.observe(eqx.tree_at(lambda s_: s_.q, state0, jnp.zeros_like(state0.q)))
    tip0 = np.asarray(straight.tip_position)

    def marker_pose(out) -> tuple[np.ndarray, np.ndarray]:
        return marker_pose_from_wrist(
            truth, np.asarray(out.angles), np.asarray(out.tip_position) - tip0
        )

    stepper = TendonStepperMap(
        torque_constant=float(params.torque_constant), pulley_radius=float(params.pulley_radius),
        current_limit=float(params.current_limit), pretension_current=float(params.pretension_current),
    )  # fmt: skip
    # the held start (module docstring): the plant's holding currents for the straight pose, the
    # firmware's positions for them, and the integral at which the controller commands them
    held_motor = np.asarray(currents_for(params, jnp.zeros(2)), np.float64)
    held_plane = np.asarray(plane_commands_from_motor(jnp.asarray(held_motor)), np.float64)
    held_steps, _ = stepper.current_to_steps(plane_to_motor(held_plane))
    integral0 = holding_integral(spec, held_plane)
    cstate0 = ControllerState(np.zeros(2), integral0, np.zeros(2), False)
    # zero pose recorded from frames of the straight wrist, as on the rig
    pose_straight = marker_pose(straight)
    cam0 = SyntheticCamera(
        k, d, MARKER_LENGTH_M, lambda: pose_straight, marker_id=MARKER_ID, seed=seed + 1
    )
    zero = [trk.estimate(cam0.read()[1]) for _ in range(ZERO_FRAMES)]
    if all(z is None for z in zero):
        raise RuntimeError(
            "the tracker found no marker in the straight-wrist frames (check the calibration)"
        )
    estimator = WristPoseEstimator.from_zero_poses(zero, marker_offset_m=MARKER_OFFSET_M)

    try:
        firmware, runner = build(baud=baud)
        emu = Emulator(firmware, runner=runner, limit_s=hold + duration + 30.0).start()
    except EmulatorError as e:
        raise HILUnavailable(f"the firmware emulator did not start: {e}") from e
    link = None
    try:
        link = emu.link()
        link.handshake()  # and ZERO: the emulated tendons are just slack at reset
        start_status = _hold_positions(link, stepper, held_steps)
        link.start_heartbeat()  # the drivers are on: feed the watchdog until the loop runs
        camera = EmulatedCamera(
            wrist, stepper, link, marker_pose,
            lambda pose_fn: SyntheticCamera(k, d, MARKER_LENGTH_M, pose_fn, marker_id=MARKER_ID, seed=seed,
                                            noise_frames=HIL_NOISE_FRAMES),
            diverged_rad=DIVERGED_RAD, diverged_error=HILDiverged,
            initial_tension=tension_from_steps(stepper, start_status.positions),
        )  # fmt: skip
        runtime = RigRuntime(
            link, camera, trk, estimator, None if plan is not None else MLPController(spec),
            stepper, rate_hz=rate_hz, reference=ref_fn, reference_deflection=ref_defl_fn,
            controller_state=cstate0, orientation_tau=orientation_tau,
            reference_jacobian=ref_jac_fn,
            plan=None if plan is None else (lambda t: plan(max(t - hold, 0.0))),
            pipeline=pipeline,
        )  # fmt: skip
        try:
            with _single_threaded_cv2():
                arrays, header = runtime.run(duration_s=hold + duration)
        except HILDiverged as e:  # RigRuntime has sent STOP
            assert runtime.last_result is not None  # run() records before it raises
            h = runtime.last_result.header
            raise HILDiverged(
                f"HIL loop diverged after {h['n_ticks']} ticks ({e}); {h['overruns']} ticks overran "
                f"the {1e3 * dt:g} ms period (median tick {1e3 * (h['tick_cost_median_s'] or 0):.1f} ms): "
                "is the host overloaded? simavr needs a free core to keep real time",
                h["overruns"],
                h["n_ticks"],
            ) from None
    finally:
        try:
            if link is not None:
                link.close()
        except Exception:
            pass
        emu.close()

    n = min(len(camera.record["time"]), header["n_ticks"])
    if n < 2:
        raise RuntimeError(
            f"HIL run ended after {n} ticks ({header['stop_reason']}: {header['error']})"
        )
    arrays = {key: np.asarray(v)[:n] for key, v in arrays.items()}
    plant_truth = camera.truth(n)
    extras = {
        "plant_time": plant_truth["time"],
        "firmware_uptime_ms": np.asarray(plant_truth["uptime_ms"], np.int64),
        "step_positions": np.asarray(plant_truth["positions"], np.int64),
        "step_targets": arrays["targets"],
        "commanded_tensions": arrays["tensions"],
    }
    units = {"plant_time": "s", "firmware_uptime_ms": "ms", "step_positions": "steps", "step_targets": "steps",
             "commanded_tensions": "N"}  # fmt: skip
    if plant_wrench is not None:  # the disturbance at each tick's plant time
        at = np.clip(np.rint(plant_truth["time"] / PLANT_DT).astype(np.int64), 0, n_plant - 1)
        extras["disturbance_wrench"] = plant_wrench[at]
        units["disturbance_wrench"] = "N, N m"
    # the scored part: the ticks from the first one with the step's reference (host clock >= hold)
    k0 = int(np.searchsorted(arrays["time"], hold, side="left")) if hold > 0 else 0
    if n - k0 < 2:
        raise RuntimeError(
            f"HIL run ended after {n} ticks, {n - k0} after the {hold:g} s pre-roll "
            f"({header['stop_reason']}: {header['error']})"
        )
    held = {
        "hold_s": hold,
        "plane_current_A": held_plane.tolist(),
        "step_targets": [int(v) for v in held_steps],
        "initial_integral_m_s": integral0.tolist(),
        "angles_at_step_deg": np.degrees(plant_truth["angles"][k0]).tolist(),
        "worst_bend_in_pre_roll_deg": float(np.degrees(np.max(np.abs(plant_truth["angles"][: k0 + 1])))),
    }  # fmt: skip
    timing = ("stop_reason", "error", "n_ticks", "dropped_frames", "overruns", "tick_cost_p50_s",
              "tick_cost_p99_s", "tick_cost_max_s", "tick_period_p50_s", "tick_period_p99_s",
              "tick_period_max_s", "tick_cost_median_s", "stop_sent")  # fmt: skip
    host_span = float(arrays["time"][n - 1] - arrays["time"][0])
    plant_span = float(plant_truth["time"][n - 1] - plant_truth["time"][0])
    report: dict[str, Any] = {
        "direction": direction, "angle_deg": angle_deg, "duration_s": duration, "rate_hz": rate_hz,
        "baud": baud, "hold_s": hold, "motion": motion, "push_force_N": push_force,
        "controller_sha256": None if plan is not None else spec.sha256,
        "controller_metadata": None if plan is not None else spec.metadata, "tracker": tracker,
        "plan": None if plan is None else {"dt": plan.dt, "duration_s": plan.duration_s,
                                           "segments": plan.header.get("segments")},
        "held_start": held,
        "runtime": {**{k_: header[k_] for k_ in timing}, "scored_ticks": n - k0,
                    "plant_time_s": float(plant_truth["time"][-1]),
                    # how far the emulated world (simavr's clock, which the plant follows) fell
                    # behind the host's over the run: simavr short of a core runs slow
                    "plant_behind_host_s": float(host_span - plant_span),
                    # simavr's speed against the host's clock: 1 keeps real time; the designs
                    # assume it (a slow firmware lengthens the plant's tick in the loop's eyes)
                    "firmware_real_time_factor": float(plant_span / host_span) if host_span > 0 else None},
    }  # fmt: skip
    meta = {**{k_: v for k_, v in report.items() if k_ != "runtime"}, "plant_start": "static",
            "tendon_model": "tension = clip(k_s (x - offset), 0, T_max), x = dir (p - zero)/steps_per_mm"}  # fmt: skip
    record = Trajectory.from_rig_run(arrays, header, source="hil", metadata=meta, truth=plant_truth,
                                     extras=extras, units=units)  # fmt: skip
    # a plan has no target to score against: its log is the result
    report["hil"] = (
        None if plan is not None else _metrics(_scored(arrays, header, plant_truth, k0), plane)
    )
    if compare:
        wrench = (
            pulse_wrench(len(ref_angles), dt, force=push_force, direction=push)
            if push_force > 0
            else None
        )
        report["simulation"] = _pure_simulation(
            params, spec, ref_angles, plane, wrench, hold=hold, initial_integral=integral0,
            orientation_tau=orientation_tau,
        )  # fmt: skip
    if log is not None:
        save_trajectory(log, record, allow_nonfinite=True)
        report["log"] = str(Path(log))
    report["wall_s"] = time.perf_counter() - wall0
    return report


@contextlib.contextmanager
def _single_threaded_cv2():
    """OpenCV on one thread while the loop runs: simavr keeps the other core busy, and a
    `parallel_for` that splits a remap, a blur or the marker detection over two threads waits
    for the worker that simavr has preempted. Measured at 200 Hz (2026-12-20, 800 ticks):
    tick cost p50 / p99 4.8 / 9.2 ms and 25 overruns with OpenCV's 2 threads, 3.9 / 5.4 ms and
    none with 1."""
    import cv2

    before = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        yield
    finally:
        cv2.setNumThreads(before)


def _hold_positions(link, stepper: TendonStepperMap, steps, timeout: float = 3.0):
    """Before the loop: the position window (SET_LIMITS, as the runtime sends it again), then
    the held start's step targets, and wait (the status requests feed the watchdog) until the
    firmware stands at them. **Returns** that status."""
    link.set_limits(*stepper.position_window())
    status = link.set_targets([int(v) for v in steps])
    deadline = time.monotonic() + timeout
    while status.moving or tuple(status.positions) != tuple(int(v) for v in steps):
        if time.monotonic() > deadline:
            raise RuntimeError(
                f"the firmware did not reach the held start's targets {list(steps)} within "
                f"{timeout:g} s (at {list(status.positions)})"
            )
        time.sleep(0.005)
        status = link.status()
    return status


def _scored(arrays: dict, header: dict, truth: dict, k0: int) -> Trajectory:
    """The record from tick `k0` (the step) on, both clocks counted from that tick."""
    a = {key: v[k0:] for key, v in arrays.items()}
    a["time"] = a["time"] - a["time"][0]
    t = {key: v[k0:] for key, v in truth.items()}
    t["time"] = t["time"] - t["time"][0]
    return Trajectory.from_rig_run(a, header, source="hil", truth=t)


def _metrics(record, plane: int) -> dict[str, Any]:
    """`episode_metrics` plus the final bending angle (deg) of the plane."""
    window = record.time >= record.time[-1] - 0.05 * (record.time[-1] - record.time[0])
    final = math.degrees(float(np.mean(record.angles[window, plane])))
    return {**episode_metrics(record, plane), "final_angle_deg": final}


def _pure_simulation(
    params: WristParams,
    spec: MLPSpec,
    ref_angles: np.ndarray,
    plane: int,
    wrench=None,
    *,
    hold: float = HIL_HOLD_S,
    initial_integral=None,
    orientation_tau: float = 0.0,
) -> dict:
    """The same controller (as [`SpecController`][], from the same `initial_integral`),
    reference, pre-roll `hold` (s) and disturbance `wrench` ((T, 4) per control tick, or none)
    in `simulate`, 1 ms plant substeps, no delay or noise. Its plant starts, as the HIL's, at
    rest in the equilibrium of the straight pose's holding currents."""
    ctrl = SpecController(spec, initial_integral)
    substeps = max(1, round(spec.dt / PLANT_DT))
    scenario = (
        make_scenario(ref_angles, hold=hold, orientation_tau=orientation_tau)
        if wrench is None
        else make_scenario(ref_angles, wrench=wrench, hold=hold, orientation_tau=orientation_tau)
    )
    r = simulate(params, ctrl, scenario, substeps=substeps, throw=False)
    return _metrics(Trajectory.from_simulation(r), plane)
