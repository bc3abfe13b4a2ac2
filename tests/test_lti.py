"""The linear modal model, its zeros and loop margins, against python-control and scipy."""

import math

import control
import numpy as np
import pytest
import scipy.signal

import softwrist as sw
from softwrist._lti import discretise, loop_margins, output_zeros, pid_controller, plane_model
from softwrist.controllers import PID

SEED = sw.WristParams.preset("seed")
CREDIBLE = sw.WristParams.preset("credible")


def _rhp(z):
    return np.sort(z[z.real > 1e-9].real)


@pytest.mark.parametrize(
    "offset, want",
    [(0.0, 34.51), (0.020, 53.83), (0.030, 67.00), (0.050, 118.5)],
)
def test_seed_zeros_reproduce_the_issue(offset, want):
    # issue 9 (old plant): disc 5 +34.5 rad/s, marker 20 mm 53.8, 50 mm 118
    z = _rhp(output_zeros(SEED, offset=offset))
    assert z.size == 1
    np.testing.assert_allclose(z[0], want, rtol=2e-4)


@pytest.mark.parametrize("offset", [0.0685, 0.070, 0.100])
def test_seed_no_rhp_zero_beyond_68_5_mm(offset):
    assert _rhp(output_zeros(SEED, offset=offset)).size == 0


def test_deflection_output_equals_marker_at_zero_offset():
    np.testing.assert_allclose(
        output_zeros(CREDIBLE, output="deflection"), output_zeros(CREDIBLE, offset=0.0), rtol=1e-9
    )


def test_credible_zeros():
    # the new plant's figures (recorded; see the report): disc 5 38.4 rad/s, marker at the rig's
    # 30 mm 67.8 rad/s, 50 mm 115.5 rad/s, none at 70 mm
    for offset, want in ((0.0, 38.41), (0.030, 67.76), (0.050, 115.52)):
        z = _rhp(output_zeros(CREDIBLE, offset=offset))
        assert z.size == 1
        np.testing.assert_allclose(z[0], want, rtol=2e-4)
    assert _rhp(output_zeros(CREDIBLE, offset=0.070)).size == 0


def test_critical_marker_offset():
    from softwrist._lti import critical_marker_offset

    np.testing.assert_allclose(critical_marker_offset(SEED), 0.06849, atol=2e-5)  # issue: 68.5 mm
    np.testing.assert_allclose(critical_marker_offset(CREDIBLE), 0.06862, atol=2e-5)


@pytest.mark.parametrize("params", [SEED, CREDIBLE], ids=["seed", "credible"])
@pytest.mark.parametrize("offset", [0.0, 0.03, 0.05])
def test_zeros_against_python_control(params, offset):
    ss = plane_model(params, offset=offset)
    ours = output_zeros(params, offset=offset)
    theirs = np.asarray(control.ss(ss.a, ss.b, ss.c, ss.d).zeros())
    assert ours.size == theirs.size
    for z in ours:
        np.testing.assert_allclose(np.min(np.abs(theirs - z)) / max(abs(z), 1.0), 0.0, atol=1e-6)


def test_low_zeros_against_scipy_ss2zpk():
    # an independent route (transfer-function numerator roots); only the low zeros are well
    # conditioned there, so compare those below 1000 rad/s
    ss = plane_model(CREDIBLE, offset=0.03)
    z, _, _ = scipy.signal.ss2zpk(ss.a, ss.b, ss.c, ss.d)
    ours = output_zeros(CREDIBLE, offset=0.03)
    for w in ours[np.abs(ours) < 200]:
        assert np.min(np.abs(z - w)) / abs(w) < 1e-4


def test_plane_model_static_gain_matches_plant_statics():
    # DC gain of the rotation output: rotation per ampere = compliance * moment per ampere
    ss = plane_model(CREDIBLE, output="rotation")
    dc = (-ss.c @ np.linalg.solve(ss.a, ss.b))[0, 0]
    compliance, _ = sw._plant.static_compliance(CREDIBLE)
    want = float(compliance) * float(sw._tendon.plane_moment_per_amp(CREDIBLE))
    np.testing.assert_allclose(dc, want, rtol=1e-9)


