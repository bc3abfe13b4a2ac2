"""The neuro-controller: the paper's MLP (3 hidden tanh layers of 5, 7, 10 neurons).

**Network** (paper, section 5.1 and its eq. (2)): per plane, `u = current_limit tanh(W4 h3 +
b4)`, `h_l = tanh(W_l h_{l-1} + b_l)` with widths 5, 7, 10 (MATLAB's `tansig` is `tanh`); the
same weights serve both planes. The output's `current_limit tanh` keeps the command inside the
motor rating, as the saturated PID data it imitates.

**Features** (`features`):

- `"error"` (paper-faithful): the deflection error alone, `x = e / e_s`. A static map of the
  error is a nonlinear P controller: it cannot hold a bend without an error, which is why the
  paper's neuro-controller shows a large steady-state error (0.019 m).
- `"pid"` (default, our improvement): `x = (e / e_s, I / I_s, D / D_s)` with the clamped
  integral `I_k = clip(I_{k-1} + e_k dt, +-I_max)` and the filtered derivative
  `D_k = a D_{k-1} + (1 - a)(e_k - e_{k-1})/dt`, `a = exp(-dt/tau_d)` — the PID's own signals,
  so the network can represent the PID it is fitted to.

Normalisation scales (defaults): `e_s = 0.02 m` (the tip deflection of a ~40 deg bend, the
largest motion), `I_s = I_max` (the integral's clamp, default the PID's `current_limit / Ki`),
`D_s = 0.1 m/s` (peak tip speed of a 30 deg step at the PID's bandwidth, ~`8 rad/s * 14.7 mm`).

**Output** (`offset`). The error is disc 5's deflection error (`offset` 0, the default), or the
error of the point `offset` m beyond disc 5 on the hand's axis (`y_5 + offset theta` against
`r_5 + offset theta_r`, [`point_observation`][softwrist.controllers.point_observation]), which
the network then regulates itself: the rig's networks, trained on the rig loop's PID of that
point (`softwrist train --rig`). Why a point on the hand holds better through the rig's delay:
`softwrist._design.design_point_lqg`.

**Weight file** (`save_neuro_controller` / `load_neuro_controller`): one file; its first line is
a UTF-8 JSON object `{"format": "softwrist-neuro", "version": 1, "layers": [n_in, 5, 7, 10, 1],
"features", "scales", "dt", "tau_d", "i_max", "current_limit", "note"}` (version 2: a network
of a point on the hand, the same with `"offset"` (m, > 0); a disc-5 network is written as
version 1, so a reader that knows only version 1 refuses a point network rather than run it
on disc 5), the rest is
`equinox.tree_serialise_leaves` of the layers (weights, biases) followed by `scales`, `tau_d`,
`i_max` and `current_limit` (NumPy `.npy` records, no pickle). Written
atomically (`softwrist._atomic.atomic_open`). A wrong format, version
or layer size raises `ValueError`.

**Shipped weights** (`softwrist/data/`): `nn_lm.eqx`, the paper's scheme (features `"pid"`,
trained by Levenberg-Marquardt on the PID closed-loop data set of `softwrist.training`), loaded by
default, and `nn_e2e.eqx`, the same network trained further end to end through the plant
(`softwrist.training.train_e2e`). `softwrist train --method lm|e2e --out softwrist/data`
regenerates them.
"""

from __future__ import annotations

import functools
import json
import math
import os
from importlib import resources
from typing import Any, final

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, PRNGKeyArray

from .._atomic import atomic_open
from .._conventions import FEATURE_SETS
from .._params import WristParams
from ._mlp import TanhMLP
from ._point import point_observation
from .base import (
    AbstractFilteredController,
    ErrorFilterState,
    Observation,
    as_scalar,
    check_dt,
    resolve_params,
)

NEURO_FORMAT = "softwrist-neuro"
NEURO_VERSION = 1
#: the version of a network of a point on the hand (the header's `"offset"`, module docstring).
NEURO_POINT_VERSION = 2
#: the largest point offset (m beyond disc 5) a network may regulate: past the hand.
MAX_OFFSET = 0.5
HIDDEN = (5, 7, 10)
#: features name -> number of network inputs (see `softwrist._conventions.FEATURE_SETS`).
FEATURES = {name: len(cols) for name, cols in FEATURE_SETS.items()}
SHIPPED_WEIGHTS = "nn_lm.eqx"


