"""Controllers for the hardware-in-the-loop run, in the rig's softwrist-mlp form.

**Default controller** ([`tanh_pid_spec`][]): a one-layer softwrist-mlp network
``u = I_lim tanh((Kp e + Ki I + Kd D) / I_lim)``, i.e. the softwrist PID with a smooth
saturation, designed by pole placement for 50 Hz with a 1-2 tick delay margin: bandwidth
4 rad/s, integral pole 2 rad/s, `tau_d` 0.1 s (closed-loop poles (s + 2)(s + 4)^2 on the
nominal model). It runs through exactly the same numpy `MLPController` as a trained network.

[`SpecController`][] runs any softwrist-mlp file in the pure JAX closed loop, next to the HIL run.
"""

from __future__ import annotations

from typing import final

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from softwrist_rig.controller import MLPSpec

from .._conventions import FEATURE_ORDER
from .._params import WristParams
from ..controllers import PID, TanhMLP
from ..controllers.base import AbstractFilteredController, ErrorFilterState, Observation

__all__ = ["HIL_RATE_HZ", "SpecController", "tanh_pid_spec"]

HIL_RATE_HZ = 50.0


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
        features=FEATURE_ORDER, input_scales=scales, dt=dt, tau_d=tau_d, integral_limit=i_max,
        metadata={"source": "softwrist.hil.tanh_pid_spec", "bandwidth_rad_s": bandwidth,
                  "integral_pole_rad_s": integral_pole, "kp_A_per_m": float(pid.kp),
                  "ki_A_per_m_s": float(pid.ki), "kd_A_s_per_m": float(pid.kd)},
    )  # fmt: skip


@final
class SpecController(AbstractFilteredController):
    """Any softwrist-mlp network (`MLPSpec`) as a JAX controller, for the pure simulation next
    to the HIL run: the feature filter of `softwrist.controllers.base` and the spec's layers as
    a [`softwrist.controllers.TanhMLP`][], both planes with the same weights (rig/WEIGHTS.md).
    Output (2,) A."""

    mlp: TanhMLP
    input_scales: Float[Array, " n_in"]
    tau_d: Float[Array, ""]
    i_max: Float[Array, ""]
    current_limit: Float[Array, ""]
    feature_index: tuple[int, ...] = eqx.field(static=True)
    dt: float = eqx.field(static=True)

    def __init__(self, spec: MLPSpec):
        if not isinstance(spec, MLPSpec):
            raise ValueError(f"spec must be an MLPSpec, got {type(spec).__name__}")
        self.mlp = TanhMLP.from_arrays(spec.weights, spec.biases, spec.activations)
        self.input_scales = jnp.asarray(spec.input_scales)
        self.tau_d = jnp.asarray(spec.tau_d)
        self.i_max = jnp.asarray(spec.integral_limit)
        self.current_limit = jnp.asarray(spec.output_scale)
        self.feature_index = tuple(FEATURE_ORDER.index(f) for f in spec.features)
        self.dt = float(spec.dt)

    def law(self, error: ErrorFilterState, output: ErrorFilterState, obs: Observation, law_state):
        del output, obs
        raw = jnp.stack([error.previous, error.integral, error.derivative], axis=-1)  # (2, 3)
        x = raw[:, jnp.asarray(self.feature_index)] / self.input_scales[None, :]
        return self.current_limit * jax.vmap(self.mlp)(x)[:, 0], law_state
