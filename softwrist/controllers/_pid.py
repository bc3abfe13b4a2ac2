"""PID on the tip-deflection error (the paper's data-generating controller)."""

from __future__ import annotations

from typing import final

import equinox as eqx
from jaxtyping import Array, ArrayLike, Float

from .._params import WristParams
from .base import (
    AbstractFilteredController,
    ErrorFilterState,
    Observation,
    as_scalar,
    design_point,
    nominal_model,
    pid_pole_placement,
)

#: The paper's gains (section 5.1, "crude tuning"), read as A/m, A/(m s), A s/m.
PAPER_GAINS = {"kp": 100.0, "ki": 10.0, "kd": 100.0}
#: Default design of [`PID`][]: closed-loop poles `(s + 4)(s + 8)^2` rad/s on the nominal model.
PID_BANDWIDTH = 8.0
PID_DAMPING = 1.0
PID_INTEGRAL_POLE = 4.0
PID_TAU_D = 0.05


@final
class PID(AbstractFilteredController):
    """Discrete PID on the deflection error of each plane (parallel form):

        u_k = sat( Kp e_k + Ki I_k + Kd D_k ),   sat = clip to +-current_limit,

    with `e = y_d - y_o` in m and `u` the signed plane current in A, the clamped integral
    `I_k = clip(I_{k-1} + e_k dt, +-I_max)` and the filtered derivative
    `D_k = a D_{k-1} + (1 - a)(e_k - e_{k-1})/dt`, `a = exp(-dt/tau_d)` (see
    `softwrist.controllers.base`).

    **The paper's gains** (section 5.1) are `Kp = 100`, `Ki = 10`, `Kd = 100`, unitless, from
    "crude tuning" of an unpublished Simulink model. Its controller maps the deflection error
    (m) to motor current (A), so we read them as `Kp = 100 A/m`, `Ki = 10 A/(m s)`,
    `Kd = 100 A s/m` ([`PID.paper`][]): then a 30 deg step (14.7 mm) gives `Kp e = 1.47 A`, at the
    1.5 A limit, the one physically consistent reading (error in mm or rad would saturate the
    motors for any error above 15 um or 15 mrad). **They do not stabilise our plant** (a
    saturated limit cycle; see `tests/test_controllers.py`): the tip deflection of disc 5 is
    *non-collocated* with the tendon moment. The heavy hand (0.35 kg, 70 mm beyond disc 5)
    rotates about its centre of mass in the second bending mode (16.5 Hz, 1.4 % damped), so
    disc 5 moves *against* the moment there: the mode's residue in the deflection response is
    ~-9 times the first mode's, the response has a right-half-plane zero near 35 rad/s and a
    resonance peak of ~0.19 m/A with the opposite sign. `Kd = 100 A s/m` puts the loop
    crossover near `Kd b ~ 500 rad/s` and the loop gain at 16.5 Hz near 2000. No single scale
    factor rescues the paper's ratios (`Ti = Kp/Ki = 10 s`, `Td = Kd/Kp = 1 s`): scaled down
    until the 16.5 Hz loop gain is below one, the proportional and integral actions become so
    weak that the slowest closed-loop pole is near -0.01 rad/s.

    **Default gains** (what `softwrist` calls "PID"): the same structure, gains by pole
    placement on the nominal first-mode model ([`softwrist.controllers.base.nominal_model`][],
    [`pid_pole_placement`][]) at `(s + 4)(s + 8)^2` (rad/s): bandwidth 8 rad/s, a quarter of the
    right-half-plane zero (the usual limit, Åström & Murray, *Feedback Systems*, section 14.4),
    critically damped, integral pole at half the bandwidth. With the default plant this gives
    `Kp ~ 11 A/m`, `Ki ~ 48 A/(m s)`, `Kd ~ 3.6 A s/m`, i.e. the paper's gains scaled by
    ~0.11, ~4.8 and ~0.036.

    **Derivative filter** `tau_d = 0.05 s`: with it the derivative path gives at 16.5 Hz a gain
    `Kd / tau_d ~ 70 A/m` whose phase keeps the resonance stable; 5-10 ms (e.g. Simulink's
    default `N = 100`) lets the second mode go unstable, and above ~0.1 s the filter lag eats the
    phase margin at 8 rad/s. **Anti-windup**: the integral is clamped at
    `I_max = current_limit / Ki` (the integral alone can command the full current, no more), the
    conditional-integration family of Åström & Hägglund, *Advanced PID Control*, section 3.5.

    **Arguments:** `params` (the nominal model for the design and `current_limit`; default
    `WristParams()`), `dt` control period (s), `kp`, `ki`, `kd` (override the design), `tau_d`
    (s), `i_max` (m s; default `current_limit / ki`), `bandwidth`, `damping`, `integral_pole`
    (rad/s, the pole-placement design).
    """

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
        kp: ArrayLike | None = None,
        ki: ArrayLike | None = None,
        kd: ArrayLike | None = None,
        tau_d: float = PID_TAU_D,
        i_max: ArrayLike | None = None,
        bandwidth: float = PID_BANDWIDTH,
        damping: float = PID_DAMPING,
        integral_pole: float = PID_INTEGRAL_POLE,
    ):
        params, self.dt = design_point(
            params, dt, bandwidth=bandwidth, damping=damping, integral_pole=integral_pole
        )
        if kp is None or ki is None or kd is None:
            dkp, dki, dkd = pid_pole_placement(
                nominal_model(params), bandwidth, damping, integral_pole
            )
            kp = dkp if kp is None else kp
            ki = dki if ki is None else ki
            kd = dkd if kd is None else kd
        self.kp, self.kd = as_scalar("kp", kp), as_scalar("kd", kd)
        self.ki = as_scalar("ki", ki, nonneg=True)
        self.tau_d = as_scalar("tau_d", tau_d)
        self.current_limit = as_scalar("current_limit", params.current_limit)
        if i_max is None:
            i_max = self.current_limit / self.ki if float(self.ki) > 0 else 1e3
        self.i_max = as_scalar("i_max", i_max)

    @classmethod
    def paper(
        cls, params: WristParams | None = None, *, dt: float = 1e-3, tau_d: float = 0.01
    ) -> PID:
        """The paper's published gains, `Kp = 100 A/m`, `Ki = 10 A/(m s)`, `Kd = 100 A s/m`,
        with Simulink's default derivative filter (`N = 100`, `tau_d = 0.01 s`). Unstable on
        our plant (see the class docstring); kept for the record and the tests."""
        return cls(params, dt=dt, tau_d=tau_d, **PAPER_GAINS)

    def law(self, error: ErrorFilterState, output: ErrorFilterState, obs: Observation, law_state):
        del output, obs
        return (
            self.kp * error.previous + self.ki * error.integral + self.kd * error.derivative,
            law_state,
        )
