"""Export the JAX neuro-controller to the rig's ``softwrist-mlp`` weight format.

The training side (`softwrist.controllers.NeuroController`, equinox) and the rig runtime
(`softwrist_rig.controller.MLPController`, numpy, no JAX) share one controller definition,
specified in ``rig/WEIGHTS.md``. This module translates the first into the second:

| NeuroController                        | MLPSpec                                       |
|----------------------------------------|-----------------------------------------------|
| `layers[l].weight` (out, in), `.bias`  | `weights[l]`, `biases[l]` (float64)            |
| hidden `tanh`, output `limit * tanh`   | `activations = ("tanh",) * L`, `output_scale` |
| `current_limit` (A)                    | `output_scale` (A)                            |
| `features="pid"` / `"error"`           | `("error", "integral", "derivative")` / `("error",)` |
| `scales` (m, m s, m/s)                 | `input_scales`                                |
| `dt`, `tau_d` (s), `i_max` (m s)       | `dt`, `tau_d`, `integral_limit`               |
| `offset` (m; 0 = disc 5)               | `point_offset` (version 2 when > 0)           |

The two feature filters are the same equations (`softwrist.controllers.base`, WEIGHTS.md): a
clamped integral `I_k = clip(I_{k-1} + e_k dt, +-I_max)` and a filtered difference `D_k = a
D_{k-1} + (1 - a)(e_k - e_{k-1})/dt` with `D_0 = 0`; they differ only in floating-point
operation order, so float64 outputs agree to ~1e-15 A (tests/test_export.py asserts 1e-12 A).

**Re-timing** (`dt=` of [`controller_to_spec`][]): the network's inputs are the error, its
integral (m s) and its filtered derivative (m/s), all continuous-time quantities whose discrete
estimates do not depend on the tick length to first order. A network fitted at 1 kHz may
therefore be exported for the rig's slower loop (50-100 Hz) by giving the new period: the
weights are unchanged and the filter constants (`a = exp(-dt/tau_d)`) follow the new `dt`.
This is an approximation (the derivative filter's discretisation and the loop's sampling delay
change); the closed-loop check of the exported controller is `softwrist rig sim`.

Only the numbers move here; the encodings (json / npz / c-header), the hash and every refusal
of a malformed file (wrong format, version, shape, hash) belong to `softwrist_rig.controller`.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from softwrist_rig.controller import ENCODINGS, MLPSpec, load_weights, save_weights

from ._conventions import FEATURE_SETS
from .controllers import NeuroController, TanhMLP

__all__ = [
    "FEATURE_NAMES",
    "controller_to_spec",
    "export_controller",
    "spec_from_layers",
    "spec_to_controller",
]

#: NeuroController `features` -> MLPSpec feature names, in input order.
FEATURE_NAMES: dict[str, tuple[str, ...]] = dict(FEATURE_SETS)
FORMATS = ENCODINGS


def spec_from_layers(
    layers: Sequence[tuple[Any, Any]],
    *,
    features: Sequence[str],
    input_scales: Sequence[float],
    dt: float,
    tau_d: float,
    integral_limit: float,
    current_limit: float,
    metadata: Mapping | None = None,
    point_offset: float = 0.0,
) -> MLPSpec:
    """The adapter below [`controller_to_spec`][]: an MLP given as plain arrays.

    **Arguments:**

    - `layers`: `[(W, b), ...]`, `W` (out, in), `b` (out,); every layer is `tanh`, the last one
      scaled by `current_limit` (the NeuroController's network; paper eq. (2)).
    - `features`: MLPSpec feature names (`"error"`, `"integral"`, `"derivative"`).
    - `input_scales`: (n_in,) divisors (m, m s, m/s). `dt`, `tau_d` (s), `integral_limit` (m s),
      `current_limit` (A). `metadata`: provenance (JSON-able). `point_offset` (m): the point
      on the hand whose error the network takes (0: disc 5's deflection; rig/WEIGHTS.md).

    **Raises** `ValueError` (from `MLPSpec`) naming the inconsistent field or layer.
    """
    if len(layers) == 0:
        raise ValueError("layers must hold at least one (W, b) pair")
    ws, bs = [], []
    for i, pair in enumerate(layers):
        if len(pair) != 2:
            raise ValueError(f"layer {i}: expected a (W, b) pair, got {len(pair)} items")
        ws.append(np.asarray(pair[0], dtype=np.float64))
        bs.append(np.asarray(pair[1], dtype=np.float64))
    return MLPSpec(
        weights=tuple(ws),
        biases=tuple(bs),
        activations=("tanh",) * len(ws),
        output_scale=float(current_limit),
        features=tuple(features),
        input_scales=np.asarray(input_scales, dtype=np.float64),
        dt=float(dt),
        tau_d=float(tau_d),
        integral_limit=float(integral_limit),
        metadata=dict(metadata or {}),
        point_offset=float(point_offset),
    )


def controller_to_spec(
    controller: NeuroController, *, dt: float | None = None, metadata: Mapping | None = None
) -> MLPSpec:
    """The [`NeuroController`][]'s network and feature filter as an `MLPSpec` (float64).

    **Arguments:** `controller`; `dt`: export for another control period (s; default the
    controller's own, see "Re-timing" in the module docstring); `metadata`: extra provenance,
    merged over `{"source": "softwrist.NeuroController", "trained_dt": ...}`.
    """
    if not isinstance(controller, NeuroController):
        raise ValueError(f"controller must be a NeuroController, got {type(controller).__name__}")
    layers = []
    for i, layer in enumerate(controller.layers):
        if layer.bias is None:
            raise ValueError(f"layer {i} has no bias; the softwrist-mlp format needs one per layer")
        layers.append((np.asarray(layer.weight), np.asarray(layer.bias)))
    meta = {"source": "softwrist.NeuroController", "trained_dt": controller.dt}
    meta.update(metadata or {})
    return spec_from_layers(
        layers,
        features=FEATURE_NAMES[controller.features],
        input_scales=np.asarray(controller.scales),
        dt=controller.dt if dt is None else dt,
        tau_d=float(controller.tau_d),
        integral_limit=float(controller.i_max),
        current_limit=float(controller.current_limit),
        metadata=meta,
        point_offset=controller.offset,
    )


def spec_to_controller(spec: MLPSpec, params=None) -> NeuroController:
    """The inverse of [`controller_to_spec`][], for specs of the NeuroController's shape (every
    layer tanh, hidden 5-7-10, features `("error",)` or all three in order). Used to run an
    exported file in the pure-JAX closed loop. **Raises** `ValueError` for other specs."""
    import equinox as eqx
    import jax

    from ._params import WristParams

    by_names = {v: k for k, v in FEATURE_NAMES.items()}
    if spec.features not in by_names:
        raise ValueError(
            f"features {spec.features} have no NeuroController equivalent ({sorted(by_names)})"
        )
    if any(a != "tanh" for a in spec.activations):
        raise ValueError(f"NeuroController layers are all tanh, got {spec.activations}")
    base = WristParams() if params is None else params
    base = base.replace(current_limit=np.asarray(spec.output_scale))
    skel = NeuroController(
        jax.random.PRNGKey(0), base, dt=spec.dt, features=by_names[spec.features],
        scales=spec.input_scales, tau_d=spec.tau_d, i_max=spec.integral_limit,
        offset=float(spec.point_offset),
    )  # fmt: skip
    if tuple(skel.layer_sizes) != tuple(spec.layer_sizes):
        raise ValueError(
            f"layer sizes {spec.layer_sizes} differ from the NeuroController's {skel.layer_sizes}"
        )
    mlp = TanhMLP.from_arrays(spec.weights, spec.biases, spec.activations)
    return eqx.tree_at(lambda c: c.mlp, skel, mlp)


def export_controller(
    neuro_controller: NeuroController,
    path: str | os.PathLike[str],
    format: str | None = None,
    *,
    dt: float | None = None,
    metadata: Mapping | None = None,
    verify: bool = True,
) -> Path:
    """Write `neuro_controller` as a ``softwrist-mlp`` file (atomically, by `save_weights`).

    **Arguments:** `path`; `format`: `"json"`, `"npz"` or `"c-header"` (default from the
    suffix: `.json`, `.npz`, `.h`); `dt`, `metadata`: as [`controller_to_spec`][]; `verify`:
    read the file back with `load_weights` (which checks format, version, shapes and hash) and
    compare its hash with the exported spec's.

    **Returns:** the path written. **Raises** `ValueError` for an unknown format or a file that
    does not read back to the same controller.
    """
    if format is not None and format not in FORMATS:
        raise ValueError(f"unknown export format {format!r}; choose from {', '.join(FORMATS)}")
    spec = controller_to_spec(neuro_controller, dt=dt, metadata=metadata)
    out = save_weights(path, spec, format=format)
    if verify:
        back = load_weights(out)
        if back.sha256 != spec.sha256:
            raise ValueError(f"{out}: read back with hash {back.sha256}, exported {spec.sha256}")
    return Path(out)
