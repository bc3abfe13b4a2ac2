"""Trajectory logs as identification data: read and check them, and write synthetic ones.

**What identification takes from a log** (format: `softwrist._trajlog`): the known input, the
motor currents `currents` (T, 4) A, and the measured marker signal, the tip deflection
`tip_deflection` (T, 2) m. Samples where the marker was lost (NaN, declared in the header) are
left out of the fit; the input must be finite everywhere.

**Timing.** The log must be sampled uniformly at the plant tick `dt` (the median spacing of
`time`). Sample `k` is the wrist after `round(time[k] / dt)` ticks of the currents
`currents[0], currents[1], ...`, each held for one tick: logs of closed-loop simulations and the
rig start at `time[0] = 0` (sample `k` is taken before `currents[k]` is applied), the open-loop
`simulate --current` log starts at `time[0] = dt` (sample `k` follows `currents[k]`). Any other
start, an irregular clock, or a rate other than the other logs' is refused.

**Hardware-in-the-loop logs** ([`hil_log_data`][]): the HIL plant is not driven by currents
but by the tendon tensions that the firmware's stepper positions give (position-driven
actuation, `softwrist.hil`), and the camera samples it at the loop rate (~100 Hz) on the
firmware's millisecond clock, not uniformly. Such a log becomes identification data on the
plant's 1 ms grid: the input is the recorded tension, interpolated between ticks exactly as the
HIL bridge applies it (`actuation = "tension"`), and the measurement is present only at the
ticks' milliseconds (the `mask` holds the rest out of the fit). A HIL run that starts held (the
log's metadata `plant_start` is `"static"`, every `softwrist rig sim` log since the held start)
starts its plant at rest in the equilibrium of its first tick's tension, and so does the fit
(`start`); older logs start straight at rest with slack tendons (`WristPlant.init`).

**Rig logs** ([`rig_log_data`][]): the rig's steppers are position-driven too, and the
tensions a `softwrist rig run` log records are the ones its controller *asked* for (the tendon
map's model of its currents), not what the tendons carried: identification uses instead the
firmware's reply to each tick, its step positions (extra `step_positions`) on its millisecond
clock (`firmware_uptime_ms`), turned into tension by the run's own tendon map (the log's
`metadata.runtime.stepper`, `softwrist_rig.stepper.TendonStepperMap.tension_from_steps`),
interpolated as for a HIL log. The measurement is the camera's tip deflection at that tick,
taken to be at the firmware's time of the reply. On the HIL that is exact (its camera renders
the plant at the reply's time); on hardware the frame is a few ms older (exposure, transfer,
the tick's work), and the tendon path's length change with the bend is not in the tendon map
(`softwrist.hil`): both are errors of the model, which the residual shows, not of the reading.
A rig run starts with the steppers at rest, so its fit starts at rest in the static
equilibrium of the first reply's tension (a `plant_start` in the metadata overrides it). Rig
logs written before the replies were kept are refused with that reason.

**Where the plant starts.** A log whose metadata says `plant_start: "static"` starts its fit
at rest in the static equilibrium of its first recorded tendon tensions: every `softwrist
simulate` log (the simulator starts each episode held, and its 2 s pre-roll ends at rest; the
first tick's *currents* already answer the step at t = 0, the tensions still hold the straight
pose), every `softwrist rig sim` log, and the excitation plan's run. Any other log
starts straight at rest with slack tendons (`WristPlant.init`). On the credible wrist the
difference is the hand's weight: fitted from rest, a held log's first samples look like a
41.7 deg drop that never happened, which the fit absorbed into the damping (measured on a 5 s
PID log, hidden scale 0.9, 0.5 mm noise: damping factor 2.21 and 0.86 mm residual, against
the noise's 0.5 mm, before the start was read from the log).
"""

from __future__ import annotations

import dataclasses
import os

import numpy as np

from .._params import WristParams
from .._simulate import SimulationResult
from .._trajlog import Trajectory, load_trajectory, save_trajectory

#: Fewest samples a log must have (0.1 s at 1 kHz): below that no mode is resolved.
MIN_SAMPLES = 100


