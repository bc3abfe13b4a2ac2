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


@pytest.mark.parametrize("scale", [0.5, 1.5])
def test_retarget_statics_are_the_scaled_plants(scale):
    """The deflection shift the retargeting uses is the scaled plant's exact inverse statics
    (`reference_deflection` of the plant with every spring scaled), and its reading of the
    nominal springs is the first-mode model's secant between the straight and the bent wrist."""
    from softwrist._simulate import reference_deflection
    from softwrist.controllers.base import nominal_model

    p = sw.WristParams()
    statics = AdaptiveFeedforward(make_controller("pid", p, dt=1e-3), p, retarget=True).statics
    scaled = p.replace(spring_stiffness=p.spring_stiffness * scale)
    model = nominal_model(p)
    straight_u = plane_commands_from_motor(currents_for(p, jnp.zeros(2)))
    straight_y = reference_deflection(p, jnp.zeros(2))
    for plane, deg in ((0, 30.0), (1, 30.0), (0, 45.0), (1, -15.0)):
        a = jnp.zeros(2).at[plane].set(np.radians(deg))
        want = reference_deflection(scaled, a) - reference_deflection(p, a)
        np.testing.assert_allclose(statics.offset(a, jnp.asarray(scale)), want, rtol=0, atol=1e-9)
        u = plane_commands_from_motor(currents_for(p, a))
        secant = model.b * (u - straight_u) / (model.a0 * (reference_deflection(p, a) - straight_y))
        np.testing.assert_allclose(statics.reading(a)[plane], secant[plane], rtol=1e-9)
    # the shifts are not small: 0.5x springs move the 30 deg extension target by 4.5 mm
    ext = jnp.array([0.0, np.radians(30.0)])
    assert abs(float(statics.offset(ext, jnp.asarray(0.5))[1])) > 4e-3


def test_retarget_brings_the_angle_on_weaker_springs():
    """On 0.7x springs (30 deg extension, 1 kHz, 3 s) the nominal deflection target is another
    angle; retargeting takes the angle error at steady state down by more than 5x (measured
    4.9e-2 -> 4.5e-3 rad at 3 s, 9.5x), and on the nominal plant it stays under 1e-3 rad (2e-4)."""
    from softwrist._conventions import DIRECTIONS
    from softwrist._episode import episode_metrics

    p = sw.WristParams()
    nn = make_controller("nn_e2e", p, dt=1e-3)
    cases = [HeldOutCase("nominal"), HeldOutCase("s", stiffness_scale=(0.7,) * 5)]
    scen, labels = robust_scenarios("1kHz", cases=cases, directions=[("extension", 30.0)],
                                    duration=3.0)  # fmt: skip
    plane = DIRECTIONS["extension"][0]
    err = {}
    for retarget in (False, True):
        res = simulate_many(p, AdaptiveFeedforward(nn, p, retarget=retarget), scen)
        err[retarget] = [
            episode_metrics(res.member(i), plane)["steady_state_error_rad"]
            for i in range(len(labels))
        ]
    assert err[True][0] < 1e-3
    assert err[True][1] < err[False][1] / 5


def test_retarget_holds_its_estimate_after_the_window_and_not_on_a_corrected_loop():
    """The retargeting's spring follows the estimate for `retarget_window` after the target
    angle changes, then holds it while the estimate goes on moving; a loop whose measurement is
    orientation-corrected (`raw_measurement` given) gets no shift at all."""
    from softwrist.controllers import Observation

    p = sw.WristParams()
    inner = make_controller("pid", p, dt=1e-3)
    fast = {"lam": 40.0}  # a short warm-up (200 ticks) keeps the test short
    ctrl = AdaptiveFeedforward(inner, p, retarget=True, retarget_window=0.2, **fast)
    plain = AdaptiveFeedforward(inner, p, **fast)
    step = eqx.filter_jit(ctrl.step)
    z2 = jnp.zeros(2)
    target = jnp.array([0.02, 0.0])
    angle = jnp.array([np.radians(30.0), 0.0])
    state, springs, estimates = ctrl.init(), [], []
    for k in range(ctrl.warmup + 600):
        a = angle if k >= ctrl.warmup else z2
        y = target * min(1.0, max(0, k - ctrl.warmup) / 300) * 0.8  # a slow, short response
        _, state = step(state, Observation(target, z2, z2, a, y))
        springs.append(float(state.target_spring))
        estimates.append(np.asarray(state.theta))
    w = ctrl.warmup
    assert ctrl.window == 200
    assert springs[w + 150] != springs[w + 50]  # follows within the window
    assert springs[-1] == springs[w + 200]  # then holds
    assert np.abs(estimates[-1] - estimates[w + 200]).max() > 1e-6  # the estimate moves on
    # the corrected loop: the same commands as without retargeting
    plain_step = eqx.filter_jit(plain.step)
    sa, sb = ctrl.init(), plain.init()
    for _ in range(ctrl.warmup + 100):
        obs = Observation(target, z2, z2, angle, target * 0.5, raw_measurement=target * 0.4)
        ua, sa = step(sa, obs)
        ub, sb = plain_step(sb, obs)
    np.testing.assert_allclose(ua, ub, rtol=0, atol=1e-15)
    with pytest.raises(ValueError, match="retarget_window"):
        AdaptiveFeedforward(inner, p, retarget=True, retarget_window=0.0)
    # with_retarget turns it on in a built loop: the same commands as building it on
    later = plain.with_retarget(p, window=0.2)
    later_step = eqx.filter_jit(later.step)
    sa, sb = ctrl.init(), later.init()
    for k in range(ctrl.warmup + 100):
        obs = Observation(target, z2, z2, angle if k > 50 else z2, target * k / 300)
        ua, sa = step(sa, obs)
        ub, sb = later_step(sb, obs)
    np.testing.assert_allclose(ub, ua, rtol=0, atol=1e-15)
    assert float(sa.target_spring) != 1.0
    with pytest.raises(ValueError, match="adaptation on"):
        AdaptiveFeedforward(inner, p, adapt=False, **fast).with_retarget(p)