@final
class NeuroController(AbstractFilteredController):
    """The MLP neuro-controller (module docstring). Build a random one with a `key`, or load a
    weight file with [`load_neuro_controller`][].

    **Arguments:** `key` (weight initialisation, equinox's default uniform init), `params`
    (for `current_limit`), `dt` (s), `features` (`"error"` or `"pid"`), `scales` (per feature,
    in m, m s, m/s), `tau_d` (s), `i_max` (m s), `offset` (m, in `[0, 0.5]`: the point it
    regulates, 0 = disc 5; module docstring).
    """

    mlp: TanhMLP
    scales: Float[Array, " n_in"]
    tau_d: Float[Array, ""]
    i_max: Float[Array, ""]
    current_limit: Float[Array, ""]
    features: str = eqx.field(static=True)
    dt: float = eqx.field(static=True)
    offset: float = eqx.field(static=True)

    def __init__(
        self,
        key: PRNGKeyArray,
        params: WristParams | None = None,
        *,
        dt: float = 1e-3,
        features: str = "pid",
        scales: Any = None,
        tau_d: float = 0.05,
        i_max: float | None = None,
        offset: float = 0.0,
    ):
        params = resolve_params(params)
        if (
            isinstance(offset, bool)
            or not isinstance(offset, (int, float))
            or not 0 <= offset <= MAX_OFFSET
        ):
            raise ValueError(
                f"offset must be a number of metres in [0, {MAX_OFFSET}] (0 = disc 5), got {offset!r}"
            )
        self.offset = float(offset)
        if features not in FEATURES:
            raise ValueError(f"features must be one of {sorted(FEATURES)}, got {features!r}")
        self.dt = check_dt(dt)
        self.features = features
        self.current_limit = as_scalar("current_limit", params.current_limit)
        if i_max is None:
            # the default PID's clamp, current_limit / Ki (Ki ~ 48 A/(m s) on the nominal plant)
            from ._pid import PID

            i_max = float(PID(params, dt=dt).i_max)
        self.i_max = as_scalar("i_max", i_max)
        self.tau_d = as_scalar("tau_d", tau_d)
        n_in = FEATURES[features]
        if scales is None:
            scales = [0.02, i_max, 0.1][:n_in]
        scales = np.asarray(scales, dtype=float)
        if scales.shape != (n_in,) or not np.all(np.isfinite(scales)) or np.any(scales <= 0):
            raise ValueError(
                f"scales must be {n_in} positive numbers for features={features!r}, got {scales}"
            )
        self.scales = jnp.asarray(scales)
        self.mlp = TanhMLP.init((n_in, *HIDDEN, 1), key)

    @property
    def layers(self) -> tuple[eqx.nn.Linear, ...]:
        """The network's layers (`self.mlp.layers`)."""
        return self.mlp.layers

    @property
    def layer_sizes(self) -> list[int]:
        return self.mlp.sizes

    def network(self, x: Float[Array, " n_in"]) -> Float[Array, ""]:
        """The MLP on one plane's normalised features; returns the signed current (A)."""
        return self.current_limit * self.mlp(x)[0]

    def feature_vector(self, f: ErrorFilterState) -> Float[Array, "2 n_in"]:
        """Normalised features of both planes from the filter state (module docstring)."""
        if self.features == "error":
            raw = f.previous[:, None]
        else:
            raw = jnp.stack([f.previous, f.integral, f.derivative], axis=-1)
        return raw / self.scales[None, :]

    def step(self, state, obs: Observation):
        # a network of a point on the hand sees the observation at that point (module docstring)
        return super().step(state, obs if self.offset == 0 else point_observation(obs, self.offset))

    def law(self, error: ErrorFilterState, output: ErrorFilterState, obs: Observation, law_state):
        del output, obs
        return jax.vmap(self.network)(self.feature_vector(error)), law_state


def _config(c: NeuroController, note: str) -> dict[str, Any]:
    point = {} if c.offset == 0 else {"offset": c.offset}
    return {
        "format": NEURO_FORMAT,
        "version": NEURO_VERSION if c.offset == 0 else NEURO_POINT_VERSION,
        **point,
        "layers": c.layer_sizes,
        "features": c.features,
        "scales": [float(s) for s in np.asarray(c.scales)],
        "dt": c.dt,
        "tau_d": float(c.tau_d),
        "i_max": float(c.i_max),
        "current_limit": float(c.current_limit),
        "note": note,
    }


def _skeleton(
    base: WristParams, features: str, scales, *, current_limit, dt, tau_d, i_max, offset=0.0
) -> NeuroController:
    base = base.replace(current_limit=np.asarray(current_limit))
    return NeuroController(
        jax.random.PRNGKey(0),
        base,
        dt=dt,
        features=features,
        scales=scales,
        tau_d=tau_d,
        i_max=i_max,
        offset=offset,
    )


@functools.lru_cache(maxsize=16)
def _default_skeleton(
    features: str, scales: tuple[float, ...], **numbers: float
) -> NeuroController:
    return _skeleton(WristParams(), features, list(scales), **numbers)


