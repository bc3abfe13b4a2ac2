"""Tests of the supervised trainers: trainlm-like Levenberg–Marquardt and the Adam baseline."""

import os

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
import pytest
from jax.flatten_util import ravel_pytree

from softwrist.controllers import TanhMLP
from softwrist.training import (
    AdamHistory,
    LMHistory,
    ScaledModel,
    make_pid_dataset,
    plot_training,
    train_adam,
    train_lm,
)
from softwrist.training._data import _prepare
from softwrist.training._lm import _cholesky_solve_xla, _linearise


def fitnet(sizes, key):
    """`tansig` hidden layers and a linear output, like MATLAB's `fitnet`."""
    mlp = TanhMLP.init(sizes, key)
    return TanhMLP(layers=mlp.layers, activations=("tanh",) * (len(sizes) - 2) + ("identity",))


PAPER_SIZES = (3, 5, 7, 10, 1)  # the paper's 5-7-10 network on our (e, integral, derivative) inputs


@pytest.fixture(scope="module")
def pid_small():
    # the project's own PID closed-loop data (softwrist.training.make_pid_dataset), small
    data = make_pid_dataset(seed=0, n_episodes=4, duration=2.5, stride=10)
    return data.inputs("pid") / np.array([0.02, data.meta["pid"]["i_max"], 0.1]), data.y[:, None]


@pytest.fixture(scope="module")
def lm_run(pid_small):
    x, y = pid_small
    calls = []
    model = fitnet(PAPER_SIZES, jax.random.PRNGKey(0))
    best, hist = train_lm(model, x, y, key=jax.random.PRNGKey(1), progress=calls.append)
    return model, best, hist, calls


def test_lm_reaches_paper_regression(lm_run):
    _, best, hist, _ = lm_run
    assert isinstance(best, ScaledModel) and isinstance(hist, LMHistory)
    # the PID's targets are a clipped linear map of these inputs: R ~ 1 by construction, less
    # the samples where the PID saturates while it catches the hand under gravity at the start of
    # an episode (the credible wrist; measured R_all 0.976 on this small set, 0.99999999999761 on
    # the full shipped one)
    assert hist.r_all >= 0.96
    for r in (hist.r_train, hist.r_val, hist.r_test):
        assert r >= 0.95


def test_records_and_progress(lm_run):
    _, _, hist, calls = lm_run
    n = hist.n_epochs
    assert n >= 1
    for field in ("train_mse", "val_mse", "test_mse", "grad_norm", "mu", "val_fail",
                  "n_rejected", "r_all_epoch", "wall_time"):  # fmt: skip
        assert getattr(hist, field).shape == (n + 1,), field
    assert len(calls) == n
    assert [c["epoch"] for c in calls] == list(range(1, n + 1))
    assert calls[-1]["mu"] == hist.mu[-1]
    assert np.all(np.diff(hist.wall_time) >= 0)
    assert hist.stop_reason in ("goal", "max_epochs", "min_grad", "mu_max", "max_fail")
    assert hist.targets.shape == hist.outputs.shape == (hist.subset.shape[0], 1)
    # Training SSE never increases under trainlm's acceptance rule.
    assert np.all(np.diff(hist.train_mse) <= 1e-15)


def test_mu_schedule(lm_run):
    _, _, hist, _ = lm_run
    assert hist.mu[0] == pytest.approx(1e-3)
    for k in range(1, hist.n_epochs + 1):
        if hist.mu[k] > 1e10:  # final, fully rejected epoch
            continue
        expected = max(hist.mu[k - 1] * 10.0 ** hist.n_rejected[k] * 0.1, 1e-20)
        assert hist.mu[k] == pytest.approx(expected, rel=1e-12)
    steps = np.diff(np.log10(hist.mu))
    assert np.any(np.isclose(steps, -1.0))  # accepted at the first try: μ ÷ 10
    assert np.any(hist.n_rejected > 0) and np.any(steps > 0)  # rejections: μ × 10 per try


def test_mu_increases_until_mu_max():
    # A linear model reaches its least-squares optimum in a step or two; after that no step can
    # lower the SSE, so μ is multiplied by 10 until it exceeds mu_max.
    x = np.linspace(-1.0, 1.0, 50)
    y = 0.3 * x + 0.1 + 0.05 * np.sin(17 * x)
    model = eqx.nn.Linear(1, 1, key=jax.random.PRNGKey(0))
    _, hist = train_lm(model, x, y, key=jax.random.PRNGKey(0), mu_max=1e2, min_grad=0.0,
                       max_epochs=200, split=(1.0, 0.0, 0.0))  # fmt: skip
    assert hist.stop_reason == "mu_max"
    assert hist.mu[-1] > 1e2
    assert hist.n_rejected[-1] >= 1
    assert np.isnan(hist.val_mse).all()  # no validation set: no early stopping


