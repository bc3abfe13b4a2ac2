"""Closed-loop simulation: references, disturbances, scenarios and the episode loop.

**Timing.** A controller runs every `controller.dt` seconds (default 1 ms, 1 kHz); between two
ticks the plant is integrated exactly in `substeps` plant steps of `controller.dt / substeps`
(the plant's exact modal discretisation, so `substeps=1` is already exact for held currents).
At tick `k` (time `t_k = k dt`) the loop (1) reads the plant, (2) forms the measurement (noise,
delay), (3) runs the controller, (4) maps its signed plane currents to the four motors with
[`softwrist.plane_to_motor`][] and (5) holds them, with the external wrench of tick `k`, until
`t_{k+1}`. Every recorded array holds the values at `t_k`, so sample 0 is the wrist at rest.

**Rig-like mode** ([`rig_scenario`][]): the paper's rig
closes the loop through a depth camera, ROS and MATLAB; we model it as a 100 Hz controller
(`RIG_DT = 0.01` s), a measurement delay of `RIG_DELAY_TICKS = 3` ticks (30 ms: one 30 fps camera
frame plus transport; an estimate, the paper gives none) kept in a ring buffer in the scan carry,
and Gaussian noise of `RIG_NOISE_STD = 2e-4` m on the tip deflection (ArUco marker position
noise of a few tenths of a millimetre at arm's length; estimate). Noise comes from the
scenario's `jax.random` key, so a seed fixes the run.

**References** (target bending angles per tick, rad, shape `(T, 2)`): [`step_reference`][],
[`ramp_reference`][], [`sinusoid_reference`][] and [`motion_reference`][] for the paper's eight
motions. The controllers regulate the tip deflection; the reference deflection of an angle is the
static tip deflection of the *nominal* plant there ([`reference_deflection`][]).

**Reference model / prefilter.** A second-order model `y_m'' + 2 zeta w y_m' + w^2 y_m = w^2 r`,
default `w = 5 rad/s`, `zeta = 1` (critically damped, no overshoot, 2 % settling ~5.8/w = 1.17
s: the 1-1.5 s the paper's controllers settle in). It is always run, for `tracking_rmse`; with
`prefilter=True` the controllers are given its output (and its exact derivatives) instead of the
raw reference.

**Disturbances** (all fields of [`Scenario`][], arrays so a batch of scenarios is one `vmap`):
an external wrench on the hand over time (use [`pulse_wrench`][]: the paper's push by a human
hand), a spring-stiffness scale, a slow drift of that stiffness over the episode, a payload
added to the hand mass, measurement noise and delay; current saturation is always on (the plant
clips every motor to `[0, current_limit]`).

**Stiffness drift** (`Scenario.drift`, e.g. springs that weaken as they fatigue or warm): every
spring's stiffness falls linearly from its (scaled) value at `t = 0` to `1 - drift` times it at
the end of the episode (the pre-roll runs at the initial stiffness). A uniform factor on every
spring scales the whole stiffness matrix (bending, shear and axial scale alike, see
`softwrist._params`), so the M-orthonormal mode shapes stay those of the initial plant and only
the frequencies (`omega sqrt(s)`) and modal damping (`alpha + beta s omega^2`) change: the
episode keeps the initial plant's modal coordinates, input and output maps, and switches the
exact per-mode discretisation at `DRIFT_SEGMENTS` equal segments of the episode (piecewise
constant, each at the factor of its midpoint: 0.15 % steps for 30 % over 200 segments).

**Orientation channel.** Every episode also measures disc 5's orientation, as the marker gives
it: the bending angles, through the same delay as the deflection, with noise `noise_std / L`
rad (`L` the wrist's length; its own draws, so the deflection's noise is the same with it or
without it). The controller sees it as `Observation.orientation`: the correction below uses
it, and so do the controllers of a point on the hand (`softwrist.controllers.PointOutput`,
`LQG(output="point")`).

**Orientation correction** (`Scenario.orientation_tau` > 0, off by default). The loops
regulate disc 5's deflection towards the deflection the *nominal* statics give the target
angle. Off the nominal springs that deflection is another angle (e.g. the hand's weight shears
weaker springs further, and the loop bends the wrist to make up the deflection). The marker
gives disc 5's orientation as well (the rig's `WristPoseEstimator`), so the loop can correct
its measurement: with `y` and `theta` the deflection and angles seen (same delay; angle noise
`noise_std / L`, `L` the wrist's length), `r` the nominal deflection of the target angles
`theta_r` and `J` its Jacobian there, the mismatch `m = y - r - J (theta - theta_r)` (what the
nominal statics get wrong about the present shape, to first order about the target) is
low-passed with time constant `tau` and subtracted, `y_c = y - LP(m)`. At high frequency the
controllers see `y` (their designed loop); at steady state `y_c = r` means `J (theta - theta_r)
= 0`: the target angle, on any springs, with no model of them. The correction starts settled
at the initial rest. A low-pass lags a mismatch that keeps changing (springs that drift: the
held-out 30 % over 20 s left 3.3e-3 rad), so a trim is added, `y_c = y - LP(m) + trim`:
while the orientation seen is within [`ORIENTATION_TRIM_BAND`][] (rad, both planes) of the
target, it integrates at [`ORIENTATION_TRIM_GAIN`][]` / tau` per second

    (1 - k) (LP(m) - m - trim) + k J (theta - theta_r),

and outside the band (the step's transient, a push) it holds. The first term is what the
low-pass lags behind the mismatch and the trim has not yet taken up: it depends on the
mismatch alone, not on how far the loop still is from its target, so it removes the lag
without closing a loop around the controller. The second is the orientation error itself: it
also takes up what a controller leaves behind a drifting plant, but it includes what the loop
is still correcting, so on a loop that converges slowly (the rig's 100 Hz with 3 ticks of
delay) it winds up and overshoots. Hence `k` = [`ORIENTATION_TRIM_SHARE`][] until the target
has stood for [`ORIENTATION_TRIM_WINDOW`][] s, and 1 after: past the criteria's settling time
what is left is a lag behind a slow change. `k = 1` throughout (the orientation error alone)
was the law until 2026-12-24: on the nominal plant the rig's LQG ended its 30 deg ulnar step
4.2e-3 rad off after 5 s, noise off; now 4.3e-4 rad
(benchmarks/orientation-trim-2026-12-24.md). The rig's runtime runs the same law
(`softwrist_rig.runtime.RigRuntime(orientation_tau=...)`).
"""

from __future__ import annotations

import math
from typing import final

import equinox as eqx
import jax
import jax.core
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from ._conventions import DIRECTIONS, direction_plane
from ._params import WristParams
from ._plant import (
    N_BEND,
    WristPlant,
    _discretise,
    _expm,
    angles_from_rotations,
    build_plant,
    currents_for,
    rotations_from_angles,
    static_compliance,
)
from ._tendon import motor_from_plane_moment, plane_to_motor, tension_from_current
from .controllers.base import AbstractController, Observation

__all__ = [
    "DIRECTIONS",
    "DIVERGED_ANGLE_RAD",
    "MOTIONS",
    "RESULTS",
    "Scenario",
    "SimulationFailed",
    "SimulationResult",
    "make_scenario",
    "motion_reference",
    "pulse_wrench",
    "ramp_reference",
    "reference_deflection",
    "rig_scenario",
    "simulate",
    "simulate_many",
    "simulate_open_loop",
    "sinusoid_reference",
    "status_names",
    "step_reference",
]