def test_discretisation_matches_plant_step():
    # the discrete model reproduces the JAX plant's exact tick for a plane current command
    import jax.numpy as jnp

    dt = 1e-3
    p = CREDIBLE.replace(gravity=np.zeros(3))
    d = discretise(plane_model(p), dt)
    plant = sw.WristPlant(p, dt=dt)
    state = plant.init()
    x = np.zeros(d.a.shape[0])
    u = 0.3
    for _ in range(50):
        state = plant.step(state, sw.plane_to_motor(jnp.array([u, 0.0])))
        x = d.a @ x + d.b[:, 0] * u
    y_plant = float(plant.marker_deflection_linear(state)[0])
    np.testing.assert_allclose((d.c @ x)[0], y_plant, rtol=1e-9)


def _control_loop(k, p):
    return control.ss(k.a, k.b, k.c, k.d, k.dt) * control.ss(p.a, p.b, p.c, p.d, p.dt)


@pytest.mark.parametrize("dt, delay", [(1e-3, 0), (1e-2, 3)])
def test_margins_against_python_control(dt, delay):
    pid = PID(SEED)
    k = pid_controller(
        float(pid.kp) * (0.3 if delay else 1.0),
        float(pid.ki) * (0.1 if delay else 1.0),
        float(pid.kd) * (0.3 if delay else 1.0),
        float(pid.tau_d),
        dt,
    )
    p = discretise(plane_model(SEED, output="deflection"), dt, delay)
    m = loop_margins(k, p)
    gm, pm, sm, wpc, wgc, _ = control.stability_margins(_control_loop(k, p), method="frd")
    np.testing.assert_allclose(m.gain_margin, gm, rtol=1e-4)
    np.testing.assert_allclose(m.phase_margin_deg, pm, rtol=1e-4)
    np.testing.assert_allclose(m.gain_crossover, wgc, rtol=1e-4)
    np.testing.assert_allclose(m.phase_crossover, wpc, rtol=1e-4)
    np.testing.assert_allclose(1.0 / m.ms, sm, rtol=1e-3)
    # closed-loop poles against python-control's feedback
    cl = control.feedback(_control_loop(k, p), 1)
    np.testing.assert_allclose(np.sort_complex(m.poles_z), np.sort_complex(cl.poles()), atol=1e-8)


def test_default_pid_on_seed_plant_reproduces_the_issue():
    # issue 9: Ms 4.55, GM 1.41 (3 dB), PM 16.5 deg, delay margin ~11 ms, slow poles -2.9 +- 1.8j
    pid = PID(SEED)
    k = pid_controller(float(pid.kp), float(pid.ki), float(pid.kd), float(pid.tau_d), 1e-3)
    m = loop_margins(k, discretise(plane_model(SEED, output="deflection"), 1e-3))
    assert m.stable
    np.testing.assert_allclose(m.ms, 4.54, rtol=2e-3)
    np.testing.assert_allclose(m.gain_margin, 1.409, rtol=1e-3)
    np.testing.assert_allclose(m.phase_margin_deg, 16.53, rtol=1e-3)
    np.testing.assert_allclose(m.delay_margin, 0.01122, rtol=2e-3)
    slow = m.poles_s[np.argmax(m.poles_s.real)]
    np.testing.assert_allclose(slow.real, -2.92, rtol=2e-3)


def test_delay_margin_is_the_delay_that_destabilises():
    # add whole ticks of delay: stable below the delay margin, unstable above it
    pid = PID(SEED)
    dt = 1e-3
    k = pid_controller(float(pid.kp), float(pid.ki), float(pid.kd), float(pid.tau_d), dt)
    m = loop_margins(k, discretise(plane_model(SEED, output="deflection"), dt))
    below = math.floor(m.delay_margin / dt)
    assert loop_margins(k, discretise(plane_model(SEED, output="deflection"), dt, below)).stable
    assert not loop_margins(
        k, discretise(plane_model(SEED, output="deflection"), dt, below + 1)
    ).stable


def test_bad_arguments_name_the_field():
    with pytest.raises(ValueError, match="output"):
        plane_model(SEED, output="angle")
    with pytest.raises(ValueError, match="delay"):
        discretise(plane_model(SEED), 1e-3, -1)
    with pytest.raises(ValueError, match="dt"):
        discretise(plane_model(SEED), 0.0)
    with pytest.raises(ValueError, match="offset"):
        plane_model(SEED, offset=-0.01)
