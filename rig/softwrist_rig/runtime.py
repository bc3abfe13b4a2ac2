"""Fixed-rate control loop of the rig: camera -> marker -> wrist state -> MLP -> stepper targets.

One tick of :class:`RigRuntime` (default 100 Hz, the controller's ``dt``)::

    image = camera.read()                      # any cv2.VideoCapture-like object
    pose  = tracker.estimate(image, previous)  # MarkerTracker; None = marker lost
    state = pose_estimator.estimate(pose)      # WristPoseEstimator: angles (2,), tip (3,)
    e     = reference_deflection(reference(t)) - tip[1:3]                         (m)
    e    += a * (reference(t) - angles)        # a point network only (a = spec.point_offset)
    u     = controller.step(e)                 # (2,) signed plane currents, A
    i     = plane_to_motor(u)                  # (4,) motors 1, 2, 4, 5, A
    steps = stepper.current_to_steps(i)        # tendon model (softwrist_rig.stepper)
    status = link.set_targets(steps)           # protocol v2: the reply is the firmware status

Safety (rig/PROTOCOL.md, "Watchdog" and "Zero and limits"):

- Before the first tick the run stops any heartbeat thread (it may feed the watchdog during
  set-up only), sends the position window of the tendon map (SET_LIMITS) and refuses to start
  (``stop_reason "not_zeroed"``) unless the firmware is zeroed or `zero_confirmed` says the
  user checked that every tendon is just slack (then it sends ZERO).  A latched trip from
  before refuses the start too (``"tripped_before_start"``): only ``link.rearm()`` clears it.
- The loop itself is the heartbeat: every tick sends SET_TARGETS, or STATUS when it holds.
  A stalled loop, or a camera read that blocks, goes silent and lets the firmware trip.
- The loop runs with the objects that existed before it frozen out of Python's cycle
  collector (:func:`frozen_heap`): a full collection of a large host process (a long test
  session, a notebook) pauses every thread for longer than the watchdog's 100 ms (133 ms
  measured after one HIL run in a fresh process) and tripped the firmware of a HIL run in CI;
  frozen, a collection only traverses what the run itself allocated.
- Every tick reads the status (pipelined, `pipeline=True`: the status that answered the
  previous tick's targets, collected just before this tick's send, so the round trip does not
  add to the period); a watchdog trip or position fault ends the run as
  ``"watchdog_tripped"`` / ``"position_fault"`` with the log kept.
- A lost marker, a failed camera read or one slower than `camera_timeout_s` *holds*: no
  command is computed from stale data, no new targets are sent, and the drop is counted;
  after `max_consecutive_losses` such ticks the run STOPs.  STOP (after which the firmware
  releases the drivers) is also sent on KeyboardInterrupt, on a lost link, on any exception
  and at the end of every run, always from a ``finally``.

A network with ``spec.point_offset`` a > 0 (format version 2, rig/WEIGHTS.md) regulates the
point a metres beyond disc 5 on the hand's axis, not disc 5: its error adds ``a`` times the
bending-angle error (reference minus the angles seen), the simulator's
``softwrist.controllers.point_observation``.  With the orientation correction on, the disc-5
part is the corrected deflection's, as for any network.

The run returns per-tick numpy arrays and a header dict (:class:`RunResult`); the
``softwrist`` package owns the log writer.  The dry-run link (``null_link.NullLink``), the
rendered camera (``synthetic_camera.SyntheticCamera``), the ROI tracker
(``roi_tracker.RoiTracker``) and the constant-curvature helpers (``kinematics``) live in their
own modules; their old names here are re-exported.
"""

from __future__ import annotations

import contextlib
import gc
import math
import time
from collections.abc import Callable, Iterator
from typing import NamedTuple

import numpy as np

from . import protocol as P
from .controller import ControllerState, MLPController, plane_to_motor
from .kinematics import WRIST_LENGTH_M, arc_tip_deflection, marker_pose_from_wrist
from .link import RigError, RigNakError, RigTimeoutError
from .null_link import NullLink
from .roi_tracker import RoiTracker
from .stepper import TendonStepperMap
from .synthetic_camera import SyntheticCamera

