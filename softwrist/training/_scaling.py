"""Input/target scaling of the supervised trainers (MATLAB `mapminmax`, see `._data`)."""

from __future__ import annotations

from typing import Any, final

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float


@final
class MinMaxScaling(eqx.Module):
    """MATLAB `mapminmax` constants: `x_n = g·(x − x_min) − 1` maps `[x_min, x_max]` to `[−1, 1]`.

    **Arguments:**

    - `x_min`, `x_gain`: input minimum (physical units, e.g. m) and gain `2/(x_max − x_min)`,
        shape `(n_in,)`.
    - `y_min`, `y_gain`: the same for the targets (e.g. A), shape `(n_out,)`.
    """

    x_min: Float[Array, " n_in"]
    x_gain: Float[Array, " n_in"]
    y_min: Float[Array, " n_out"]
    y_gain: Float[Array, " n_out"]

    def normalise_x(self, x: Float[Array, " n_in"]) -> Float[Array, " n_in"]:
        return self.x_gain * (x - self.x_min) - 1.0

    def normalise_y(self, y: Float[Array, " n_out"]) -> Float[Array, " n_out"]:
        return self.y_gain * (y - self.y_min) - 1.0

    def denormalise_y(self, y_n: Float[Array, " n_out"]) -> Float[Array, " n_out"]:
        return (y_n + 1.0) / self.y_gain + self.y_min


def _gain(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    span = hi - lo
    # A constant column carries no information; gain 1 keeps the map finite (mapminmax does too).
    return np.where(span > 0, 2.0 / np.where(span > 0, span, 1.0), 1.0)


def _fit_scaling(x: np.ndarray, y: np.ndarray, normalise: bool, dtype) -> MinMaxScaling:
    if normalise:
        x_min, y_min = x.min(axis=0), y.min(axis=0)
        x_gain, y_gain = _gain(x_min, x.max(axis=0)), _gain(y_min, y.max(axis=0))
    else:  # identity map: g = 1, x_min = −1
        x_min, x_gain = -np.ones(x.shape[1]), np.ones(x.shape[1])
        y_min, y_gain = -np.ones(y.shape[1]), np.ones(y.shape[1])
    return MinMaxScaling(*(jnp.asarray(a, dtype=dtype) for a in (x_min, x_gain, y_min, y_gain)))


@final
class ScaledModel(eqx.Module):
    """A network trained on normalised data, called in physical units.

    **Arguments:**

    - `model`: the trained Module, `(n_in,) → (n_out,)` in normalised units (`[−1, 1]`).
    - `scaling`: the `MinMaxScaling` used in training.

    Calling it with one physical input `(n_in,)` returns one physical output `(n_out,)`.
    """

    model: Any
    scaling: MinMaxScaling

    def __call__(self, x: Float[Array, " n_in"]) -> Float[Array, " n_out"]:
        return self.scaling.denormalise_y(self.model(self.scaling.normalise_x(x)))
