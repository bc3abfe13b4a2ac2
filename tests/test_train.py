"""Training: LM on the PID data, gradients through an episode, e2e loss decrease, resume."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import DATASET_DURATION, DATASET_WIDTH
from jax.flatten_util import ravel_pytree

from softwrist import WristParams
from softwrist.controllers import NeuroController
from softwrist.training import (
    E2EConfig,
    e2e_batch,
    e2e_loss,
    fit_adam,
    fit_lm,
    make_pid_dataset,
    train_e2e,
)

TINY = {
    "batch": 2,
    "duration": 0.5,
    "amplitude_deg": (30.0, 30.0),
    "stiffness_spread": 0.0,
    "payload_max": 0.0,
}


@pytest.fixture(scope="module")
def data():
    # the size of `softwrist reproduce --quick`'s data set (tests/helpers.py): its compiled PID
    # loop and, at its 2400 samples, its compiled LM and Adam epochs serve these fits too
    return make_pid_dataset(seed=5, n_episodes=DATASET_WIDTH, duration=DATASET_DURATION, stride=10)


@pytest.fixture(scope="module")
def lm(data):
    return fit_lm(data, features="pid", seed=0, max_epochs=40)


def test_lm_reaches_r(lm):
    ctrl, hist = lm
    assert isinstance(ctrl, NeuroController) and ctrl.features == "pid"
    assert hist.r_all >= 0.98 and min(hist.r_train, hist.r_val, hist.r_test) >= 0.98
    assert hist.mu[0] == pytest.approx(1e-3)


def test_trained_layers_are_the_controllers(lm, data):
    # the controller's network reproduces the PID currents it was fitted to
    ctrl, hist = lm
    x = jnp.asarray(data.inputs("pid")) / ctrl.scales[None, :]
    u = np.asarray(jax.vmap(ctrl.network)(x))
    r = np.corrcoef(u, data.y)[0, 1]
    assert r == pytest.approx(hist.r_all, abs=1e-3)


def test_error_only_is_worse_and_adam_runs(data):
    _, h_err = fit_lm(data, features="error", seed=0, max_epochs=20)
    assert h_err.r_all < 0.9  # a static map of the error cannot give the integral's hold current
    _, h_adam = fit_adam(data, features="pid", seed=0, epochs=30)
    assert h_adam.n_epochs == 30 and np.isfinite(h_adam.r_all)


@pytest.fixture(scope="module")
def start(lm):
    return lm[0]


def test_gradient_matches_finite_differences(start):
    params = WristParams()
    scen = e2e_batch(E2EConfig(**TINY), 0)
    layers, frozen = eqx.partition(start.mlp, eqx.is_inexact_array)
    flat, unravel = ravel_pytree(layers)

    @eqx.filter_jit
    def loss(f):
        c = eqx.tree_at(lambda m: m.mlp, start, eqx.combine(unravel(f), frozen))
        return e2e_loss(c, params, scen, 1e-3)

    g = jax.grad(loss)(flat)
    v = jax.random.normal(jax.random.PRNGKey(0), flat.shape)
    v = v / jnp.linalg.norm(v)
    h = 1e-5
    fd = (loss(flat + h * v) - loss(flat - h * v)) / (2 * h)
    assert float(jnp.dot(g, v)) == pytest.approx(float(fd), rel=1e-5, abs=1e-9)
    assert float(jnp.linalg.norm(g)) > 0


def test_e2e_reduces_loss(start):
    cfg = E2EConfig(steps=6, learning_rate=1e-3, **TINY)
    params = WristParams()
    scen = e2e_batch(cfg, 0)
    before = float(e2e_loss(start, params, scen, cfg.effort_weight))
    trained, hist = train_e2e(start, config=cfg)
    after = float(e2e_loss(trained, params, scen, cfg.effort_weight))
    assert hist.loss.shape == (6,) and hist.resumed_from == 0
    assert hist.loss[0] == pytest.approx(before, rel=1e-12)
    assert after < before


def test_resume_after_interruption_matches(start, tmp_path):
    cfg = E2EConfig(steps=4, checkpoint_every=2, learning_rate=1e-3, **TINY)
    full, _ = train_e2e(start, config=cfg)
    ckpt = tmp_path / "ckpt.eqx"

    def kill(rec):
        if rec["step"] == 3:
            raise KeyboardInterrupt  # killed after step 3: the last checkpoint is step 2

    with pytest.raises(KeyboardInterrupt):
        train_e2e(start, config=cfg, checkpoint=ckpt, progress=kill)
    resumed, hist = train_e2e(start, config=cfg, checkpoint=ckpt)
    assert hist.resumed_from == 2 and hist.loss.shape == (4,)
    a, b = (
        ravel_pytree(eqx.filter(full.mlp, eqx.is_inexact_array))[0],
        ravel_pytree(eqx.filter(resumed.mlp, eqx.is_inexact_array))[0],
    )
    np.testing.assert_allclose(np.asarray(b), np.asarray(a), rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="another config"):
        train_e2e(
            start,
            config=E2EConfig(steps=5, checkpoint_every=2, learning_rate=1e-3, **TINY),
            checkpoint=ckpt,
        )
    (tmp_path / "bad.eqx").write_bytes(b"not json\n")
    with pytest.raises(ValueError, match="checkpoint"):
        train_e2e(start, config=cfg, checkpoint=tmp_path / "bad.eqx")


def test_config_validation():
    with pytest.raises(ValueError):
        E2EConfig(steps=0)
    with pytest.raises(ValueError):
        E2EConfig(amplitude_deg=(50.0, 10.0))
    with pytest.raises(ValueError):
        train_e2e("not a controller")


def test_margin_penalty_is_the_linearised_loops_sensitivity_peak():
    from softwrist._design import network_margins
    from softwrist.controllers._adaptive import load_shipped_network
    from softwrist.training._e2e import margin_data, margin_penalty

    p = WristParams()
    nn = load_shipped_network("nn_e2e", p, 1e-3)
    data = margin_data(p, 1e-3, 0)
    ms = np.array([m["ms"] for m in network_margins(nn, p, 0)])
    # the same peaks on a 600-point grid (network_margins refines each peak): 34.65 against
    # 34.86 for ms_max 2, measured
    pen = float(margin_penalty(nn, data, 2.0))
    assert pen == pytest.approx(np.mean(np.maximum(ms - 2.0, 0.0) ** 2), rel=0.02)
    assert float(margin_penalty(nn, data, 20.0)) == 0.0  # every peak below 20: no penalty
    # differentiable in the weights: the gradient along one direction against central
    # differences of the penalty
    layers, rest = eqx.partition(nn.mlp, eqx.is_inexact_array)
    flat, unravel = ravel_pytree(layers)
    v = jax.random.normal(jax.random.PRNGKey(3), flat.shape)
    v = v / jnp.linalg.norm(v)

    def f(x):
        return margin_penalty(eqx.tree_at(lambda c: c.mlp, nn, eqx.combine(unravel(x), rest)),
                              data, 2.0)  # fmt: skip

    g = float(jax.grad(f)(flat) @ v)
    h = 1e-6
    fd = (float(f(flat + h * v)) - float(f(flat - h * v))) / (2 * h)
    assert g == pytest.approx(fd, rel=1e-4)


def test_margin_config_and_its_json():
    assert "margin_weight" not in E2EConfig().to_json()  # old checkpoints still resume
    cfg = E2EConfig(margin_weight=1.0, ms_max=2.5)
    assert cfg.to_json()["margin_weight"] == 1.0 and cfg.to_json()["ms_max"] == 2.5
    for bad in ({"margin_weight": -1.0}, {"ms_max": 1.0}, {"margin_weight": float("nan")}):
        with pytest.raises(ValueError, match="margin_weight"):
            E2EConfig(**bad)


def test_angle_reference_model_is_the_critically_damped_step():
    # the simulator's reference model (zeta 1) run on a target angle: a step of theta_r from
    # rest gives theta_r (1 - (1 + w t) exp(-w t)) at the ticks (exact zero-order hold of a
    # held step), the point's share of a point network's loss target
    from softwrist._simulate import make_scenario, step_reference
    from softwrist.training._e2e import angle_reference_model

    dt, w = 0.01, 3.0
    ref = step_reference("ulnar", 30.0, duration=3.0, dt=dt)
    scen = make_scenario(ref, prefilter_omega=w, prefilter_zeta=1.0)
    got = np.asarray(angle_reference_model(scen, dt))
    t = np.arange(ref.shape[0]) * dt
    theta = np.asarray(ref)[0]
    want = theta[None, :] * (1 - (1 + w * t) * np.exp(-w * t))[:, None]
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    assert np.all(np.asarray(ref) == theta)  # a held step, so the closed form applies


def test_e2e_trains_a_point_network_on_its_point():
    """A network of a point on the hand keeps its point through `train_e2e`, and its loss is
    the point's: for the same weights it differs from the disc-5 network's, and the steps
    lower it."""
    from softwrist._simulate import RIG_DT
    from softwrist.controllers import load_shipped_network

    params = WristParams()
    point = load_shipped_network("nn_lm", params, dt=RIG_DT)  # the rig's, 90 mm out
    disc5 = eqx.tree_at(lambda c: c.mlp, NeuroController(
        jax.random.PRNGKey(1), params, dt=RIG_DT, scales=point.scales, tau_d=float(point.tau_d),
        i_max=float(point.i_max)), point.mlp)  # fmt: skip
    cfg = E2EConfig(steps=4, learning_rate=1e-3, **dict(TINY, duration=2.0))
    scen = e2e_batch(cfg, 0, dt=RIG_DT)
    before = float(e2e_loss(point, params, scen, cfg.effort_weight))
    assert abs(before - float(e2e_loss(disc5, params, scen, cfg.effort_weight))) > 1e-3 * before
    trained, hist = train_e2e(point, params, config=cfg)
    assert trained.offset == 0.09 and hist.loss[0] == pytest.approx(before, rel=1e-12)
    assert float(e2e_loss(trained, params, scen, cfg.effort_weight)) < before
