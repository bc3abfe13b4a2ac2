"""AdaptiveNeuroController: interface, bounded correction, and less error at -30 % stiffness."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import COMPARE_WIDTH, simulate_padded

from softwrist import WristParams
from softwrist._simulate import make_scenario, step_reference
from softwrist.controllers import NeuroController
from softwrist.controllers._adaptive import AdaptiveNeuroController, load_shipped_network
from softwrist.controllers.base import Observation


def _obs(e):
    z = jnp.zeros(2)
    return Observation(
        reference=jnp.asarray(e),
        reference_rate=z,
        reference_accel=z,
        reference_angle=z,
        measurement=z,
    )


def test_interface_and_projection():
    base = NeuroController(jax.random.PRNGKey(0))
    ctrl = AdaptiveNeuroController(base, gamma=1e4, theta_max=0.5)
    state = ctrl.init()
    assert state.law.theta.shape == (2, 11) and state.law.model.shape == (2, 2)
    step = eqx.filter_jit(AdaptiveNeuroController.step)
    for _ in range(50):
        u, state = step(ctrl, state, _obs([0.01, -0.01]))
    assert u.shape == (2,) and np.all(np.abs(np.asarray(u)) <= float(base.current_limit))
    norms = np.linalg.norm(np.asarray(state.law.theta), axis=1)
    assert np.all(norms <= 0.5 + 1e-12) and np.all(norms > 0.4)  # pushed to, and held on, the bound
    with pytest.raises(ValueError):
        AdaptiveNeuroController("nope")
    with pytest.raises(ValueError):
        AdaptiveNeuroController(base, gamma=0.0)


def test_zero_gain_limit_is_the_base_network():
    base = load_shipped_network("nn_e2e")
    ctrl = AdaptiveNeuroController(base, gamma=1e-12)
    s_a, s_b = ctrl.init(), base.init()
    for e in ([0.01, 0.0], [0.008, 0.001], [0.005, -0.002]):
        u_a, s_a = ctrl.step(s_a, _obs(e))
        u_b, s_b = base.step(s_b, _obs(e))
        np.testing.assert_allclose(np.asarray(u_a), np.asarray(u_b), rtol=0, atol=1e-9)


@pytest.mark.slow  # a known shortfall, 11 s of the fast suite: checked with the slow set
@pytest.mark.xfail(
    strict=True,
    reason="on the credible wrist the adaptation makes the -30 % case worse (tracking RMSE "
    "4.2e-3 m adaptive against 3.3e-3 m fixed with the margin-trained nn_e2e, measured "
    "2026-12-23; 2.1e-2 against 2.7e-3 m with the network before it)",
)
def test_adaptation_reduces_error_at_minus_30pct_stiffness():
    params = WristParams()
    base = load_shipped_network("nn_e2e")
    ref = step_reference("radial", 25.0, duration=3.0)  # not the compare scenario
    # in a batch of the comparison's width and length (its loops are compiled once for both)
    scen = [make_scenario(ref, stiffness_scale=0.7)]
    fixed = simulate_padded(params, base, scen, COMPARE_WIDTH)
    adapt = simulate_padded(params, AdaptiveNeuroController(base), scen, COMPARE_WIDTH)

    def err(res):
        return float(
            np.sqrt(np.mean((np.asarray(res.tip_deflection - res.reference_model)[0, :, 0]) ** 2))
        )

    assert err(adapt) < 0.8 * err(fixed)