__all__ = [
    "FLAG_CAMERA_FAILED",
    "FLAG_CAMERA_TIMEOUT",
    "FLAG_CURRENT_SATURATED",
    "FLAG_MARKER_LOST",
    "FLAG_OVERRUN",
    "WRIST_LENGTH_M",
    "NullLink",
    "RigRuntime",
    "RoiTracker",
    "RunResult",
    "SyntheticCamera",
    "arc_tip_deflection",
    "benchmark_host_path",
    "frozen_heap",
    "marker_pose_from_wrist",
]

#: Per-tick flag bits (``arrays["flags"]``).
FLAG_MARKER_LOST = 1  # tracker found no plausible marker: held
FLAG_CAMERA_FAILED = 2  # camera.read() returned ok=False: held
FLAG_OVERRUN = 4  # the tick started a full period or more late (ticks were skipped)
FLAG_CURRENT_SATURATED = 8  # a motor current was clipped at the current limit
FLAG_CAMERA_TIMEOUT = 16  # camera.read() took longer than camera_timeout_s: its frame is dropped


class RunResult(NamedTuple):
    """`arrays`: per-tick numpy arrays (first axis T); `header`: run-level facts (JSON-able)."""

    arrays: dict
    header: dict


# ---------------------------------------------------------------------------------------------
# The loop