def _stored(c: NeuroController) -> tuple:
    # the file's leaf order (version 1): the layers' weights and biases, then scales, tau_d,
    # i_max and current_limit; spelled out so that it does not follow the class's field order
    return (c.mlp, c.scales, c.tau_d, c.i_max, c.current_limit)


def save_neuro_controller(
    path: str | os.PathLike[str], controller: NeuroController, *, note: str = ""
) -> None:
    """Write `controller` to `path` (format in the module docstring), atomically."""
    if not isinstance(controller, NeuroController):
        raise ValueError(f"controller must be a NeuroController, got {type(controller).__name__}")
    header = json.dumps(_config(controller, note)) + "\n"
    with atomic_open(path, "wb") as fh:
        fh.write(header.encode("utf-8"))
        eqx.tree_serialise_leaves(fh, _stored(controller))


def load_neuro_controller(
    path: str | os.PathLike[str] | None = None, params: WristParams | None = None
) -> NeuroController:
    """Load a weight file (default: the shipped `nn_lm.eqx`, see the module docstring).

    `params` only supplies defaults for the skeleton; `current_limit`, scales, `dt`, `tau_d`
    and `i_max` come from the file. **Raises** `ValueError` for a file that is not a
    softwrist-neuro file, has another version, or whose layer sizes or arrays do not match.
    """
    if path is None:
        ref = resources.files("softwrist").joinpath("data", SHIPPED_WEIGHTS)
        with resources.as_file(ref) as p:
            return load_neuro_controller(p, params)
    path = os.fspath(path)
    with open(path, "rb") as fh:
        line = fh.readline()
        try:
            cfg = json.loads(line.decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as err:
            raise ValueError(
                f"{path}: not a softwrist neuro-controller file (bad JSON header)"
            ) from err
        if not isinstance(cfg, dict) or cfg.get("format") != NEURO_FORMAT:
            raise ValueError(
                f"{path}: not a softwrist neuro-controller file (format {cfg.get('format') if isinstance(cfg, dict) else None!r})"
            )
        version = cfg.get("version")
        if version not in (NEURO_VERSION, NEURO_POINT_VERSION) or isinstance(version, bool):
            raise ValueError(
                f"{path}: neuro-controller file version {version!r}, this softwrist reads "
                f"versions {NEURO_VERSION} and {NEURO_POINT_VERSION}"
            )
        offset = cfg.get("offset")
        if version == NEURO_VERSION and offset is not None:
            raise ValueError(
                f"{path}: a version-{NEURO_VERSION} file has no 'offset' (a network of a point "
                f"on the hand is version {NEURO_POINT_VERSION})"
            )
        if version == NEURO_POINT_VERSION and (
            isinstance(offset, bool)
            or not isinstance(offset, (int, float))
            or not 0 < offset <= MAX_OFFSET
        ):
            raise ValueError(
                f"{path}: header 'offset' of a version-{NEURO_POINT_VERSION} file must be a "
                f"number of metres in (0, {MAX_OFFSET}], got {offset!r}"
            )
        features = cfg.get("features")
        if features not in FEATURES:
            raise ValueError(f"{path}: unknown features {features!r}")
        want = [FEATURES[features], *HIDDEN, 1]
        if cfg.get("layers") != want:
            raise ValueError(
                f"{path}: layer sizes {cfg.get('layers')!r}, expected {want} (the paper's 5-7-10 network)"
            )
        base = WristParams() if params is None else params
        numbers = {}
        for key in ("current_limit", "dt", "tau_d", "i_max"):
            v = cfg.get(key)
            if (
                isinstance(v, bool)
                or not isinstance(v, (int, float))
                or not math.isfinite(v)
                or v <= 0
            ):
                raise ValueError(
                    f"{path}: header {key!r} must be a positive finite number, got {v!r}"
                )
            numbers[key] = float(v)
        numbers["offset"] = 0.0 if offset is None else float(offset)
        scales = cfg.get("scales")
        if not (
            isinstance(scales, list)
            and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in scales)
        ):
            raise ValueError(f"{path}: header 'scales' must be a list of numbers, got {scales!r}")
        try:
            if params is None:  # the common case; a skeleton costs ~10 ms of eager JAX
                skeleton = _default_skeleton(features, tuple(float(x) for x in scales), **numbers)
            else:
                skeleton = _skeleton(base, features, scales, **numbers)
        except ValueError as err:
            raise ValueError(f"{path}: {err}") from None
        try:
            mlp, scales, tau_d, i_max, limit = eqx.tree_deserialise_leaves(fh, _stored(skeleton))
        except Exception as err:  # shape/dtype mismatch or truncated file
            raise ValueError(f"{path}: weights do not match the header's network ({err})") from err
        return eqx.tree_at(
            lambda c: (c.mlp, c.scales, c.tau_d, c.i_max, c.current_limit),
            skeleton,
            (mlp, scales, tau_d, i_max, limit),
        )
