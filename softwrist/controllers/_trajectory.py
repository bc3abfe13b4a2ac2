"""A smooth desired trajectory in front of a controller: `SmoothedReference`."""

from __future__ import annotations

from typing import final

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from .._params import WristParams
from .base import (
    AbstractController,
    Observation,
    SecondOrderModel,
    as_scalar,
    check_positive,
    nominal_model,
    reference_model_zoh,
)

#: The two-degree-of-freedom loop's reference model (`SmoothedReference(omega=..., zeta=...,
#: feedforward=params)`; `softwrist simulate --feedforward`): 10 rad/s, zeta 0.9, which settles
#: in 0.470 s with 0.15 % overshoot. Chosen at 1 kHz on the nominal 30 deg steps behind the
#: shipped `nn_e2e`, for issue 9's target (settling <= 0.5 s, tracking RMSE <= 0.3 mm, a
#: reference model inside 0.5 s): critically damped at 12 rad/s the loop tracked to 0.32 mm, at
#: zeta 0.8-0.85 it overshot past the 2 % band (benchmarks/nominal-ff-2026-12-24.md).
FEEDFORWARD_REFERENCE: dict[str, float] = {"omega": 10.0, "zeta": 0.9}


class SmoothedState(eqx.Module):
    """The trajectory generator's state `x = (y_d, y_d')` (2 states, 2 planes), whether it has
    seen its first tick (`started`, (), 0 or 1), and the wrapped controller's state."""

    x: Float[Array, "2 2"]
    started: Float[Array, ""]
    inner: eqx.Module


@final
class SmoothedReference(AbstractController):
    """`inner` fed a smooth desired trajectory instead of the raw target: per plane the
    critically damped model `y_d'' = omega^2 (r - y_d) - 2 zeta omega y_d'` of the target `r`
    (`obs.reference`, held over each tick, discretised exactly), whose `y_d`, `y_d'`, `y_d''`
    replace the observation's `reference`, `reference_rate` and `reference_accel` (the
    measurement and the target angle are passed on as they are). It starts at rest at the first
    measurement it sees (as the simulator's own prefilter starts where the wrist is held), so a
    step is followed from the wrist's position, not jumped to.

    It is the scenario's prefilter (`Scenario.prefilter`) carried by the controller, so that it
    goes where the controller goes (a sweep, the rig) without the scenario having to ask for it.
    Give it the raw target (`Scenario.prefilter` off, the default): a prefiltered one would be
    filtered twice.

    **Feed-forward** (`feedforward=params`): the current that makes the nominal first-mode
    model ([`nominal_model`][]`(params)`, `y'' + a1 y' + a0 (y - y_g) = b u`) follow that
    trajectory, `u_ff = (y_d'' + a1 y_d' + a0 (y_d - y_g)) / b`, evaluated at the middle of the
    tick over which it is held, is added to `inner`'s current (the sum limited to
    `params.current_limit`), so that `inner` is left only the model's error to correct: a
    two-degree-of-freedom loop. On the model itself it follows a 3 cm step's trajectory to
    1.5e-5 of the step (evaluated at the tick's start, the held current lags half a tick:
    1.8e-4 m). The model leaves out the higher modes, which give the disc-5 deflection its
    right-half-plane zero (docs/model.md), and the 10 ms motor lag; adding the lag's term
    `tau u_ff'` was tried and made the worst of the four 30 deg steps worse
    (`benchmarks/nominal-ff-2026-12-24.md`).

    **Arguments:** `inner` (any controller), `omega` (rad/s, default 5: the simulator's
    reference model), `zeta` (default 1), `feedforward` (default `None`: none; else the
    `WristParams` whose nominal model it inverts)."""

    inner: AbstractController
    omega: Float[Array, ""]
    zeta: Float[Array, ""]
    phi: Float[Array, "2 2"]
    gam: Float[Array, "2"]
    phi_half: Float[Array, "2 2"]
    gam_half: Float[Array, "2"]
    model: SecondOrderModel | None
    current_limit: Float[Array, ""] | None
    dt: float = eqx.field(static=True)

    def __init__(
        self,
        inner: AbstractController,
        *,
        omega: float = 5.0,
        zeta: float = 1.0,
        feedforward: WristParams | None = None,
    ):
        if not isinstance(inner, AbstractController):
            raise ValueError(f"inner must be a controller, got {type(inner).__name__}")
        check_positive("omega", omega)
        check_positive("zeta", zeta)
        if feedforward is not None and not isinstance(feedforward, WristParams):
            raise ValueError(
                f"feedforward must be WristParams or None, got {type(feedforward).__name__}"
            )
        self.inner, self.dt = inner, inner.dt
        if feedforward is None:
            self.model, self.current_limit = None, None
        else:
            self.model = nominal_model(feedforward)
            self.current_limit = as_scalar("current_limit", feedforward.current_limit)
        self.omega, self.zeta = jnp.asarray(float(omega)), jnp.asarray(float(zeta))
        self.phi, self.gam = reference_model_zoh(omega, zeta, inner.dt)
        self.phi_half, self.gam_half = reference_model_zoh(omega, zeta, 0.5 * inner.dt)

    def _accel(self, r, y, rate):
        # the trajectory's y_d'' (the model's right-hand side)
        return self.omega**2 * (r - y) - 2 * self.zeta * self.omega * rate

    def trajectory_state(
        self, state: SmoothedState, measurement: Float[Array, "2"]
    ) -> Float[Array, "2 2"]:
        """The trajectory's `(y_d, y_d')` at this tick: the state's, or on the first tick at
        rest at the `measurement` (m), where the wrist is measured to be."""
        start = jnp.stack([measurement, jnp.zeros_like(measurement)])
        return jnp.where(state.started > 0, state.x, start)

    def midtick(
        self, x: Float[Array, "2 2"], r: Float[Array, "2"]
    ) -> tuple[Float[Array, "2"], Float[Array, "2"], Float[Array, "2"]]:
        """The trajectory half a tick on from the state `x = (y_d, y_d')` towards the target
        `r`: `(y_d, y_d', y_d'')` there, where a current held over the tick inverts a model to
        O(dt^2) (a feed-forward's evaluation point)."""
        y_h, rate_h = self.phi_half @ x + self.gam_half[:, None] * r[None, :]
        return y_h, rate_h, self._accel(r, y_h, rate_h)

    def init(self) -> SmoothedState:
        return SmoothedState(x=jnp.zeros((2, 2)), started=jnp.zeros(()), inner=self.inner.init())

    def step(
        self, state: SmoothedState, obs: Observation
    ) -> tuple[Float[Array, "2"], SmoothedState]:
        r = obs.reference
        x = self.trajectory_state(state, obs.measurement)
        y_d, rate = x[0], x[1]
        accel = self._accel(r, y_d, rate)
        smooth = Observation(
            reference=y_d,
            reference_rate=rate,
            reference_accel=accel,
            reference_angle=obs.reference_angle,
            measurement=obs.measurement,
            raw_measurement=obs.raw_measurement,
            orientation=obs.orientation,
        )
        u, inner = self.inner.step(state.inner, smooth)
        if self.model is not None and self.current_limit is not None:
            # the trajectory half a tick on: the current held over the tick is the model's
            # inverse at the tick's middle, which follows it to O(dt^2), not O(dt)
            u_ff = self.model.inverse(*self.midtick(x, r))
            u = jnp.clip(u + u_ff, -self.current_limit, self.current_limit)
        x_new = self.phi @ x + self.gam[:, None] * r[None, :]
        return u, SmoothedState(x=x_new, started=jnp.ones(()), inner=inner)