class RigRuntime:
    """Fixed-rate rig control loop (see the module docstring for one tick).

    **Arguments:**

    - `link`: a handshaken :class:`~softwrist_rig.link.RigLink`, or :class:`NullLink` (dry run).
    - `camera`: object with ``read() -> (ok, image)`` (cv2.VideoCapture, :class:`SyntheticCamera`).
    - `tracker`: :class:`~softwrist_rig.tracking.MarkerTracker` (``estimate(image, previous)``).
    - `pose_estimator`: :class:`~softwrist_rig.tracking.WristPoseEstimator`.
    - `controller`: :class:`~softwrist_rig.controller.MLPController`; its ``spec.dt`` must be
      ``1 / rate_hz``. None only with a `plan` (an open-loop run). With ``spec.point_offset``
      a > 0 the error it is given (and logged, ``error``) is the point's: ``(ref_defl -
      corrected) + a (ref - angles)``, m.
    - `stepper`: :class:`~softwrist_rig.stepper.TendonStepperMap` (current -> step targets).
    - `rate_hz`: loop rate, Hz.
    - `reference`: ``t (s since start) -> (2,)`` reference bend angles in rad; default zero.
    - `reference_deflection`: ``(2,) rad -> (2,) m`` tip-deflection reference; default
      :func:`arc_tip_deflection` (constant curvature, :data:`WRIST_LENGTH_M`).
    - `max_consecutive_losses`: STOP after this many held ticks in a row (default 10 = 0.1 s at
      100 Hz, the firmware watchdog's own horizon).
    - `zero_confirmed`: the user confirmed that every tendon is just slack now; the run then
      sends ZERO.  Without it a firmware that is not zeroed (e.g. after the reset an Uno does
      when the port opens) refuses the start.
    - `camera_timeout_s`: a ``camera.read()`` slower than this (s; default 0.08 s, 80 % of
      the firmware watchdog) counts as a lost frame.
    - `orientation_tau`: s; > 0 corrects the deflection measurement by the marker's
      orientation, low-passed with this time constant (:class:`_OrientationCorrection`), so
      the loop holds the target angle on springs that differ from the reference map's model;
      default 0 (off: the controller sees the deflection alone). The correction is logged
      per tick (``orientation_correction``, m).
    - `reference_jacobian`: ``(2,) rad -> (2, 2) m/rad``, the Jacobian of
      `reference_deflection` for the correction; default central differences of it (four calls
      of the map on each new target: give this where the map is not cheap).
    - `controller_state`: the controller's state at the first tick (a
      :class:`~softwrist_rig.controller.ControllerState`; default ``controller.init()``, at
      rest).  A bumpless start gives it the integral that already commands the current
      holding the wrist, so the first targets do not drop it.
    - `plan`: ``t (s since start) -> (2,)`` signed plane currents (A), an open-loop schedule
      (an excitation plan of ``softwrist excite``) sent in place of the controller's command;
      default None (closed loop). The marker is still tracked and logged, and a lost marker
      still STOPs the run after `max_consecutive_losses` ticks, but a lost frame no longer
      holds the motors: the schedule is the known input an identification needs. A
      controller given with a plan is not stepped.
    - `pipeline`: the round trip off the loop's critical path (default False). Each tick
      sends its targets (or, holding, its status request) without waiting
      (``link.send_targets``) and collects that reply (``link.collect``) just before it
      sends the next, by which time it has long arrived: the loop's period is then bounded by
      the tick's work or the round trip, whichever is longer, not by their sum (at 115200
      baud the round trip alone is 6.1 ms, rig/PROTOCOL.md section 8). The firmware gets each
      tick's targets as early as without; what it costs is that the status a tick records and
      checks (a trip, a fault, a refusal of its targets) is the previous tick's, one period
      later. The reply still pending when the run ends is collected (best effort) before STOP.
    - `clock`, `sleep`: time source (s) and sleep function, injectable for tests.
    """

    def __init__(
        self,
        link,
        camera,
        tracker,
        pose_estimator,
        controller: MLPController | None,
        stepper: TendonStepperMap | None = None,
        *,
        rate_hz: float = 100.0,
        reference: Callable[[float], np.ndarray] | None = None,
        reference_deflection: Callable[[np.ndarray], np.ndarray] = arc_tip_deflection,
        max_consecutive_losses: int = 10,
        zero_confirmed: bool = False,
        camera_timeout_s: float | None = None,
        orientation_tau: float = 0.0,
        reference_jacobian: Callable[[np.ndarray], np.ndarray] | None = None,
        controller_state: ControllerState | None = None,
        plan: Callable[[float], np.ndarray] | None = None,
        pipeline: bool = False,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
    ):
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"rate_hz must be > 0, got {rate_hz}")
        dt = 1.0 / rate_hz
        if controller is None and plan is None:
            raise ValueError("give a controller (closed loop) or a plan (open loop)")
        if controller is not None and abs(controller.spec.dt - dt) > 1e-9 * dt:
            raise ValueError(
                f"controller was trained for dt = {controller.spec.dt} s but the loop runs at "
                f"{rate_hz} Hz (dt = {dt} s); its integral and derivative features would be wrong"
            )
        if int(max_consecutive_losses) < 1:
            raise ValueError(f"max_consecutive_losses must be >= 1, got {max_consecutive_losses}")
        self.stepper = TendonStepperMap() if stepper is None else stepper
        info = link.info
        if info is not None and self.stepper.max_abs_steps > info.soft_limit_steps:
            raise ValueError(
                f"stepper.max_abs_steps {self.stepper.max_abs_steps} exceeds the firmware's "
                f"absolute limit {info.soft_limit_steps}"
            )
        if camera_timeout_s is None:
            # 80 % of the firmware watchdog: a read this slow has all but starved it (a
            # 100 Hz camera delivers in 10 ms; the HIL's rendered camera in tens of ms).
            camera_timeout_s = 0.8 * P.WATCHDOG_MS / 1000.0
        if not (math.isfinite(camera_timeout_s) and camera_timeout_s > 0):
            raise ValueError(f"camera_timeout_s must be > 0 s, got {camera_timeout_s}")
        if controller_state is not None and not isinstance(controller_state, ControllerState):
            raise ValueError(
                f"controller_state must be a ControllerState, got {type(controller_state).__name__}"
            )
        self.controller_state = controller_state
        self.zero_confirmed = bool(zero_confirmed)
        self.camera_timeout_s = float(camera_timeout_s)
        self.link = link
        self.camera = camera
        self.tracker = tracker
        self.pose_estimator = pose_estimator
        self.controller = controller
        # m: the point the controller's error is formed at, beyond disc 5 (0: disc 5)
        self._point_offset = 0.0 if controller is None else float(controller.spec.point_offset)
        self.rate_hz = float(rate_hz)
        self.dt = dt
        self.reference = (lambda t: np.zeros(2)) if reference is None else reference
        self.reference_deflection = reference_deflection
        self.max_consecutive_losses = int(max_consecutive_losses)
        if isinstance(orientation_tau, bool) or not (
            isinstance(orientation_tau, (int, float))
            and math.isfinite(orientation_tau)
            and orientation_tau >= 0
        ):
            raise ValueError(
                f"orientation_tau must be a finite number of seconds >= 0 (0 = off), got "
                f"{orientation_tau!r}"
            )
        self.orientation_tau = float(orientation_tau)
        self.reference_jacobian = reference_jacobian
        if plan is not None and not callable(plan):
            raise ValueError(f"plan must be a callable t -> (2,) plane currents, got {plan!r}")
        self.plan = plan
        if not isinstance(pipeline, bool):
            raise ValueError(f"pipeline must be True or False, got {pipeline!r}")
        if pipeline and not all(
            hasattr(link, a) for a in ("send_targets", "send_status_request", "collect")
        ):
            raise ValueError(
                f"pipeline=True needs a link with send_targets/send_status_request/collect; "
                f"{type(link).__name__} has not"
            )
        self.pipeline = pipeline
        self.clock = clock
        self.sleep = sleep
        #: The partial record of the last run that ended in an exception (for post-mortems).
        self.last_result: RunResult | None = None

    def run(self, duration_s: float | None = None, max_ticks: int | None = None) -> RunResult:
        """Run until `duration_s` (s) or `max_ticks`, N lost frames, a lost link, Ctrl-C.

        Returns :class:`RunResult`; ``header["stop_reason"]`` is one of ``"duration"``,
        ``"max_ticks"``, ``"marker_lost"``, ``"interrupted"``, ``"link_lost"``, ``"nak"``,
        ``"watchdog_tripped"``, ``"position_fault"`` (the firmware halted a motor past its
        window), ``"position_limit"`` (the host refused targets outside it), ``"not_zeroed"``,
        ``"tripped_before_start"``.
        Any other exception is re-raised after STOP (the partial record is in
        :attr:`last_result`).
        """
        with frozen_heap():
            return self._run(duration_s, max_ticks)

    def _run(self, duration_s: float | None, max_ticks: int | None) -> RunResult:
        if duration_s is None and max_ticks is None:
            raise ValueError("give duration_s or max_ticks (a run must end by itself)")
        if max_ticks is not None:
            n_max = int(max_ticks)
        else:
            assert duration_s is not None
            n_max = math.ceil(duration_s * self.rate_hz)
        rec = _Recorder(int(n_max))
        header = {
            "rate_hz": self.rate_hz,
            "dt": self.dt,
            "controller_sha256": None if self.controller is None else self.controller.spec.sha256,
            "controller_features": None
            if self.controller is None
            else list(self.controller.spec.features),
            "controller_dtype": None if self.controller is None else str(self.controller.dtype),
            "controller_point_offset_m": None if self.controller is None else self._point_offset,
            "stepper": self.stepper.to_dict(),
            "max_consecutive_losses": self.max_consecutive_losses,
            "dry_run": isinstance(self.link, NullLink),
            "started_unix_s": time.time(),
            "stop_reason": None,
            "error": None,
        }
        info = getattr(self.link, "info", None)
        if info is not None:
            header["firmware"] = {
                "protocol_version": info.protocol_version,
                "firmware_version": list(info.firmware_version),
                "board_id": info.board_id,
            }
        header["position_window"] = [list(w) for w in self.stepper.position_window()]
        header["zero_confirmed"] = self.zero_confirmed
        header["camera_timeout_s"] = self.camera_timeout_s
        header["orientation_tau_s"] = self.orientation_tau
        header["open_loop_plan"] = self.plan is not None
        header["pipelined"] = self.pipeline
        cstate = self.controller_state
        if cstate is None and self.controller is not None:
            cstate = self.controller.init()
        previous = None
        losses = 0
        t_ctrl = None  # clock at the last controller update
        correction = _OrientationCorrection(
            self.reference_deflection, self.orientation_tau, self.reference_jacobian
        )
        last = {"u": np.zeros(2), "i": np.zeros(4), "t": np.zeros(4), "s": None}
        t0 = self.clock()
        next_tick = t0
        k = 0
        try:
            why = self._arm()
            if why is not None:
                header["stop_reason"], header["error"] = why
                n_max = 0
            while k < n_max:
                now = self.clock()
                flags = 0
                if now - next_tick >= self.dt:  # a whole period late: skip to the present
                    flags |= FLAG_OVERRUN
                    next_tick += math.floor((now - next_tick) / self.dt) * self.dt
                t = now - t0
                ref = np.asarray(self.reference(t), np.float64).reshape(2)
                ref_defl = np.asarray(self.reference_deflection(ref), np.float64).reshape(2)
                t_read = self.clock()
                ok, image = self.camera.read()
                if ok and self.clock() - t_read > self.camera_timeout_s:
                    ok, image = False, None
                    flags |= FLAG_CAMERA_TIMEOUT
                pose = self.tracker.estimate(image, previous) if ok else None
                angles = tip = err = np.full(2, np.nan)
                control_dt = math.nan
                u = None  # the plane command to send this tick (None: hold)
                if self.plan is not None:  # open loop: the schedule is sent whatever is seen
                    u = np.asarray(self.plan(t), np.float64).reshape(2)
                if not ok or pose is None:
                    if not flags & FLAG_CAMERA_TIMEOUT:
                        flags |= FLAG_MARKER_LOST if ok else FLAG_CAMERA_FAILED
                    losses += 1
                else:
                    losses = 0
                    previous = pose
                    ws = self.pose_estimator.estimate(pose)
                    angles = np.asarray(ws.angles_rad, np.float64)
                    tip = np.asarray(ws.tip_displacement_m, np.float64)[1:3]
                    # Measured time since the last update: a dropout of N ticks integrates
                    # over (N + 1) dt and takes the slope over it (not N + 1 times the slope).
                    h = None if t_ctrl is None else max(now - t_ctrl, 0.5 * self.dt)
                    t_ctrl = now
                    err = ref_defl - correction.corrected(tip, angles, ref, ref_defl, h)
                    if self._point_offset > 0:  # a point network: the point's error
                        err = err + self._point_offset * (ref - angles)
                    if self.controller is not None and self.plan is None:
                        u, cstate = self.controller.step(cstate, err, h)
                        u = np.asarray(u, np.float64)
                    control_dt = math.nan if h is None else h
                if self.pipeline:  # the reply to the last tick's request, long arrived
                    got = self.link.collect()
                    status = self.link.status() if got is None else got  # None: the first tick
                if u is None:  # the held tick still feeds the watchdog
                    if self.pipeline:
                        self.link.send_status_request()
                    else:
                        status = self.link.status()
                else:
                    currents = plane_to_motor(u)
                    steps, tensions = self.stepper.current_to_steps(currents)
                    if self.stepper.saturated(currents):
                        flags |= FLAG_CURRENT_SATURATED
                    if not self.stepper.within_window(steps):  # the host's own limit check
                        header["stop_reason"] = "position_limit"
                        header["error"] = (
                            f"targets {[int(v) for v in steps]} leave the position window "
                            f"{header['position_window']} (refused by the host, not sent)"
                        )
                        break
                    if self.pipeline:
                        self.link.send_targets(steps)
                    else:
                        status = self.link.set_targets(steps)
                    last = {"u": u, "i": currents, "t": tensions, "s": steps}
                rec.add(
                    time=t,
                    reference=ref,
                    reference_deflection=ref_defl,
                    angles=angles,
                    tip_deflection=tip,
                    error=err,
                    plane_command=last["u"],
                    currents=last["i"],
                    tensions=last["t"],
                    targets=last["s"] if last["s"] is not None else np.zeros(4, np.int64),
                    target_valid=last["s"] is not None,
                    flags=flags,
                    control_dt=control_dt,
                    orientation_correction=correction.value,
                    positions=status.positions,
                    uptime_ms=int(status.uptime_ms),
                    firmware_flags=int(status.flags),
                    tick_cost=self.clock() - now,
                )
                k += 1
                if status.watchdog_tripped or status.position_fault:
                    header["stop_reason"] = (
                        "watchdog_tripped" if status.watchdog_tripped else "position_fault"
                    )
                    header["error"] = (
                        f"firmware status {status.flags!r}, fault {status.fault!r}; "
                        "the firmware halted the motors (call link.rearm() to move again)"
                    )
                    break
                if losses >= self.max_consecutive_losses:
                    header["stop_reason"] = "marker_lost"
                    break
                next_tick += self.dt
                wait = next_tick - self.clock()
                if wait > 0 and k < n_max:
                    self.sleep(wait)
            else:
                if header["stop_reason"] is None:  # not refused by _arm
                    header["stop_reason"] = "max_ticks" if max_ticks is not None else "duration"
        except KeyboardInterrupt:
            header["stop_reason"] = "interrupted"
        except RigNakError as e:
            header["stop_reason"], header["error"] = "nak", str(e)
        except (RigTimeoutError, RigError, OSError) as e:
            header["stop_reason"], header["error"] = "link_lost", f"{type(e).__name__}: {e}"
        except BaseException as e:
            header["stop_reason"], header["error"] = "exception", f"{type(e).__name__}: {e}"
            raise
        finally:
            if self.pipeline and getattr(self.link, "pending", False):
                # the last tick's reply, before STOP (a lost link has said so already)
                with contextlib.suppress(Exception):
                    self.link.collect(retries=0)
            header["stop_sent"] = self._send_stop()
            header["wall_s"] = self.clock() - t0
            arrays = rec.arrays()
            header["n_ticks"] = len(arrays["time"])
            lost = arrays["flags"] & (FLAG_MARKER_LOST | FLAG_CAMERA_FAILED | FLAG_CAMERA_TIMEOUT)
            header["dropped_frames"] = int(np.count_nonzero(lost))
            header.update(_timing(arrays, self.dt))
            self.last_result = RunResult(arrays, header)
        return self.last_result

    def _arm(self) -> tuple[str, str] | None:
        """Set-up before the first tick (module docstring); ``(stop_reason, error)`` if the run
        must not start."""
        self.link.stop_heartbeat()  # from here on the loop alone feeds the watchdog
        status = self.link.status()
        if status.watchdog_tripped or status.fault != P.FaultCode.NONE:
            return "tripped_before_start", (
                f"the firmware holds a latched trip or fault ({status.flags!r}, "
                f"{status.fault!r}); inspect the rig, then call link.rearm()"
            )
        if status.moving:  # left moving by an earlier session: limits and zero need rest
            self.link.stop()
            deadline = self.clock() + 1.0
            while status.moving and self.clock() < deadline:
                self.sleep(0.005)
                status = self.link.status()
        self.link.set_limits(*self.stepper.position_window())
        if not status.zeroed:
            if not self.zero_confirmed:
                return "not_zeroed", (
                    "the firmware has no zero (it was reset, e.g. when the port opened): set "
                    "every tendon just slack, then confirm (zero_confirmed=True) so the run "
                    "sends ZERO"
                )
            self.link.zero()
        return None

    def _send_stop(self) -> bool:
        """STOP, best effort (the link may be gone; the firmware watchdog then stops)."""
        try:
            self.link.stop()
            return True
        except BaseException:
            return False