#: bending beyond this (rad, either plane, any tick) marks an episode `diverged`: 80 deg, past
#: every motion of the paper (45 deg) and where the small-strain plant stops being a model of the
#: wrist (the tendons would leave their eyelets well before).
DIVERGED_ANGLE_RAD = math.radians(80.0)
#: `lax.scan` unroll of the closed-loop tick (measured in benchmarks/README.md: 1 is fastest).
_UNROLL = 1
#: XLA options for every jitted episode: no YNNPACK fusions. XLA:CPU otherwise hands the tick's
#: tiny products to YNNPACK kernels whose per-call cost dominates at these sizes: measured on
#: the 2-core CPU, 256 vmapped closed-loop members 3.57 s -> 0.69 s, one episode 18.7 -> 15.5 ms
#: (benchmarks/README.md). The option only concerns the CPU backend.
COMPILER_OPTIONS = {"xla_cpu_experimental_ynn_fusion_type": ""}
#: XLA options for wide batches of episodes (`softwrist sweep`): also no multi-threaded Eigen.
#: Under `vmap` the networks' layers are matrix products (`TanhMLP.products = "dot"`), which
#: Eigen otherwise splits over the thread pool at a cost above the product's own: 256 members in
#: chunks of 64, back to back on the 2-core CPU, 0.97-1.08 s -> 0.80-0.82 s. One episode has no
#: such products and is slower with the option (19 -> 31 ms), so `simulate` does not use it.
BATCH_COMPILER_OPTIONS = {**COMPILER_OPTIONS, "xla_cpu_multi_thread_eigen": False}
RIG_DT = 0.01
RIG_DELAY_TICKS = 3
RIG_NOISE_STD = 2e-4
#: The orientation correction's trim (module docstring, "Orientation correction"): its
#: integral rate in units of 1 / `orientation_tau`, and the band (rad, both planes) of the
#: orientation error within which it integrates. Chosen on a design set disjoint from the
#: held-out set (`softwrist._robust`; docs/controllers.md); the rig's runtime uses the same
#: (`softwrist_rig.runtime.ORIENTATION_TRIM_GAIN`, `_BAND`, `_SHARE`, `_WINDOW`).
ORIENTATION_TRIM_GAIN = 1.0
ORIENTATION_TRIM_BAND = 0.04
#: The share of the orientation error in what the trim integrates until the target has stood
#: for `ORIENTATION_TRIM_WINDOW`; the rest is the low-pass's own lag behind the mismatch
#: (module docstring). 1 was the law before 2026-12-24 (the orientation error alone), which
#: winds up on a loop still converging. Chosen from 0, 0.125, 0.25, 0.5 and 1, with the gain and
#: band kept, on the design set that chose them, at both loops, for the most episodes meeting
#: the criteria (benchmarks/orientation-trim-2026-12-24.md).
ORIENTATION_TRIM_SHARE = 0.125
#: Seconds after the target last changed from which the trim integrates the orientation error
#: alone (share 1): the held-out criteria's 3 s settling, past which what a loop still leaves
#: is its lag behind a slow change (springs that drift), not a transient.
ORIENTATION_TRIM_WINDOW = 3.0

#: Default pre-roll (s) of every episode ([`Scenario`][]`.hold`): the controller holds the wrist
#: straight for 2 s before the reference starts, so that it has taken up the hand's weight
#: (the credible preset's gravity) when the measured episode begins. 2 s: every shipped
#: controller holds the straight pose within 2 % by then (tests/test_simulate.py).
HOLD_S = 2.0
DEFAULT_DURATION = 5.0
#: Segments of a drifting episode (module docstring, "Stiffness drift").
DRIFT_SEGMENTS = 200
REFERENCE_OMEGA = 5.0
REFERENCE_ZETA = 1.0

#: The paper's eight motions (its Fig. 'Motion of wrist'; it shows no profiles, so these are
#: ours): "<Direction>-1" is a step to the target angle at t = 0, held (the Table 2 test);
#: "<Direction>-2" goes there and back: a minimum-jerk move out over 1 s from t = 0, a 1 s hold,
#: a minimum-jerk return over 1 s, then rest at 0.
MOTIONS = tuple(f"{d.capitalize()}-{i}" for d in DIRECTIONS for i in (1, 2))


def _direction(direction: str) -> tuple[int, int]:
    return direction_plane(direction)


