"""A smooth desired trajectory in front of a controller: `SmoothedReference`."""

from __future__ import annotations

from typing import final

import equinox as eqx
import jax.numpy as jnp
import jax.scipy.linalg
from jaxtyping import Array, Float

from .base import AbstractController, Observation, check_positive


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

    **Arguments:** `inner` (any controller), `omega` (rad/s, default 5: the simulator's
    reference model), `zeta` (default 1)."""

    inner: AbstractController
    omega: Float[Array, ""]
    zeta: Float[Array, ""]
    phi: Float[Array, "2 2"]
    gam: Float[Array, "2"]
    dt: float = eqx.field(static=True)

    def __init__(self, inner: AbstractController, *, omega: float = 5.0, zeta: float = 1.0):
        if not isinstance(inner, AbstractController):
            raise ValueError(f"inner must be a controller, got {type(inner).__name__}")
        check_positive("omega", omega)
        check_positive("zeta", zeta)
        self.inner, self.dt = inner, inner.dt
        w, z = float(omega), float(zeta)
        self.omega, self.zeta = jnp.asarray(w), jnp.asarray(z)
        # exact zero-order hold of (y_d, y_d') with the input r held over the tick
        a = jnp.array([[0.0, 1.0, 0.0], [-(w**2), -2 * z * w, w**2], [0.0, 0.0, 0.0]])
        f = jax.scipy.linalg.expm(a * inner.dt)
        self.phi, self.gam = f[:2, :2], f[:2, 2]

    def init(self) -> SmoothedState:
        return SmoothedState(x=jnp.zeros((2, 2)), started=jnp.zeros(()), inner=self.inner.init())

    def step(
        self, state: SmoothedState, obs: Observation
    ) -> tuple[Float[Array, "2"], SmoothedState]:
        r = obs.reference
        # the first tick starts the trajectory at rest where the wrist is measured to be
        start = jnp.stack([obs.measurement, jnp.zeros_like(r)])
        x = jnp.where(state.started > 0, state.x, start)
        y_d, rate = x[0], x[1]
        accel = self.omega**2 * (r - y_d) - 2 * self.zeta * self.omega * rate
        smooth = Observation(
            reference=y_d,
            reference_rate=rate,
            reference_accel=accel,
            reference_angle=obs.reference_angle,
            measurement=obs.measurement,
        )
        u, inner = self.inner.step(state.inner, smooth)
        x_new = self.phi @ x + self.gam[:, None] * r[None, :]
        return u, SmoothedState(x=x_new, started=jnp.ones(()), inner=inner)
