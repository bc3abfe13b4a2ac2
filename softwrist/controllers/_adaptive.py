"""The adaptive neuro-controller: a trained [`NeuroController`][] whose output layer is corrected
online from the tracking error (the paper's "adaptive neuro-controller", section 1 and 6).

**Law** (per plane `p`, every tick). With the fixed network's last hidden layer
`h_p = h_3(x_p)` (10,) and the regressor `phi_p = (h_p, 1)` (11,), the command is

    u_p = current_limit * tanh(W_4 h_p + b_4 + theta_p . phi_p),

and the correction `theta_p` (11,), carried in the controller state, follows the normalised
gradient (MIT-rule / Lyapunov-type) update of a last-layer adaptive element,

    theta_p <- Proj( theta_p + dt * gamma * (e_m,p / e_s) * phi_p / (1 + phi_p . phi_p) ),

`e_m,p = y_m,p - y_o,p` (m) the *tracking* error against a reference model run inside the
controller (the simulator's critically damped second-order model `y_m'' + 2 zeta w y_m' + w^2 y_m
= w^2 y_d`, default `w = 5 rad/s`, `zeta = 1`, exact zero-order-hold discretisation, started at
the first measurement), `e_s` the network's error scale (m). Adapting on `y_m - y_o` rather than
on `y_d - y_o` leaves the correction at rest while the plant follows the model the network was
trained to follow (`nn_e2e`), and drives it only by the deviation a changed plant or a load
causes — on the raw error the bias term winds up during every step transient and adds overshoot
(measured: 14 % on the nominal 30 deg step at `gamma = 1`). It uses only the
sign of the plant's static gain (more current in a plane bends it further that way, `du/de > 0`
for the loop), as the last-layer adaptive laws of Lewis, Jagannathan & Yesildirek, *Neural
Network Control of Robot Manipulators and Nonlinear Systems* (1999), ch. 4, do. The
normalisation `1 + |phi|^2` bounds the effective learning rate by `gamma` whatever the
regressor (Ioannou & Sun, *Robust Adaptive Control*, section 4.3: normalised gradient), and
`Proj` scales `theta_p` back onto the ball `|theta_p| <= theta_max` (parameter projection, ibid.
section 4.11.3), so the correction stays bounded under persistent disturbances.

Because `phi` contains a constant 1, a persistent error drives the bias correction like an extra
integrator: near `z = 0` its gain is about `current_limit * gamma / (e_s (1 + |phi|^2))`
A/(m s). The default `gamma = 1` 1/s gives ~5-20 A/(m s), below the PID's `Ki ~ 48 A/(m s)` so the
adaptation is slower than the loop it corrects (time-scale separation); `theta_max = 1` lets it
add up to about `tanh(1) ~ 0.76` of the current limit.
"""

from __future__ import annotations

from typing import final

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from ._designs import RIG_DT
from ._neuro import NeuroController
from .base import (
    AbstractFilteredController,
    ErrorFilterState,
    Observation,
    check_positive,
    reference_model_zoh,
)

__all__ = [
    "SHIPPED_NETWORKS",
    "AdaptiveLawState",
    "AdaptiveNeuroController",
    "load_shipped_network",
]


class AdaptiveLawState(eqx.Module):
    """The last-layer correction `theta` (2 planes, 11 = 10 + bias), the reference-model state
    `model` (2 states `(y_m, y_m')`, 2 planes; m, m/s) and a flag `(2,)` that is 0 until the
    first measurement (where the model starts)."""

    theta: Float[Array, "2 11"]
    model: Float[Array, "2 2"]
    started: Float[Array, "2"]