def test_validation_early_stopping_returns_best_model():
    # 40 noisy samples, 143 parameters: LM overfits the 20 training samples quickly.
    rng = np.random.default_rng(0)
    x = rng.uniform(-1.0, 1.0, 40)
    y = np.sin(2.0 * x) + 0.3 * rng.normal(size=40)
    model = fitnet((1, 5, 7, 10, 1), jax.random.PRNGKey(2))
    best, hist = train_lm(model, x, y, key=jax.random.PRNGKey(3), split=(0.5, 0.25, 0.25))
    assert hist.stop_reason == "max_fail"
    assert hist.val_fail[-1] == 6
    assert hist.best_epoch == int(np.argmin(hist.val_mse))
    assert hist.n_epochs == hist.best_epoch + 6
    assert hist.train_mse[-1] < hist.train_mse[hist.best_epoch]  # it kept fitting the training set
    val = hist.subset == 1
    pred = np.asarray(jax.vmap(best)(jnp.asarray(x[val, None])))
    np.testing.assert_allclose(np.mean((pred - y[val, None]) ** 2), hist.val_mse[hist.best_epoch],
                               rtol=1e-10)  # fmt: skip


def test_gradient_matches_finite_differences():
    rng = np.random.default_rng(1)
    x, y = rng.normal(size=(12, 2)), rng.normal(size=(12, 2))
    model = fitnet((2, 3, 2), jax.random.PRNGKey(4))
    data, *_ = _prepare(model, x, y, (1.0, 0.0, 0.0), jax.random.PRNGKey(0), True)
    params, static = eqx.partition(model, eqx.is_inexact_array)
    flat, unravel = ravel_pytree(params)

    def half_sse(f):
        m = eqx.combine(unravel(f), static)
        r = jax.vmap(m)(data.x_tr) - data.y_tr
        return 0.5 * jnp.sum(r * r)

    for jac in ("rev", "fwd"):
        hess, grad, sse = _linearise(model, data, jac)
        assert float(sse) == pytest.approx(2 * float(half_sse(flat)), rel=1e-12)
        h = 1e-6
        fd = np.array([(half_sse(flat + h * e) - half_sse(flat - h * e)) / (2 * h)
                       for e in np.eye(flat.size)])  # fmt: skip
        np.testing.assert_allclose(np.asarray(grad), fd, rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(np.asarray(hess), np.asarray(hess).T, rtol=1e-12)


def test_cholesky_solve_matches_numpy():
    rng = np.random.default_rng(2)
    a = rng.normal(size=(30, 30))
    a = a @ a.T + 1e-3 * np.eye(30)
    b = rng.normal(size=30)
    z = np.asarray(jax.jit(_cholesky_solve_xla)(jnp.asarray(a), jnp.asarray(b)))
    b = jnp.asarray(b)
    np.testing.assert_allclose(z, np.linalg.solve(a, b), rtol=1e-8)
    assert np.isnan(np.asarray(_cholesky_solve_xla(jnp.asarray(a - 50 * np.eye(30)), b))).any()


def test_lapack_solver_same_result(pid_small):
    x, y = pid_small
    model = fitnet(PAPER_SIZES, jax.random.PRNGKey(0))
    kw = {"key": jax.random.PRNGKey(1), "max_epochs": 5}
    _, h1 = train_lm(model, x, y, linear_solver="xla", **kw)
    _, h2 = train_lm(model, x, y, linear_solver="lapack", **kw)
    np.testing.assert_allclose(h1.train_mse, h2.train_mse, rtol=1e-8)
    np.testing.assert_array_equal(h1.mu, h2.mu)


def test_deterministic_for_fixed_key(pid_small, lm_run):
    x, y = pid_small
    model, best, hist, _ = lm_run
    best2, hist2 = train_lm(model, x, y, key=jax.random.PRNGKey(1))
    np.testing.assert_array_equal(hist.train_mse, hist2.train_mse)
    np.testing.assert_array_equal(hist.subset, hist2.subset)
    same = jax.tree_util.tree_map(
        lambda a, b: bool(jnp.all(a == b)),
        eqx.filter(best, eqx.is_array),
        eqx.filter(best2, eqx.is_array),
    )
    assert all(jax.tree_util.tree_leaves(same))
    _, hist3 = train_lm(model, x, y, key=jax.random.PRNGKey(2), max_epochs=1)
    assert not np.array_equal(hist.subset, hist3.subset)


def test_scaled_model_is_physical(lm_run, pid_small):
    x, _ = pid_small
    _, best, hist, _ = lm_run
    s = hist.scaling
    xn = jax.vmap(s.normalise_x)(jnp.asarray(x))
    assert float(xn.min()) == pytest.approx(-1.0) and float(xn.max()) == pytest.approx(1.0)
    direct = jax.vmap(lambda xi: s.denormalise_y(best.model(s.normalise_x(xi))))(jnp.asarray(x))
    np.testing.assert_allclose(np.asarray(jax.vmap(best)(jnp.asarray(x))), np.asarray(direct))
    # the same network evaluated twice (recorded by LM, and here): they differ by rounding
    # (reassociation), which scales with the outputs' range (1.27 A), not with each output: a
    # few ulps of it. Measured 5e-17, and 1.14e-15 (4.0 ulps of the range) with the compiled
    # nominal_model's rounding of the data set; the bound is 8 ulps (2.3e-15)
    atol = 8 * np.finfo(float).eps * float(np.ptp(hist.outputs))
    np.testing.assert_allclose(np.asarray(direct), hist.outputs, rtol=1e-12, atol=atol)


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"x": np.zeros(10), "y": np.zeros(9)}, "`x` and `y`"),
        ({"x": np.r_[np.zeros(9), np.nan], "y": np.zeros(10)}, "`x`"),
        ({"x": np.zeros(10), "y": np.r_[np.zeros(9), np.inf]}, "`y`"),
        ({"x": np.zeros((10, 2, 2)), "y": np.zeros(10)}, "`x`"),
        ({"split": (0.5, 0.5, 0.5)}, "`split`"),
        ({"split": (0.9, -0.1, 0.2)}, "`split`"),
        ({"split": (1.0, 0.0)}, "`split`"),
        ({"split": (0.99, 0.01, 0.0)}, "`split`"),
        ({"x": np.zeros((10, 2))}, "`model`"),
        ({"mu": -1.0}, "`mu`"),
        ({"mu_decrease": 2.0}, "`mu_decrease`"),
        ({"max_fail": 0}, "`max_fail`"),
    ],
)
def test_bad_inputs_raise(kwargs, name):
    args = {"x": np.linspace(-1, 1, 10), "y": np.linspace(0, 1, 10)}
    args.update(kwargs)
    model = fitnet((1, 3, 1), jax.random.PRNGKey(0))
    with pytest.raises(ValueError, match=name):
        train_lm(model, args.pop("x"), args.pop("y"), key=jax.random.PRNGKey(0), **args)