@contextlib.contextmanager
def frozen_heap() -> Iterator[None]:
    """Keep the objects that exist now out of Python's cycle collector while the block runs.

    A real-time loop cannot afford the collector's full (generation 2) collection: it
    traverses every tracked object with the GIL held, so in a large process it stops the
    loop, the link's heartbeat thread and all, for longer than the firmware watchdog's
    horizon. `gc.freeze` moves every tracked object to the permanent generation, which
    collections skip; the cycles the block itself makes are still collected. On exit the
    objects are handed back (`gc.unfreeze`) unless the caller had frozen some already, in which
    case they stay frozen, as the caller wanted.
    """
    caller_froze = gc.get_freeze_count() > 0
    gc.freeze()
    try:
        yield
    finally:
        if not caller_froze:
            gc.unfreeze()


#: The orientation correction's trim (`_OrientationCorrection`; the simulator's
#: `softwrist._simulate.ORIENTATION_TRIM_*` hold the same values, tests/test_simulate.py):
#: its integral rate in units of 1 / tau, the band (rad, both planes) within which it acts,
#: and the share of the orientation error in what it integrates.
ORIENTATION_TRIM_GAIN = 1.0
ORIENTATION_TRIM_BAND = 0.04
ORIENTATION_TRIM_SHARE = 0.125
#: Seconds after the target last changed from which the trim integrates the orientation error
#: alone (share 1).
ORIENTATION_TRIM_WINDOW = 3.0


