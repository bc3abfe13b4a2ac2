"""Model-reference adaptive control with a Lyapunov adaptation law."""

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
    check_positive,
    design_point,
    nominal_model,
)


class MRACState(eqx.Module):
    """Reference-model state `x_m = (y_m, y_m')` (2 planes, 2) and adaptive gains
    `theta = (k_y, k_v, k_r, k_b)` (2 planes, 4)."""

    x_m: Float[Array, "2 2"]
    theta: Float[Array, "2 4"]


@final
class MRAC(AbstractFilteredController):
    """State-feedback MRAC (Ioannou & Sun, *Robust Adaptive Control*, 1996, section 6.3;
    Lavretsky & Wise, *Robust and Adaptive Control*, 2013, chapter 9), per plane.

    Plant (unknown `a0`, `a1`, `b > 0` and load `u_g`): `x' = A x + B (u - u_g)`, `x = (y, y')`
    (the [`SecondOrderModel`][]: `u_g = -a0 y_g / b`, the current that holds the hand's
    weight). Reference
    model `x_m' = A_m x_m + B_m r`, `A_m = [[0, 1], [-w^2, -2 zeta w]]`, `B_m = (0, w^2)`, with
    `r = y_d`. Control `u = k_y y + k_v y' + k_r r + k_b = theta . omega`, `omega = (y, y', r,
    1)`: the constant regressor's gain `k_b` (matching value `u_g`) adapts to the load, without
    which the law has no way to hold the hand (measured before it was added: the idle plane at
    -37.6 deg on the 30 deg step of the credible wrist, against an uncontrolled sag of 41.7 deg).
    With `e = x - x_m` and `P = P^T > 0` solving `A_m^T P + P A_m = -Q`, the Lyapunov function
    `V = e^T P e + |b| (theta - theta*)^T Gamma^{-1} (theta - theta*)` gives `V' = -e^T Q e <= 0`
    under the adaptation law

        theta' = -Gamma omega (e^T P B0) sign(b) - sigma (theta - theta_0),   B0 = (0, 1),

    (this is *not* the MIT rule: it follows from `V`, not from a gradient of `e^2`). For
    robustness to the unmodelled modes, motor lag and noise we add sigma-modification (leakage
    towards the nominal-model gains `theta_0`, Ioannou & Sun section 8.4.1; we write the leakage
    rate `sigma` in 1/s rather than as `sigma Gamma`, since with the large normalised `Gamma` the
    latter makes the explicit Euler update of the leakage itself unstable) and a projection of
    `theta` onto the box `theta_0 +- bound` (clipping after each explicit Euler step).

    **Tuning** (defaults): reference model `w = 5 rad/s`, `zeta = 1` (the module reference model
    of `softwrist._simulate`; 2 % in ~1.2 s), `Q = diag(w^2, 1)` (weights position and rate
    errors alike at the model's bandwidth), `theta_0 = ((a0 - w^2)/b, (a1 - 2 zeta w)/b, w^2/b,
    u_g)` (the matching gains of the nominal model, so adaptation starts from a correct model and
    only has to absorb the error), `Gamma = gamma diag(1, 1/w^2, 1, y_s^2) / y_s^2` with `gamma =
    20 A^2/(m^2 s)`-equivalent and signal scale `y_s = 0.01 m` (normalises `omega e` ~ `y_s^2`;
    the bias's regressor is 1, not ~`y_s`, so its gain is `gamma` and it moves at the same rate
    in amperes as the other terms), `sigma = 0.05 1/s` (a 20 s leak: slow next to the 1.2 s
    model), bounds `+-|theta_0| + 5 A/m` (gains) and `u_g +- I_lim` (bias), `tau_d = 0.05 s` as
    for PID.

    **`adapt_feedback=False`** (the rig's loop, `MRAC_DESIGNS`): the state-feedback gains `k_y`,
    `k_v` keep their nominal matching values `theta_0` and only the reference gain `k_r` and the
    load `k_b` adapt (their rows of `Gamma` are zero; the law above is unchanged for the rest,
    and it is the full law for a plant whose `a0`, `a1` are the model's). The feedback then
    stays the nominal design, whose loop the delay and the unmodelled modes leave stable, while
    the adaptation takes up the load and the input gain. At the rig's 100 Hz with 30 ms of
    delay, adapting `k_y`, `k_v` as well diverged on 10 of the 28 design-set episodes
    (`softwrist.controllers._designs`).
    """

    a_m: Float[Array, "2 2"]
    b_m: Float[Array, "2"]
    pb: Float[Array, "2"]
    theta0: Float[Array, "2 4"]
    bound: Float[Array, "2 4"]
    gamma: Float[Array, "4"]
    sigma: Float[Array, ""]
    tau_d: Float[Array, ""]
    i_max: Float[Array, ""]
    current_limit: Float[Array, ""]
    dt: float = eqx.field(static=True)

    def __init__(
        self,
        params: WristParams | None = None,
        *,
        dt: float = 1e-3,
        omega: float = 5.0,
        zeta: float = 1.0,
        gamma: float = 20.0,
        signal_scale: float = 0.01,
        sigma: float = 0.05,
        tau_d: float = 0.05,
        adapt_feedback: bool = True,
    ):
        params, self.dt = design_point(
            params, dt, omega=omega, zeta=zeta, gamma=gamma, signal_scale=signal_scale
        )
        check_positive("sigma", sigma, allow_zero=True)
        w, z = float(omega), float(zeta)
        self.a_m = jnp.array([[0.0, 1.0], [-(w**2), -2 * z * w]])
        self.b_m = jnp.array([0.0, w**2])
        # P for Q = diag(w^2, 1): solve the 2x2 Lyapunov equation as a 3x3 linear system
        q11, q22 = w**2, 1.0
        a21, a22 = -(w**2), -2 * z * w
        # unknowns (p11, p12, p22): rows from (1,1), (1,2), (2,2) of A^T P + P A = -Q
        lhs = jnp.array([[0.0, 2 * a21, 0.0], [1.0, a22, a21], [0.0, 2.0, 2 * a22]])
        _p11, p12, p22 = jnp.linalg.solve(lhs, jnp.array([-q11, 0.0, -q22]))
        self.pb = jnp.stack([p12, p22])
        m = nominal_model(params)
        gains = jnp.stack([(m.a0 - w**2) / m.b, (m.a1 - 2 * z * w) / m.b, w**2 / m.b])
        u_g = -m.a0 * m.gravity_offset / m.b
        self.theta0 = jnp.concatenate([jnp.broadcast_to(gains, (2, 3)), u_g[:, None]], axis=1)
        limit = jnp.asarray(params.current_limit, dtype=float)
        self.bound = jnp.concatenate(
            [jnp.broadcast_to(jnp.abs(gains) + 5.0, (2, 3)), jnp.full((2, 1), limit)], axis=1
        )
        if not isinstance(adapt_feedback, bool):
            raise ValueError(f"adapt_feedback must be True or False, got {adapt_feedback!r}")
        # adapt_feedback=False: k_y, k_v stay at theta_0 (no adaptation gain), only k_r, k_b adapt
        adapted = jnp.array([1.0, 1.0, 1.0, 1.0] if adapt_feedback else [0.0, 0.0, 1.0, 1.0])
        self.gamma = (
            gamma * adapted * jnp.array([1.0, 1.0 / w**2, 1.0, signal_scale**2]) / signal_scale**2
        )
        self.sigma = jnp.asarray(sigma, dtype=float)
        self.tau_d = as_scalar("tau_d", tau_d)
        self.i_max = jnp.asarray(jnp.inf)  # MRAC integrates nothing of the error
        self.current_limit = as_scalar("current_limit", params.current_limit)

    def law_init(self) -> MRACState:
        return MRACState(x_m=jnp.zeros((2, 2)), theta=self.theta0)

    def law(
        self,
        error: ErrorFilterState,
        output: ErrorFilterState,
        obs: Observation,
        law_state: MRACState,
    ):
        del error
        y, dy, r = obs.measurement, output.derivative, obs.reference
        omega = jnp.stack([y, dy, r, jnp.ones_like(y)], axis=-1)  # (2 planes, 4)
        e = jnp.stack([y, dy], axis=-1) - law_state.x_m  # (2, 2)
        epb = e @ self.pb  # (2,)
        theta = law_state.theta
        g, th0, bnd = self.gamma[None, :], self.theta0, self.bound
        dtheta = -g * omega * epb[:, None] - self.sigma * (theta - th0)
        theta_new = jnp.clip(theta + self.dt * dtheta, th0 - bnd, th0 + bnd)
        u = jnp.sum(theta * omega, axis=-1)
        # reference model, exact for the held r would be nicer; explicit Euler is ample at
        # dt * w = 5e-3
        x_m = law_state.x_m + self.dt * (
            law_state.x_m @ self.a_m.T + r[:, None] * self.b_m[None, :]
        )
        return u, MRACState(x_m=x_m, theta=theta_new)
