"""Supervised training of the neuro-controller: a MATLAB-`trainlm`-like Levenberg–Marquardt and an
optax Adam baseline, on error → current pairs logged from a PID loop (paper §5.1, Fig. 4, Table 1).

Both trainers are generic: `model` is any equinox Module whose call maps one input vector
`(n_in,)` to one output vector `(n_out,)`; the trainers `jax.vmap` it over samples.

**Levenberg–Marquardt schedule (`trainlm`, MATLAB Deep Learning Toolbox documentation and the
classic `trainlm.m`).** With residuals `r` (training set, normalised) and Jacobian `J = ∂r/∂θ`
w.r.t. the flattened inexact parameters `θ`, each epoch solves `(JᵀJ + μI) δ = −Jᵀr` (Cholesky);
if the training SSE at `θ + δ` is lower the step is accepted and `μ ← max(μ·mu_decrease, 1e−20)`,
else `μ ← μ·mu_increase` and the solve is retried, as long as `μ ≤ mu_max`. Training stops (checked
at the start of each epoch, in this order) when the training MSE ≤ `goal`, after `max_epochs`
epochs, when the gradient norm `‖Jᵀr‖₂` (Euclidean, normalised residuals, the classic
`normgX = sqrt(je'*je)`; newer MATLAB releases may display a scaled variant) is below
`min_grad`, when `μ > mu_max`, or after `max_fail` validation failures. A *validation failure* is
an epoch whose validation MSE exceeds the best one so far (`vperf > best`), reset to 0 whenever a
new best is found — MATLAB's rule; the returned model is the one with the best validation MSE.
The defaults (`mu=1e−3, mu_dec=0.1, mu_inc=10, mu_max=1e10, min_grad=1e−7, epochs=1000,
max_fail=6, goal=0`) are `trainlm`'s documented defaults.

**Why not `optimistix.LevenbergMarquardt` directly.** `optx.LevenbergMarquardt` is a
`DampedNewtonDescent` (λ = 1/step size, QR solve) driven by `ClassicalTrustRegion`: it accepts a
step when the actual reduction is at least 1 % of the predicted one and rescales the step size by
3.5 or 0.25 from trust-region ratios (cut-offs 0.99/0.01, Gould et al.), starting at λ = 1. The
factors can be set to trainlm's (`ClassicalTrustRegion(high_cutoff=0, low_cutoff=0,
high_constant=10, low_constant=0.1)` in a custom `AbstractGaussNewton`), but `optx.least_squares`
has no hook for a held-out validation set, no "best-validation iterate" and no `mu_max` / `min_grad`
stop, and it counts every rejected trial as a solver step, so an *epoch* in trainlm's sense is not
observable from outside. We therefore implement the documented schedule directly on JAX linear
algebra; `tests/test_train_lm.py` and `benchmarks/lm_vs_adam.md` compare it with
`optx.least_squares(..., optx.LevenbergMarquardt(...))` on the same data.

The LM epoch (Jacobian, the whole inner μ loop as a `lax.while_loop`, and the metrics at the new
point) is one `eqx.filter_jit`; the Python loop over epochs only does early stopping, records and
the `progress` callback. The Jacobian is built per sample, `vmap(jacrev)`: for 143 parameters × 2100 residuals it took
~5 ms against ~56 ms for `jax.jacfwd` and ~800 ms for `jax.jacrev` of the stacked residual
vector (2-core CPU, float64; see `benchmarks/lm_vs_adam.md`).
"""

from __future__ import annotations

from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import jax.scipy.linalg as jsl
import numpy as np
from jax.flatten_util import ravel_pytree
from jaxtyping import Array, ArrayLike, Float, PRNGKeyArray

from ._data import _Data, _final_regression, _metrics, _prepare
from ._history import EpochLog, LMHistory
from ._scaling import ScaledModel

# trainlm clamps μ from below after a successful step (classic trainlm.m).
_MU_MIN = 1e-20

_STOP_REASONS = ("goal", "max_epochs", "min_grad", "mu_max", "max_fail")


