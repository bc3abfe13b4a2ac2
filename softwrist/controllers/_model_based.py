"""The GVS-like model-based controller: inverse-statics feed-forward plus PID feedback."""

from __future__ import annotations

from collections.abc import Mapping
from typing import final

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from .._params import WristParams
from ._point import point_observation
from .base import (
    AbstractFilteredController,
    ErrorFilterState,
    Observation,
    as_scalar,
    check_positive,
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

    `gains` (a mapping with `kp`, `ki`, `kd`, `tau_d`) replaces the pole placement, and
    `feedforward_omega` > 0 (rad/s) makes the feed-forward follow the target through a
    critically damped second-order filter, the feedback acting on the deviation from that
    planned path (the error less the filter's lag, mapped to deflection by the reference map's
    slope at the straight pose); both are what the rig's loop uses (`MODEL_DESIGNS`), where a
    step of feed-forward current kicks the lightly damped first mode and the pole-placement
    feedback is unstable with 30 ms of delay.

    `offset` > 0 (m) regulates the point that far beyond disc 5 on the hand instead of disc 5
    ([`point_observation`][softwrist.controllers.point_observation]; the feed-forward is the
    same, the target angle's currents): the error is the point's, and the planned path's lag
    is mapped to the point by the slope plus `offset` (the point moves by `offset` more per
    radian than disc 5). `gains` must then be a design for that point.
    """

    model_params: WristParams
    kp: Float[Array, ""]
    ki: Float[Array, ""]
    kd: Float[Array, ""]
    tau_d: Float[Array, ""]
    feedforward_omega: Float[Array, ""]
    deflection_slope: Float[Array, "2"]
    i_max: Float[Array, ""]
    current_limit: Float[Array, ""]
    dt: float = eqx.field(static=True)
    offset: float = eqx.field(static=True)

    def __init__(
        self,
        params: WristParams | None = None,
        *,
        dt: float = 1e-3,
        bandwidth: float = 6.0,
        damping: float = 1.0,
        integral_pole: float = 4.0,
        tau_d: float = 0.05,
        gains: Mapping[str, float] | None = None,
        feedforward_omega: float = 0.0,
        offset: float = 0.0,
    ):
        params, self.dt = design_point(
            params, dt, bandwidth=bandwidth, damping=damping, integral_pole=integral_pole
        )
        self.model_params = params
        if gains is None:
            kp, ki, kd = pid_pole_placement(
                nominal_model(params), bandwidth, damping, integral_pole
            )
        else:
            missing = sorted({"kp", "ki", "kd", "tau_d"} - set(gains))
            if missing:
                raise ValueError(
                    f"gains must give kp, ki, kd and tau_d; missing {', '.join(missing)}"
                )
            kp, ki, kd = (as_scalar(k, gains[k]) for k in ("kp", "ki", "kd"))
            tau_d = gains["tau_d"]
        self.kp, self.ki, self.kd = kp, ki, kd
        self.tau_d = as_scalar("tau_d", tau_d)
        self.feedforward_omega = as_scalar("feedforward_omega", feedforward_omega, nonneg=True)
        check_positive("offset", offset, allow_zero=True)
        self.offset = float(offset)
        self.deflection_slope = (
            _deflection_slope(params) + self.offset
            if float(feedforward_omega) > 0
            else jnp.zeros(2)
        )
        self.current_limit = as_scalar("current_limit", params.current_limit)
        self.i_max = self.current_limit / jnp.maximum(ki, 1e-12)

    def step(self, state, obs: Observation):
        # a law of a point on the hand sees the observation at that point (class docstring)
        return super().step(state, obs if self.offset == 0 else point_observation(obs, self.offset))

    def law(self, error: ErrorFilterState, output: ErrorFilterState, obs: Observation, law_state):
        from .._plant import currents_for

        del output
        # the target angle the feed-forward follows: the reference itself, or (feedforward_omega
        # > 0) the reference through a critically damped second-order filter, so that a step of
        # the target does not kick the lightly damped first mode with a step of current
        w = self.feedforward_omega
        r_f, v_f, i_lag = law_state
        a = w * w * (obs.reference_angle - r_f) - 2.0 * w * v_f
        v_f = v_f + self.dt * a
        r_f = r_f + self.dt * v_f
        on = w > 0
        target = jnp.where(on, r_f, obs.reference_angle)
        u_ff = plane_commands_from_motor(currents_for(self.model_params, target))
        # the feedback acts on the deviation from the path the feed-forward plans: the error
        # less the filter's lag, mapped to deflection by the reference map's slope at straight
        # (first order), so that the integral does not wind up while the target is still
        # filtered in
        lag = jnp.where(on, self.deflection_slope * (obs.reference_angle - target), 0.0)
        i_lag = jnp.clip(i_lag + self.dt * lag, -self.i_max, self.i_max)
        lag_rate = jnp.where(on, -self.deflection_slope * v_f, 0.0)
        u_fb = (
            self.kp * (error.previous - lag)
            + self.ki * (error.integral - i_lag)
            + self.kd * (error.derivative - lag_rate)
        )
        return u_ff + u_fb, (r_f, v_f, i_lag)

    def law_init(self):
        return (jnp.zeros(2), jnp.zeros(2), jnp.zeros(2))


def _deflection_slope(params: WristParams) -> Float[Array, "2"]:
    """The slope (m/rad) of each plane's reference deflection at the straight pose, by central
    differences of 1e-3 rad (the inverse statics has a kink at zero, where the antagonist
    takes over)."""
    from .._simulate import reference_deflection

    h = 1e-3
    eye = jnp.eye(2) * h
    return jnp.stack(
        [(reference_deflection(params, eye[i]) - reference_deflection(params, -eye[i]))[i]
         for i in range(2)]
    ) / (2 * h)  # fmt: skip
