"""Hardware-in-the-loop simulation: the rig's host software and real firmware around the JAX plant.

One control tick (default 50 Hz, see "Rate" below), with the pieces that run on the rig in
**bold**::

    firmware STATUS  -> step counts p_k (4,), uptime (ms)         **RigLink over the simavr pty**
    p_{k-1} -> p_k   -> tendon model -> tensions (4,) N, linear in time over the tick
    JAX WristPlant   <- those tensions, held per 1 ms substep, for uptime_k - uptime_{k-1} ms
    plant state      -> disc-5 angles + position -> marker pose (marker_pose_from_wrist)
    SyntheticCamera  -> 640x480 frame with the default (or given) intrinsics
    **MarkerTracker -> WristPoseEstimator -> MLPController -> plane_to_motor -> TendonStepperMap**
    **RigLink.set_targets -> the Arduino firmware in simavr (accel/speed-limited steppers)**

The host side is `softwrist_rig.runtime.RigRuntime` unchanged: this module only supplies a
camera whose `read()` advances the plant to the firmware's present and renders it.

**Tendon model (step counts -> tension).** The inverse of `TendonStepperMap`'s series-spring
model: per motor ``x = direction (p - zero_steps) / steps_per_mm`` (mm of tendon wound in) and
``T = clip(tendon_stiffness (x - pretension_offset_mm), 0, max_tension)`` (N). Once the
firmware has reached a target, ``T`` is the commanded tension to within half a step (0.03 N
with the defaults); on the way the tension follows the firmware's motion profile: at most
3000 steps/s (177 N/s) and 20000 steps/s^2. That replaces the plant's first-order current lag
(`motor_time_constant`, 10 ms): a position-controlled stepper winding a tendon through a spring
has no current loop, so the plant is fed the tension directly (`WristPlant.step_tension`, a
zero-order hold of it per substep: the position-driven mode of `WristPlant.step_position`). The
coupling of tendon path length to the bend (a 15 mm offset shortens a tendon by ~4 mm at
30 deg) is *not* modelled: the lumped `tendon_stiffness` is meant to be calibrated on the rig
at the working pose (rig/WEIGHTS.md). So HIL differs from the pure simulation by the camera
(rendering, detection, pose noise), the stepper's rate limits and step quantisation, the
serial transport (one tick of delay between a frame and its targets) and real-time jitter.

**Rate.** The HIL reads the firmware's position with a STATUS request every tick, on top of
the SET_TARGETS the rig sends anyway. At 115200 baud these 82 wire bytes take 7.1 ms; measured
in simavr, STATUS costs 5.5 ms and SET_TARGETS 4.8 ms (medians), so 100 Hz (10 ms) does not
fit and the default is 50 Hz (the real rig, which needs no STATUS, can run 100 Hz). The
controller must have been made for the rate: the default is the tanh-PID below; a
NeuroController fitted at 1 kHz and re-timed to 50 Hz is not stable (neither is the default
1 kHz PID design run at 50 Hz: the non-collocated second mode at 16.5 Hz is near Nyquist).

**Default controller** ([`tanh_pid_spec`][]): a one-layer softwrist-mlp network
``u = I_lim tanh((Kp e + Ki I + Kd D) / I_lim)``, i.e. the softwrist PID with a smooth
saturation, designed by pole placement for 50 Hz with a 1-2 tick delay margin: bandwidth
4 rad/s, integral pole 2 rad/s, `tau_d` 0.1 s (closed-loop poles (s + 2)(s + 4)^2 on the
nominal model). It runs through exactly the same numpy `MLPController` as a trained network.

**Camera** ([`DEFAULT_INTRINSICS`][]): a 640x480 webcam, fx = fy = 615 px (55 deg horizontal
field of view), principal point at the centre, mild barrel distortion (k1 0.08, k2 -0.15,
p1 0.001, p2 -0.0005, k3 0.05: the values of rig/TRACKING.md's tests); override with a
calibration JSON (`softwrist_rig.calibration`). The camera looks at the 28 mm marker on the
back of the hand from 0.33 m, 20 deg off its normal (TRACKING.md: oblique views avoid the IPPE
ambiguity); the marker centre is 30 mm distal and 18 mm dorsal of disc 5. The pose estimator's
zero pose is *recorded* from 20 rendered frames of the straight wrist, as on the rig.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

import cv2
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float
from softwrist_rig.controller import MLPController, MLPSpec, load_weights
from softwrist_rig.runtime import RoiTracker, SyntheticCamera, marker_pose_from_wrist
from softwrist_rig.stepper import TendonStepperMap
from softwrist_rig.tracking import MarkerTracker, Pose, WristPoseEstimator

from ._metrics import step_info
from ._params import WristParams
from ._plant import WristPlant
from ._simulate import DIRECTIONS, make_scenario, reference_deflection, simulate, step_reference
from ._trajlog import Trajectory, save_trajectory
from .controllers._pid import PID
from .controllers.base import (
    AbstractController,
    ErrorFilterState,
    Observation,
    error_filter_init,
    error_filter_update,
)

__all__ = [
    "DEFAULT_INTRINSICS",
    "HIL_RATE_HZ",
    "HILDiverged",
    "HILUnavailable",
    "SpecController",
    "bench_rig_host_path",
    "hil_available",
    "run_hil",
    "scene",
    "step_metrics",
    "tanh_pid_spec",
    "tension_from_steps",
]

HIL_RATE_HZ = 50.0
PLANT_DT = 1e-3
#: 640x480 webcam intrinsics (module docstring): camera matrix (3, 3) px and distortion (5,).
DEFAULT_INTRINSICS = (
    np.array([[615.0, 0.0, 320.0], [0.0, 615.0, 240.0], [0.0, 0.0, 1.0]]),
    np.array([0.08, -0.15, 0.001, -0.0005, 0.05]),
)
MARKER_LENGTH_M = 0.028
MARKER_ID = 0
MARKER_OFFSET_M = (0.03, 0.0, 0.018)
_CAMERA_ROTATION = cv2.Rodrigues(np.array([math.pi, 0.0, 0.0]))[0] @ cv2.Rodrigues(np.array([0.35, 0.0, 0.0]))[0]
#: True marker pose (marker -> camera) with the wrist straight: 0.33 m away, 20 deg oblique.
ZERO_POSE = Pose(cv2.Rodrigues(_CAMERA_ROTATION)[0].ravel(), [0.01, 0.0, 0.33], MARKER_ID)
ZERO_FRAMES = 20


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


DIVERGED_RAD = math.radians(80.0)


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


# ---------------------------------------------------------------------------------- controllers
def tanh_pid_spec(
    params: WristParams | None = None,
    dt: float = 1.0 / HIL_RATE_HZ,
    *,
    bandwidth: float = 4.0,
    integral_pole: float = 2.0,
    tau_d: float = 0.1,
) -> MLPSpec:
    """The softwrist PID (pole placement on the nominal model, `bandwidth`, `integral_pole` in
    rad/s, `tau_d` s) as a one-layer softwrist-mlp network `u = I_lim tanh((Kp e + Ki I + Kd
    D)/I_lim)` for control period `dt` (s). Input scales 0.02 m, I_max, 0.1 m/s (the
    NeuroController's); I_max = I_lim / Ki (the PID's clamp)."""
    params = WristParams() if params is None else params
    pid = PID(params, dt=dt, bandwidth=bandwidth, integral_pole=integral_pole, tau_d=tau_d)
    limit = float(params.current_limit)
    i_max = float(pid.i_max)
    scales = np.array([0.02, i_max, 0.1])
    w = np.array([[float(pid.kp), float(pid.ki), float(pid.kd)]]) * scales[None, :] / limit
    return MLPSpec(
        weights=(w,), biases=(np.zeros(1),), activations=("tanh",), output_scale=limit,
        features=("error", "integral", "derivative"), input_scales=scales, dt=dt, tau_d=tau_d,
        integral_limit=i_max,
        metadata={"source": "softwrist._hil.tanh_pid_spec", "bandwidth_rad_s": bandwidth,
                  "integral_pole_rad_s": integral_pole, "kp_A_per_m": float(pid.kp),
                  "ki_A_per_m_s": float(pid.ki), "kd_A_s_per_m": float(pid.kd)},
    )  # fmt: skip


class SpecController(AbstractController):
    """Any softwrist-mlp network (`MLPSpec`) as a JAX controller, for the pure simulation next
    to the HIL run: the feature filter of `softwrist.controllers.base` and the layers of the
    spec, both planes with the same weights (rig/WEIGHTS.md). Output (2,) A."""

    weights: tuple[Float[Array, "o i"], ...]
    biases: tuple[Float[Array, " o"], ...]
    input_scales: Float[Array, " n_in"]
    tau_d: Float[Array, ""]
    i_max: Float[Array, ""]
    output_scale: Float[Array, ""]
    feature_index: tuple[int, ...] = eqx.field(static=True)
    tanh: tuple[bool, ...] = eqx.field(static=True)
    dt: float = eqx.field(static=True)

    def __init__(self, spec: MLPSpec):
        if not isinstance(spec, MLPSpec):
            raise ValueError(f"spec must be an MLPSpec, got {type(spec).__name__}")  # noqa: TRY004 - the project raises ValueError for bad arguments
        self.weights = tuple(jnp.asarray(w) for w in spec.weights)
        self.biases = tuple(jnp.asarray(b) for b in spec.biases)
        self.input_scales = jnp.asarray(spec.input_scales)
        self.tau_d = jnp.asarray(spec.tau_d)
        self.i_max = jnp.asarray(spec.integral_limit)
        self.output_scale = jnp.asarray(spec.output_scale)
        order = ("error", "integral", "derivative")
        self.feature_index = tuple(order.index(f) for f in spec.features)
        self.tanh = tuple(a == "tanh" for a in spec.activations)
        self.dt = float(spec.dt)

    def init(self) -> ErrorFilterState:
        return error_filter_init()

    def step(self, state: ErrorFilterState, obs: Observation):
        f = error_filter_update(state, obs.error, self.dt, self.tau_d, self.i_max)
        raw = jnp.stack([f.previous, f.integral, f.derivative], axis=-1)  # (2, 3)
        h = raw[:, jnp.asarray(self.feature_index)] / self.input_scales[None, :]
        for w, b, t in zip(self.weights, self.biases, self.tanh):
            h = h @ w.T + b[None, :]
            h = jnp.tanh(h) if t else h
        return self.output_scale * h[:, 0], f


# ------------------------------------------------------------------------------- tendon model
def tension_from_steps(stepper: TendonStepperMap, positions) -> np.ndarray:
    """Tendon tensions (4,) N from stepper positions (4,) steps: the inverse of
    `stepper.steps_from_tension` (module docstring), clipped to `[0, stepper.max_tension]`."""
    p = np.asarray(positions, dtype=np.float64)
    if p.shape != (4,):
        raise ValueError(f"positions must have shape (4,) (motors 1, 2, 4, 5), got {p.shape}")
    x_mm = np.asarray(stepper.direction) * (p - np.asarray(stepper.zero_steps)) / stepper.steps_per_mm
    t = stepper.tendon_stiffness * (x_mm - stepper.pretension_offset_mm)
    return np.clip(t, 0.0, stepper.max_tension)


# ------------------------------------------------------------------------------------- scene
def scene(calibration: str | None = None, tracker: str = "roi"):
    """Camera intrinsics, the true marker geometry and a tracker for the HIL.

    `calibration`: a `softwrist_rig.calibration` JSON, else [`DEFAULT_INTRINSICS`][].
    `tracker`: `"default"` (MarkerTracker, edge refinement), `"subpix"`, `"roi"` (RoiTracker
    + edges: the same poses, faster) or `"roi-subpix"`.
    **Returns** `(camera_matrix, dist_coeffs, true_estimator, tracker)`.
    """
    if calibration is None:
        k, d = DEFAULT_INTRINSICS
    else:
        from softwrist_rig.calibration import load_calibration

        cal = load_calibration(calibration)
        k, d = cal.camera_matrix, cal.dist_coeffs
    return k, d, WristPoseEstimator(ZERO_POSE, marker_offset_m=MARKER_OFFSET_M), make_tracker(k, d, tracker)


TRACKERS = ("default", "subpix", "roi", "roi-subpix")


def make_tracker(k, d, kind: str, marker_length_m: float = MARKER_LENGTH_M, marker_id: int | None = MARKER_ID):
    """A tracker by name (see [`scene`][])."""
    if kind not in TRACKERS:
        raise ValueError(f"unknown tracker {kind!r}; choose from {', '.join(TRACKERS)}")
    refinement = "subpix" if kind.endswith("subpix") else "edges"
    if kind.startswith("roi"):
        return RoiTracker(k, d, marker_length_m, marker_id=marker_id, refinement=refinement)
    return MarkerTracker(k, d, marker_length_m, marker_id=marker_id, refinement=refinement)


# ------------------------------------------------------------------------------------- plant
class _Plant(eqx.Module):
    """The JAX plant driven by tendon tension (module docstring), one jitted `advance`."""

    plant: WristPlant

    def advance(self, state, t_from: Float[Array, 4], t_to: Float[Array, 4], n):
        """`n` (traced int) substeps of 1 ms with the tension going linearly from `t_from` to
        `t_to` (N), each substep holding its end value; returns the state and its outputs."""

        def sub(j, s):
            frac = (j + 1.0) / jnp.maximum(n, 1)
            t = t_from + frac * (t_to - t_from)
            return self.plant.step_tension(s, t)  # the position-driven mode: no current lag

        state = jax.lax.fori_loop(0, n, sub, state)
        return state, self.plant.observe(state)


@eqx.filter_jit
def _advance(model: _Plant, state, t_from, t_to, n):
    return model.advance(state, t_from, t_to, n)


def _make_plant(params: WristParams) -> _Plant:
    plant = WristPlant(params, dt=PLANT_DT)
    return _Plant(plant=plant)


# ------------------------------------------------------------------------------------ metrics
def step_metrics(t, tip, angles, ref_deflection, ref_angle, plane: int) -> dict[str, float | None]:
    """Step metrics of one plane (keys as `softwrist compare`): `rmse_m`, `settling_time_s`
    (2 % band of the step; None if never settled), `rise_time_s` (10-90 %; None if never), `overshoot_pct`, `steady_state_error_m` (tip
    deflection), `steady_state_error_rad` (angle), `final_angle_deg`. `t` (T,) s, `tip`,
    `angles`, `ref_*` (T, 2) in m / rad."""
    t = np.asarray(t, dtype=np.float64)
    si = step_info(t, np.asarray(tip)[:, plane], np.asarray(ref_deflection)[:, plane])
    sa = step_info(t, np.asarray(angles)[:, plane], np.asarray(ref_angle)[:, plane])
    def finite(v):  # never settled / never rose: None (JSON null), as `softwrist compare`
        return v if math.isfinite(v) else None

    return {
        "rmse_m": si["rmse"],
        "settling_time_s": finite(si["settling_time"]),
        "rise_time_s": finite(si["rise_time"]),
        "overshoot_pct": si["overshoot"],
        "steady_state_error_m": si["steady_state_error"],
        "steady_state_error_rad": sa["steady_state_error"],
        "final_angle_deg": math.degrees(sa["y_final"]),
    }


# ---------------------------------------------------------------------------------------- run
def run_hil(
    *,
    duration: float = 5.0,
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
) -> dict[str, Any]:
    """Closed-loop step in hardware-in-the-loop (module docstring), and the same controller and
    reference in the pure JAX simulation (`softwrist._simulate.simulate`, 1 ms substeps).

    **Arguments:** `duration` s; `angle_deg` and `direction` (`radial`, `ulnar`, `extension`,
    `flexion`): a step at t = 0; `spec` or `weights` (a softwrist-mlp file; default
    [`tanh_pid_spec`][] for `rate_hz`); `rate_hz` (must equal 1 / the spec's dt); `calibration`
    JSON; `tracker` (see [`scene`][]); `log`: write a trajectory log (source "hil"); `params`:
    the plant; `seed`: camera noise; `compare`: also run the pure simulation.

    **Returns** a JSON-able dict: `hil` and `simulation` metrics (see [`step_metrics`][]),
    `runtime` (stop reason, dropped frames, overruns, tick cost), `wall_s`, `log`.

    **Raises** [`HILUnavailable`][] when simavr/avr-gcc are missing, `ValueError` for bad
    arguments.
    """
    why = hil_available()
    if why is not None:
        raise HILUnavailable(f"softwrist rig sim needs the firmware emulator: {why}")
    from softwrist_rig.emulator import Emulator, EmulatorError
    from softwrist_rig.runtime import RigRuntime

    wall0 = time.perf_counter()
    jax.config.update("jax_enable_x64", True)
    if direction not in DIRECTIONS:
        raise ValueError(f"direction must be one of {sorted(DIRECTIONS)}, got {direction!r}")
    if not (math.isfinite(duration) and 0 < duration <= 120):
        raise ValueError(f"duration must be in (0, 120] s, got {duration}")
    params = WristParams() if params is None else params
    if spec is None:
        spec = load_weights(weights) if weights is not None else tanh_pid_spec(params, 1.0 / rate_hz)
    dt = 1.0 / rate_hz
    if abs(spec.dt - dt) > 1e-9 * dt:
        raise ValueError(
            f"the controller was made for dt = {spec.dt} s but the HIL runs at {rate_hz} Hz; "
            f"export it for this rate (softwrist export --dt {dt:g}) or pass --rate {1 / spec.dt:g}"
        )
    plane, _ = DIRECTIONS[direction]
    ref_angles = step_reference(direction, angle_deg, duration=duration, dt=dt)  # (T, 2)
    target = ref_angles[-1]
    ref_defl_target = np.asarray(reference_deflection(params, jnp.asarray(target)))
    zero_defl = np.asarray(reference_deflection(params, jnp.zeros(2)))

    def ref_fn(t: float) -> np.ndarray:
        return target if t >= 0.0 else np.zeros(2)

    def ref_defl_fn(angles: np.ndarray) -> np.ndarray:
        # the step reference has two values; anything else is computed (and is not expected)
        if np.array_equal(angles, target):
            return ref_defl_target
        if not np.any(angles):
            return zero_defl
        return np.asarray(reference_deflection(params, jnp.asarray(angles)))

    k, d, truth, trk = scene(calibration, tracker)
    model = _make_plant(params)
    state0 = model.plant.init()
    tip0 = np.asarray(model.plant.observe(eqx.tree_at(lambda s: s.q, state0, jnp.zeros_like(state0.q))).tip_position)
    stepper = TendonStepperMap(
        torque_constant=float(params.torque_constant), pulley_radius=float(params.pulley_radius),
        current_limit=float(params.current_limit), pretension_current=float(params.pretension_current),
    )  # fmt: skip
    zeros4 = jnp.zeros(4)
    _advance(model, state0, zeros4, zeros4, jnp.asarray(2, jnp.int32))  # compile before the clock runs

    def marker_pose(out) -> tuple[np.ndarray, np.ndarray]:
        angles = np.asarray(out.angles)
        return marker_pose_from_wrist(truth, angles, np.asarray(out.tip_position) - tip0)

    # zero pose recorded from frames of the straight wrist, as on the rig
    straight = eqx.tree_at(lambda s: s.q, state0, jnp.zeros_like(state0.q))
    pose_straight = marker_pose(model.plant.observe(straight))
    cam0 = SyntheticCamera(k, d, MARKER_LENGTH_M, lambda: pose_straight, marker_id=MARKER_ID, seed=seed + 1)
    zero = [trk.estimate(cam0.read()[1]) for _ in range(ZERO_FRAMES)]
    if all(z is None for z in zero):
        raise RuntimeError("the tracker found no marker in the straight-wrist frames (check the calibration)")
    estimator = WristPoseEstimator.from_zero_poses(zero, marker_offset_m=MARKER_OFFSET_M)

    rec: dict[str, list] = {k_: [] for k_ in ("plant_time", "uptime_ms", "positions", "angles", "tip", "tension")}
    sim = {"state": state0, "tension": np.zeros(4), "uptime": None, "time": 0.0}

    try:
        emu = Emulator(limit_s=duration + 30.0).start()
    except EmulatorError as e:
        raise HILUnavailable(f"the firmware emulator did not start: {e}") from e
    link = None
    try:
        link = emu.link()
        link.handshake()

        def pose_fn():
            st = link.status()  # a lost link raises here: RigRuntime STOPs
            tension = tension_from_steps(stepper, st.positions)
            n = 0 if sim["uptime"] is None else int(np.clip(st.uptime_ms - sim["uptime"], 0, 1000))
            state, out = _advance(model, sim["state"], jnp.asarray(sim["tension"]), jnp.asarray(tension), jnp.asarray(n, jnp.int32))
            sim.update(state=state, tension=tension, uptime=st.uptime_ms, time=sim["time"] + n * PLANT_DT)
            rec["plant_time"].append(sim["time"])
            rec["uptime_ms"].append(st.uptime_ms)
            rec["positions"].append(st.positions)
            rec["angles"].append(np.asarray(out.angles))
            rec["tip"].append(np.asarray(out.tip_deflection))
            rec["tension"].append(tension)
            if np.max(np.abs(rec["angles"][-1])) >= DIVERGED_RAD:
                raise HILDiverged(f"the wrist bent to {np.degrees(rec['angles'][-1])} deg", 0, 0)
            return marker_pose(out)

        camera = SyntheticCamera(k, d, MARKER_LENGTH_M, pose_fn, marker_id=MARKER_ID, seed=seed)
        runtime = RigRuntime(
            link, camera, trk, estimator, MLPController(spec), stepper, rate_hz=rate_hz,
            reference=ref_fn, reference_deflection=ref_defl_fn,
        )  # fmt: skip
        try:
            result = runtime.run(duration_s=duration)
        except HILDiverged as e:  # RigRuntime has sent STOP
            h = runtime.last_result.header
            raise HILDiverged(
                f"HIL loop diverged after {h['n_ticks']} ticks ({e}); {h['overruns']} ticks overran "
                f"the {1e3 * dt:g} ms period (median tick {1e3 * (h['tick_cost_median_s'] or 0):.1f} ms): "
                "is the host overloaded? simavr needs a free core to keep real time",
                h["overruns"], h["n_ticks"],
            ) from None
    finally:
        try:
            if link is not None:
                link.close()
        except Exception:  # noqa: BLE001, S110 - closing is best effort; the emulator goes next
            pass
        emu.close()

    arrays, header = result
    n = min(len(rec["plant_time"]), header["n_ticks"])
    if n < 2:
        raise RuntimeError(f"HIL run ended after {n} ticks ({header['stop_reason']}: {header['error']})")
    t_plant = np.asarray(rec["plant_time"][:n])
    angles = np.stack(rec["angles"][:n])
    tip = np.stack(rec["tip"][:n])
    ref = arrays["reference"][:n]
    ref_defl = arrays["reference_deflection"][:n]
    report: dict[str, Any] = {
        "direction": direction, "angle_deg": angle_deg, "duration_s": duration, "rate_hz": rate_hz,
        "controller_sha256": spec.sha256, "controller_metadata": spec.metadata, "tracker": tracker,
        "hil": step_metrics(t_plant, tip, angles, ref_defl, ref, plane),
        "runtime": {k_: header[k_] for k_ in ("stop_reason", "error", "n_ticks", "dropped_frames",
                                                 "overruns", "tick_cost_median_s", "tick_cost_max_s", "stop_sent")},
    }  # fmt: skip
    if compare:
        report["simulation"] = _pure_simulation(params, spec, ref_angles, plane)
    if log is not None:
        extras = {
            "plant_time": t_plant,
            "firmware_uptime_ms": np.asarray(rec["uptime_ms"][:n], np.int64),
            "step_positions": np.asarray(rec["positions"][:n], np.int64),
            "step_targets": arrays["targets"][:n],
            "commanded_tensions": arrays["tensions"][:n],
            "measured_angles": arrays["angles"][:n],
            "measured_tip_deflection": arrays["tip_deflection"][:n],
            "reference_deflection": ref_defl,
            "plane_command": arrays["plane_command"][:n],
            "flags": arrays["flags"][:n],
        }
        units = {"plant_time": "s", "firmware_uptime_ms": "ms", "step_positions": "steps",
                 "step_targets": "steps", "commanded_tensions": "N", "measured_angles": "rad",
                 "measured_tip_deflection": "m", "reference_deflection": "m", "plane_command": "A"}  # fmt: skip
        meta = {k_: v for k_, v in report.items() if k_ not in ("simulation",)}
        meta["runtime_header"] = header
        meta["tendon_model"] = "tension = clip(k_s (x - offset), 0, T_max), x = dir (p - zero)/steps_per_mm"
        # plant time is the firmware's clock; fall back to the host's if it ever stood still
        t_log = t_plant if np.all(np.diff(t_plant) > 0) else arrays["time"][:n]
        traj = Trajectory(
            time=t_log, reference=ref, angles=angles, tip_deflection=tip,
            currents=arrays["currents"][:n], tensions=np.stack(rec["tension"][:n]),
            header={"source": "hil", "metadata": meta, "units": units}, extras=extras,
        )  # fmt: skip
        save_trajectory(log, traj, allow_nonfinite=True)
        report["log"] = str(Path(log))
    report["wall_s"] = time.perf_counter() - wall0
    return report


def _pure_simulation(params: WristParams, spec: MLPSpec, ref_angles: np.ndarray, plane: int) -> dict:
    """The same controller (as [`SpecController`][]) and reference in `simulate`, 1 ms plant
    substeps, no delay or noise."""
    ctrl = SpecController(spec)
    substeps = max(1, round(spec.dt / PLANT_DT))
    r = simulate(params, ctrl, make_scenario(ref_angles), substeps=substeps)
    return step_metrics(
        np.asarray(r.time), np.asarray(r.tip_deflection), np.asarray(r.angles),
        np.asarray(r.reference_deflection), np.asarray(r.reference), plane,
    )  # fmt: skip



# ---------------------------------------------------------------------------------- benchmark
def _bench_frames(k, d, truth: WristPoseEstimator, n: int, seed: int = 0) -> list[np.ndarray]:
    """`n` 640x480 frames of a smooth wrist motion (+-0.4 rad in both planes, Lissajous)."""
    rng = np.random.default_rng(seed)
    frames = []
    from softwrist_rig.synthetic import render_marker

    for i in range(n):
        s = 2 * math.pi * i / n
        angles = np.array([0.4 * math.sin(s), 0.4 * math.sin(2 * s + 0.5)])
        rv, tv = marker_pose_from_wrist(truth, angles)
        frames.append(render_marker(k, d, rv, tv, MARKER_LENGTH_M, marker_id=MARKER_ID, rng=rng))
    return frames


def bench_rig_host_path(params: WristParams | None = None, *, frames: int = 300, repeat: int = 3) -> dict:
    """Host cost of one rig tick (`softwrist_rig.runtime.benchmark_host_path`): 640x480 frame ->
    detect + pose -> wrist state -> MLP (the shipped NeuroController exported for 100 Hz) ->
    tendon model -> SET_TARGETS frame bytes; no camera I/O, no sleeping.

    Options: `default` (full-frame MarkerTracker, edge refinement: the baseline), `subpix`,
    `roi` (RoiTracker + edges: identical poses) and `roi-subpix`; `frames` frames of a smooth
    motion, each timed `repeat` times. **Returns** the `softwrist bench` keys for `roi`
    (`warm_s` = its median, `cold_s` = its first tick on a fresh tracker, `baseline_s` = the
    default tracker's median, `ratio` = baseline / ours), `p50_s`/`p99_s`, the target (2 ms
    p99) and `options`: per option p50/p99 (s) and the worst angle error (deg)."""
    from softwrist_rig.runtime import benchmark_host_path

    from ._export import controller_to_spec
    from .controllers import load_neuro_controller

    params = WristParams() if params is None else params
    jax.config.update("jax_enable_x64", True)
    k, d = DEFAULT_INTRINSICS
    truth = WristPoseEstimator(ZERO_POSE, marker_offset_m=MARKER_OFFSET_M)
    images = _bench_frames(k, d, truth, frames)
    spec = controller_to_spec(load_neuro_controller(None, params), dt=0.01)
    stepper = TendonStepperMap()
    options = {}
    cold = None
    for name in TRACKERS:
        trk = make_tracker(k, d, name)
        first = benchmark_host_path(trk, truth, MLPController(spec), stepper, images[:1], repeat=1)
        t = benchmark_host_path(trk, truth, MLPController(spec), stepper, images, repeat=repeat)
        errs, prev = [], None
        for i, img in enumerate(images[:: max(1, frames // 60)]):
            pose = trk.estimate(img, prev)
            if pose is not None:
                prev = pose
                s = 2 * math.pi * (i * max(1, frames // 60)) / frames
                want = np.array([0.4 * math.sin(s), 0.4 * math.sin(2 * s + 0.5)])
                errs.append(float(np.max(np.abs(truth.estimate(pose).angles_rad - want))))
        options[name] = {
            "p50_s": float(np.median(t)), "p99_s": float(np.percentile(t, 99)),
            "max_angle_error_deg": math.degrees(max(errs)) if errs else None,
        }  # fmt: skip
        if name == "roi":
            cold = float(first[0])
    ours, base = options["roi"], options["default"]
    return {
        "cold_s": cold,
        "warm_s": ours["p50_s"],
        "baseline_s": base["p50_s"],
        "ratio": base["p50_s"] / ours["p50_s"],
        "p50_s": ours["p50_s"],
        "p99_s": ours["p99_s"],
        "target_p99_s": 2e-3,
        "ours": "roi",
        "baseline": "default",
        "options": options,
    }
