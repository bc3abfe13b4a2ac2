"""The credible plant (issue 9, section 1): a spring that can exist, gravity, holding currents,
the position-driven actuator mode and the marker output."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import softwrist as sw
from softwrist._params import (
    CREDIBLE_SPRING_DESIGN,
    FOREARM_ORIENTATIONS,
    PRESETS,
    gravity_vector,
    spring_design_check,
)
from softwrist._plant import gravity_sag, holding_currents
from softwrist._tendon import position_from_tension, tension_from_position

SEED = sw.WristParams.preset("seed")
CREDIBLE = sw.WristParams.preset("credible")


def test_credible_spring_is_in_haringx_range():
    c = CREDIBLE_SPRING_DESIGN
    assert c["solid_ratio"] <= 0.6 and c["solid_height"] == pytest.approx(0.008)
    assert c["pitch"] == pytest.approx(0.005) and c["coil_gap"] == pytest.approx(0.006)
    assert 4 <= c["spring_index"] <= 12 and c["helix_angle_deg"] <= 12 and c["slenderness"] <= 2.6
    np.testing.assert_allclose(np.asarray(CREDIBLE.spring_stiffness), 2.7642, rtol=1e-4)


def test_tendon_compression_leaves_a_coil_gap():
    from softwrist._params import _CREDIBLE_SPRING

    closing = 4 * float(CREDIBLE.max_tension) / _CREDIBLE_SPRING["axial_stiffness"]
    np.testing.assert_allclose(closing, 1.614e-3, rtol=1e-3)
    assert closing < 0.5 * CREDIBLE_SPRING_DESIGN["coil_gap"]


def test_seed_spring_is_refused():
    # the seed spring: 2 active + 2 end coils of 2 mm wire in 8 mm, a solid stack
    with pytest.raises(ValueError, match="free_length.*solid height"):
        spring_design_check(2e-3, 14e-3, 2.0, 0.008)


@pytest.mark.parametrize(
    "args, match",
    [
        ((2e-3, 30e-3, 2.0, 0.014), "coil_diameter"),  # index 15
        ((1e-3, 5e-3, 2.0, 0.012), "helix angle"),  # 20 deg
        ((1e-3, 5e-3, 6.0, 0.014), "slenderness"),
        ((1e-3, 6e-3, 1.5, 0.007), "active_coils"),
        ((-1e-3, 8e-3, 2.0, 0.014), "wire_diameter"),
    ],
)
def test_spring_check_names_the_criterion(args, match):
    with pytest.raises(ValueError, match=match):
        spring_design_check(*args)


def test_seed_preset_keeps_the_old_values():
    np.testing.assert_allclose(np.asarray(SEED.spring_stiffness), 1.57956, rtol=1e-5)
    np.testing.assert_allclose(np.asarray(SEED.disc_spacing), 0.012)
    np.testing.assert_array_equal(np.asarray(SEED.gravity), 0.0)
    assert float(SEED.damping_alpha) == 0.8


def test_credible_frequencies_and_damping():
    # PRESETS quotes mode 1 at 1.546 Hz and alpha for 5 % of critical there
    plant = sw.WristPlant(CREDIBLE)
    f1 = float(plant.natural_frequencies()[0][0])
    np.testing.assert_allclose(f1, 1.5461, rtol=1e-4)
    zeta1 = float(plant.bend.damping[0]) / (2 * 2 * math.pi * f1)
    np.testing.assert_allclose(zeta1, 0.05, rtol=1e-3)
    np.testing.assert_array_equal(np.asarray(CREDIBLE.gravity), [0.0, 0.0, -9.81])


def test_preset_fields_are_arrays():
    for name in PRESETS:
        p = sw.WristParams.preset(name)
        for f in p.__dataclass_fields__:
            assert isinstance(getattr(p, f), np.ndarray), (name, f)


def test_presets_and_orientations_validate():
    with pytest.raises(ValueError, match="preset"):
        sw.WristParams.preset("nominal")
    with pytest.raises(ValueError, match="forearm"):
        gravity_vector("sideways")
    up = sw.WristParams.preset("credible", forearm="horizontal_thumb_up")
    np.testing.assert_array_equal(
        np.asarray(up.gravity), FOREARM_ORIENTATIONS["horizontal_thumb_up"]
    )
    assert set(PRESETS) == {"seed", "credible"}
    with pytest.raises(ValueError, match="tendon_stiffness"):
        CREDIBLE.replace(tendon_stiffness=0.0)


def test_sag_under_the_hand():
    # the uncontrolled wrist, horizontal forearm, palm down: flexion sag
    np.testing.assert_allclose(
        np.degrees(np.asarray(gravity_sag(CREDIBLE))), [0.0, -41.72], atol=0.01
    )
    seed_g = sw.WristParams.preset("seed", forearm="horizontal_palm_down")
    np.testing.assert_allclose(
        np.degrees(np.asarray(gravity_sag(seed_g))), [0.0, -63.37], atol=0.01
    )  # issue: 63 deg


def test_holding_currents_within_limit():
    # +-45 deg in all four directions against gravity and the worst 2 N push, from the statics
    got = {k: float(v) for k, v in holding_currents(CREDIBLE).items()}
    limit = float(CREDIBLE.current_limit)
    assert max(got.values()) < limit
    np.testing.assert_allclose(got["extension"], 1.2069, rtol=1e-3)  # 80 % of 1.5 A
    np.testing.assert_allclose(got["flexion"], 0.2960, rtol=1e-3)
    # and the currents really hold the pose in the plant's statics
    plant = sw.WristPlant(CREDIBLE)
    target = jnp.array([0.0, math.radians(45.0)])
    push = jnp.array([0.0, -2.0, 0.0, 0.0])
    c = sw.currents_for(CREDIBLE, target, push)
    out = plant.observe(plant.static_state(c, push))
    np.testing.assert_allclose(np.asarray(out.angles), np.asarray(target), atol=1e-9)


def test_position_mode_is_tension_law_and_zoh():
    x = jnp.array([0.0, 0.0004, 0.002, 1.0])  # slack, slack, taut, beyond the stall
    t = tension_from_position(CREDIBLE, x)
    np.testing.assert_allclose(
        np.asarray(t), [0.0, 0.0, 5000 * 0.0015, float(CREDIBLE.max_tension)]
    )
    np.testing.assert_allclose(np.asarray(position_from_tension(CREDIBLE, t[2])), 0.002)
    plant = sw.WristPlant(CREDIBLE)
    s0 = plant.init()
    a = plant.step_position(s0, x)
    b = plant.step_tension(s0, t)
    np.testing.assert_array_equal(np.asarray(a.q), np.asarray(b.q))
    np.testing.assert_array_equal(np.asarray(a.tension), np.asarray(t))
    # a tension-held tick is the current-driven tick with the lag state already at the target
    c = plant.step(eqx_tension(s0, t), t * float(CREDIBLE.pulley_radius / CREDIBLE.torque_constant))
    np.testing.assert_allclose(np.asarray(b.q), np.asarray(c.q), rtol=1e-12, atol=1e-18)


def eqx_tension(state, t):
    import equinox as eqx

    return eqx.tree_at(lambda s: s.tension, state, t)


def test_position_mode_reproduces_hil():
    # softwrist.hil feeds the plant tension_from_steps(stepper, positions), interpolated
    # linearly over the tick; the plant's position mode with the same parameters gives the same
    # states as long as no tendon crosses slack inside a tick (then _hil interpolates tension,
    # the position mode interpolates position, which is what the stepper does)
    pytest.importorskip("cv2")
    from softwrist.hil import EmulatedWrist, tension_from_steps
    from softwrist.hil._bridge import _advance
    from softwrist_rig.stepper import TendonStepperMap

    params = SEED
    stepper = TendonStepperMap()
    assert stepper.tendon_stiffness * 1e3 == float(params.tendon_stiffness)
    assert stepper.pretension_offset_mm * 1e-3 == float(params.tendon_slack_length)
    model = EmulatedWrist(params)
    rng = np.random.default_rng(0)
    positions = [np.array([200, 150, 120, 100])]
    for _ in range(5):
        positions.append(positions[-1] + rng.integers(0, 200, 4))
    s_hil = model.plant.init()
    s_pos = model.plant.init()
    t_from = tension_from_steps(stepper, positions[0])
    x_from = np.asarray(positions[0]) / stepper.steps_per_mm * 1e-3
    for p in positions[1:]:
        t_to = tension_from_steps(stepper, p)
        s_hil, _ = _advance(
            model, s_hil, jnp.asarray(t_from), jnp.asarray(t_to), jnp.asarray(20, jnp.int32)
        )
        x_to = np.asarray(p) / stepper.steps_per_mm * 1e-3
        for j in range(20):
            s_pos = model.plant.step_position(
                s_pos, jnp.asarray(x_from + (j + 1) / 20 * (x_to - x_from))
            )
        t_from, x_from = t_to, x_to
    np.testing.assert_allclose(np.asarray(s_pos.q), np.asarray(s_hil.q), rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(np.asarray(s_pos.tension), np.asarray(s_hil.tension), rtol=1e-12)


def test_marker_output():
    plant = sw.WristPlant(CREDIBLE.replace(gravity=np.zeros(3)))
    s = plant.static_state(sw.plane_to_motor(jnp.array([0.01, -0.02])))
    out = plant.observe(s)
    lin = plant.marker_deflection_linear(s)
    # small bend: the exact marker position agrees with the linear output to second order
    np.testing.assert_allclose(np.asarray(out.marker_deflection), np.asarray(lin), rtol=2e-3)
    np.testing.assert_allclose(
        np.asarray(plant.marker_deflection_linear(s, 0.0)),
        np.asarray(out.tip_deflection),
        rtol=2e-3,
    )
    assert float(jnp.abs(out.marker_deflection[0])) > float(jnp.abs(out.tip_deflection[0]))


def test_holding_currents_grad_is_finite():
    g = jax.grad(lambda k: holding_currents(CREDIBLE.replace(spring_stiffness=k))["extension"])(
        jnp.asarray(CREDIBLE.spring_stiffness)
    )
    assert np.all(np.isfinite(np.asarray(g))) and np.all(np.asarray(g) > 0)
