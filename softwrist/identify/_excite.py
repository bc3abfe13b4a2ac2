"""Excitation plans for identification: `softwrist excite`.

**Plan.** Open-loop signed plane currents (A) at the plant tick, in segments:

1. a logarithmic chirp in plane 0 (radial/ulnar) from `f_low` to `f_high` (default 0.5 to 60 Hz:
   through the first two bending modes, ~1.3 and ~16 Hz, into the third, ~120 Hz, as far as the
   10 ms motor lag lets through), amplitude `amplitude` (default 0.04 A: ~7 deg static, kept
   small because the first mode amplifies it ~10x at resonance);
2. the same chirp in plane 1 (extension/flexion);
3. the same chirp on the diagonal (both planes in phase), so that the two planes' tendons are
   excited together;
4. steps of `step_current` (default 0.12 A, ~20 deg) in the four directions, each held for
   `hold` s and followed by `hold` s at zero current (free decay of the first mode: damping).

Every segment rides on the plane commands that hold the straight wrist against the hand's
weight (`currents_for(params, 0)` of the nominal wrist, `hold_plane_current` in the header; zero
without gravity), and the run starts at rest in that held pose: on the credible wrist the hand
would otherwise drop 41.7 deg before the chirp begins. The currents are
`softwrist.plane_to_motor` of the plane commands (each tendon only pulls).

**File** (`.npz`, no pickle): `time` (T,) s, `plane_current` (T, 2) A, `currents` (T, 4) A
(motors 1, 2, 4, 5), `segment` (T,) int (segment index), and `header` (UTF-8 JSON bytes):
`{"format": "softwrist-excitation", "version": 1, "dt", "segments": [{name, start_s, stop_s}],
"settings": {...}}`. The rig runs it as an open-loop current schedule and logs a trajectory that
`softwrist identify` reads.
"""

from __future__ import annotations

import json
import math
import os

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._atomic import atomic_open
from .._params import WristParams
from .._plant import WristPlant, currents_for
from .._tendon import plane_to_motor
from .._trajlog import Trajectory
from ..controllers.base import plane_commands_from_motor

PLAN_FORMAT = "softwrist-excitation"
PLAN_VERSION = 1


def excitation_plan(
    *,
    params: WristParams | None = None,
    dt: float = 1e-3,
    chirp_s: float = 6.0,
    f_low: float = 0.5,
    f_high: float = 60.0,
    amplitude: float = 0.04,
    step_current: float = 0.12,
    hold: float = 0.75,
) -> dict:
    """The plan of the module docstring as a dict of numpy arrays plus `header`; `params`: the
    wrist whose holding current the plan rides on (default `WristParams()`)."""
    checks = {"--dt": dt, "--chirp-s": chirp_s, "--f-low": f_low, "--f-high": f_high,
              "--amplitude": amplitude, "--step-current": step_current, "--hold": hold}  # fmt: skip
    for key, v in checks.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
            raise ValueError(f"{key}: must be a finite number > 0, got {v!r}")
    if f_high <= f_low:
        raise ValueError(f"--f-high: must exceed --f-low ({f_low} Hz), got {f_high}")
    if f_high >= 0.5 / dt:
        raise ValueError(
            f"--f-high: must stay below the Nyquist frequency {0.5 / dt:g} Hz, got {f_high}"
        )
    if max(amplitude, step_current) >= 1.5:
        raise ValueError("--amplitude/--step-current: must stay below the 1.5 A current limit")
    n = round(chirp_s / dt)
    t = dt * np.arange(n)
    k = math.log(f_high / f_low) / chirp_s
    chirp = amplitude * np.sin(2 * np.pi * f_low * (np.exp(k * t) - 1) / k)
    segs, names = [], []
    for name, d in (
        ("chirp_plane_0", (1, 0)),
        ("chirp_plane_1", (0, 1)),
        ("chirp_diagonal", (1, 1)),
    ):
        segs.append(chirp[:, None] * np.asarray(d, float)[None, :])
        names.append(name)
    h = round(hold / dt)
    for name, d in (("step_radial", (1, 0)), ("step_ulnar", (-1, 0)), ("step_extension", (0, 1)),
                    ("step_flexion", (0, -1))):  # fmt: skip
        seg = np.zeros((2 * h, 2))
        seg[:h] = step_current * np.asarray(d, float)
        segs.append(seg)
        names.append(name)
    hold_cmd = np.asarray(
        plane_commands_from_motor(currents_for(params or WristParams(), jnp.zeros(2)))
    )
    plane = np.concatenate(segs) + hold_cmd[None, :]
    index = np.concatenate([np.full(len(s), i) for i, s in enumerate(segs)])
    bounds = np.cumsum([0] + [len(s) for s in segs]) * dt
    header = {
        "format": PLAN_FORMAT, "version": PLAN_VERSION, "dt": dt,
        "segments": [{"name": nm, "start_s": float(a), "stop_s": float(b)} for nm, a, b in zip(names, bounds[:-1], bounds[1:])],
        "settings": {k_.lstrip("-").replace("-", "_"): v for k_, v in checks.items()},
        "hold_plane_current": [float(v) for v in hold_cmd],
    }  # fmt: skip
    currents = np.asarray(jax.vmap(plane_to_motor)(jnp.asarray(plane)))
    return {"time": dt * np.arange(len(plane)), "plane_current": plane, "currents": currents,
            "segment": index.astype(np.int64), "header": header}  # fmt: skip


