"""Controllers for the hardware-in-the-loop run, in the rig's softwrist-mlp form.

**Default controller** ([`tanh_pid_spec`][]): a one-layer softwrist-mlp network
``u = I_lim tanh((Kp e + Ki I + Kd D) / I_lim)``, i.e. the softwrist PID with a smooth
saturation, with the gains of the full-model loop-shaped design for the HIL's loop
(`softwrist.controllers._designs.HIL_PID_DESIGNS`: 100 Hz, 2 ticks of delay; kp 0.755 A/m,
ki 13.8 A/(m s), kd 0.382 A s/m, tau_d 44.8 ms; Ms 1.98, GM 10.1 dB, PM 44.7 deg; and 200 Hz,
4 ticks: kp 0.573, ki 26.6, kd 0.539, tau_d 38.5 ms; Ms 1.98, GM 12.7 dB, PM 43.0 deg). At a period
without a loop-shaped design it refuses, unless a pole-placement design is asked for
(`bandwidth`), and that is refused too when it comes out with `kp <= 0` (on the credible wrist
the first-mode pole placement at 4 rad/s, below the 9.7 rad/s first mode, gives kp = -9.6 A/m:
a design that pushes the wrist the wrong way). It runs through exactly the same numpy
`MLPController` as a trained network.

**Bumpless start** ([`holding_integral`][]): the integral state (m s) whose command is a given
plane current, so that the run can start with the controller already holding the wrist
against gravity instead of dropping it while the integrator winds up.

[`SpecController`][] runs any softwrist-mlp file in the pure JAX closed loop, next to the HIL run,
from the same (optionally preloaded) integral.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import final

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from softwrist_rig.controller import MLPController, MLPSpec

from .._conventions import FEATURE_ORDER
from .._params import WristParams
from ..controllers import PID, TanhMLP
from ..controllers._designs import HIL_DESIGN_DELAY_TICKS, HIL_PID_DESIGNS, design_for
from ..controllers.base import (
    AbstractFilteredController,
    ErrorFilterState,
    FilteredState,
    Observation,
    check_dt,
    check_positive,
)

__all__ = ["HIL_RATE_HZ", "SpecController", "holding_integral", "tanh_pid_spec"]

#: Default HIL loop rate (Hz): the rig's 100 Hz. Measured in simavr at the firmware's default
#: 1 Mbaud, pipelined (module docstring of `softwrist.hil._run`), a tick costs 4.7-5.1 ms (p50)
#: of the 10 ms; `rig sim --rate 200` runs the 200 Hz design at 2.8-4.6 ms of the 5 ms.
HIL_RATE_HZ = 100.0


def tanh_pid_spec(
    params: WristParams | None = None,
    dt: float = 1.0 / HIL_RATE_HZ,
    *,
    gains: Mapping[str, float] | None = None,
    bandwidth: float | None = None,
    integral_pole: float = 2.0,
    tau_d: float = 0.1,
) -> MLPSpec:
    """The softwrist PID as a one-layer softwrist-mlp network `u = I_lim tanh((Kp e + Ki I +
    Kd D)/I_lim)` for control period `dt` (s). Input scales 0.02 m, I_max, 0.1 m/s (the
    NeuroController's); I_max = I_lim / Ki (the PID's clamp).

    **Gains**, in order: `gains` (a mapping with `kp` A/m, `ki` A/(m s), `kd` A s/m, `tau_d`
    s), else `bandwidth` given: pole placement on the nominal first-mode model of `params`
    (`bandwidth`, `integral_pole` rad/s, `tau_d` s), else the loop-shaped HIL design for `dt`
    (`HIL_PID_DESIGNS`; the nominal design: its gains do not follow `params`).

    **Raises** `ValueError` when `dt` has no loop-shaped design (and no other gains are
    given), and for any design with `kp <= 0` or `ki <= 0`: on this plant such a PID pushes
    the wrist the wrong way or cannot hold it."""
    params = WristParams() if params is None else params
    dt = check_dt(dt)
    if gains is not None:
        missing = sorted({"kp", "ki", "kd", "tau_d"} - set(gains))
        if missing:
            raise ValueError(f"gains must give kp, ki, kd and tau_d; missing {', '.join(missing)}")
        g, source = {k: float(gains[k]) for k in ("kp", "ki", "kd", "tau_d")}, "gains"
    elif bandwidth is not None:
        pid = PID(params, dt=dt, bandwidth=bandwidth, integral_pole=integral_pole, tau_d=tau_d)
        g = {"kp": float(pid.kp), "ki": float(pid.ki), "kd": float(pid.kd), "tau_d": tau_d}
        source = "pole placement (first mode)"
    else:
        found = design_for(HIL_PID_DESIGNS, dt)
        if found is None:
            rates = ", ".join(f"{1 / k:g} Hz" for k in HIL_PID_DESIGNS)
            raise ValueError(
                f"no loop-shaped HIL design for dt = {dt:g} s (shipped: {rates}); make one with "
                f"softwrist._design.design_pid(params, {dt:g}, delay, output='deflection') and "
                "pass its gains"
            )
        ticks = design_for(HIL_DESIGN_DELAY_TICKS, dt)
        g, source = found, f"HIL_PID_DESIGNS ({ticks} ticks of delay)"
    if not (math.isfinite(g["kp"]) and g["kp"] > 0 and math.isfinite(g["ki"]) and g["ki"] > 0):
        raise ValueError(
            f"the {source} design gives kp = {g['kp']:.4g} A/m, ki = {g['ki']:.4g} A/(m s): a PID "
            "needs kp > 0 and ki > 0 on this plant (kp <= 0 pushes the wrist the wrong way); use "
            "the loop-shaped design for this rate (softwrist._design.design_pid)"
        )
    check_positive("tau_d", g["tau_d"])
    pid = PID(params, dt=dt, kp=g["kp"], ki=g["ki"], kd=g["kd"], tau_d=g["tau_d"])
    limit = float(params.current_limit)
    i_max = float(pid.i_max)
    scales = np.array([0.02, i_max, 0.1])
    w = np.array([[g["kp"], g["ki"], g["kd"]]]) * scales[None, :] / limit
    meta = {"source": "softwrist.hil.tanh_pid_spec", "design": source, "kp_A_per_m": g["kp"],
            "ki_A_per_m_s": g["ki"], "kd_A_s_per_m": g["kd"], "tau_d_s": g["tau_d"]}  # fmt: skip
    if bandwidth is not None and gains is None:
        meta.update(bandwidth_rad_s=bandwidth, integral_pole_rad_s=integral_pole)
    return MLPSpec(
        weights=(w,), biases=(np.zeros(1),), activations=("tanh",), output_scale=limit,
        features=FEATURE_ORDER, input_scales=scales, dt=dt, tau_d=g["tau_d"], integral_limit=i_max,
        metadata=meta,
    )  # fmt: skip


def holding_integral(spec: MLPSpec, plane_current) -> np.ndarray:
    """The integral state `I` (2,) m s at which the network commands `plane_current` (2,) A with
    zero error and zero derivative, per plane (both planes share the weights): the start of a
    bumpless transfer. Searched on `[-integral_limit, integral_limit]` (a grid, then bisection
    where the command crosses the target); where the network cannot reach the current the
    nearest grid point is taken. Zero for a network without the integral feature."""
    u_target = np.asarray(plane_current, np.float64)
    if u_target.shape != (2,) or not np.all(np.isfinite(u_target)):
        raise ValueError(f"plane_current must be finite with shape (2,) A, got {u_target}")
    if "integral" not in spec.features:
        return np.zeros(2)
    ctrl = MLPController(spec)
    j = list(spec.features).index("integral")
    scale = float(spec.input_scales[j])
    i_max = float(spec.integral_limit)

    def command(i):  # (N,) m s -> (N,) A
        x = np.zeros((np.size(i), len(spec.features)))
        x[:, j] = np.asarray(i).ravel() / scale
        return ctrl.forward(x)

    grid = np.linspace(-i_max, i_max, 2001)
    u_grid = command(grid)
    out = np.zeros(2)
    for p, target in enumerate(u_target):
        d = u_grid - target
        k = int(np.argmin(np.abs(d)))
        lo_hi = [(a, a + 1) for a in (k - 1, k) if 0 <= a < grid.size - 1 and d[a] * d[a + 1] <= 0]
        if not lo_hi:
            out[p] = grid[k]
            continue
        lo, hi = grid[lo_hi[0][0]], grid[lo_hi[0][1]]
        s_lo = np.sign(command(lo)[0] - target)
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if np.sign(command(mid)[0] - target) == s_lo:
                lo = mid
            else:
                hi = mid
        out[p] = 0.5 * (lo + hi)
    return out


@final
class SpecController(AbstractFilteredController):
    """Any softwrist-mlp network (`MLPSpec`) as a JAX controller, for the pure simulation next
    to the HIL run: the feature filter of `softwrist.controllers.base` (clamped integral, filtered
    derivative) and the spec's layers as a [`softwrist.controllers.TanhMLP`][], both planes with
    the same weights (rig/WEIGHTS.md). Output (2,) A, limited to the spec's output scale.

    `initial_integral` (2,) m s: the integral state at rest (default zero); the HIL's bumpless
    start gives it [`holding_integral`][] so that both loops start from the same state."""

    mlp: TanhMLP
    input_scales: Float[Array, " n_in"]
    tau_d: Float[Array, ""]
    i_max: Float[Array, ""]
    current_limit: Float[Array, ""]
    initial_integral: Float[Array, "2"]
    feature_index: tuple[int, ...] = eqx.field(static=True)
    dt: float = eqx.field(static=True)

    def __init__(self, spec: MLPSpec, initial_integral: Float[ArrayLike, "2"] | None = None):
        if not isinstance(spec, MLPSpec):
            raise ValueError(f"spec must be an MLPSpec, got {type(spec).__name__}")
        self.mlp = TanhMLP.from_arrays(spec.weights, spec.biases, spec.activations)
        self.input_scales = jnp.asarray(spec.input_scales)
        self.tau_d = jnp.asarray(spec.tau_d)
        self.i_max = jnp.asarray(spec.integral_limit)
        self.current_limit = jnp.asarray(spec.output_scale)
        i0 = np.zeros(2) if initial_integral is None else np.asarray(initial_integral, float)
        if i0.shape != (2,) or not np.all(np.isfinite(i0)):
            raise ValueError(f"initial_integral must be finite with shape (2,) m s, got {i0}")
        self.initial_integral = jnp.asarray(i0)
        self.feature_index = tuple(FEATURE_ORDER.index(f) for f in spec.features)
        self.dt = float(spec.dt)

    def init(self) -> FilteredState:
        # the base's rest state, with the error integral seeded (the held start)
        state = super().init()
        return eqx.tree_at(lambda s: s.error.integral, state, self.initial_integral)

    def law(self, error: ErrorFilterState, output: ErrorFilterState, obs: Observation, law_state):
        del output, obs
        raw = jnp.stack([error.previous, error.integral, error.derivative], axis=-1)  # (2, 3)
        x = raw[:, jnp.asarray(self.feature_index)] / self.input_scales[None, :]
        return self.current_limit * jax.vmap(self.mlp)(x)[:, 0], law_state