@dataclasses.dataclass(frozen=True)
class LogData:
    """One log ready for the fit: `currents` (T, 4) A, `measured` (T, 2) m, `mask` (T,) bool
    (True where the marker was seen), `dt` (s), `offset` (0 or 1: ticks before sample 0),
    `actuation`: `"current"` (the plant's motor model turns `currents` into tension) or
    `"tension"` (`currents` holds tendon tensions (T, 4) N, applied without lag: the
    position-driven steppers of a HIL or rig log, see [`hil_log_data`][], [`rig_log_data`][]); `start`: `None` (the plant
    starts straight at rest, `WristPlant.init`) or the tendon tensions (4,) N whose static
    equilibrium it starts in (a held start: the log's first recorded tensions)."""

    path: str
    currents: np.ndarray
    measured: np.ndarray
    mask: np.ndarray
    dt: float
    offset: int
    source: str
    actuation: str = "current"
    start: np.ndarray | None = None


def log_data(traj: Trajectory, path: str = "log") -> LogData:
    """Check a loaded trajectory for identification (module docstring). **Raises**
    `ValueError("<path>: <field>: <what is wrong>")`."""
    t = traj.time
    n = t.shape[0]
    if n < MIN_SAMPLES:
        raise ValueError(f"{path}: time: {n} samples; identification needs at least {MIN_SAMPLES}")
    steps = np.diff(t)
    dt = float(np.median(steps))
    if not np.all(np.abs(steps - dt) <= 1e-6 * dt + 1e-9):
        raise ValueError(
            f"{path}: time: not uniformly sampled (spacing {steps.min():.3g} to {steps.max():.3g} s)"
        )
    offset = round(float(t[0]) / dt)
    if offset not in (0, 1) or abs(float(t[0]) - offset * dt) > 1e-6 * dt + 1e-9:
        raise ValueError(
            f"{path}: time: starts at {t[0]:.6g} s; expected 0 or one tick ({dt:.6g} s)"
        )
    if not np.all(np.isfinite(traj.currents)):
        raise ValueError(f"{path}: currents: NaN or inf in the known input")
    if not np.any(traj.currents != 0):
        raise ValueError(f"{path}: currents: all zero, the log holds no excitation")
    mask = np.all(np.isfinite(traj.tip_deflection), axis=1)
    if mask.sum() < MIN_SAMPLES:
        raise ValueError(
            f"{path}: tip_deflection: only {int(mask.sum())} finite samples (marker lost)"
        )
    measured = np.where(mask[:, None], traj.tip_deflection, 0.0)
    currents = np.asarray(traj.currents)
    return LogData(
        path,
        currents,
        measured,
        mask,
        dt,
        int(offset),
        traj.header.get("source", ""),
        start=np.asarray(traj.tensions[0], dtype=float).copy()
        if _plant_start(traj, path) == "static"
        else None,
    )


def _plant_start(traj: Trajectory, path: str, default: str = "rest") -> str:
    """The log's `plant_start` metadata: `"rest"` (straight at rest, slack tendons:
    `WristPlant.init`) or `"static"` (at rest in the static equilibrium of the first sample's
    tendon tensions); `default` for logs that do not say."""
    start = traj.header.get("metadata", {}).get("plant_start", default)
    if start not in ("rest", "static"):
        raise ValueError(f"{path}: metadata: plant_start must be 'rest' or 'static', got {start!r}")
    return start


#: The plant substep of the position-driven logs' fit (s): softwrist.hil.PLANT_DT, the HIL
#: plant's step and the firmware's millisecond clock (identify does not import softwrist.hil).
_MS = 1e-3


def _on_ms_grid(path: str, clock: str, ms, tension, y, signal: str):
    """A position-driven log on the 1 ms grid of its clock (module docstring): `ms` (T,) the
    ticks' milliseconds from 0, `tension` (T, 4) N each tick's, `y` (T, 2) m its measurement
    (NaN where unseen). **Returns** `(inputs (M, 4), measured (M, 2), mask (M,))`."""
    if ms.ndim != 1 or ms.shape[0] != tension.shape[0] or ms[0] != 0 or np.any(np.diff(ms) < 0):
        raise ValueError(f"{path}: {clock}: must start at 0 and never decrease")
    if not np.all(np.isfinite(tension)):
        raise ValueError(f"{path}: tensions: NaN or inf in the known input")
    total = int(ms[-1])
    if total < MIN_SAMPLES:
        raise ValueError(f"{path}: {clock}: {total} ms; identification needs {MIN_SAMPLES}")
    # tension of substep j (1-based) in the advance (ms[k-1], ms[k]]: linear from tick k-1's to
    # tick k's, reached at the advance's last substep (softwrist.hil.EmulatedWrist.step)
    j = np.arange(1, total + 1)
    k = np.searchsorted(ms, j, side="left")  # the advance that contains substep j
    n = np.maximum(ms[k] - ms[k - 1], 1)
    frac = ((j - ms[k - 1]) / n)[:, None]
    inputs = tension[k - 1] + frac * (tension[k] - tension[k - 1])
    measured = np.zeros((total, 2))
    mask = np.zeros(total, dtype=bool)
    seen = (ms > 0) & np.all(np.isfinite(y), axis=1)
    # sample at ms m is the state after m substeps: index m - 1 of the fit's prediction (offset
    # 1); of two ticks on the same millisecond the later one is kept
    measured[ms[seen] - 1] = y[seen]
    mask[ms[seen] - 1] = True
    if mask.sum() < MIN_SAMPLES:
        raise ValueError(f"{path}: {signal}: only {int(mask.sum())} samples seen")
    return inputs, measured, mask