class _OrientationCorrection:
    """The loop's correction of its deflection measurement by the marker's orientation
    (`RigRuntime(orientation_tau=...)`; the rig's form of `softwrist.Scenario.orientation_tau`).

    With `tip` and `angles` the disc-5 deflection (m) and bending angles (rad) seen,
    `ref_defl = reference_deflection(ref)` and `J` its Jacobian at the target `ref` (central
    differences, 1e-4 rad, kept while the target stays), the mismatch `tip - ref_defl -
    J (angles - ref)` (what the reference map gets wrong about the present shape, to first
    order about the target) is low-passed with time constant `tau` over the measured
    interval and subtracted from `tip`. It starts at the first sample's mismatch (settled).

    A slow trim removes what the low-pass leaves while the mismatch keeps changing (springs
    that drift): while the orientation seen is within `ORIENTATION_TRIM_BAND` of the target in
    both planes, it integrates at `ORIENTATION_TRIM_GAIN / tau` per second `(1 - k)` times the
    low-pass's lag behind the mismatch not yet taken up (`low - mismatch - trim`) plus `k` times
    the orientation error through `J` (`k = ORIENTATION_TRIM_SHARE`; 1 once the target has stood
    for `ORIENTATION_TRIM_WINDOW` s), and is added back to the corrected deflection; outside
    the band (the step's own transient, a push) it holds. `value` is the correction now,
    low-pass minus trim (m, (2,); zero while off). The same law as `softwrist.Scenario.orientation_tau` in the simulator."""

    _STEP = 1e-4  # rad

    def __init__(
        self,
        reference_deflection: Callable[[np.ndarray], np.ndarray],
        tau: float,
        jacobian: Callable[[np.ndarray], np.ndarray] | None = None,
    ):
        self.reference_deflection, self.tau = reference_deflection, tau
        self.jacobian = self._central_differences if jacobian is None else jacobian
        self._low = np.zeros(2)
        self._trim = np.zeros(2)
        self._started = False
        self._target: np.ndarray | None = None
        self._stood = 0.0  # s the target has stood
        self._jac_at: np.ndarray | None = None
        self._jac = np.zeros((2, 2))

    @property
    def value(self) -> np.ndarray:
        """The correction now: the low-pass minus the trim (m, (2,); zero while off)."""
        return self._low - self._trim

    def _central_differences(self, ref: np.ndarray) -> np.ndarray:
        cols = []
        for e in np.eye(2) * self._STEP:
            hi = np.asarray(self.reference_deflection(ref + e), np.float64).reshape(2)
            lo = np.asarray(self.reference_deflection(ref - e), np.float64).reshape(2)
            cols.append((hi - lo) / (2 * self._STEP))
        return np.stack(cols, 1)

    def _jacobian(self, ref: np.ndarray) -> np.ndarray:
        """The Jacobian at `ref`, kept while the target stays."""
        if self._jac_at is None or not np.array_equal(ref, self._jac_at):
            self._jac = np.asarray(self.jacobian(ref), np.float64).reshape(2, 2)
            self._jac_at = ref.copy()
        return self._jac

    def corrected(self, tip, angles, ref, ref_defl, interval: float | None) -> np.ndarray:
        """The deflection the controller is given this tick (m, (2,))."""
        if self.tau <= 0:
            return tip
        jac = self._jacobian(ref)
        err = jac @ (angles - ref)
        mismatch = tip - ref_defl - err
        moved = self._target is None or not np.array_equal(ref, self._target)
        self._stood = 0.0 if moved or interval is None else self._stood + interval
        self._target = np.array(ref, dtype=np.float64)
        if not self._started or interval is None:
            self._low, self._started = mismatch, True
        else:
            blend = 1.0 - math.exp(-interval / self.tau)
            self._low = self._low + blend * (mismatch - self._low)
            if np.max(np.abs(angles - ref)) < ORIENTATION_TRIM_BAND:
                k = 1.0 if self._stood >= ORIENTATION_TRIM_WINDOW else ORIENTATION_TRIM_SHARE
                lag = (1.0 - k) * (self._low - mismatch - self._trim) + k * err
                self._trim = self._trim + ORIENTATION_TRIM_GAIN * blend * lag
        return tip - self.value