def save_plan(path: str | os.PathLike, plan: dict) -> None:
    """Write a plan atomically (module docstring)."""
    text = json.dumps(plan["header"], sort_keys=True).encode()
    with atomic_open(path, "wb") as f:
        np.savez(f, time=plan["time"], plane_current=plan["plane_current"], currents=plan["currents"],
                 segment=plan["segment"], header=np.frombuffer(text, np.uint8))  # fmt: skip


def load_plan(path: str | os.PathLike) -> dict:
    """Read a plan written by [`save_plan`][]; **raises** `ValueError` naming the problem."""
    path = os.fspath(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError) as e:
        raise ValueError(f"{path}: not a readable excitation plan ({e})") from None
    try:
        header = json.loads(bytes(data.pop("header")).decode())
    except (KeyError, ValueError):
        raise ValueError(f"{path}: header: missing or not JSON") from None
    if header.get("format") != PLAN_FORMAT or header.get("version") != PLAN_VERSION:
        raise ValueError(f"{path}: header: not a {PLAN_FORMAT} version {PLAN_VERSION} file")
    for k, w in (("time", None), ("plane_current", 2), ("currents", 4), ("segment", None)):
        if k not in data:
            raise ValueError(f"{path}: {k}: missing")
        a = data[k]
        if (a.ndim != 1 if w is None else a.shape[1:] != (w,)) or len(a) != len(data["time"]):
            raise ValueError(f"{path}: {k}: wrong shape {a.shape}")
    data["header"] = header
    return data


# one jit for every call (a jit defined inside `simulate_plan` compiled again on each call);
# `dt`, a Python float, is static under filter_jit
@eqx.filter_jit
def _run_plan(params: WristParams, currents, dt: float):
    plant = WristPlant(params, dt=dt)
    s0 = plant.static_state(currents[0])  # at rest in the held pose the plan starts from
    states = plant.rollout(s0, currents[:-1], method="parallel")
    states = jax.tree.map(lambda a, b: jnp.concatenate([a[None], b]), s0, states)
    return jax.vmap(plant.observe)(states)


def simulate_plan(params: WristParams, plan: dict) -> Trajectory:
    """The noise-free trajectory log of running `plan` open loop on a plant with `params`
    (sample `k` at `t_k = k dt` before `currents[k]` is applied, as a closed-loop log)."""
    dt = float(plan["header"]["dt"])
    currents = jnp.asarray(plan["currents"])
    out = _run_plan(params, currents, dt)
    n = currents.shape[0]
    return Trajectory(
        time=dt * np.arange(n), reference=np.zeros((n, 2)), angles=np.asarray(out.angles),
        tip_deflection=np.asarray(out.tip_deflection), currents=np.asarray(currents),
        tensions=np.asarray(out.tension),
        header={"source": "simulation", "metadata": {"excitation": plan["header"], "plant_start": "static"}},
    )  # fmt: skip