def _residual_fn(static, unravel, x: Array, y: Array) -> Callable[[Array], Array]:
    def residuals(flat: Array) -> Array:
        m = eqx.combine(unravel(flat), static)
        return (jax.vmap(m)(x) - y).reshape(-1)

    return residuals


def _linearise(model, data: _Data, jac: str):
    """`(JᵀJ, Jᵀr, SSE)` of the training residuals at `model` (normalised units).

    The Jacobian is built per sample and vmapped (`vmap(jacrev)` by default): each sample's
    `n_out` residuals need only `n_out` reverse passes, which beats both `jacfwd` (one tangent per
    parameter) and `jacrev` of the stacked residual vector (one cotangent per residual).
    """
    params, static = eqx.partition(model, eqx.is_inexact_array)
    flat, unravel = ravel_pytree(params)

    def residual(f, xi, yi):
        return eqx.combine(unravel(f), static)(xi) - yi

    jac_fn = jax.jacfwd if jac == "fwd" else jax.jacrev
    j = jax.vmap(jac_fn(residual), in_axes=(None, 0, 0))(flat, data.x_tr, data.y_tr)
    j = j.reshape(-1, flat.size)
    r = jax.vmap(residual, in_axes=(None, 0, 0))(flat, data.x_tr, data.y_tr).reshape(-1)
    return j.T @ j, j.T @ r, r @ r


def _cholesky_solve_xla(a: Float[Array, "p p"], b: Float[Array, " p"]) -> Float[Array, " p"]:
    """Solve `a z = b` for symmetric positive-definite `a` by Cholesky, in plain XLA loops.

    Why not `jax.scipy.linalg.cho_solve`: on CPU that calls LAPACK `dpotrf` from the bundled
    OpenBLAS, which goes multi-threaded above n ≈ 128; on a 2-core machine that is busy with
    other processes its threads contend and one 143×143 factorisation took 20–200 ms instead of
    0.15 ms (measured; `OPENBLAS_NUM_THREADS=1` also cures it). This column (left-looking)
    Cholesky plus two substitutions costs ~0.5 ms at n = 143 regardless of load. A matrix that is
    not positive definite gives NaN, which the LM loop treats as a rejected step.
    """
    p = a.shape[0]
    idx = jnp.arange(p)

    def column(j, low):
        v = a[:, j] - low @ low[j, :]  # columns ≥ j of `low` are still zero
        d = jnp.sqrt(v[j])
        return low.at[:, j].set(jnp.where(idx > j, v / d, jnp.where(idx == j, d, 0.0)))

    low = jax.lax.fori_loop(0, p, column, jnp.zeros_like(a))

    def forward(i, z):
        return z.at[i].set((b[i] - low[i, :] @ z) / low[i, i])

    z = jax.lax.fori_loop(0, p, forward, jnp.zeros_like(b))

    def backward(k, w):
        i = p - 1 - k
        return w.at[i].set((z[i] - low[:, i] @ w) / low[i, i])

    return jax.lax.fori_loop(0, p, backward, jnp.zeros_like(b))


def _spd_solve(a: Array, b: Array, linear_solver: str) -> Array:
    if linear_solver == "lapack":
        return jsl.cho_solve(jsl.cho_factor(a, lower=True), b)
    return _cholesky_solve_xla(a, b)


@eqx.filter_jit
def _lm_start(model, data: _Data, jac: str):
    hess, grad, sse = _linearise(model, data, jac)
    return hess, grad, sse, _metrics(model, data)