_FIELDS = {
    "time": ((), np.float64),
    "reference": ((2,), np.float64),
    "reference_deflection": ((2,), np.float64),
    "angles": ((2,), np.float64),
    "tip_deflection": ((2,), np.float64),
    "error": ((2,), np.float64),
    "plane_command": ((2,), np.float64),
    "currents": ((4,), np.float64),
    "tensions": ((4,), np.float64),
    "targets": ((4,), np.int64),
    "target_valid": ((), np.bool_),
    "flags": ((), np.uint8),
    "control_dt": ((), np.float64),
    "positions": ((4,), np.int64),
    "uptime_ms": ((), np.int64),
    "firmware_flags": ((), np.uint8),
    "tick_cost": ((), np.float64),
    "orientation_correction": ((2,), np.float64),
}


def _timing(arrays: dict, dt: float) -> dict:
    """Loop-timing histogram of a run: tick cost (work, s) and tick period (start to start,
    s) as p50/p99/max, and the overruns (ticks that started a whole period late)."""
    out: dict = {"overruns": int(np.count_nonzero(arrays["flags"] & FLAG_OVERRUN))}
    series = {"tick_cost": arrays["tick_cost"], "tick_period": np.diff(arrays["time"])}
    for name, v in series.items():
        for q, key in ((50, "p50"), (99, "p99"), (100, "max")):
            out[f"{name}_{key}_s"] = float(np.percentile(v, q)) if v.size else None
    out["tick_cost_median_s"] = out["tick_cost_p50_s"]  # the names of earlier logs
    out["period_s"] = dt
    return out


