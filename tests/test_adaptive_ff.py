"""`AdaptiveFeedforward`: adaptation off is the nominal feed-forward loop exactly; the estimator
reads the springs' scale and the hand's inertia off the real plant; bad input."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import softwrist as sw
from softwrist import plane_to_motor
from softwrist._plant import currents_for
from softwrist._robust import HeldOutCase, robust_scenarios
from softwrist._simulate import _open_loop_jit, simulate_many
from softwrist.controllers import AdaptiveFeedforward, SmoothedReference, make_controller
from softwrist.controllers.base import plane_commands_from_motor


def test_adaptation_off_is_the_nominal_feedforward_loop():
    p = sw.WristParams()
    nn = make_controller("nn_e2e", p, dt=1e-3)
    scen, _ = robust_scenarios("1kHz", cases=[HeldOutCase("s", stiffness_scale=(0.7,) * 5)],
                               duration=1.0)  # fmt: skip
    off = simulate_many(p, AdaptiveFeedforward(nn, p, adapt=False), scen)
    ref = simulate_many(p, SmoothedReference(nn, omega=10.0, zeta=0.9, feedforward=p), scen)
    np.testing.assert_allclose(off.plane_current, ref.plane_current, rtol=0, atol=1e-12)
    on = simulate_many(p, AdaptiveFeedforward(nn, p), scen)
    assert np.abs(np.asarray(on.plane_current - off.plane_current)).max() > 1e-3  # it adapts


def _estimate_open_loop(params, nominal, plane_current, delay=0):
    """The estimator's `theta` along an open-loop run of `params` under the plane commands
    `plane_current` (T, 2), fed as a controller would see them."""
    out = _open_loop_jit(params, jax.vmap(plane_to_motor)(jnp.asarray(plane_current)), 1e-3)
    ctrl = AdaptiveFeedforward(make_controller("pid", nominal, dt=1e-3), nominal, delay=delay)
    y = out.tip_deflection  # after step k, under command k

    def body(state, yu):
        y_k, u_k = yu
        # the command held over the interval that ends at this sample
        state = eqx.tree_at(lambda s: s.history, state, u_k[None])
        x, theta, cov = ctrl.estimate(state, y_k)
        state = eqx.tree_at(lambda s: (s.x, s.theta, s.cov, s.ticks), state,
                            (x, theta, cov, jnp.minimum(state.ticks + 1, ctrl.warmup)))  # fmt: skip
        return state, theta

    _, theta = jax.lax.scan(body, ctrl.init(), (y, jnp.asarray(plane_current)))
    return np.asarray(theta)


@pytest.mark.parametrize("scale, payload", [(0.7, 0.0), (1.3, 0.0), (1.0, 0.15)])
def test_estimator_reads_the_springs_and_the_inertia(scale, payload):
    """Held at its straight pose for 2 s, then a 0.3 A step in the ulnar plane: the springs'
    scale and the inertia ratio the estimator settles on, from the full 10-dof plant."""
    nominal = sw.WristParams()
    plant = nominal.replace(spring_stiffness=np.asarray(nominal.spring_stiffness) * scale,
                            hand_mass=nominal.hand_mass + payload)  # fmt: skip
    n = 5000
    u = np.zeros((n, 2))
    u[:, 1] = plane_commands_from_motor(currents_for(plant, jnp.zeros(2)))[1]  # the hand held
    u[2000:, 0] = -0.3
    theta = _estimate_open_loop(plant, nominal, u)
    s_hat, mu_hat = theta[-1, 0, 0], theta[-1, 0, 1]
    # measured 2026-12-24: s 0.733 / 1.271 / 0.992 (4.7, 2.2, 0.8 % off); mu 1.049 / 0.977 / 1.31
    # (the payload's 0.15 kg is 1.43 times the hand's mass, less of the first mode's)
    assert abs(s_hat - scale) < 0.06 * scale, s_hat
    if payload:
        assert 1.2 < mu_hat < (nominal.hand_mass + payload) / nominal.hand_mass, mu_hat
    else:
        assert abs(mu_hat - 1.0) < 0.06, mu_hat
    assert np.all(np.isfinite(theta))


def test_bad_input():
    p = sw.WristParams()
    nn = make_controller("pid", p, dt=1e-3)
    with pytest.raises(ValueError, match="inner must be a controller"):
        AdaptiveFeedforward("pid", p)
    with pytest.raises(ValueError, match="params must be WristParams"):
        AdaptiveFeedforward(nn, {"spring": 1})
    with pytest.raises(ValueError, match="delay"):
        AdaptiveFeedforward(nn, p, delay=-1)
    with pytest.raises(ValueError, match="q must be"):
        AdaptiveFeedforward(nn, p, q=(1e-3, 1e-3))
    with pytest.raises(ValueError, match="s_min"):
        AdaptiveFeedforward(nn, p, s_min=1.2)
    with pytest.raises(ValueError, match="lam"):
        AdaptiveFeedforward(nn, p, lam=0.0)


def test_estimator_reads_the_plant_output_not_the_corrected_measurement():
    """With the orientation correction on, `measurement` carries the correction's offset and
    `raw_measurement` the plant's own deflection: the estimator follows the latter (its filters
    and estimate are those of an observation without the offset), the network the former."""
    from softwrist.controllers import Observation

    p = sw.WristParams()
    ctrl = AdaptiveFeedforward(make_controller("pid", p, dt=1e-3), p)
    step = eqx.filter_jit(ctrl.step)
    z2 = jnp.zeros(2)
    raw = jnp.array([0.01, -0.02])
    plain = Observation(jnp.array([0.02, 0.0]), z2, z2, z2, raw)
    shifted = Observation(jnp.array([0.02, 0.0]), z2, z2, z2, raw + 3e-3, raw_measurement=raw)
    a = b = ctrl.init()
    for _ in range(ctrl.warmup + 50):
        u_a, a = step(a, plain)
        u_b, b = step(b, shifted)
        b = eqx.tree_at(lambda s: s.history, b, a.history)  # the same commands fed back
    np.testing.assert_allclose(b.x, a.x, rtol=0, atol=1e-15)
    np.testing.assert_allclose(b.theta, a.theta, rtol=0, atol=1e-15)
    assert np.abs(np.asarray(u_b - u_a)).max() > 1e-3  # the feedback saw the offset
    assert plain.plant_output is plain.measurement and shifted.plant_output is raw
