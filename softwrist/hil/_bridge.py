"""The bridge between the real firmware and the JAX plant: stepper positions -> tendon tension ->
plant, with an explicit state, and the emulated camera that renders the plant's marker.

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
at the working pose (rig/WEIGHTS.md).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import final

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from softwrist_rig.stepper import TendonStepperMap

from .._params import WristParams
from .._plant import WristOutputs, WristPlant, WristState, build_plant

__all__ = ["PLANT_DT", "BridgeState", "EmulatedWrist", "tension_from_steps"]

PLANT_DT = 1e-3


def tension_from_steps(stepper: TendonStepperMap, positions) -> np.ndarray:
    """Tendon tensions (4,) N from stepper positions (4,) steps: the inverse of
    `stepper.steps_from_tension` (module docstring), clipped to `[0, stepper.max_tension]`."""
    p = np.asarray(positions, dtype=np.float64)
    if p.shape != (4,):
        raise ValueError(f"positions must have shape (4,) (motors 1, 2, 4, 5), got {p.shape}")
    return stepper.tension_from_steps(p)


class BridgeState(eqx.Module):
    """The plant state, the tension (4,) N applied at the end of the last advance, and the
    firmware uptime (ms; -1 before the first status) and plant time (s) it has reached."""

    plant: WristState
    tension: Float[Array, "4"]
    uptime_ms: int
    time: float


@final
class EmulatedWrist(eqx.Module):
    """The JAX plant driven by tendon tension from the firmware's step positions (module
    docstring): `init() -> state`, `step(state, tension, uptime_ms) -> (state, outputs)`, the
    tension (4,) N from the firmware's positions by [`tension_from_steps`][].

    `wrench`: an optional disturbance on the hand, `(N, 4)` `(F_y, F_z, M_0, M_1)` in N and N m
    per 1 ms plant substep from plant time 0 (as `softwrist.pulse_wrench(N, PLANT_DT, ...)`
    gives it; held at its last row after the end); default none."""

    plant: WristPlant
    wrench: Float[Array, "N 4"]
    _packed: Callable = eqx.field(static=True, repr=False)

    def __init__(self, params: WristParams, wrench=None):
        self.plant = build_plant(params, PLANT_DT)
        w = jnp.zeros((1, 4)) if wrench is None else jnp.asarray(wrench, dtype=float)
        if w.ndim != 2 or w.shape[1] != 4 or w.shape[0] < 1:
            raise ValueError(f"wrench must have shape (N, 4), got {w.shape}")
        self.wrench = w
        # The real-time path of `step`: one compiled program with the plant and the wrench as
        # constants, one flat float64 vector in and one out. Through `_advance` (filter_jit)
        # each call flattens this module and moves state and outputs leaf by leaf: ~1 ms of
        # dispatch per tick with the simulator on the other core, for ~0.1 ms of arithmetic.
        plant, wrench_ = self.plant, w
        lay = _layout(int(plant.init().q.shape[0]))

        def packed(x, n):
            state = WristState(
                q=x[lay["in_q"]], v=x[lay["in_v"]], tension=x[lay["in_tension"]],
                time=x[lay["in_time"]][0],
            )  # fmt: skip
            new, out = _advance_body(plant, wrench_, state, x[lay["in_from"]], x[lay["in_to"]], n)
            return jnp.concatenate(
                [new.q, new.v, new.tension, new.time[None], out.angles, out.tip_deflection,
                 out.tip_position, out.tension, out.marker_deflection]
            )  # fmt: skip

        self._packed = jax.jit(packed)

    def init(self, tension=None) -> BridgeState:
        """The state before the first status: with `tension` (4,) N the wrist at rest in the
        static equilibrium it holds under those tensions and gravity
        (`WristPlant.static_state_tension`: the held start of `run_hil`), else straight at rest
        with slack tendons (`WristPlant.init`)."""
        if tension is None:
            return BridgeState(
                plant=self.plant.init(), tension=jnp.zeros(4), uptime_ms=-1, time=0.0
            )
        t = jnp.asarray(tension, dtype=float)
        if t.shape != (4,):
            raise ValueError(f"tension must have shape (4,) N, got {t.shape}")
        return BridgeState(
            plant=self.plant.static_state_tension(t), tension=t, uptime_ms=-1, time=0.0
        )

    def step(self, state: BridgeState, tension, uptime_ms: int) -> tuple[BridgeState, WristOutputs]:
        """Advance the plant to the firmware's `uptime_ms`, the tension going linearly from the
        last one to `tension` (4,) N over the elapsed 1 ms substeps."""
        tension = np.asarray(tension, dtype=np.float64)
        if tension.shape != (4,):
            raise ValueError(f"tension must have shape (4,) N, got {tension.shape}")
        n = 0 if state.uptime_ms < 0 else int(np.clip(uptime_ms - state.uptime_ms, 0, 1000))
        s = state.plant
        x = np.concatenate(
            [np.asarray(s.q), np.asarray(s.v), np.asarray(s.tension), np.asarray(s.time)[None],
             np.asarray(state.tension), tension]
        )  # fmt: skip
        y = np.asarray(self._packed(x, np.int32(n)))
        lay = _layout(s.q.shape[0])
        plant = WristState(
            q=y[lay["out_q"]], v=y[lay["out_v"]], tension=y[lay["out_tension"]],
            time=y[lay["out_time"]][0],
        )  # fmt: skip
        out = WristOutputs(
            *(y[lay[f"out_{k}"]] for k in ("angles", "tip_deflection", "tip_position", "out_tension",
                                           "marker_deflection"))
        )  # fmt: skip
        return BridgeState(
            plant=plant, tension=tension, uptime_ms=int(uptime_ms), time=state.time + n * PLANT_DT
        ), out

    def _advance(self, state, t_from, t_to, n):
        return _advance_body(self.plant, self.wrench, state, t_from, t_to, n)

    def warm_up(self) -> None:
        """Compile the advance before the real-time loop starts."""
        state = self.init()
        self.step(self.step(state, np.zeros(4), 0)[0], np.zeros(4), 2)


def _advance_body(plant: WristPlant, wrench, state, t_from, t_to, n):
    """`n` 1 ms substeps from `state`, the tension going linearly from `t_from` to `t_to`; the
    state reached and its outputs."""

    def sub(j, s):
        frac = (j + 1).astype(t_from.dtype) / jnp.maximum(n, 1).astype(t_from.dtype)
        t = t_from + frac * (t_to - t_from)
        # the disturbance of the substep that starts at the plant's present time
        k = jnp.clip(jnp.round(s.time / PLANT_DT).astype(jnp.int32), 0, wrench.shape[0] - 1)
        # the position-driven mode: no current lag
        return plant.step_tension(s, t, wrench=wrench[k])

    state = jax.lax.fori_loop(0, n, sub, state)
    return state, plant.observe(state)


@functools.lru_cache(maxsize=8)
def _layout(m: int) -> dict[str, slice]:
    """The flat vectors of `EmulatedWrist._packed` for `m` modes: in, the plant state (q, v,
    tension, time) then the tension from and to; out, the state reached then the outputs in
    `WristOutputs`' field order."""
    sizes = [("q", m), ("v", m), ("tension", 4), ("time", 1)]
    ins = [*sizes, ("from", 4), ("to", 4)]
    outs = [*sizes, ("angles", 2), ("tip_deflection", 2), ("tip_position", 3), ("out_tension", 4),
            ("marker_deflection", 2)]  # fmt: skip
    lay, lay_out = {}, {}
    for table, fields in ((lay, ins), (lay_out, outs)):
        i = 0
        for name, k in fields:
            table[name], i = slice(i, i + k), i + k
    return {**{f"in_{k}": v for k, v in lay.items()}, **{f"out_{k}": v for k, v in lay_out.items()}}


