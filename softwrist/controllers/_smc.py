"""Sliding-mode control with a boundary layer."""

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
    SecondOrderModel,
    as_scalar,
    design_point,
    nominal_model,
)


@final
class SlidingMode(AbstractFilteredController):
    """Sliding-mode controller with an integral sliding surface and a boundary layer
    (Slotine & Li, *Applied Nonlinear Control*, 1991, sections 7.1-7.2), per plane, on the
    nominal model `y'' + a1 y' + a0 (y - y_g) = b u` ([`nominal_model`][]):

        s = e' + 2 zeta lam e + lam^2 int(e),                e = y_d - y
        u = [ y_d'' + a1 y' + a0 (y_d - y_g) + 2 zeta lam e' + lam^2 e + k sat(s / phi) ] / b,

    so that on the model `s' = -k sat(s/phi) + a0 e` and on `s = 0` the error obeys
    `(d^2/dt^2 + 2 zeta lam d/dt + lam^2) e = 0` up to the spring term (`zeta = 1`, the default:
    Slotine & Li's `(d/dt + lam)^2`). The spring force is compensated at the
    *reference* (`a0 y_d`, the "desired compensation" form of Sadegh & Horowitz, IJRR 1990),
    not at the measurement: compensating `a0 y` (the textbook form) makes the law's
    proportional gain `(lam^2 - a0 + 2 lam eta)/b` negative whenever `lam^2 + 2 lam eta < a0`,
    which on the credible preset (a0 = 94 1/s^2) is every design the margins allow, and under
    gravity the wrist then sags past 90 deg while the law pushes it further (measured: a
    diverged hold at 1 kHz); compensated at `y_d` the proportional gain is
    `(lam^2 + 2 lam eta)/b > 0`. `y'` is the measurement's filtered derivative (`tau_d`), `e' =
    y_d' - y'` with `y_d'`, `y_d''` from the observation. `y_g` places the hand's weight in the
    model ([`SecondOrderModel`][]`.gravity_offset`), so that `-a0 y_g / b` is the current that
    holds it: without it the integral path (`lam^2 int(e) / b`) has to take up the whole load, which it
    did not within 7 s (measured: the idle plane at -38.5 deg on the 30 deg step of the credible
    wrist, against an uncontrolled sag of 41.7 deg). The integral term (Slotine & Li's
    `(d/dt + lam)^n int e` surface) removes the steady-state error a boundary layer otherwise
    leaves under model error. `sat` makes it chattering-free: inside `|s| < phi` the law is
    linear with `s' = -(k/phi) s`.

    **Adaptation of the model error beyond the layer** (`gamma` > 0, 1/s; default 0: off). The
    switching term corrects at most `k` of model error (m/s^2), so a plant further from the
    model than `k` (springs at 0.5x: `0.5 a0 y`) leaves `s` outside the layer and the error
    where `a0 e` balances the rest. With `gamma` the law adds an estimate `d` of that error,

        u <- u + d / b,        d' = gamma s_D,        s_D = s - clip(s, -phi, phi),

    `s_D` the distance of `s` from the layer (Slotine & Li 1991, section 8.2's adaptation with
    a boundary-layer dead zone). For a constant model error `D` on the model of the law,
    `V = s_D^2 / 2 + (D + d)^2 / (2 gamma)` has `V' = -k |s_D| <= 0` (with the spring term's
    `a0 e`), so `s` returns to the layer and `d` stays bounded; inside the layer `d` is frozen,
    so the law there, and every margin of its interior, is that of `gamma = 0`. `d` is kept in
    `+-b * current_limit` (the whole command range), one explicit Euler step per tick.

    **The surface's damping** `zeta` (default 1). Inside the layer the law is a PID with
    `kp = (lam^2 + 2 zeta lam eta)/b`, `ki = eta lam^2 / b`, `kd = (2 zeta lam + eta - a1)/b`
    (`softwrist._design.smc_interior_gains`), so `ki / kp = eta lam / (lam + 2 zeta eta)`: at
    `zeta = 1` below `min(lam / 2, eta)`, which caps how fast the interior's integral takes up a
    model error that the switching leaves inside the layer. A lower `zeta` lifts that cap
    towards `eta` at the price of a less damped motion on the surface itself.

    **Tuning** (defaults): `lam = 4 rad/s` (on the surface a double pole at -4: ~1.5 s to the
    2 % band, the paper's SMC settling time), `k = 1 m/s^2` (bounds the model error of springs
    +-30 % at a 30 deg bend: `0.3 a0 y ~ 0.3 m/s^2`, with margin), boundary layer
    `phi = k / eta` with `eta = 8 rad/s` (the layer's bandwidth; kept below the 35 rad/s
    right-half-plane zero of the deflection response, see [`PID`][]), `tau_d = 0.05 s` as for
    PID, integral clamp `I_max = 0.05 m s`.
    """

    model: SecondOrderModel
    lam: Float[Array, ""]
    zeta: Float[Array, ""]
    k: Float[Array, ""]
    phi: Float[Array, ""]
    tau_d: Float[Array, ""]
    i_max: Float[Array, ""]
    gamma: Float[Array, ""]
    current_limit: Float[Array, ""]
    dt: float = eqx.field(static=True)

    def __init__(
        self,
        params: WristParams | None = None,
        *,
        dt: float = 1e-3,
        lam: float = 4.0,
        k: float = 1.0,
        eta: float = 8.0,
        tau_d: float = 0.05,
        i_max: float = 0.05,
        gamma: float = 0.0,
        zeta: float = 1.0,
    ):
        params, self.dt = design_point(params, dt, lam=lam, k=k, eta=eta, zeta=zeta)
        self.model = nominal_model(params)
        self.lam = as_scalar("lam", lam)
        self.zeta = as_scalar("zeta", zeta)
        self.k = as_scalar("k", k)
        self.phi = as_scalar("phi", k / eta)
        self.tau_d = as_scalar("tau_d", tau_d)
        self.i_max = as_scalar("i_max", i_max)
        self.gamma = as_scalar("gamma", gamma, nonneg=True)
        self.current_limit = as_scalar("current_limit", params.current_limit)

    def law_init(self) -> Float[Array, "2"]:
        """The model-error estimate `d` (m/s^2, per plane) at rest: zero."""
        return jnp.zeros(2)

    def law(self, error: ErrorFilterState, output: ErrorFilterState, obs: Observation, law_state):
        m, lam = self.model, self.lam
        c1 = 2 * self.zeta * lam
        dy = output.derivative
        e = obs.error
        de = obs.reference_rate - dy
        s = de + c1 * e + lam**2 * error.integral
        sat = jnp.clip(s / self.phi, -1.0, 1.0)
        u = (
            obs.reference_accel
            + m.a1 * dy
            + m.a0 * (obs.reference - m.gravity_offset)
            + c1 * de
            + lam**2 * e
            + self.k * sat
            + law_state
        ) / m.b
        bound = jnp.abs(m.b) * self.current_limit
        d = law_state + self.dt * self.gamma * (s - jnp.clip(s, -self.phi, self.phi))
        return u, jnp.clip(d, -bound, bound)
