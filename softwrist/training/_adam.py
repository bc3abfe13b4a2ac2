"""The optax Adam baseline of the supervised trainers (same data handling as `train_lm`)."""

from __future__ import annotations

from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax
from jaxtyping import ArrayLike, Float, PRNGKeyArray

from ._data import _Data, _eval_metrics, _final_regression, _metrics, _prepare
from ._history import AdamHistory, EpochLog
from ._scaling import ScaledModel


@eqx.filter_jit
def _adam_epoch(model, opt_state, learning_rate, key, data: _Data, batch_size: int | None):
    """One Adam epoch (full batch, or a scan over shuffled mini-batches): grads and updates."""
    params, static = eqx.partition(model, eqx.is_inexact_array)
    # Built inside the trace so the learning rate is a traced value (no recompiles per call).
    optimiser = optax.adam(learning_rate)

    def loss(p, xb, yb):
        m = eqx.combine(p, static)
        err = jax.vmap(m)(xb) - yb
        return jnp.mean(err * err)

    def update(carry, batch):
        p, s = carry
        g = jax.grad(loss)(p, *batch)
        with jax.numpy_dtype_promotion("standard"):  # optax mixes its int32 step count with floats
            upd, s = optimiser.update(g, s, p)
        gnorm = optax.tree.norm(g)
        return (optax.apply_updates(p, upd), s), gnorm

    n = data.x_tr.shape[0]
    if batch_size is None or batch_size >= n:
        (params, opt_state), gnorm = update((params, opt_state), (data.x_tr, data.y_tr))
    else:
        n_b = n // batch_size  # the last incomplete batch of each shuffle is dropped
        perm = jax.random.permutation(key, n)[: n_b * batch_size].reshape(n_b, batch_size)
        (params, opt_state), gnorms = jax.lax.scan(
            update, (params, opt_state), (data.x_tr[perm], data.y_tr[perm])
        )
        gnorm = gnorms[-1]
    new_model = eqx.combine(params, static)
    return new_model, opt_state, gnorm, _metrics(new_model, data)


def train_adam(
    model,
    x: Float[ArrayLike, "n_samples n_in"],
    y: Float[ArrayLike, "n_samples n_out"],
    *,
    learning_rate: float = 1e-2,
    epochs: int = 3000,
    batch_size: int | None = None,
    split: tuple[float, float, float] = (0.7, 0.15, 0.15),
    key: PRNGKeyArray,
    max_fail: int = 200,
    progress: Callable[[dict[str, float]], None] | None = None,
    normalise: bool = True,
) -> tuple[ScaledModel, AdamHistory]:
    """Train `model` with optax Adam on the same division and normalisation as `train_lm`.

    **Arguments:**

    - `model`, `x`, `y`, `split`, `key`, `progress`, `normalise`: as in `train_lm` (the same
        `key` gives the same division).
    - `learning_rate`: Adam step size (normalised units); 1e−2 was the fastest stable value on
        the synthetic PID data (see `benchmarks/lm_vs_adam.md`).
    - `epochs`: most epochs; one epoch is one full-batch step, or one pass of mini-batches.
    - `batch_size`: `None` (default) for full batch.
    - `max_fail`: epochs without a new best validation MSE before stopping; larger than trainlm's
        6 because single Adam steps are small and noisy.

    **Returns:** `(best_model, history)`: the best-validation `ScaledModel` and an `AdamHistory`.
    """
    if int(epochs) != epochs or epochs < 0:
        raise ValueError(f"`epochs` must be a non-negative integer, got {epochs}")
    if not (np.isfinite(learning_rate) and learning_rate > 0):
        raise ValueError(f"`learning_rate` must be positive, got {learning_rate}")
    if int(max_fail) != max_fail or max_fail < 1:
        raise ValueError(f"`max_fail` must be a positive integer, got {max_fail}")
    if batch_size is not None and (int(batch_size) != batch_size or batch_size < 1):
        raise ValueError(f"`batch_size` must be a positive integer or None, got {batch_size}")
    # The division uses `key` itself, as in train_lm, so both trainers see the same subsets.
    data, subset, y_np, dtype = _prepare(model, x, y, split, key, normalise)
    key_batch = jax.random.fold_in(key, 1)
    has_val = data.x_va.shape[0] > 0
    opt_state = optax.adam(1.0).init(eqx.filter(model, eqx.is_inexact_array))
    lr = jnp.asarray(learning_rate, dtype=dtype)
    log = EpochLog(("grad_norm",), model, has_val)
    log.record(_eval_metrics(model, data), grad_norm=float("nan"))
    reason = "max_epochs"
    bs = None if batch_size is None else int(batch_size)
    for epoch in range(1, int(epochs) + 1):
        if has_val and log.fails >= max_fail:
            reason = "max_fail"
            break
        model, opt_state, gnorm, metrics = _adam_epoch(
            model, opt_state, lr, jax.random.fold_in(key_batch, epoch), data, bs
        )
        log.consider(model, epoch, float(metrics["val_mse"]))
        vals = log.record(metrics, grad_norm=float(gnorm))
        if progress is not None:
            progress({"epoch": epoch, **{k: vals[k] for k in ("train_mse", "val_mse", "test_mse",
                                                              "grad_norm", "val_fail",
                                                              "r_all")}})  # fmt: skip
    outputs, rs = _final_regression(log.best, data, subset, y_np)
    history = AdamHistory(
        **log.arrays(), r_train=rs[0], r_val=rs[1], r_test=rs[2], r_all=rs[3], best_epoch=log.best_epoch,
        stop_reason=reason, targets=y_np, outputs=outputs, subset=subset, scaling=data.scaling,
    )  # fmt: skip
    return ScaledModel(log.best, data.scaling), history