@eqx.filter_jit
def _lm_epoch(
    model,
    hess,
    grad,
    sse,
    mu,
    hyper: tuple[Array, Array, Array],
    data: _Data,
    jac: str,
    linear_solver: str,
):
    """One trainlm epoch: the inner μ loop, then the linearisation and metrics at the result."""
    mu_increase, mu_decrease, mu_max = hyper
    params, static = eqx.partition(model, eqx.is_inexact_array)
    flat, unravel = ravel_pytree(params)
    residuals = _residual_fn(static, unravel, data.x_tr, data.y_tr)
    eye = jnp.eye(flat.size, dtype=flat.dtype)

    def cond(carry):
        mu_k, accepted, _, _, _ = carry
        return jnp.logical_not(accepted) & (mu_k <= mu_max)

    def body(carry):
        mu_k, _, _, _, n_rej = carry
        trial = flat - _spd_solve(hess + mu_k * eye, grad, linear_solver)
        r_new = residuals(trial)
        sse_new = r_new @ r_new
        # A failed factorisation gives NaN, which compares False: treated as a rejection.
        ok = sse_new < sse
        mu_next = jnp.where(ok, jnp.maximum(mu_k * mu_decrease, _MU_MIN), mu_k * mu_increase)
        return mu_next, ok, jnp.where(ok, trial, flat), jnp.where(ok, sse_new, sse), n_rej + 1

    init = (mu, jnp.array(False), flat, sse, jnp.array(0))
    mu_new, accepted, flat_new, _, n_tries = jax.lax.while_loop(cond, body, init)
    new_model = eqx.combine(unravel(flat_new), static)
    hess_new, grad_new, sse_new = _linearise(new_model, data, jac)
    n_rejected = n_tries - accepted.astype(n_tries.dtype)
    return new_model, hess_new, grad_new, sse_new, mu_new, n_rejected, _metrics(new_model, data)


def _validate_lm(mu, mu_increase, mu_decrease, mu_max, min_grad, max_epochs, max_fail):
    if not (np.isfinite(mu) and mu > 0):
        raise ValueError(f"`mu` must be positive and finite, got {mu}")
    if not mu_increase > 1:
        raise ValueError(f"`mu_increase` must be > 1, got {mu_increase}")
    if not 0 < mu_decrease < 1:
        raise ValueError(f"`mu_decrease` must be in (0, 1), got {mu_decrease}")
    if not mu_max > mu:
        raise ValueError(f"`mu_max` must exceed `mu`, got {mu_max} <= {mu}")
    if not min_grad >= 0:
        raise ValueError(f"`min_grad` must be >= 0, got {min_grad}")
    if int(max_epochs) != max_epochs or max_epochs < 0:
        raise ValueError(f"`max_epochs` must be a non-negative integer, got {max_epochs}")
    if int(max_fail) != max_fail or max_fail < 1:
        raise ValueError(f"`max_fail` must be a positive integer, got {max_fail}")


def _stop_reason(
    train_mse, goal, epoch, max_epochs, grad_norm, min_grad, mu, mu_max, fails, max_fail
):
    # trainlm's order of checks.
    if train_mse <= goal:
        return "goal"
    if epoch >= max_epochs:
        return "max_epochs"
    if grad_norm < min_grad:
        return "min_grad"
    if mu > mu_max:
        return "mu_max"
    if fails >= max_fail:
        return "max_fail"
    return None