class _Recorder:
    """Preallocated per-tick arrays (no allocation growth inside the loop)."""

    def __init__(self, n: int):
        self._a = {k: np.zeros((n, *shape), dtype) for k, (shape, dtype) in _FIELDS.items()}
        self._n = 0

    def add(self, **values) -> None:
        i = self._n
        for k, v in values.items():
            self._a[k][i] = v
        self._n += 1

    def arrays(self) -> dict:
        return {k: v[: self._n].copy() for k, v in self._a.items()}


# ---------------------------------------------------------------------------------------------
# Host-path benchmark


def benchmark_host_path(tracker, pose_estimator, controller, stepper, images, repeat: int = 1):
    """Host cost of one tick without camera I/O or sleeping: image -> ``tracker.estimate`` ->
    wrist state -> controller -> plane_to_motor -> stepper -> SET_TARGETS frame bytes.

    The reference is zero: the error is ``-tip``, and ``-tip - a angles`` for a point network
    (``controller.spec.point_offset`` a > 0), as :class:`RigRuntime` forms it.

    `images`: sequence of frames, each timed `repeat` times.  Returns (N,) seconds.
    """
    offset = float(controller.spec.point_offset)
    cstate = controller.init()
    previous = None
    out = []
    seq = 0
    for img in images:
        for _ in range(repeat):
            t0 = time.perf_counter()
            pose = tracker.estimate(img, previous)
            if pose is not None:
                previous = pose
                ws = pose_estimator.estimate(pose)
                e = -np.asarray(ws.tip_displacement_m)[1:3]
                if offset > 0:
                    e = e - offset * np.asarray(ws.angles_rad)
                u, cstate = controller.step(cstate, e)
                steps, _ = stepper.current_to_steps(plane_to_motor(np.asarray(u, np.float64)))
                seq = (seq + 1) & 0xFF
                P.encode(P.set_targets(seq, [int(s) for s in steps]))
            out.append(time.perf_counter() - t0)
    return np.array(out)