@eqx.filter_jit
def _advance(model: EmulatedWrist, state, t_from, t_to, n):
    return model._advance(state, t_from, t_to, n)


class EmulatedCamera:
    """The camera of the HIL run: each `read()` asks the firmware for its step positions, advances
    the [`EmulatedWrist`][]'s explicit state to the firmware's clock, records the plant's true
    output and renders the marker where the plant has put it (`softwrist_rig.runtime`'s
    `SyntheticCamera`). `read()` returns `(ok, frame)` like `cv2.VideoCapture`.

    **Arguments:** `wrist`, `stepper` (the tendon map), `link` (a `RigLink`), `render(angles (2,)
    rad, tip displacement (3,) m) -> (rvec, tvec)` (the marker pose), `camera_factory(pose_fn) ->
    SyntheticCamera`, `diverged_rad` (a bend beyond it raises `diverged_error`),
    `initial_tension` (4,) N: the plant starts at rest in the equilibrium of these tensions
    ([`EmulatedWrist.init`][]; default: straight with slack tendons).
    """

    def __init__(self, wrist: EmulatedWrist, stepper: TendonStepperMap, link, pose_of, camera_factory,
                 *, diverged_rad: float, diverged_error, initial_tension=None):  # fmt: skip
        self.wrist, self.stepper, self.link = wrist, stepper, link
        self.state = wrist.init(initial_tension)
        self._pose_of, self._diverged_rad, self._diverged_error = (
            pose_of,
            diverged_rad,
            diverged_error,
        )
        self.record: dict[str, list] = {
            k: []
            for k in ("time", "uptime_ms", "positions", "angles", "tip_deflection", "tensions")
        }
        self._camera = camera_factory(self._pose)

    def _pose(self):
        # protocol v2 answers every SET_TARGETS with the status, so the last reply is this tick's
        # firmware state: no second round trip (a lost link raises in the runtime's own call)
        # (a pipelined run, `RigRuntime(pipeline=True)`: the reply to the last targets if it
        # has come, else the one before, a tick older; never a wait)
        if getattr(self.link, "pending", False):
            self.link.poll()
        st = self.link.last_status if self.link.last_status is not None else self.link.status()
        tension = tension_from_steps(self.stepper, st.positions)
        self.state, out = self.wrist.step(self.state, tension, st.uptime_ms)
        angles = np.asarray(out.angles)
        for k, v in (("time", self.state.time), ("uptime_ms", st.uptime_ms), ("positions", st.positions),
                     ("angles", angles), ("tip_deflection", np.asarray(out.tip_deflection)), ("tensions", tension)):  # fmt: skip
            self.record[k].append(v)
        if np.max(np.abs(angles)) >= self._diverged_rad:
            raise self._diverged_error(f"the wrist bent to {np.degrees(angles)} deg", 0, 0)
        return self._pose_of(out)

    def read(self):
        return self._camera.read()

    def truth(self, n: int) -> dict[str, np.ndarray]:
        """The first `n` recorded ticks as arrays."""
        return {k: np.asarray(v[:n]) for k, v in self.record.items()}
