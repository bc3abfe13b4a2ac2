"""The GVS-like model-based controller: inverse-statics feed-forward plus PID feedback."""

from __future__ import annotations

from typing import final

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from .._params import WristParams
from .base import (
    AbstractFilteredController,
    ErrorFilterState,
    Observation,
    as_scalar,
    design_point,
    nominal_model,
    pid_pole_placement,
    plane_commands_from_motor,
)


@final
class ModelBased(AbstractFilteredController):
    """Model-based control in the spirit of the paper's GVSC (its ref. [15], a geometric
    variable-strain model): the model's inverse statics give the feed-forward current, a PID on
    the deflection error corrects what the model gets wrong:

        u = u_ff(theta_ref) + Kp e + Ki I + Kd D,
        u_ff = plane commands of currents_for(model_params, theta_ref),

    where `currents_for` ([`softwrist.currents_for`][]) is the plant's exact inverse statics
    (minimum-effort antagonistic pairs, gravity compensated) for the *model's* parameters
    (nominal, so springs at -30 % are model error) and `theta_ref` is the observation's target
    angle. Feedback: pole placement at `(s + 4)(s + 6)^2` rad/s on the nominal model — a lower
    bandwidth than [`PID`][]'s 8 rad/s since the feed-forward already supplies the static
    current and the feedback's job is to damp the 5 % damped first mode that the feed-forward
    step excites; the integral pole stays at PID's 4 rad/s, because model error and a push on
    the hand must be integrated out within ~1-2 s (with 2 rad/s a 2 N push takes > 3 s to
    recover) — with `tau_d = 0.05 s` and clamped integral as for PID.
    """

    model_params: WristParams
    kp: Float[Array, ""]
    ki: Float[Array, ""]
    kd: Float[Array, ""]
    tau_d: Float[Array, ""]
    i_max: Float[Array, ""]
    current_limit: Float[Array, ""]
    dt: float = eqx.field(static=True)

    def __init__(
        self,
        params: WristParams | None = None,
        *,
        dt: float = 1e-3,
        bandwidth: float = 6.0,
        damping: float = 1.0,
        integral_pole: float = 4.0,
        tau_d: float = 0.05,
    ):
        params, self.dt = design_point(
            params, dt, bandwidth=bandwidth, damping=damping, integral_pole=integral_pole
        )
        self.model_params = params
        kp, ki, kd = pid_pole_placement(nominal_model(params), bandwidth, damping, integral_pole)
        self.kp, self.ki, self.kd = kp, ki, kd
        self.tau_d = as_scalar("tau_d", tau_d)
        self.current_limit = as_scalar("current_limit", params.current_limit)
        self.i_max = self.current_limit / jnp.maximum(ki, 1e-12)

    def law(self, error: ErrorFilterState, output: ErrorFilterState, obs: Observation, law_state):
        from .._plant import currents_for

        del output
        u_ff = plane_commands_from_motor(currents_for(self.model_params, obs.reference_angle))
        return (
            u_ff + self.kp * error.previous + self.ki * error.integral + self.kd * error.derivative,
            law_state,
        )
