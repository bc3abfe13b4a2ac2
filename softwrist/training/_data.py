"""Data validation, division and the metrics both supervised trainers record.

**Data handling (as MATLAB's `fitnet` defaults).**

- *Division* (`dividerand`): the samples are shuffled with `key` and split into training,
  validation and test sets by the fractions `split` (default 0.70/0.15/0.15, MATLAB's default).
- *Normalisation* (`mapminmax`): every input and every target column is mapped affinely to
  `[−1, 1]` using its minimum and maximum over **all** samples (MATLAB processes the whole data
  set before dividing it). A constant column gets gain 1. The network is trained on normalised
  data, but the trainers return a `ScaledModel` whose call takes and returns *physical* units
  (metres in, amperes out): `ScaledModel.model` is the trained network in normalised units and
  `ScaledModel.scaling` the `MinMaxScaling` constants. To deploy a bare MLP, fold the scaling into
  its first and last `Linear`: `W₁' = W₁·diag(g_x)`, `b₁' = b₁ + W₁(−g_x ⊙ x_min − 1)` for the
  input and `W_L' = diag(1/g_y)·W_L`, `b_L' = (b_L + 1)/g_y + y_min` for the output.
- *Errors*: all recorded MSEs are in physical target units squared (A²); the LM update itself
  minimises the sum of squared *normalised* residuals (identical up to a constant factor for one
  output).
"""

from __future__ import annotations

from typing import final

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike

from ._scaling import MinMaxScaling, _fit_scaling


@final
class _Data(eqx.Module):
    # Normalised training/validation/test/all data; the all-data targets are physical.
    x_tr: Array
    y_tr: Array
    x_va: Array
    y_va: Array
    x_te: Array
    y_te: Array
    x_all: Array
    y_all: Array
    scaling: MinMaxScaling


def _as_2d(name: str, a: ArrayLike) -> np.ndarray:
    try:
        arr = np.asarray(a, dtype=float)
    except (TypeError, ValueError) as err:
        raise ValueError(f"`{name}` must be a numeric array, got {type(a).__name__}") from err
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2:
        raise ValueError(
            f"`{name}` must have shape (n_samples,) or (n_samples, n), got {arr.shape}"
        )
    if arr.shape[0] == 0:
        raise ValueError(f"`{name}` has no samples")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"`{name}` contains NaN or inf")
    return arr


def _check_split(split: tuple[float, float, float], n: int) -> tuple[int, int, int]:
    try:
        fr = tuple(float(s) for s in split)
    except (TypeError, ValueError) as err:
        raise ValueError(f"`split` must be three fractions, got {split!r}") from err
    if len(fr) != 3 or any(not np.isfinite(f) or f < 0 for f in fr):
        raise ValueError(f"`split` must be three non-negative fractions, got {split!r}")
    if abs(sum(fr) - 1.0) > 1e-9:
        raise ValueError(f"`split` must sum to 1, got {split!r} (sum {sum(fr)})")
    n_tr, n_va = round(fr[0] * n), round(fr[1] * n)
    n_va = min(n_va, n - n_tr)
    n_te = n - n_tr - n_va
    if n_tr < 1 or (fr[1] > 0 and n_va < 1) or (fr[2] > 0 and n_te < 1):
        raise ValueError(f"`split` {split!r} leaves an empty subset for {n} samples")
    return n_tr, n_va, n_te