def hil_log_data(traj: Trajectory, path: str = "hil log", *, signal: str = "measured") -> LogData:
    """A hardware-in-the-loop log (`softwrist rig sim --log`, source `"hil"`) as identification
    data (module docstring). **Arguments:** `signal`: `"measured"` fits the camera's tip
    deflection (extra `measured_tip_deflection`, NaN where the marker was lost); `"truth"` fits
    the plant's own (the core column: what a perfect camera would see, to separate the camera's
    error from the rest). **Raises** `ValueError("<path>: <field>: <what is wrong>")`."""
    if traj.header.get("source") != "hil":
        raise ValueError(f"{path}: header: source is {traj.header.get('source')!r}, not 'hil'")
    if signal not in ("measured", "truth"):
        raise ValueError(f"signal: must be 'measured' or 'truth', got {signal!r}")
    for name in ("plant_time", "measured_tip_deflection"):
        if name not in traj.extras:
            raise ValueError(f"{path}: {name}: missing (not a softwrist.hil log)")
    ms = np.rint(np.asarray(traj.extras["plant_time"], np.float64) / _MS).astype(np.int64)
    if ms.ndim != 1 or ms.shape[0] != traj.num_samples:
        raise ValueError(f"{path}: plant_time: must hold one time per sample")
    tension = np.asarray(traj.tensions, np.float64)
    y = traj.extras["measured_tip_deflection"] if signal == "measured" else traj.tip_deflection
    name = "measured_tip_deflection" if signal == "measured" else "tip_deflection"
    inputs, measured, mask = _on_ms_grid(
        path, "plant_time", ms, tension, np.asarray(y, np.float64), name
    )
    start = tension[0].copy() if _plant_start(traj, path) == "static" else None
    return LogData(path, inputs, measured, mask, _MS, 1, "hil", actuation="tension", start=start)


def rig_log_data(traj: Trajectory, path: str = "rig log") -> LogData:
    """A log of the rig itself (`softwrist rig run --log`, source `"rig"`) as identification
    data (module docstring, "Rig logs"): the input is the tension that the firmware's step
    positions give through the run's tendon map, on the firmware's millisecond clock, and the
    measurement is the camera's tip deflection (NaN where the marker was lost). **Raises**
    `ValueError("<path>: <field>: <what is wrong>")`."""
    from softwrist_rig.stepper import TendonStepperMap

    if traj.header.get("source") != "rig":
        raise ValueError(f"{path}: header: source is {traj.header.get('source')!r}, not 'rig'")
    for name in ("step_positions", "firmware_uptime_ms"):
        if name not in traj.extras:
            raise ValueError(
                f"{path}: {name}: missing (a rig log without the firmware's replies, written "
                "before softwrist kept them: the rig is position-driven, and identification "
                "needs the step positions and their clock)"
            )
    section = traj.header.get("metadata", {}).get("runtime", {}).get("stepper")
    if section is None:
        raise ValueError(
            f"{path}: metadata: runtime.stepper missing (the tendon map that turns the step "
            "positions into tension)"
        )
    stepper = TendonStepperMap.from_dict(section, f"{path}: metadata: runtime.stepper")
    positions = np.asarray(traj.extras["step_positions"])
    if positions.shape != (traj.num_samples, 4):
        raise ValueError(
            f"{path}: step_positions: shape {positions.shape}, expected ({traj.num_samples}, 4)"
        )
    up = np.asarray(traj.extras["firmware_uptime_ms"], np.int64)
    if up.shape != (traj.num_samples,):
        raise ValueError(f"{path}: firmware_uptime_ms: must hold one time per sample")
    # the firmware's clock is a 32-bit millisecond counter: a step back by most of 2^32 is its
    # wrap (every 49.7 days), any other step back a broken log
    steps = np.diff(up)
    steps = np.where(steps < -(2**31), steps + 2**32, steps)
    ms = np.concatenate([[0], np.cumsum(steps)]).astype(np.int64)
    tension = stepper.tension_from_steps(positions)
    inputs, measured, mask = _on_ms_grid(
        path, "firmware_uptime_ms", ms, tension, np.asarray(traj.tip_deflection), "tip_deflection"
    )
    if not np.any(inputs != 0):
        raise ValueError(f"{path}: step_positions: every tendon slack, the log holds no excitation")
    start = tension[0].copy() if _plant_start(traj, path, "static") == "static" else None
    return LogData(path, inputs, measured, mask, _MS, 1, "rig", actuation="tension", start=start)


