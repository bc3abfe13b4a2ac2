"""A point on the hand as the controlled output: [`PointOutput`][] and [`point_observation`][]."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from .base import AbstractController, Observation, check_positive


def point_observation(obs: Observation, offset: Float[Array, ""] | float) -> Observation:
    """`obs` seen at the point `offset` (m) beyond disc 5 on the hand's axis: the measurement
    `y_5 + offset theta` (`theta` the seen orientation, `obs.orientation`) and the reference
    `r_5 + offset theta_r` (`theta_r` = `obs.reference_angle`), the model's output at that
    point to first order in the angle (`softwrist._lti.plane_model(output="marker",
    offset=offset)`). The reference's rate and acceleration are passed on as they are (a
    held target's are zero after its first tick). Raises `ValueError` (at trace time) where
    the observation has no orientation."""
    if obs.orientation is None:
        raise ValueError(
            "a point on the hand is formed from the seen orientation: the observation has none "
            "(Observation.orientation is None)"
        )
    seen = (obs.measurement + offset * obs.orientation,
            obs.reference + offset * obs.reference_angle)  # fmt: skip
    return eqx.tree_at(lambda o: (o.measurement, o.reference), obs, seen)


class PointOutput(AbstractController):
    """`inner` regulating the point `offset` (m) beyond disc 5 on the hand's axis instead of
    disc 5: each observation is passed on as [`point_observation`][] forms it, so `inner` must
    be designed for that output (e.g. `softwrist._design.design_pid(output="marker",
    offset=offset)`). Why a point out on the hand holds better through the rig's delay:
    `softwrist._design.design_point_lqg`.

    **Arguments:** `inner` (any controller), `offset` (m, > 0)."""

    inner: AbstractController
    offset: Float[Array, ""]
    dt: float = eqx.field(static=True)

    def __init__(self, inner: AbstractController, offset: float):
        check_positive("offset", offset)
        self.inner = inner
        self.offset = jnp.asarray(offset, dtype=float)
        self.dt = inner.dt

    def init(self) -> eqx.Module:
        return self.inner.init()

    def step(self, state: eqx.Module, obs: Observation) -> tuple[Float[Array, "2"], eqx.Module]:
        return self.inner.step(state, point_observation(obs, self.offset))