def test_adam_baseline_same_split(pid_small, lm_run):
    x, y = pid_small
    model, _, hist_lm, _ = lm_run
    calls = []
    _best, hist = train_adam(model, x, y, key=jax.random.PRNGKey(1), epochs=1500,
                            progress=calls.append)  # fmt: skip
    assert isinstance(hist, AdamHistory)
    np.testing.assert_array_equal(hist.subset, hist_lm.subset)
    assert hist.r_all >= 0.94  # measured 0.958 on the credible wrist's small set (see above)
    assert len(calls) == hist.n_epochs and hist.train_mse.shape == (hist.n_epochs + 1,)
    _, hist_mb = train_adam(model, x, y, key=jax.random.PRNGKey(1), epochs=20, batch_size=64)
    assert hist_mb.train_mse[-1] < hist_mb.train_mse[0]


@pytest.mark.slow  # a comparison for benchmarks/lm_vs_adam.md (~35 s), not a correctness gate
def test_compare_with_optimistix_levenberg_marquardt(pid_small, lm_run):
    # The stock optimistix LM (trust-region damping, no validation stop) on the same normalised
    # training set. On the PID data (a clipped linear map of the inputs) both fit the PID to
    # about a mA RMS or better (measured values below).
    x, y = pid_small
    model, _best, hist, _ = lm_run
    data, *_ = _prepare(model, x, y, (0.7, 0.15, 0.15), jax.random.PRNGKey(1), True)
    params, static = eqx.partition(model, eqx.is_inexact_array)
    flat, unravel = ravel_pytree(params)

    def residuals(f, _):
        return (jax.vmap(eqx.combine(unravel(f), static))(data.x_tr) - data.y_tr).reshape(-1)

    sol = optx.least_squares(residuals, optx.LevenbergMarquardt(rtol=1e-6, atol=1e-8), flat,
                             max_steps=50, throw=False)  # fmt: skip
    optx_model = ScaledModel(eqx.combine(unravel(sol.value), static), data.scaling)
    train = hist.subset == 0
    pred = np.asarray(jax.vmap(optx_model)(jnp.asarray(x[train])))
    mse_optx = float(np.mean((pred - y[train]) ** 2))
    # measured on the credible wrist's small set (2026-12-15): optimistix 2.43e-6 A^2 (1.56 mA
    # RMS) in its 50 steps, ours 8.7e-12 (the data's saturated catch samples slow the stock LM;
    # on the seed wrist it reached ~1e-8): both well inside the PID's mA-level resolution
    assert mse_optx < 4e-6 and hist.train_mse[hist.best_epoch] < 1e-6
    assert np.corrcoef(pred[:, 0], y[train, 0])[0, 1] >= 0.98


def test_plot_training_atomic(tmp_path, lm_run):
    _, _, hist, _ = lm_run
    path = tmp_path / "fig4.png"
    plot_training(hist, path)
    assert path.stat().st_size > 10_000
    assert os.listdir(tmp_path) == ["fig4.png"]