def _n_ticks(duration: float, dt: float) -> int:
    if not (isinstance(duration, (int, float)) and math.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be a positive number of seconds, got {duration!r}")
    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
    n = round(duration / dt)
    if n < 2:
        raise ValueError(f"duration {duration} s gives fewer than 2 ticks of dt = {dt} s")
    return n


def _in_plane(profile: np.ndarray, direction: str) -> np.ndarray:
    plane, sign = _direction(direction)
    out = np.zeros((profile.shape[0], 2))
    out[:, plane] = sign * profile
    return out


def _check_angle(angle_deg: float) -> float:
    if not (isinstance(angle_deg, (int, float)) and math.isfinite(angle_deg)):
        raise ValueError(f"angle must be a finite number of degrees, got {angle_deg!r}")
    if not 0 <= angle_deg < 80:
        raise ValueError(
            f"angle must lie in [0, 80) deg (magnitude; the direction gives the sign), got {angle_deg}"
        )
    return math.radians(angle_deg)


def step_reference(
    direction: str = "ulnar",
    angle_deg: float = 30.0,
    *,
    duration: float = DEFAULT_DURATION,
    dt: float = 1e-3,
    step_time: float = 0.0,
) -> Float[np.ndarray, "T 2"]:
    """Step to `angle_deg` (deg, magnitude) in `direction` at `step_time` (s), held.

    Default: the paper's 30 deg ulnar step. **Returns:** target angles (rad), shape (T, 2),
    `T = round(duration / dt)`, sample `k` at `t = k dt`.
    """
    n = _n_ticks(duration, dt)
    t = dt * np.arange(n)
    return _in_plane(np.where(t >= step_time, _check_angle(angle_deg), 0.0), direction)


def ramp_reference(
    direction: str = "ulnar",
    angle_deg: float = 30.0,
    *,
    ramp_time: float = 1.0,
    duration: float = DEFAULT_DURATION,
    dt: float = 1e-3,
) -> Float[np.ndarray, "T 2"]:
    """Linear ramp from 0 to `angle_deg` over `ramp_time` (s) from t = 0, then held."""
    if not ramp_time > 0:
        raise ValueError(f"ramp_time must be > 0 s, got {ramp_time!r}")
    n = _n_ticks(duration, dt)
    t = dt * np.arange(n)
    return _in_plane(_check_angle(angle_deg) * np.clip(t / ramp_time, 0.0, 1.0), direction)


def sinusoid_reference(
    direction: str = "ulnar",
    angle_deg: float = 30.0,
    *,
    frequency: float = 0.5,
    duration: float = DEFAULT_DURATION,
    dt: float = 1e-3,
) -> Float[np.ndarray, "T 2"]:
    """`angle_deg/2 * (1 - cos(2 pi f t))`: a smooth oscillation between 0 and `angle_deg` at
    `frequency` (Hz), starting at rest (zero rate at t = 0)."""
    if not frequency > 0:
        raise ValueError(f"frequency must be > 0 Hz, got {frequency!r}")
    n = _n_ticks(duration, dt)
    t = dt * np.arange(n)
    prof = 0.5 * _check_angle(angle_deg) * (1.0 - np.cos(2 * np.pi * frequency * t))
    return _in_plane(prof, direction)


def _min_jerk(s: np.ndarray) -> np.ndarray:
    s = np.clip(s, 0.0, 1.0)
    return s**3 * (10 - 15 * s + 6 * s**2)  # Flash & Hogan (1985) minimum-jerk profile


def motion_reference(
    name: str,
    angle_deg: float = 30.0,
    *,
    duration: float = DEFAULT_DURATION,
    dt: float = 1e-3,
    move_time: float = 1.0,
    hold_time: float = 1.0,
) -> Float[np.ndarray, "T 2"]:
    """One of the paper's eight motions `MOTIONS` ("Radial-1" ... "Extension-2"; see there)."""
    if name not in MOTIONS:
        raise ValueError(f"motion must be one of {MOTIONS}, got {name!r}")
    direction, kind = name.split("-")
    direction = direction.lower()
    if kind == "1":
        return step_reference(direction, angle_deg, duration=duration, dt=dt)
    n = _n_ticks(duration, dt)
    t = dt * np.arange(n)
    out = _min_jerk(t / move_time) - _min_jerk((t - move_time - hold_time) / move_time)
    return _in_plane(_check_angle(angle_deg) * out, direction)


def pulse_wrench(
    n_ticks: int,
    dt: float,
    *,
    force: float = 2.0,
    direction: str = "radial",
    start: float = 2.0,
    length: float = 0.3,
) -> Float[np.ndarray, "T 4"]:
    """A rectangular force pulse on the hand (the paper's push by a human hand).

    `force` (N) acts at the hand's centre of mass along the plane axis of `direction` (e.g.
    `"radial"`: +y), from `start` for `length` s. Defaults 2 N for 0.3 s at 2 s: a light push
    (a fingertip press is 1-5 N), about one tenth of a second longer than a tap, applied after the
    nominal 30 deg step has settled so that the recovery is measured on its own; 2 N at the
    ~0.13 m lever of the hand gives ~0.26 N m, more than the 0.16 N m that holds 30 deg, so an
    uncontrolled wrist would be pushed past neutral. **Returns:** `(T, 4)` wrench `(F_y, F_z, M_0,
    M_1)` per tick (N, N m).
    """
    plane, sign = _direction(direction)
    t = dt * np.arange(n_ticks)
    w = np.zeros((n_ticks, 4))
    w[:, plane] = sign * force * ((t >= start) & (t < start + length))
    return w


class Scenario(eqx.Module):
    """One closed-loop episode's reference and disturbances (all array leaves, so a batch of
    scenarios with equal `T` and `delay` is a `vmap`; build with [`make_scenario`][]).

    - `reference` (T, 2) rad: target bending angle per controller tick.
    - `wrench` (T, 4): external load on the hand per tick, `(F_y, F_z, M_0, M_1)` (N, N m).
    - `stiffness_scale` (5,): factor on every spring's stiffness (0.7 = springs at -30 %).
    - `payload` () kg: mass added at the hand's centre of mass.
    - `noise_std` () m: standard deviation of white Gaussian noise on the measured deflection.
    - `prefilter` () 0/1: give the controllers the reference-model output instead of the raw
      reference. `prefilter_omega` () rad/s and `prefilter_zeta` (): that model.
    - `key`: `jax.random.PRNGKey` (uint32 (2,)) for the noise.
    - `delay` (static int): measurement delay in controller ticks (ring buffer).
    - `hold` (static float) s: the controller first holds the wrist straight for this long
      before `t = 0` (not recorded; see [`HOLD_S`][]).
    - `drift` (static float in [0, 1)): the fraction of every spring's stiffness lost, linearly,
      by the end of the episode (module docstring, "Stiffness drift"); 0 = none.
    - `orientation_tau` (static float) s: the time constant with which the loop corrects its
      deflection measurement by the marker's orientation (module docstring, "Orientation
      correction"); 0 = off, the controllers see the deflection alone.
    """

    reference: Float[Array, "T 2"]
    wrench: Float[Array, "T 4"]
    stiffness_scale: Float[Array, "5"]
    payload: Float[Array, ""]
    noise_std: Float[Array, ""]
    prefilter: Float[Array, ""]
    prefilter_omega: Float[Array, ""]
    prefilter_zeta: Float[Array, ""]
    key: Array
    delay: int = eqx.field(static=True)
    hold: float = eqx.field(static=True, default=0.0)
    drift: float = eqx.field(static=True, default=0.0)
    orientation_tau: float = eqx.field(static=True, default=0.0)


def make_scenario(
    reference: ArrayLike,
    *,
    wrench: ArrayLike | None = None,
    stiffness_scale: float | ArrayLike = 1.0,
    payload: float = 0.0,
    noise_std: float = 0.0,
    delay: int = 0,
    prefilter: bool = False,
    prefilter_omega: float = REFERENCE_OMEGA,
    prefilter_zeta: float = REFERENCE_ZETA,
    seed: int = 0,
    hold: float | None = None,
    drift: float = 0.0,
    orientation_tau: float = 0.0,
) -> Scenario:
    """Validate and pack a [`Scenario`][] (see its fields; `seed` gives the noise key; `hold`
    (s) defaults to [`HOLD_S`][])."""
    hold = HOLD_S if hold is None else hold
    if (
        isinstance(drift, bool)
        or not isinstance(drift, (int, float))
        or not math.isfinite(drift)
        or not 0.0 <= drift < 1.0
    ):
        raise ValueError(f"drift must be a fraction in [0, 1) of the stiffness, got {drift!r}")
    if not (isinstance(hold, (int, float)) and math.isfinite(hold) and hold >= 0):
        raise ValueError(f"hold must be a finite number of seconds >= 0, got {hold!r}")
    if (
        isinstance(orientation_tau, bool)
        or not isinstance(orientation_tau, (int, float))
        or not math.isfinite(orientation_tau)
        or orientation_tau < 0
    ):
        raise ValueError(
            f"orientation_tau must be a finite number of seconds >= 0 (0 = off), got "
            f"{orientation_tau!r}"
        )
    ref = np.asarray(reference, dtype=float)
    if ref.ndim != 2 or ref.shape[1] != 2 or ref.shape[0] < 2:
        raise ValueError(f"reference must have shape (T >= 2, 2) (rad), got {ref.shape}")
    if not np.all(np.isfinite(ref)) or np.any(np.abs(ref) >= np.pi / 2):
        raise ValueError("reference angles must be finite and below 90 deg in magnitude")
    n = ref.shape[0]
    w = np.zeros((n, 4)) if wrench is None else np.asarray(wrench, dtype=float)
    if w.shape != (n, 4) or not np.all(np.isfinite(w)):
        raise ValueError(f"wrench must be finite with shape ({n}, 4), got {w.shape}")
    scale = np.broadcast_to(np.asarray(stiffness_scale, dtype=float), (5,)).copy()
    if not np.all(np.isfinite(scale)) or np.any(scale <= 0):
        raise ValueError(f"stiffness_scale must be finite and > 0, got {stiffness_scale!r}")
    for name, v, lo in (("payload", payload, 0.0), ("noise_std", noise_std, 0.0)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= lo):
            raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")
    if isinstance(delay, bool) or not isinstance(delay, (int, np.integer)) or delay < 0:
        raise ValueError(f"delay must be an int >= 0 (controller ticks), got {delay!r}")
    if not (prefilter_omega > 0 and prefilter_zeta > 0):
        raise ValueError("prefilter_omega (rad/s) and prefilter_zeta must be > 0")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise ValueError(f"seed must be an int, got {seed!r}")
    return Scenario(
        reference=jnp.asarray(ref),
        wrench=jnp.asarray(w),
        stiffness_scale=jnp.asarray(scale),
        payload=jnp.asarray(float(payload)),
        noise_std=jnp.asarray(float(noise_std)),
        prefilter=jnp.asarray(1.0 if prefilter else 0.0),
        prefilter_omega=jnp.asarray(float(prefilter_omega)),
        prefilter_zeta=jnp.asarray(float(prefilter_zeta)),
        key=jax.random.PRNGKey(int(seed)),
        delay=int(delay),
        hold=float(hold),
        drift=float(drift),
        orientation_tau=float(orientation_tau),
    )


def rig_scenario(reference: ArrayLike, **kwargs) -> Scenario:
    """[`make_scenario`][] with the rig-like measurement: `RIG_DELAY_TICKS` of delay and
    `RIG_NOISE_STD` of noise (override either by keyword). Use a controller with
    `dt=RIG_DT` and a reference sampled at `RIG_DT`."""
    kwargs.setdefault("delay", RIG_DELAY_TICKS)
    kwargs.setdefault("noise_std", RIG_NOISE_STD)
    return make_scenario(reference, **kwargs)


class RESULTS(eqx.Enumeration):
    """How an episode ended (optimistix-style status; batched under `vmap`)."""

    successful = ""
    diverged = "the wrist bent beyond DIVERGED_ANGLE_RAD (80 deg): the loop went unstable"
    nonfinite = "a simulated value became NaN or inf"


def status_names(status) -> str | list[str]:
    """The name (`"successful"`, `"diverged"`, `"nonfinite"`) of a status, or a list of names for
    a batched one."""
    names = list(RESULTS._name_to_item)
    v = np.asarray(status._value)
    return names[int(v)] if v.ndim == 0 else [names[int(i)] for i in v.reshape(-1)]


class SimulationFailed(RuntimeError):
    """`simulate(..., throw=True)` on an episode that did not end `successful`."""


class SimulationResult(eqx.Module):
    """An episode's record, sampled at the controller ticks `t_k` (values at `t_k`).

    - `time` (T,) s.
    - `reference` (T, 2) rad: target bending angle.
    - `reference_deflection` (T, 2) m: the raw deflection reference `y_d`.
    - `reference_model` (T, 2) m: the reference-model output (for `tracking_rmse`).
    - `angles` (T, 2) rad, `tip_deflection` (T, 2) m: true plant outputs.
    - `measurement` (T, 2) m: what the controller saw (delayed, noisy).
    - `plane_current` (T, 2) A: the controller's signed command per plane.
    - `currents` (T, 4) A: motor currents applied (after clipping to `[0, current_limit]`).
    - `tensions` (T, 4) N: tendon tensions.
    - `status`: a [`RESULTS`][] item: `successful`, `diverged` (beyond `DIVERGED_ANGLE_RAD`) or
      `nonfinite`.
    """

    time: Float[Array, " T"]
    reference: Float[Array, "T 2"]
    reference_deflection: Float[Array, "T 2"]
    reference_model: Float[Array, "T 2"]
    angles: Float[Array, "T 2"]
    tip_deflection: Float[Array, "T 2"]
    measurement: Float[Array, "T 2"]
    plane_current: Float[Array, "T 2"]
    currents: Float[Array, "T 4"]
    tensions: Float[Array, "T 4"]
    status: RESULTS

    def member(self, i: int) -> SimulationResult:
        """Member `i` of a batched result, as NumPy-backed arrays."""
        return jax.tree.map(lambda x: np.asarray(x)[i], self)


def reference_deflection(params: WristParams, angles: Float[ArrayLike, "2"]) -> Float[Array, "2"]:
    """Reference tip deflection (m, (2,)) for target bending angles (rad, (2,)): disc 5's
    deflection in the static equilibrium of the plant with `params` under
    `currents_for(params, angles)` (inverse statics, gravity compensated)."""
    plant = build_plant(params)
    return plant.observe(
        plant.static_state(currents_for(params, jnp.asarray(angles)))
    ).tip_deflection


def _reference_model_matrices(omega, zeta, dt):
    # exact zero-order-hold discretisation of (y, y') with input w^2 r
    a = jnp.array([[0.0, 1.0, 0.0], [-(omega**2), -2 * zeta * omega, omega**2], [0.0, 0.0, 0.0]])
    f = _expm((a * dt)[None])[0]
    return f[:2, :2], f[:2, 2]


def _reference_model_run(scenario, signal, y0, dt):
    """The scenario's reference model (`prefilter_omega`, `prefilter_zeta`) run on `signal`
    (T, 2) from `y0` (2,) at rest: its value, rate and acceleration at the ticks, each (T, 2)."""
    phi, gam = _reference_model_matrices(scenario.prefilter_omega, scenario.prefilter_zeta, dt)

    def ref_model(x, rk):  # x: (2 states, 2 planes)
        acc = (
            scenario.prefilter_omega**2 * (rk - x[0])
            - 2 * scenario.prefilter_zeta * scenario.prefilter_omega * x[1]
        )
        out = (x[0], x[1], acc)
        return phi @ x + gam[:, None] * rk[None, :], out

    return jax.lax.scan(ref_model, jnp.stack([y0, jnp.zeros_like(y0)]), signal)[1]


def _output_map(plant: WristPlant) -> tuple[Float[Array, "11 10"], Float[Array, "5 5"]]:
    """The linear part of the plant's output map, as its two blocks: `bend` (11, 10), shared by
    both planes' 10 bending modes, rows 0-4 the chord rotations `(w_i - w_{i-1}) / l_i`, rows
    5-9 the relative disc rotations `theta_i - theta_{i-1}`, row 10 disc 5's rotation
    `theta_5`; `axial` (5, 5), the axial strains `(u_i - u_{i-1}) / l_i` from the 5 axial modes.
    The dense (27, 25) map of all 25 modal coordinates is zero outside these blocks, so
    `_outputs` does 245 products a tick instead of 675 (`benchmarks/README.md`). One small
    product per tick instead of the nodal transform, the differences and the disc orientations
    of `WristPlant.observe` (see `_tip_from_outputs`)."""
    phi = plant.bend.shapes  # (10 nodal, 10 modes): rows w1, theta1, ..., w5, theta5
    length = jnp.asarray(plant.params.disc_spacing)[:, None]

    def diff(rows):  # node i minus node i-1 (node 0, the platform, is fixed)
        return rows - jnp.concatenate([jnp.zeros_like(rows[:1]), rows[:-1]])

    bend = jnp.concatenate([diff(phi[0::2]) / length, diff(phi[1::2]), phi[-1][None, :]])
    return bend, diff(plant.axial.shapes) / length


def _outputs(out_map, q: Float[Array, "25"]) -> tuple[Float[Array, "2 11"], Float[Array, "5"]]:
    """`_output_map`'s outputs of the modal coordinates `q`: per plane (2, 11) and axial (5,).
    Broadcast-multiply-reduce, not dots: under `vmap` every member has its own map (see
    `_fast_step`)."""
    bend, axial = out_map
    yb = jnp.sum(bend[None, :, :] * q[: 2 * N_BEND].reshape(2, 1, N_BEND), axis=2)
    return yb, jnp.sum(axial * q[2 * N_BEND :][None, :], axis=1)


# pi/2 in two parts for the range reduction of `_sin` (fdlibm's pio2_1, pio2_1t): the first
# has 33 significant bits, so k * _PIO2_HI is exact for |k| < 2^20
_PIO2_HI = 1.57079632673412561417e00
_PIO2_LO = 6.07710050650619224932e-11
# Taylor coefficients (-1)^j / (2j+1)!, j = 1..8, and (-1)^j / (2j)!, j = 1..9: on
# |r| <= pi/4 the first term left out is below 1e-19
_SIN_COEFFS = tuple((-1) ** j / math.factorial(2 * j + 1) for j in range(1, 9))
_COS_COEFFS = tuple((-1) ** j / math.factorial(2 * j) for j in range(1, 10))


def _horner(coeffs, x2):
    acc = coeffs[-1]
    for c in coeffs[-2::-1]:
        acc = c + x2 * acc
    return acc


def _sin(x: Float[Array, "*n"]) -> Float[Array, "*n"]:
    """`sin(x)` from elementwise arithmetic only: reduction by the nearest multiple `k` of pi/2,
    then the sine or cosine series of the remainder by `k mod 4`. XLA:CPU evaluates float64
    `jnp.sin` one element at a time (9 ns an element here, against 1-2 ns for arithmetic that
    vectorises); this is within 2 ulp of it for |x| < 1e5, or 1e-21 absolute next to its zeros
    (tests/test_simulate_fast.py)."""
    k = jnp.round(x * (2.0 / math.pi))
    r = (x - k * _PIO2_HI) - k * _PIO2_LO
    r2 = r * r
    sin_r = r + r * r2 * _horner(_SIN_COEFFS, r2)
    cos_r = 1.0 + r2 * _horner(_COS_COEFFS, r2)
    quadrant = jnp.mod(k, 4.0)
    value = jnp.where((quadrant == 0.0) | (quadrant == 2.0), sin_r, cos_r)
    return jnp.where(quadrant >= 2.0, -value, value)


def _fast_sinc(x: Float[Array, "*n"]) -> Float[Array, "*n"]:
    """`softwrist._plant._sinc` (`sin(x)/x`, its series below 1e-6) with `_sin`."""
    small = jnp.abs(x) < 1e-6
    safe = jnp.where(small, 1.0, x)
    return jnp.where(small, 1.0 - x**2 / 6.0, _sin(safe) / safe)


def _tip_from_outputs(y, length: Float[Array, "5"]) -> Float[Array, "2"]:
    """Tip deflection (m, (2,)) from `_outputs(out_map, q)`: the constant-curvature chain of
    `WristPlant.disc_poses` with each chord direction `R(psi) e1 = (cos|c|, sinc|c| c_0,
    sinc|c| c_1)` written out for its chord rotation `c`. Equal to
    `plant.observe(state).tip_deflection` to rounding (tests/test_simulate_fast.py)."""
    yb, ya = y
    c, dtheta = yb[:, :5], yb[:, 5:10]
    stretch = 1.0 + ya
    bend = jnp.sqrt(jnp.sum(dtheta**2, axis=0) + 1e-30)  # as disc_poses (finite gradient at 0)
    c_sq = jnp.sum(c**2, axis=0)
    small = c_sq < 1e-12
    c_abs = jnp.sqrt(jnp.where(small, 1.0, c_sq))
    sinc_c = jnp.where(small, 1.0 - c_sq / 6.0, _sin(c_abs) / c_abs)
    chord = length * stretch * _fast_sinc(0.5 * bend) * sinc_c
    return jnp.sum(chord[None, :] * c, axis=1)


def _motor_currents(u: Float[Array, "2"]) -> Float[Array, "4"]:
    """`plane_to_motor(u)` written elementwise (motors 1, 2, 4, 5: radial pulls 1+2, ulnar 4+5,
    extension 1+4, flexion 2+5), so the tick needs no matrix product for it."""
    pos, neg = jnp.maximum(u, 0.0), jnp.maximum(-u, 0.0)
    return jnp.stack([pos[0] + pos[1], pos[0] + neg[1], neg[0] + pos[1], neg[0] + neg[1]])


def _fast_step(plant: WristPlant, gains: Float[Array, "25 8"], state, t_cmd, wrench, disc=None):
    """`plant.step(state, currents, wrench=wrench)` with `t_cmd = tension_from_current(params,
    currents)` given: the held force `gains @ (t_cmd, wrench)` and the decaying tendon force
    `gains[:, :4] @ (tension - t_cmd)`; the same update otherwise (tests/test_simulate_fast.py).
    `disc`: another per-mode discretisation in the plant's modal coordinates (the drift's),
    default the plant's own."""
    # broadcast-multiply-reduce, not dots: under vmap every member has its own gains, and a
    # batched tiny dot is a loop of GEMVs on CPU while this fuses and vectorises over members
    u_const = jnp.sum(gains * jnp.concatenate([t_cmd, wrench])[None, :], axis=1) + plant.gravity
    u_exp = jnp.sum(gains[:, :4] * (state.tension - t_cmd)[None, :], axis=1)
    disc = plant.disc if disc is None else disc
    e, gc, ge = disc.e, disc.g_const, disc.g_exp
    q, v = state.q, state.v
    q_new = e[:, 0, 0] * q + e[:, 0, 1] * v + gc[:, 0] * u_const + ge[:, 0] * u_exp
    v_new = e[:, 1, 0] * q + e[:, 1, 1] * v + gc[:, 1] * u_const + ge[:, 1] * u_exp
    tension = t_cmd + (state.tension - t_cmd) * plant.lag
    return type(state)(q=q_new, v=v_new, tension=tension, time=state.time + plant.dt)


@final
class _EpisodePlants(eqx.Module):
    """What an episode needs of its two wrists, built before the loop's program (see
    `_episode_plants`): the simulated `plant` (the scenario's springs and payload, at the plant
    step), the `nominal` plant whose statics give the reference deflection (at the tick), the
    nominal statics' compliance and gravity rotation (`static_compliance`: `currents_for` of
    the nominal wrist without rebuilding it) and the currents that hold the simulated wrist
    straight (`currents_for(plant params, 0)`)."""

    plant: WristPlant
    nominal: WristPlant
    nominal_compliance: Array
    nominal_theta_g: Array
    held_straight: Array


def _episode_plants(
    params, stiffness_scale, payload, nominal_params, dt, substeps
) -> _EpisodePlants:
    """The plants of one episode. Built in a program of their own (`_plants_jit`) when
    `simulate` is called from Python: it is the same program for every controller and every
    episode length, so it compiles once a session, and the episode's program (one per
    controller) no longer carries two plant constructions (~2 s of compile each time)."""
    nominal = params if nominal_params is None else nominal_params
    plant_params = params.replace(
        spring_stiffness=params.spring_stiffness * stiffness_scale,
        hand_mass=params.hand_mass + payload,
    )
    compliance, theta_g = static_compliance(nominal)
    return _EpisodePlants(
        plant=WristPlant(plant_params, dt=dt / substeps),
        nominal=WristPlant(nominal, dt=dt),
        nominal_compliance=compliance,
        nominal_theta_g=theta_g,
        held_straight=currents_for(plant_params, jnp.zeros(2)),
    )


def _simulate(
    plants: _EpisodePlants,
    controller: AbstractController,
    scenario: Scenario,
    substeps: int,
) -> SimulationResult:
    dt = controller.dt
    plant, nominal_plant = plants.plant, plants.nominal
    plant_params, nominal = plant.params, nominal_plant.params
    n = scenario.reference.shape[0]
    r_ang = scenario.reference
    # reference_deflection per tick, with the cheap tip map (the disc orientations are not needed)
    nominal_map, nominal_length = _output_map(nominal_plant), jnp.asarray(nominal.disc_spacing)

    def nominal_currents(a):  # = currents_for(nominal, a), from the compliance built before
        moments = (rotations_from_angles(a) - plants.nominal_theta_g) / plants.nominal_compliance
        return motor_from_plane_moment(nominal, moments)

    def nominal_deflection(a):  # = reference_deflection(nominal, a), with the cheap tip map
        return _tip_from_outputs(
            _outputs(nominal_map, nominal_plant.static_state(nominal_currents(a)).q),
            nominal_length,
        )

    r = jax.vmap(nominal_deflection)(r_ang)  # (T, 2) m
    tau = scenario.orientation_tau

    # The wrist starts at rest and straight, the tendons at the tensions that hold it there
    # against gravity (slack without gravity), and the controller holds it straight for
    # `scenario.hold` s before t = 0 (the pre-roll, not recorded): a rig is held before a step,
    # not dropped with slack tendons, and the controllers' integrators take up the load there.
    n_pre = round(scenario.hold / dt)
    s0 = plant.static_state(plants.held_straight)
    r_straight = nominal_deflection(jnp.zeros(2, dtype=r_ang.dtype))
    y0 = plant.observe(s0).tip_deflection if n_pre == 0 else r_straight

    # reference model, run ahead of the loop (it does not depend on the plant)
    ym, ym_rate, ym_acc = _reference_model_run(scenario, r, y0, dt)
    r_prev = jnp.concatenate([r[:1], r[:-1]])
    r_rate = (r - r_prev) / dt
    r_acc = (r_rate - jnp.concatenate([r_rate[:1], r_rate[:-1]])) / dt
    use = scenario.prefilter > 0
    obs_ref = jnp.where(use, ym, r)
    obs_rate = jnp.where(use, ym_rate, r_rate)
    obs_acc = jnp.where(use, ym_acc, r_acc)
    noise = scenario.noise_std * jax.random.normal(scenario.key, (n, 2), dtype=r.dtype)
    # the marker's orientation noise, the deflection noise over the wrist's length (as
    # softwrist.identify's measured logs)
    wrist_length = jnp.sum(nominal_length)

    slots = scenario.delay + 1
    limit = plant_params.current_limit

    out_map, length = _output_map(plant), jnp.asarray(plant_params.disc_spacing)
    gains = jnp.concatenate([plant.tension_gain, plant.wrench_gain], axis=1)  # (25, 8)
    drift_discs = None
    if scenario.drift > 0:
        # the drift's discretisations (module docstring): row 0 the plant's own (pre-roll), row
        # 1 + j segment j at the stiffness factor of its midpoint
        n_seg = min(DRIFT_SEGMENTS, n)
        seg_len = -(-n // n_seg)
        mid = (jnp.arange(n_seg, dtype=plant.omega.dtype) + 0.5) * (seg_len / n)
        factor = 1.0 - scenario.drift * jnp.minimum(mid, 1.0)
        lam = plant.omega**2
        alpha, beta = plant_params.damping_alpha, plant_params.damping_beta
        drift_discs = jax.vmap(
            lambda f: _discretise(
                plant.omega * jnp.sqrt(f), alpha + beta * f * lam,
                plant_params.motor_time_constant, plant.dt,
            )
        )(factor)  # fmt: skip
        drift_discs = jax.tree.map(
            lambda a, b: jnp.concatenate([a[None], b]), plant.disc, drift_discs
        )

    def disc_at(k):  # the tick's discretisation: None = the plant's own
        if drift_discs is None:
            return None
        row = jnp.where(k < n_pre, 0, 1 + jnp.clip((k - n_pre) // seg_len, 0, n_seg - 1))
        return jax.tree.map(lambda a: a[row], drift_discs)

    blend = 1.0 - math.exp(-dt / tau) if tau > 0 else 0.0

    def tick(carry, inputs):
        state, cstate, buf, k, z, watch = carry
        ref, rate, acc, ang, wrench, nz, r_raw, jac = inputs
        # the tick's only output products: the block map gives the tip deflection (the
        # controller's measurement) and disc 5's rotations (recorded; angles after the loop)
        y = _outputs(out_map, state.q)
        tip = _tip_from_outputs(y, length)
        rot = y[0][:, 10]
        # and the marker's orientation, with its own noise, through the same delay
        sample = jnp.concatenate([tip + nz[:2], angles_from_rotations(rot) + nz[2:]])
        if slots == 1:
            seen = sample
        else:
            buf = buf.at[k % slots].set(sample)
            seen = buf[(k + 1) % slots]  # the sample of tick k - delay
        measured = seen[:2]
        if tau > 0:
            # what the nominal statics get wrong here: the deflection seen against the one the
            # nominal model gives the orientation seen (to first order about the target);
            # low-passed (z[0]) and taken off, so the loop regulates the orientation at low
            # frequency; near the target the trim z[1] integrates what the low-pass lags
            # behind the mismatch, and a share of the orientation error, and is added back
            off = seen[2:] - ang
            err = jac @ off
            mismatch = measured - r_raw - err
            low = z[0] + blend * (mismatch - z[0])
            near = jnp.max(jnp.abs(off)) < ORIENTATION_TRIM_BAND
            # the time the target has stood; past the window the orientation error is all
            # integrated (what is left then is the loop's lag behind a slow change)
            stood = jnp.where(jnp.any(ang != watch[0]), 0.0, watch[1] + dt)
            watch = (ang, stood)
            share = jnp.where(stood >= ORIENTATION_TRIM_WINDOW, 1.0, ORIENTATION_TRIM_SHARE)
            lag = (1.0 - share) * (low - mismatch - z[1]) + share * err
            trim = z[1] + jnp.where(near, ORIENTATION_TRIM_GAIN * blend, 0.0) * lag
            z = jnp.stack([low, trim])
            measured = measured - z[0] + z[1]
        obs = Observation(
            reference=ref,
            reference_rate=rate,
            reference_accel=acc,
            reference_angle=ang,
            measurement=measured,
            raw_measurement=seen[:2] if tau > 0 else None,  # None: not corrected
            orientation=seen[2:],
        )
        u, cstate = controller.step(cstate, obs)
        currents = _motor_currents(u)
        t_cmd = tension_from_current(plant_params, currents)
        # one record vector per tick (one dynamic-update-slice), split after the loop
        record = jnp.concatenate(
            [rot, tip, measured, u, jnp.clip(currents, 0.0, limit), state.tension]
        )

        disc = disc_at(k)

        def sub(_, s):
            return _fast_step(plant, gains, s, t_cmd, wrench, disc)

        state = jax.lax.fori_loop(0, substeps, sub, state) if substeps > 1 else sub(0, state)
        return (state, cstate, buf, k + 1, z, watch), record

    start = plant.observe(s0)
    y_start = start.tip_deflection

    def angle_noise(fold: int, m: int):
        return (
            scenario.noise_std
            / wrist_length
            * jax.random.normal(jax.random.fold_in(scenario.key, fold), (m, 2), dtype=r.dtype)
        )

    noise = jnp.concatenate([noise, angle_noise(2, n)], 1)
    if tau > 0:
        # the sensitivity of the nominal deflection to the orientation at each tick's target
        jac = jax.vmap(jax.jacfwd(nominal_deflection))(r_ang)  # (T, 2, 2) m/rad
        r_raw = r
    else:  # unused placeholders (no work, no arrays of the episode's length kept)
        jac = r_raw = jnp.zeros((n, 0), dtype=r.dtype)
    xs = (obs_ref, obs_rate, obs_acc, r_ang, scenario.wrench, noise, r_raw, jac)
    width = noise.shape[1]
    if n_pre:
        noise_pre = scenario.noise_std * jax.random.normal(
            jax.random.fold_in(scenario.key, 1), (n_pre, 2), dtype=r.dtype
        )
        zeros = jnp.zeros((n_pre, 2), dtype=r.dtype)
        straight = jnp.broadcast_to(r_straight, (n_pre, 2))
        noise_pre = jnp.concatenate([noise_pre, angle_noise(3, n_pre)], 1)
        if tau > 0:  # the straight pose's deflection and sensitivity
            jac_straight = jax.jacfwd(nominal_deflection)(jnp.zeros(2, r.dtype))
            pre_corr = (straight, jnp.broadcast_to(jac_straight, (n_pre, 2, 2)))
        else:
            pre_corr = (jnp.zeros((n_pre, 0), dtype=r.dtype),) * 2
        pre = (straight, zeros, zeros, zeros, jnp.zeros((n_pre, 4), dtype=r.dtype), noise_pre,
               *pre_corr)  # fmt: skip
        xs = jax.tree.map(lambda a, b: jnp.concatenate([a, b]), pre, xs)
    first = jnp.concatenate([y_start, start.angles])
    buf0 = jnp.broadcast_to(first + xs[5][0], (slots, width))
    if tau > 0:  # the correction starts where it would have settled at the initial rest
        z0 = y_start - xs[6][0] - xs[7][0] @ (start.angles - xs[3][0])
        z0 = jnp.stack([z0, jnp.zeros_like(z0)])
    else:
        z0 = jnp.zeros((2, 2), dtype=r.dtype)
    watch0 = (xs[3][0], jnp.zeros((), dtype=r.dtype))  # the target, and the time it has stood
    carry0 = (s0, controller.init(), buf0, jnp.zeros((), dtype=jnp.int32), z0, watch0)
    _, rec = jax.lax.scan(tick, carry0, xs, unroll=_UNROLL)
    rec = rec[n_pre:]
    rot, tip, meas, u, currents, tensions = (
        rec[:, i:j] for i, j in ((0, 2), (2, 4), (4, 6), (6, 8), (8, 12), (12, 16))
    )
    angles = jax.vmap(angles_from_rotations)(rot)
    finite = (
        jnp.all(jnp.isfinite(angles)) & jnp.all(jnp.isfinite(tip)) & jnp.all(jnp.isfinite(currents))
    )
    bent = jnp.max(jnp.abs(jnp.where(jnp.isfinite(angles), angles, 0.0))) > DIVERGED_ANGLE_RAD
    status = RESULTS.where(
        finite, RESULTS.where(bent, RESULTS.diverged, RESULTS.successful), RESULTS.nonfinite
    )
    return SimulationResult(
        time=dt * jnp.arange(n, dtype=r.dtype),
        reference=r_ang,
        reference_deflection=r,
        reference_model=ym,
        angles=angles,
        tip_deflection=tip,
        measurement=meas,
        plane_current=u,
        currents=currents,
        tensions=tensions,
        status=status,
    )


def _raise_on_failure(result: SimulationResult) -> None:
    if isinstance(result.status._value, jax.core.Tracer):
        return  # called inside someone's jit: the status is a value there, read it yourself
    names = status_names(result.status)
    names = [names] if isinstance(names, str) else names
    bad = [(i, n) for i, n in enumerate(names) if n != "successful"]
    if bad:
        i, name = bad[0]
        where = f"member {i} " if len(names) > 1 else ""
        raise SimulationFailed(
            f"{len(bad)} of {len(names)} episode(s) did not succeed; {where}{name}: "
            f"{RESULTS._index_to_message[list(RESULTS._name_to_item).index(name)]} "
            "(pass throw=False to get the status per episode instead)"
        )


def _check_args(params, controller, scenario, substeps):
    if not isinstance(params, WristParams):
        raise ValueError(f"params must be a WristParams, got {type(params).__name__}")
    if not isinstance(controller, AbstractController):
        raise ValueError(
            f"controller must be an AbstractController, got {type(controller).__name__}"
        )
    if not isinstance(scenario, Scenario):
        raise ValueError(
            f"scenario must be a Scenario (see make_scenario), got {type(scenario).__name__}"
        )
    if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
        raise ValueError(f"substeps must be an int >= 1, got {substeps!r}")


def _one(params, controller, scenario, substeps, nominal_params):
    """One episode in one program (the path inside someone else's trace)."""
    plants = _episode_plants(params, scenario.stiffness_scale, scenario.payload, nominal_params,
                             controller.dt, substeps)  # fmt: skip
    return _simulate(plants, controller, scenario, substeps)


def _many(params, controller, scenarios, substeps, nominal_params):
    return jax.vmap(lambda s: _one(params, controller, s, substeps, nominal_params))(scenarios)


def _one_built(plants, controller, scenario, substeps):
    return _simulate(plants, controller, scenario, substeps)


def _many_built(plants, controller, scenarios, substeps):
    return jax.vmap(lambda p, s: _simulate(p, controller, s, substeps))(plants, scenarios)


#: Batches of up to this many plants are built at once (`vmap`; `compare`'s are 3-14), wider ones
#: one member at a time (`lax.map`; `softwrist sweep`'s chunks, wide `simulate_many` batches).
#: jaxlib's batched symmetric eigendecomposition and Cholesky kernels split a batch over the CPU
#: thread pool and block a pool thread until it is done; two of them at once (the program runs
#: independent kernels concurrently) held both threads of this 2-core host and deadlocked, at
#: 1024 members on one device and 128 on two (2026-12-24, jaxlib 0.10.2). One member at a time
#: has no batch to split.
_BATCHED_PLANTS_UP_TO = 16


def _plants_many(params, stiffness_scale, payload, nominal_params, dt, substeps):
    def one(k, m):
        return _episode_plants(params, k, m, nominal_params, dt, substeps)

    if jnp.shape(stiffness_scale)[0] <= _BATCHED_PLANTS_UP_TO:
        return jax.vmap(one)(stiffness_scale, payload)
    return jax.lax.map(lambda a: one(*a), (stiffness_scale, payload))


# JAX accepts compiler options on top-level jits only: the optioned entry points serve calls
# from Python (the plants built in a program of their own first, `_episode_plants`), the plain
# ones calls from inside another jit/grad/vmap (which take the outer jit's options, and build
# the plants inline).
_simulate_jit = eqx.filter_jit(_one_built, compiler_options=COMPILER_OPTIONS)
_simulate_many_jit = eqx.filter_jit(_many_built, compiler_options=COMPILER_OPTIONS)
_plants_jit = eqx.filter_jit(_episode_plants)
_plants_many_jit = eqx.filter_jit(_plants_many)
_simulate_jit_nested = eqx.filter_jit(_one)
_simulate_many_jit_nested = eqx.filter_jit(_many)


def _dispatch(many, params, controller, scenario, substeps, nominal_params):
    args = (params, controller, scenario, substeps, nominal_params)
    nested = _simulate_many_jit_nested if many else _simulate_jit_nested
    if any(isinstance(x, jax.core.Tracer) for x in jax.tree.leaves(args)):
        return nested(*args)
    build, top = (_plants_many_jit, _simulate_many_jit) if many else (_plants_jit, _simulate_jit)
    plants = build(params, scenario.stiffness_scale, scenario.payload, nominal_params,
                   controller.dt, substeps)  # fmt: skip
    if any(isinstance(x, jax.core.Tracer) for x in jax.tree.leaves(plants)):
        return nested(*args)  # inside a trace with only closed-over (concrete) arguments
    try:
        return top(plants, controller, scenario, substeps)
    except ValueError as e:
        if "compiler_options" not in str(e):
            raise
        return nested(*args)


def simulate(
    params: WristParams,
    controller: AbstractController,
    scenario: Scenario,
    *,
    substeps: int = 1,
    nominal_params: WristParams | None = None,
    throw: bool = True,
) -> SimulationResult:
    """Run one closed-loop episode (one `lax.scan`, jitted; see the module docstring).

    **Arguments:**

    - `params`: the wrist's [`softwrist.WristParams`][]; the scenario's stiffness scale and
      payload are applied on top of them for the simulated plant.
    - `controller`: any [`softwrist.controllers.AbstractController`][]; its `dt` is the control
      period (s).
    - `scenario`: a [`Scenario`][] sampled at `controller.dt`.
    - `substeps`: plant steps per controller tick (static int, default 1).
    - `nominal_params`: the parameters whose static map gives the reference deflection (default
      `params` without the scenario's perturbations, i.e. the nominal plant).
    - `throw`: raise [`SimulationFailed`][] if the episode diverged or went non-finite (default);
      with `False` the result carries its `status` instead.

    **Returns:** a [`SimulationResult`][] of `T` ticks. For a batch of scenarios (equal `T` and
    `delay`) use [`simulate_many`][] or `jax.vmap` over `scenario` yourself.
    """
    _check_args(params, controller, scenario, substeps)
    result = _dispatch(False, params, controller, scenario, substeps, nominal_params)
    if throw:
        _raise_on_failure(result)
    return result


def simulate_many(
    params: WristParams,
    controller: AbstractController,
    scenarios: Scenario,
    *,
    substeps: int = 1,
    nominal_params: WristParams | None = None,
    throw: bool = False,
) -> SimulationResult:
    """[`simulate`][] vmapped over a batch of scenarios (leaves with a leading batch axis, e.g.
    `jax.tree.map(lambda *x: jnp.stack(x), s1, s2)`), one compilation for the batch.
    Failures are values: each member's `status` says how it ended (`throw=True` raises if any
    member failed). **Returns:** a [`SimulationResult`][] whose leaves have a leading batch axis.

    Batches of more than 16 build their plants one member at a time before the episodes: with
    jaxlib 0.10.2 the batched build can deadlock on the CPU thread pool (`docs/sweeps.md`)."""
    _check_args(params, controller, scenarios, substeps)
    result = _dispatch(True, params, controller, scenarios, substeps, nominal_params)
    if throw:
        _raise_on_failure(result)
    return result


def stack_scenarios(scenarios: list[Scenario]) -> Scenario:
    """Stack scenarios of equal length and delay into one batched [`Scenario`][]."""
    if not scenarios:
        raise ValueError("scenarios must be a non-empty list")
    delays = {s.delay for s in scenarios}
    shapes = {s.reference.shape for s in scenarios}
    holds = {s.hold for s in scenarios}
    drifts = {s.drift for s in scenarios}
    taus = {s.orientation_tau for s in scenarios}
    if any(len(v) != 1 for v in (delays, shapes, holds, drifts, taus)):
        raise ValueError(
            f"scenarios must share delay, hold, drift, orientation_tau and length; got delays "
            f"{delays}, holds {holds}, drifts {drifts}, orientation_tau {taus}, shapes {shapes}"
        )
    return jax.tree.map(lambda *x: jnp.stack(x), *scenarios)


def simulate_open_loop(
    params: WristParams,
    direction: str,
    current: float,
    duration: float,
    *,
    dt: float = 1e-3,
) -> dict[str, np.ndarray]:
    """Open loop: hold `current` (A) on each motor of `direction`'s tendon pair for `duration`
    (s), from rest, with the plant's exact step of `dt` (s).

    **Returns** a dict of NumPy arrays sampled *after* each step (`time` (T,) = `dt, 2 dt, ...`
    s): `reference` (T, 2) rad (zeros), `angles` (T, 2) rad, `tip_deflection` (T, 2) m,
    `currents` (T, 4) A, `tensions` (T, 4) N.
    """
    plane, sign = direction_plane(direction)
    if not (isinstance(current, (int, float)) and math.isfinite(current)):
        raise ValueError(f"current must be a finite number of amperes, got {current!r}")
    n = _n_ticks(duration, dt)
    command = jnp.zeros(2).at[plane].set(sign * current)
    currents = jnp.broadcast_to(plane_to_motor(command), (n, 4))
    out = _open_loop_jit(params, currents, dt)
    return dict(
        time=np.arange(1, n + 1) * dt,
        reference=np.zeros((n, 2)),
        angles=np.asarray(out.angles),
        tip_deflection=np.asarray(out.tip_deflection),
        currents=np.asarray(currents),
        tensions=np.asarray(out.tension),
    )


@eqx.filter_jit
def _open_loop_jit(params, currents, dt):
    plant = WristPlant(params, dt=dt)
    states = plant.rollout(plant.init(), currents)
    return jax.vmap(plant.observe)(states)