@final
class AdaptiveNeuroController(AbstractFilteredController):
    """[`NeuroController`][] `base` plus the online last-layer correction (module docstring).

    **Arguments:** `base` (the trained network; its weights stay fixed), `gamma` (1/s, adaptation
    gain, > 0), `theta_max` (bound on each plane's correction norm, > 0), `omega` (rad/s) and
    `zeta` of the reference model.
    """

    base: NeuroController
    gamma: Float[Array, ""]
    theta_max: Float[Array, ""]
    model_phi: Float[Array, "2 2"]
    model_gamma: Float[Array, "2"]
    dt: float = eqx.field(static=True)

    def __init__(
        self,
        base: NeuroController,
        *,
        gamma: float = 1.0,
        theta_max: float = 1.0,
        omega: float = 5.0,
        zeta: float = 1.0,
    ):
        if not isinstance(base, NeuroController):
            raise ValueError(f"base must be a NeuroController, got {type(base).__name__}")
        for name, v in (
            ("gamma", gamma),
            ("theta_max", theta_max),
            ("omega", omega),
            ("zeta", zeta),
        ):
            check_positive(name, v)
        self.base = base
        self.gamma = jnp.asarray(gamma, dtype=float)
        self.theta_max = jnp.asarray(theta_max, dtype=float)
        self.dt = base.dt
        # exact ZOH of (y_m, y_m') with input y_d
        self.model_phi, self.model_gamma = reference_model_zoh(omega, zeta, self.dt)

    # the feature filter is the base network's
    @property
    def tau_d(self) -> Float[Array, ""]:
        return self.base.tau_d

    @property
    def i_max(self) -> Float[Array, ""]:
        return self.base.i_max

    @property
    def current_limit(self) -> Float[Array, ""]:
        return self.base.current_limit

    def law_init(self) -> AdaptiveLawState:
        return AdaptiveLawState(
            theta=jnp.zeros((2, 11)), model=jnp.zeros((2, 2)), started=jnp.zeros(2)
        )

    def law(
        self,
        error: ErrorFilterState,
        output: ErrorFilterState,
        obs: Observation,
        law_state: AdaptiveLawState,
    ):
        del output
        b = self.base
        # the model starts at the first measurement, at rest
        start = jnp.stack([obs.measurement, jnp.zeros(2)])
        xm = jnp.where(law_state.started[None, :] > 0, law_state.model, start)
        h = jax.vmap(b.mlp.hidden)(b.feature_vector(error))  # (2, 10)
        phi = jnp.concatenate([h, jnp.ones((2, 1), dtype=h.dtype)], axis=1)  # (2, 11)
        z = jax.vmap(lambda hp: b.mlp.head(hp)[0])(h) + jnp.sum(law_state.theta * phi, axis=1)
        u = b.current_limit * b.mlp.output(z)
        e_n = (xm[0] - obs.measurement) / b.scales[0]
        norm = 1.0 + jnp.sum(phi * phi, axis=1)
        theta = law_state.theta + self.dt * self.gamma * (e_n / norm)[:, None] * phi
        size = jnp.sqrt(jnp.sum(theta * theta, axis=1))
        theta = theta * jnp.minimum(1.0, self.theta_max / jnp.maximum(size, 1e-300))[:, None]
        xm = self.model_phi @ xm + self.model_gamma[:, None] * obs.reference[None, :]
        return u, AdaptiveLawState(theta=theta, model=xm, started=jnp.ones(2))


#: The shipped trained networks (`softwrist/data/<name>.eqx`, `save_neuro_controller` format),
#: reproduced by `softwrist train --method lm|e2e --out softwrist/data`; each also for the
#: rig's loop (`<name>_rig.eqx`, dt = `RIG_DT`, `softwrist train --method lm|e2e --rig`).
SHIPPED_NETWORKS = ("nn_lm", "nn_e2e")
#: control period (s) -> file suffix of the shipped variant for that loop
SHIPPED_LOOPS = {1e-3: "", RIG_DT: "_rig"}


def load_shipped_network(name: str, params=None, dt: float = 1e-3) -> NeuroController:
    """The shipped trained [`NeuroController`][] `name` (`"nn_lm"`: PID data + LM; `"nn_e2e"`:
    then end to end through the plant) for the loop of period `dt` (s): 1 ms (default) or the
    rig's `RIG_DT` (trained with its 3 ticks of delay and 0.2 mm of noise). `params` as in
    `load_neuro_controller`. **Raises** `ValueError` for another name or `dt`."""
    from importlib import resources

    from ._neuro import load_neuro_controller

    if name not in SHIPPED_NETWORKS:
        raise ValueError(f"name must be one of {SHIPPED_NETWORKS}, got {name!r}")
    suffix = next((v for k, v in SHIPPED_LOOPS.items() if abs(dt - k) <= 1e-9 * k), None)
    if suffix is None:
        raise ValueError(
            f"the shipped {name} networks run at dt in {sorted(SHIPPED_LOOPS)} s, not {dt} s "
            "(softwrist train makes one for another loop)"
        )
    ref = resources.files("softwrist").joinpath("data", f"{name}{suffix}.eqx")
    with resources.as_file(ref) as path:
        nn = load_neuro_controller(path, params)
    if abs(nn.dt - dt) > 1e-9 * dt:
        raise ValueError(f"the shipped {name}{suffix}.eqx runs at dt = {nn.dt} s, not {dt} s")
    return nn