def read_logs(paths: list[str]) -> list[LogData]:
    """Load and check logs (module docstring; `rig sim` logs through [`hil_log_data`][], `rig
    run` logs through [`rig_log_data`][]); all must share one rate."""
    if not paths:
        raise ValueError("LOG: give at least one trajectory log")
    out = []
    for p in paths:
        traj = load_trajectory(p)
        # the position-driven logs (`rig sim --log`, `rig run --log`) are put on the plant's
        # 1 ms grid first
        read = {"hil": hil_log_data, "rig": rig_log_data}.get(traj.header.get("source"), log_data)
        d = read(traj, os.fspath(p))
        if out and abs(d.dt - out[0].dt) > 1e-9 * out[0].dt:
            raise ValueError(
                f"{p}: time: rate {1 / d.dt:.6g} Hz differs from {out[0].path}'s {1 / out[0].dt:.6g} Hz"
            )
        out.append(d)
    return out


def measured_log(
    result: SimulationResult,
    noise_std: float,
    seed: int,
    *,
    params: WristParams | None = None,
    metadata: dict | None = None,
) -> Trajectory:
    """A trajectory log of one simulated episode as a camera would see it: the known inputs
    (`currents`, `tensions`, `reference`) as simulated, the marker signal `tip_deflection` with
    white Gaussian noise of `noise_std` (m) and `angles` with `noise_std / L` (rad, `L` the wrist
    length: the same marker error across the wrist), drawn from `numpy.random.default_rng(seed)`.
    `metadata` (JSON-serialisable) goes into the header with the noise level and the seed."""  # fmt: skip
    if not (isinstance(noise_std, (int, float)) and np.isfinite(noise_std) and noise_std >= 0):
        raise ValueError(f"--noise-std: must be a finite number >= 0 (m), got {noise_std!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise ValueError(f"--seed: must be an integer, got {seed!r}")
    tip = np.asarray(result.tip_deflection)
    if tip.ndim != 2:
        raise ValueError(f"result: one episode expected, got tip_deflection of shape {tip.shape}")
    length = float(np.sum(np.asarray((params or WristParams()).disc_spacing)))
    rng = np.random.default_rng(int(seed))
    noisy_tip = tip + noise_std * rng.standard_normal(tip.shape)
    noisy_angles = np.asarray(result.angles) + noise_std / length * rng.standard_normal(tip.shape)
    # softwrist.simulate starts every episode at rest in a static equilibrium, and after its
    # pre-roll (`Scenario.hold`) in that of the first tick's currents
    meta = {"plant_start": "static", **(metadata or {}), "noise_std_m": float(noise_std),
            "noise_seed": int(seed)}  # fmt: skip
    return Trajectory(
        time=np.asarray(result.time), reference=np.asarray(result.reference), angles=noisy_angles,
        tip_deflection=noisy_tip, currents=np.asarray(result.currents), tensions=np.asarray(result.tensions),
        header={"source": "simulation", "metadata": meta},
    )  # fmt: skip


def save_measured_log(
    path: str | os.PathLike,
    result: SimulationResult,
    noise_std: float,
    seed: int = 0,
    *,
    params: WristParams | None = None,
    metadata: dict | None = None,
) -> None:
    """`softwrist simulate ... --noise-std M --save LOG`: write [`measured_log`][] atomically."""  # fmt: skip
    save_trajectory(path, measured_log(result, noise_std, seed, params=params, metadata=metadata))