def _prepare(model, x, y, split, key, normalise):
    x_np, y_np = _as_2d("x", x), _as_2d("y", y)
    if x_np.shape[0] != y_np.shape[0]:
        raise ValueError(
            f"`x` and `y` must have the same number of samples, got {x_np.shape[0]} and "
            f"{y_np.shape[0]}"
        )
    n = x_np.shape[0]
    n_tr, n_va, _n_te = _check_split(split, n)
    leaves = jax.tree_util.tree_leaves(eqx.filter(model, eqx.is_inexact_array))
    if not leaves:
        raise ValueError("`model` has no inexact-array parameters to train")
    dtype = jnp.result_type(*leaves)
    try:
        out = eqx.filter_eval_shape(model, jax.ShapeDtypeStruct((x_np.shape[1],), dtype))
    except Exception as err:
        raise ValueError(
            f"`model` cannot be called on one input of shape ({x_np.shape[1]},)"
        ) from err
    if getattr(out, "shape", None) != (y_np.shape[1],):
        raise ValueError(
            f"`model` maps ({x_np.shape[1]},) to {getattr(out, 'shape', out)}, targets need "
            f"({y_np.shape[1]},)"
        )
    perm = np.asarray(jax.random.permutation(key, n))
    subset = np.empty(n, dtype=np.int8)
    subset[perm[:n_tr]], subset[perm[n_tr : n_tr + n_va]], subset[perm[n_tr + n_va :]] = 0, 1, 2
    scaling = _fit_scaling(x_np, y_np, normalise, dtype)
    x_all = jax.vmap(scaling.normalise_x)(jnp.asarray(x_np, dtype=dtype))
    y_all_n = jax.vmap(scaling.normalise_y)(jnp.asarray(y_np, dtype=dtype))
    idx = [perm[:n_tr], perm[n_tr : n_tr + n_va], perm[n_tr + n_va :]]
    data = _Data(
        x_all[idx[0]], y_all_n[idx[0]], x_all[idx[1]], y_all_n[idx[1]], x_all[idx[2]],
        y_all_n[idx[2]], x_all, jnp.asarray(y_np, dtype=dtype), scaling,
    )  # fmt: skip
    return data, subset, y_np, dtype


# --------------------------------------------------------------------------------------------
# Shared metrics
# --------------------------------------------------------------------------------------------


def _pearson(a: Array, b: Array) -> Array:
    a, b = a.reshape(-1), b.reshape(-1)
    da, db = a - jnp.mean(a), b - jnp.mean(b)
    return jnp.sum(da * db) / jnp.sqrt(jnp.sum(da * da) * jnp.sum(db * db))


def _phys_mse(model, x_n: Array, y_n: Array, scaling: MinMaxScaling) -> Array:
    # Errors in physical units: (ŷ_n − y_n)/g_y per output.
    if x_n.shape[0] == 0:
        return jnp.array(jnp.nan, dtype=y_n.dtype)
    err = jax.vmap(lambda xi, yi: (model(xi) - yi) / scaling.y_gain)(x_n, y_n)
    return jnp.mean(err * err)


def _metrics(model, data: _Data) -> dict[str, Array]:
    s = data.scaling
    out_all = jax.vmap(lambda xi: s.denormalise_y(model(xi)))(data.x_all)
    return {
        "train_mse": _phys_mse(model, data.x_tr, data.y_tr, s),
        "val_mse": _phys_mse(model, data.x_va, data.y_va, s),
        "test_mse": _phys_mse(model, data.x_te, data.y_te, s),
        "r_all": _pearson(out_all, data.y_all),
    }


def _final_regression(model, data: _Data, subset: np.ndarray, y_np: np.ndarray):
    outputs = np.asarray(_physical_outputs(model, data))
    rs = []
    for k in range(3):
        m = subset == k
        rs.append(float(_np_pearson(outputs[m], y_np[m])) if m.sum() > 1 else float("nan"))
    rs.append(float(_np_pearson(outputs, y_np)))
    return outputs, rs


@eqx.filter_jit
def _physical_outputs(model, data: _Data) -> Array:
    return jax.vmap(lambda xn: data.scaling.denormalise_y(model(xn)))(data.x_all)


def _np_pearson(a: np.ndarray, b: np.ndarray) -> float:
    a, b = a.reshape(-1) - a.mean(), b.reshape(-1) - b.mean()
    den = np.sqrt((a * a).sum() * (b * b).sum())
    return float((a * b).sum() / den) if den > 0 else float("nan")


@eqx.filter_jit
def _eval_metrics(model, data: _Data):
    return _metrics(model, data)