def train_lm(
    model,
    x: Float[ArrayLike, "n_samples n_in"],
    y: Float[ArrayLike, "n_samples n_out"],
    *,
    mu: float = 1e-3,
    mu_increase: float = 10.0,
    mu_decrease: float = 0.1,
    mu_max: float = 1e10,
    min_grad: float = 1e-7,
    max_epochs: int = 1000,
    max_fail: int = 6,
    split: tuple[float, float, float] = (0.7, 0.15, 0.15),
    key: PRNGKeyArray,
    goal: float = 0.0,
    progress: Callable[[dict[str, float]], None] | None = None,
    normalise: bool = True,
    jac: str = "rev",
    linear_solver: str = "xla",
) -> tuple[ScaledModel, LMHistory]:
    """Train `model` with a MATLAB-`trainlm`-like Levenberg–Marquardt (see the module docstring).

    **Arguments:**

    - `model`: equinox Module, one input `(n_in,)` → one output `(n_out,)`; its inexact arrays
        are trained (their dtype sets the computation dtype).
    - `x`: inputs, shape `(n_samples, n_in)` or `(n_samples,)`, physical units (e.g. m).
    - `y`: targets, shape `(n_samples, n_out)` or `(n_samples,)`, physical units (e.g. A).
    - `mu`, `mu_increase`, `mu_decrease`, `mu_max`: damping and its schedule (trainlm defaults).
    - `min_grad`: stop when `‖Jᵀr‖₂` (normalised) falls below it.
    - `max_epochs`: most epochs (accepted or finally rejected μ loops).
    - `max_fail`: validation failures before stopping (ignored if the validation set is empty).
    - `split`: training/validation/test fractions, non-negative, summing to 1.
    - `key`: PRNG key for the random division (`dividerand`).
    - `goal`: stop when the training MSE (physical units²) is ≤ `goal`.
    - `progress`: called once per epoch with a dict of that epoch's records (`epoch`,
        `train_mse`, `val_mse`, `test_mse`, `grad_norm`, `mu`, `val_fail`, `r_all`), e.g. to
        advance a tqdm bar.
    - `normalise`: map inputs and targets to `[−1, 1]` (`mapminmax`); else train on raw values.
    - `jac`: per-sample Jacobian mode, `"rev"` (`jax.jacrev`, default; faster for few outputs)
        or `"fwd"` (`jax.jacfwd`).
    - `linear_solver`: `"xla"` (default, our Cholesky in XLA loops) or `"lapack"`
        (`jax.scipy.linalg.cho_factor`/`cho_solve`), see `_cholesky_solve_xla`.

    **Returns:** `(best_model, history)`: the `ScaledModel` (physical units) with the best
    validation MSE (the last one if there is no validation set), and an `LMHistory`.
    """
    _validate_lm(mu, mu_increase, mu_decrease, mu_max, min_grad, max_epochs, max_fail)
    if jac not in ("fwd", "rev"):
        raise ValueError(f"`jac` must be 'fwd' or 'rev', got {jac!r}")
    if linear_solver not in ("xla", "lapack"):
        raise ValueError(f"`linear_solver` must be 'xla' or 'lapack', got {linear_solver!r}")
    data, subset, y_np, dtype = _prepare(model, x, y, split, key, normalise)
    hyper = tuple(jnp.asarray(v, dtype=dtype) for v in (mu_increase, mu_decrease, mu_max))
    mu_arr = jnp.asarray(mu, dtype=dtype)

    hess, grad, sse, metrics = _lm_start(model, data, jac)
    log = EpochLog(("grad_norm", "mu", "n_rejected"), model, data.x_va.shape[0] > 0)

    def record(m, g, mu_v, n_rej):
        return log.record(
            m, grad_norm=float(np.linalg.norm(np.asarray(g))), mu=float(mu_v), n_rejected=int(n_rej)
        )

    vals = record(metrics, grad, mu, 0)
    epoch = 0
    while True:
        reason = _stop_reason(vals["train_mse"], goal, epoch, max_epochs, vals["grad_norm"],
                              min_grad, vals["mu"], mu_max, log.fails, max_fail)  # fmt: skip
        if reason is not None:
            break
        model, hess, grad, sse, mu_arr, n_rej, metrics = _lm_epoch(
            model, hess, grad, sse, mu_arr, hyper, data, jac, linear_solver
        )
        epoch += 1
        log.consider(model, epoch, float(metrics["val_mse"]))
        vals = record(metrics, grad, mu_arr, n_rej)
        if progress is not None:
            progress({"epoch": epoch, **{k: vals[k] for k in ("train_mse", "val_mse", "test_mse",
                                                              "grad_norm", "mu", "val_fail",
                                                              "r_all")}})  # fmt: skip

    outputs, rs = _final_regression(log.best, data, subset, y_np)
    history = LMHistory(
        **log.arrays(), r_train=rs[0], r_val=rs[1], r_test=rs[2], r_all=rs[3], best_epoch=log.best_epoch,
        stop_reason=reason, targets=y_np, outputs=outputs, subset=subset, scaling=data.scaling,
    )  # fmt: skip
    return ScaledModel(log.best, data.scaling), history
