"""The PID dataset: closed-loop (error features -> current) pairs for the neuro-controller.

The paper (section 5.1) trains its network on "error-current data pairs obtained from the PID
controller scheme". We log them from closed-loop runs of the default [`softwrist.controllers.PID`][]
on the simulated wrist ([`softwrist._simulate.simulate_many`][]), over a random distribution of
episodes drawn from one `numpy.random.default_rng(seed)` (so a seed fixes the data set):

- **direction**: the four of `DIRECTIONS` in turn (radial, ulnar, extension, flexion), so every
  direction has the same number of episodes;
- **reference**: a step (the Table 2 test), a minimum-jerk there-and-back motion (the paper's
  "-2" motions) or a smooth sinusoid (`0.2-1 Hz`), with probabilities 1/2, 1/4, 1/4;
- **amplitude**: uniform in `[amplitude_min, amplitude_max]` = `[5, 45]` deg (45 deg: the
  largest motion the issue asks for);
- **springs**: every spring's stiffness scaled by one factor uniform in `1 +- stiffness_spread`
  (default +-30 %, the range of the e2e training and of the `-30 %` comparison scenario);
- **payload**: uniform in `[0, payload_max]` kg added to the hand (default 0.2 kg, a light object);
- **disturbance**: with probability `disturbance_prob` (default 1/4) the force pulse of
  `pulse_wrench` (2 N, 0.3 s, against the motion) at a random time in `[0.5, duration - 0.5]` s.

**Features.** For each tick the PID's own filter signals of the plane of motion are logged (the
other plane holds zero error): the error `e = y_d - y_o` (m), its clamped integral `I` (m s) and
filtered derivative `D` (m/s), recomputed with the controllers' shared
`softwrist.controllers.base.error_filter_update` (the same `tau_d`, `i_max` as the PID), and the
PID's signed plane current `u` (A, saturated at +-`current_limit`). `x` always holds all three
columns; `dataset.inputs("error")` selects the paper-faithful error alone, `inputs("pid")` the
improved set (error, integral, derivative) — with it the current is a function of the input (the
PID law plus saturation), with the error alone it is not (same error, different currents).
Every `stride`-th tick is kept (default every 10 ms: neighbouring 1 ms samples are nearly equal
and only slow the least-squares fit), from a random offset per episode.

**Files** ([`save_dataset`][] / [`load_dataset`][]): `<stem>.npz` (arrays `x` (N, 3), `y` (N,),
`episode` (N,), no pickle) and `<stem>.json` (the generation settings, the per-episode draws, the
PID gains, column names and units, statistics); both written atomically.
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
import os
from typing import Any, final

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._atomic import atomic_open
from .._conventions import OPPOSITE_DIRECTIONS as OPPOSITE
from .._params import WristParams
from .._simulate import (
    DIRECTIONS,
    make_scenario,
    motion_reference,
    pulse_wrench,
    simulate_many,
    sinusoid_reference,
    stack_scenarios,
    step_reference,
)
from ..controllers import PID, PointOutput
from ..controllers.base import error_filter_init, error_filter_update

__all__ = ["PIDDataset", "load_dataset", "make_pid_dataset", "save_dataset"]

DATASET_FORMAT = "softwrist-pid-dataset"
DATASET_VERSION = 1
COLUMNS = ("error_m", "integral_m_s", "derivative_m_per_s")
FEATURE_COLUMNS = {"error": (0,), "pid": (0, 1, 2)}


@final
@dataclasses.dataclass(frozen=True)
class PIDDataset:
    """Logged PID pairs (module docstring).

    - `x` (N, 3): error (m), integral (m s), derivative (m/s) of the plane of motion.
    - `y` (N,): the PID's signed plane current (A).
    - `episode` (N,): index of the episode each sample comes from.
    - `meta`: JSON-able dict of the generation settings and per-episode draws.
    """

    x: np.ndarray
    y: np.ndarray
    episode: np.ndarray
    meta: dict

    def inputs(self, features: str = "pid") -> np.ndarray:
        """The network inputs (physical units) of a feature set, shape (N, 1) or (N, 3)."""
        if features not in FEATURE_COLUMNS:
            raise ValueError(f"features must be one of {sorted(FEATURE_COLUMNS)}, got {features!r}")
        return self.x[:, list(FEATURE_COLUMNS[features])]

    @property
    def n_samples(self) -> int:
        return int(self.y.shape[0])


def _check_int(name: str, v, lo: int) -> int:
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
        raise ValueError(f"{name} must be an int >= {lo}, got {v!r}")
    return int(v)


def _check_float(name: str, v, lo: float, hi: float = math.inf) -> float:
    if (
        isinstance(v, bool)
        or not isinstance(v, (int, float))
        or not math.isfinite(v)
        or not lo <= v <= hi
    ):
        raise ValueError(f"{name} must be a number in [{lo}, {hi}], got {v!r}")
    return float(v)


@eqx.filter_jit
def _filter_signals(errors, dt, tau_d, i_max):
    # errors (B, T) -> integral, derivative (B, T): the PID's own filter, run on plane 0 of a
    # state whose plane 1 stays at zero
    def one(e):
        def tick(s, ek):
            s = error_filter_update(s, jnp.stack([ek, jnp.zeros_like(ek)]), dt, tau_d, i_max)
            return s, (s.integral[0], s.derivative[0])

        return jax.lax.scan(tick, error_filter_init(), e)[1]

    return jax.vmap(one)(errors)


def make_pid_dataset(
    *,
    seed: int = 0,
    n_episodes: int = 48,
    duration: float = 3.0,
    dt: float = 1e-3,
    stride: int = 10,
    amplitude_min: float = 5.0,
    amplitude_max: float = 45.0,
    stiffness_spread: float = 0.3,
    payload_max: float = 0.2,
    disturbance_prob: float = 0.25,
    params: WristParams | None = None,
    pid: PID | None = None,
    offset: float = 0.0,
) -> PIDDataset:
    """Run the PID over `n_episodes` random episodes (module docstring) and log the pairs.

    **Arguments:** `seed` (the one source of randomness), `n_episodes` (int >= 1), `duration`
    (s per episode, >= 1.5), `dt` (controller period, s), `stride` (keep every `stride`-th tick),
    `amplitude_min`/`amplitude_max` (deg), `stiffness_spread` (fraction, in [0, 0.9)),
    `payload_max` (kg), `disturbance_prob` (in [0, 1]), `params` (nominal wrist, default
    `WristParams()`), `pid` (the PID that makes the data, with `pid.dt == dt`; default
    `PID(params, dt=dt)`, the pole-placement design of the paper's structure; the rig-rate
    networks use the rig loop's design on a point of the hand), `offset` (m, >= 0: 0 logs
    disc 5's deflection error; > 0 runs `PointOutput(pid, offset)` and logs the error of the
    point `offset` beyond disc 5 on the hand, `(r_5 + offset theta_r) - (y_5 + offset theta)`,
    the error that PID sees; the episodes have no delay or noise, so what it sees is the
    plant's own deflection and angle).

    **Returns:** a [`PIDDataset`][] of `N = n_episodes * ceil((T - start) / stride)` samples,
    `T = duration / dt`, `start` each episode's first kept tick (its draw's `"offset"`). One jitted, vmapped closed-loop batch (about 15 s to compile on a 2-core
    CPU, a fraction of a second per further batch).
    """
    seed = _check_int("seed", seed, -(2**63))
    n_episodes = _check_int("n_episodes", n_episodes, 1)
    stride = _check_int("stride", stride, 1)
    duration = _check_float("duration", duration, 1.5)
    dt = _check_float("dt", dt, 1e-5, 0.05)
    amplitude_max = _check_float("amplitude_max", amplitude_max, 0.0, 60.0)
    amplitude_min = _check_float("amplitude_min", amplitude_min, 0.0, amplitude_max)
    stiffness_spread = _check_float("stiffness_spread", stiffness_spread, 0.0, 0.89)
    payload_max = _check_float("payload_max", payload_max, 0.0, 5.0)
    disturbance_prob = _check_float("disturbance_prob", disturbance_prob, 0.0, 1.0)
    offset = _check_float("offset", offset, 0.0, 0.5)
    params = WristParams() if params is None else params
    if pid is not None and not isinstance(pid, PID):
        raise ValueError(f"pid must be a softwrist.controllers.PID, got {type(pid).__name__}")
    if pid is not None and abs(pid.dt - dt) > 1e-12 * dt:
        raise ValueError(f"pid runs at dt = {pid.dt} s, but the data set is made at dt = {dt} s")
    rng = np.random.default_rng(seed)
    directions = list(DIRECTIONS)
    n = round(duration / dt)
    scenarios, draws = [], []
    for i in range(n_episodes):
        direction = directions[i % 4]
        kind = str(rng.choice(["step", "step", "motion", "sinusoid"]))
        angle = float(rng.uniform(amplitude_min, amplitude_max))
        scale = float(rng.uniform(1.0 - stiffness_spread, 1.0 + stiffness_spread))
        payload = float(rng.uniform(0.0, payload_max))
        push = bool(rng.uniform() < disturbance_prob)
        push_at = float(rng.uniform(0.5, duration - 0.5))
        freq = float(rng.uniform(0.2, 1.0))
        phase = int(rng.integers(0, stride))
        if kind == "step":
            ref = step_reference(direction, angle, duration=duration, dt=dt)
        elif kind == "motion":
            ref = motion_reference(f"{direction.capitalize()}-2", angle, duration=duration, dt=dt)
        else:
            ref = sinusoid_reference(direction, angle, frequency=freq, duration=duration, dt=dt)
        wrench = pulse_wrench(n, dt, direction=OPPOSITE[direction], start=push_at) if push else None
        # no pre-roll: the inputs' integral and derivative are recomputed below from the logged
        # errors starting at zero, which is the PID's own state only if it starts at t = 0 too
        scenarios.append(make_scenario(ref, wrench=wrench, stiffness_scale=scale, payload=payload,
                                       hold=0.0))  # fmt: skip
        draws.append({
            "direction": direction, "reference": kind, "angle_deg": angle, "stiffness_scale": scale,
            "payload_kg": payload, "disturbance_start_s": push_at if push else None,
            "frequency_hz": freq if kind == "sinusoid" else None, "offset": phase,
        })  # fmt: skip
    pid = PID(params, dt=dt) if pid is None else pid
    loop = pid if offset == 0 else PointOutput(pid, offset)
    res = simulate_many(params, loop, stack_scenarios(scenarios))
    planes = np.array([DIRECTIONS[d["direction"]][0] for d in draws])
    rows = np.arange(n_episodes)
    # the error the PID saw (no delay, no noise: the measurement is the deflection, the
    # orientation seen the bending angle, the reference angle the target's)
    seen = res.reference_deflection - res.measurement + offset * (res.reference - res.angles)
    err = np.asarray(seen)[rows, :, planes]  # (B, T) m
    cur = np.asarray(res.plane_current)[rows, :, planes]  # (B, T) A
    integ, deriv = (
        np.asarray(a) for a in _filter_signals(jnp.asarray(err), dt, pid.tau_d, pid.i_max)
    )
    xs, ys, eps = [], [], []
    for b, d in enumerate(draws):
        keep = slice(d["offset"], None, stride)
        xs.append(np.stack([err[b, keep], integ[b, keep], deriv[b, keep]], axis=-1))
        ys.append(cur[b, keep])
        eps.append(np.full(ys[-1].shape[0], b, dtype=np.int32))
    x, y, episode = np.concatenate(xs), np.concatenate(ys), np.concatenate(eps)
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
        raise ValueError("the PID runs produced non-finite values (unstable episode?)")
    limit = float(pid.current_limit)
    meta: dict[str, Any] = {
        "format": DATASET_FORMAT,
        "version": DATASET_VERSION,
        "settings": {
            "seed": seed, "n_episodes": n_episodes, "duration_s": duration, "dt_s": dt,
            "stride": stride, "amplitude_deg": [amplitude_min, amplitude_max],
            "stiffness_spread": stiffness_spread, "payload_max_kg": payload_max,
            "disturbance_prob": disturbance_prob, "offset_m": offset,
        },
        "pid": {"kp": float(pid.kp), "ki": float(pid.ki), "kd": float(pid.kd), "tau_d": float(pid.tau_d),
                "i_max": float(pid.i_max), "current_limit": limit},
        "columns": list(COLUMNS),
        "target": "plane_current_A",
        "episodes": draws,
        "stats": _stats(x, y, limit),
    }  # fmt: skip
    return PIDDataset(x=x, y=y, episode=episode, meta=meta)


def _stats(x: np.ndarray, y: np.ndarray, limit: float) -> dict[str, Any]:
    return {
        "n_samples": int(y.shape[0]),
        "x_min": x.min(0).tolist(), "x_max": x.max(0).tolist(), "x_std": x.std(0).tolist(),
        "y_min": float(y.min()), "y_max": float(y.max()), "y_std": float(y.std()),
        "saturated_fraction": float(np.mean(np.abs(y) >= limit * (1 - 1e-9))),
    }  # fmt: skip


def _atomic_write(path: str, data: bytes) -> None:
    with atomic_open(path, make_parents=True) as fh:
        fh.write(data)


def _stem(path: str | os.PathLike[str]) -> str:
    p = os.fspath(path)
    for ext in (".npz", ".json"):
        if p.endswith(ext):
            return p[: -len(ext)]
    return p


def save_dataset(path: str | os.PathLike[str], dataset: PIDDataset) -> tuple[str, str]:
    """Write `<stem>.npz` and `<stem>.json` (`path` with or without either suffix), each
    atomically. **Returns** the two paths."""
    if not isinstance(dataset, PIDDataset):
        raise ValueError(f"dataset must be a PIDDataset, got {type(dataset).__name__}")
    stem = _stem(path)
    buf = io.BytesIO()
    np.savez(buf, x=dataset.x, y=dataset.y, episode=dataset.episode)
    _atomic_write(stem + ".npz", buf.getvalue())
    _atomic_write(stem + ".json", (json.dumps(dataset.meta, indent=1) + "\n").encode("utf-8"))
    return stem + ".npz", stem + ".json"


def load_dataset(path: str | os.PathLike[str]) -> PIDDataset:
    """Read a data set written by [`save_dataset`][]. **Raises** `ValueError` for a missing
    half, a wrong format or version, or arrays that disagree with the metadata."""
    stem = _stem(path)
    try:
        with open(stem + ".json", encoding="utf-8") as fh:
            meta = json.load(fh)
        with np.load(stem + ".npz", allow_pickle=False) as z:
            x, y, episode = z["x"], z["y"], z["episode"]
    except (OSError, KeyError, json.JSONDecodeError) as err:
        raise ValueError(f"{stem}: not a readable PID data set ({err})") from err
    if not isinstance(meta, dict) or meta.get("format") != DATASET_FORMAT:
        raise ValueError(f"{stem}.json: not a {DATASET_FORMAT} file")
    if meta.get("version") != DATASET_VERSION:
        raise ValueError(
            f"{stem}.json: version {meta.get('version')!r}, this softwrist reads {DATASET_VERSION}"
        )
    n = y.shape[0]
    if x.shape != (n, 3) or episode.shape != (n,) or meta.get("stats", {}).get("n_samples") != n:
        raise ValueError(
            f"{stem}: arrays x {x.shape}, y {y.shape}, episode {episode.shape} do not match the metadata"
        )
    return PIDDataset(x=x, y=y, episode=episode, meta=meta)
