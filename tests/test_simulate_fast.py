"""The closed loop's fused tick (`_output_map`, `_outputs`, `_tip_from_outputs`, `_fast_step`,
`_motor_currents` in `softwrist._simulate`) against the plant's own `step` / `observe` and
`plane_to_motor`, so the loop cannot drift from the plant."""

import jax
import jax.numpy as jnp
import numpy as np

import softwrist as sw
from softwrist._simulate import (
    _fast_step,
    _motor_currents,
    _output_map,
    _outputs,
    _sin,
    _tip_from_outputs,
)
from softwrist._tendon import tension_from_current


def _state(rng, scale):
    q = jnp.asarray(rng.normal(size=25) * scale * np.r_[np.ones(20), 0.01 * np.ones(5)])
    v = jnp.asarray(rng.normal(size=25) * scale)
    return sw.WristState(
        q=q, v=v, tension=jnp.asarray(rng.uniform(0, 20, size=4)), time=jnp.zeros(())
    )


def test_output_map_equals_observe():
    params = sw.WristParams().replace(spring_stiffness=np.array([1.2, 1.5, 1.6, 1.9, 1.4]))
    plant = sw.WristPlant(params)
    m, length = _output_map(plant), jnp.asarray(params.disc_spacing)
    rng = np.random.default_rng(0)
    for scale in (0.0, 1e-9, 1e-3, 0.3):
        s = _state(rng, scale)
        y = _outputs(m, s.q)
        out = plant.observe(s)
        np.testing.assert_allclose(
            _tip_from_outputs(y, length), out.tip_deflection, rtol=1e-12, atol=1e-18
        )
        np.testing.assert_allclose(y[0][:, 10], plant.tip_rotations(s), rtol=1e-12, atol=1e-18)


def test_vectorised_sine():
    """`_sin` (the tick's sine from arithmetic) against numpy's to 2 ulp over the range a
    chord rotation can take and far beyond (to 1e-21 absolute next to the zeros of sin, where
    the two-part pi/2 leaves ~1e-26 |k|), with its derivative `cos`; inf and NaN stay NaN."""
    rng = np.random.default_rng(2)
    x = np.concatenate([np.linspace(-20.0, 20.0, 20001), rng.uniform(-1e5, 1e5, 20000),
                        np.geomspace(1e-300, 1.0, 2000), [0.0, np.pi / 4, np.pi / 2, np.pi]])  # fmt: skip
    got, want = np.asarray(_sin(jnp.asarray(x))), np.sin(x)
    np.testing.assert_array_less(np.abs(got - want), 2 * np.spacing(np.abs(want)) + 1e-21)
    dx = np.asarray(jax.vmap(jax.grad(_sin))(jnp.asarray(x[:20001])))
    np.testing.assert_allclose(dx, np.cos(x[:20001]), rtol=0, atol=4e-16)
    assert np.all(np.isnan(np.asarray(_sin(jnp.asarray([np.inf, -np.inf, np.nan])))))


def test_fast_step_and_motor_map_equal_the_plant():
    params = sw.WristParams().replace(pretension_current=0.05, gravity=np.array([0.0, 0.0, -9.81]))
    plant = sw.WristPlant(params)
    gains = jnp.concatenate([plant.tension_gain, plant.wrench_gain], axis=1)
    rng = np.random.default_rng(1)
    for _ in range(3):
        s = _state(rng, 1e-2)
        u = jnp.asarray(rng.normal(size=2))
        np.testing.assert_array_equal(_motor_currents(u), sw.plane_to_motor(u))
        cur = sw.plane_to_motor(u)
        wrench = jnp.asarray(rng.normal(size=4))
        a = plant.step(s, cur, wrench=wrench)
        b = _fast_step(plant, gains, s, tension_from_current(params, cur), wrench)
        for f in ("q", "v", "tension", "time"):
            np.testing.assert_allclose(getattr(b, f), getattr(a, f), rtol=1e-12, atol=1e-15)


def test_closed_loop_equals_a_plain_loop():
    """`simulate` against a loop of `plant.step` / `plant.observe` written here (no delay)."""
    from softwrist.sweep._controllers import make_controller

    params = sw.WristParams()
    ctrl = make_controller("pid", params)
    ref = sw.step_reference("radial", 20.0, duration=0.3)
    n = ref.shape[0]
    wrench = sw.pulse_wrench(n, 1e-3, force=1.0, start=0.1, length=0.05)
    # no pre-roll: the episode starts where the tendons hold the wrist straight against gravity
    scen = sw.make_scenario(ref, wrench=wrench, stiffness_scale=0.9, hold=0.0)
    res = sw.simulate(params, ctrl, scen)
    true_params = params.replace(spring_stiffness=params.spring_stiffness * 0.9)
    plant = sw.WristPlant(true_params)
    start = plant.static_state(sw.currents_for(true_params, jnp.zeros(2)))
    r = np.asarray(res.reference_deflection)
    obs_rate = np.diff(r, axis=0, prepend=r[:1]) / 1e-3
    obs_acc = np.diff(obs_rate, axis=0, prepend=obs_rate[:1]) / 1e-3

    def tick(carry, x):
        s, c = carry
        rk, rate, acc, ang, w = x
        out = plant.observe(s)
        o = sw.controllers.Observation(reference=rk, reference_rate=rate, reference_accel=acc,
                                       reference_angle=ang, measurement=out.tip_deflection)  # fmt: skip
        u, c = ctrl.step(c, o)
        return (plant.step(s, sw.plane_to_motor(u), wrench=w), c), (
            out.angles,
            out.tip_deflection,
            u,
        )

    xs = tuple(jnp.asarray(a) for a in (r, obs_rate, obs_acc, ref, wrench))
    _, (angles, tip, u) = jax.lax.scan(tick, (start, ctrl.init()), xs)
    # 1.2e-11 m measured with gravity (the tick's linear tip map against the exact kinematics of
    # `observe`, with the wrist held by ~50 N of tension); 1e-12 without
    np.testing.assert_allclose(res.tip_deflection, tip, rtol=0, atol=5e-11)
    np.testing.assert_allclose(res.angles, angles, rtol=0, atol=5e-11)
    np.testing.assert_allclose(res.plane_current, u, rtol=0, atol=1e-10)
