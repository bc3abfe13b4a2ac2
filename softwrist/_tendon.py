"""Motor current -> tendon tension -> bending moment, and the antagonistic pair assignment.

Per motor (tendons 1, 2, 4, 5 in that column order): the commanded current plus the pretension
bias is clipped to ``[0, current_limit]`` (a tendon can only pull: a negative command slackens
it, it never pushes), the motor torque is ``torque_constant * i`` and the tendon tension
``T = torque_constant * i / pulley_radius >= 0``. The plant adds a first-order lag.

A tendon at disc-plane position ``r (y_j, z_j)`` (``TENDON_DIRECTIONS`` times the offset),
terminated at disc 5 and running parallel to the axis, applies to disc 5 an axial compression
``T`` and a bending moment ``r y_j T`` in plane 0 (radial +) and ``r z_j T`` in plane 1
(extension +). Pairs: 1+2 radial, 4+5 ulnar, 1+4 extension, 2+5 flexion.

**Two actuator modes.** *Current-driven* (the paper's model, used by `simulate`, `compare`, the
sweeps and training): `tension_from_current` plus the plant's first-order motor lag
(`WristPlant.step`). *Position-driven* (the rig's steppers, `WristPlant.step_position`): the
spool winds in `x` (m) of tendon, `T = clip(tendon_stiffness (x - tendon_slack_length), 0,
max_tension)` (`tension_from_position`), no lag (the stepper's motion profile is the
firmware's).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from ._params import TENDON_DIRECTIONS, WristParams

# Which motors a positive / negative signed command of each plane pulls. NumPy constants, not
# jnp: a jnp array at import starts the XLA backend, after which jax.distributed.initialize
# (multi-process sweeps) refuses to run.
_PLANE_POSITIVE = np.asarray(TENDON_DIRECTIONS > 0, dtype=float).T  # (2 planes, 4 motors)
_PLANE_NEGATIVE = np.asarray(TENDON_DIRECTIONS < 0, dtype=float).T


def tension_from_current(params: WristParams, currents: Float[ArrayLike, "4"]) -> Float[Array, "4"]:
    """Steady tendon tensions (N, each >= 0) for motor currents (A, any sign)."""
    i = jnp.clip(jnp.asarray(currents) + params.pretension_current, 0.0, params.current_limit)
    return params.torque_constant * i / params.pulley_radius  # pyright: ignore[reportReturnType]


def tension_from_position(
    params: WristParams, wound_in: Float[ArrayLike, "4"]
) -> Float[Array, "4"]:
    """Tendon tensions (N, each in `[0, max_tension]`) of the position-driven mode: spool
    positions `wound_in` (m of tendon wound in from the homed, just-slack position) stretch
    the tendon path of stiffness `tendon_stiffness` (N/m) once the slack `tendon_slack_length`
    (m) is taken up; beyond `max_tension` (the holding torque over the spool radius) the
    stepper stalls. `T = clip(k_s (x - x_0), 0, T_max)`."""
    x = jnp.asarray(wound_in)
    t = params.tendon_stiffness * (x - params.tendon_slack_length)
    return jnp.clip(t, 0.0, params.max_tension)


def position_from_tension(
    params: WristParams, tensions: Float[ArrayLike, "4"]
) -> Float[Array, "4"]:
    """Inverse of [`tension_from_position`][] for tensions in `[0, max_tension]` (N -> m)."""
    return params.tendon_slack_length + jnp.asarray(tensions) / params.tendon_stiffness  # pyright: ignore[reportReturnType]


def moments_from_tension(params: WristParams, tensions: Float[ArrayLike, "4"]) -> Float[Array, "2"]:
    """Bending moments (N m) on disc 5 in the two planes from tendon tensions (N)."""
    return params.tendon_offset * (jnp.asarray(TENDON_DIRECTIONS).T @ jnp.asarray(tensions))  # pyright: ignore[reportReturnType]


def plane_to_motor(command: Float[ArrayLike, "2"]) -> Float[Array, "4"]:
    """Map a signed current command per plane (A) to the four motor currents (A, >= 0).

    Plane 0: positive = radial (tendons 1+2), negative = ulnar (4+5). Plane 1: positive =
    extension (1+4), negative = flexion (2+5). Each tendon of the active pair gets `|u|`, so the
    plane moment is `2 (r / sqrt 2) (k_t / r_p) u`, linear in `u` of either sign.
    """
    u = jnp.asarray(command)
    return jnp.maximum(u, 0.0) @ _PLANE_POSITIVE + jnp.maximum(-u, 0.0) @ _PLANE_NEGATIVE


def plane_moment_per_amp(params: WristParams) -> Float[Array, ""]:
    """Plane moment (N m) per ampere of signed plane command, below saturation."""
    return 2 * params.tendon_offset / jnp.sqrt(2.0) * params.torque_constant / params.pulley_radius  # pyright: ignore[reportReturnType]


def motor_from_plane_moment(
    params: WristParams, moments: Float[ArrayLike, "2"]
) -> Float[Array, "4"]:
    """Motor currents (A, >= 0, not clipped) that give the plane moments (N m) via the pairs."""
    return plane_to_motor(jnp.asarray(moments) / plane_moment_per_amp(params))
