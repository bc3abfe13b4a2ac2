"""Designs on the full model: the linear forms of the controllers against their JAX laws, and
the LQG loop against python-control."""

import math

import control
import jax.numpy as jnp
import numpy as np
import pytest

import softwrist as sw
from softwrist._design import (
    _step_iae,
    lqg_controller,
    marker_loop,
    smc_interior_gains,
    step_figures,
)
from softwrist._lti import discretise, loop_margins, pid_controller, plane_model
from softwrist.controllers import PID, SlidingMode
from softwrist.controllers._lqg import LQG, lqg_matrices
from softwrist.controllers.base import Observation

CREDIBLE = sw.WristParams.preset("credible")


def _obs(y, r=0.0, rate=0.0):
    z = jnp.zeros(2)
    return Observation(
        reference=jnp.full(2, r),
        reference_rate=jnp.full(2, rate),
        reference_accel=z,
        reference_angle=z,
        measurement=jnp.full(2, y),
    )


def _run_linear(ss, inputs):
    x = np.zeros(ss.a.shape[0])
    out = []
    for e in inputs:
        out.append((ss.c @ x)[0] + ss.d[0, 0] * e)
        x = ss.a @ x + ss.b[:, 0] * e
    return np.array(out)


def test_pid_state_space_is_the_pid_law():
    dt = 1e-2
    pid = PID(CREDIBLE, dt=dt, kp=0.6, ki=5.0, kd=0.12, tau_d=0.04)
    errors = 1e-3 * np.random.default_rng(0).normal(size=30)
    s, got = pid.init(), []
    for e in errors:
        u, s = pid.step(s, _obs(-e))
        got.append(float(u[0]))
    want = _run_linear(pid_controller(0.6, 5.0, 0.12, 0.04, dt), errors)
    # the JAX law has no derivative on its first sample (no kick from the zero 'previous');
    # the linear form starts from e_{-1} = 0: they agree from the second tick on
    np.testing.assert_allclose(
        np.array(got[2:]) - want[2:],
        (np.array(got[1]) - want[1]) * math.exp(-dt / 0.04) ** np.arange(1, 29),
        rtol=1e-6,
        atol=1e-12,
    )


@pytest.mark.parametrize("zeta", [1.0, 0.2])
def test_smc_interior_is_a_pid(zeta):
    dt = 1e-3
    smc = SlidingMode(CREDIBLE, dt=dt, lam=5.0, k=100.0, eta=3.0, tau_d=0.05, i_max=10.0, zeta=zeta)
    kp, ki, kd = smc_interior_gains(smc.model, 5.0, 3.0, zeta)
    pid = PID(CREDIBLE, dt=dt, kp=kp, ki=ki, kd=kd, tau_d=0.05, i_max=10.0)
    errors = 1e-4 * np.random.default_rng(1).normal(size=20)  # thin signals: |s| << phi
    s1, s2 = smc.init(), pid.init()
    for e in errors:
        u1, s1 = smc.step(s1, _obs(-e))
        u2, s2 = pid.step(s2, _obs(-e))
        np.testing.assert_allclose(float(u1[0]), float(u2[0]), rtol=1e-9, atol=1e-12)


def test_smc_adaptation_is_frozen_inside_the_layer():
    # inside the boundary layer the estimate does not move, so the law (and its margins) is
    # that of gamma = 0, to rounding
    kw = dict(dt=1e-3, lam=5.0, k=100.0, eta=3.0, tau_d=0.05, i_max=10.0)
    a, b = SlidingMode(CREDIBLE, **kw), SlidingMode(CREDIBLE, **kw, gamma=50.0)
    errors = 1e-4 * np.random.default_rng(3).normal(size=50)
    s1, s2 = a.init(), b.init()
    for e in errors:
        u1, s1 = a.step(s1, _obs(-e))
        u2, s2 = b.step(s2, _obs(-e))
        np.testing.assert_allclose(np.asarray(u2), np.asarray(u1), rtol=1e-13, atol=0)
    assert np.all(np.asarray(s2.law) == 0.0)


def _smc_on_its_model(smc, model_error, ticks, r=0.02):
    """The law on the plant of its own model, `y'' = -a1 y' - a0 (y - y_g) + b u + D` per
    plane (semi-implicit Euler at the law's dt), from rest at `y_g` to the constant `r` (m).
    Returns the final error (m, plane 0) and the law's estimate."""
    import jax

    m, dt = smc.model, smc.dt
    yg = m.gravity_offset

    def tick(carry, _):
        y, v, state = carry
        u, state = smc.step(state, _obs_planes(y, r))
        v = v + dt * (-m.a1 * v - m.a0 * (y - yg) + m.b * u + model_error)
        return (y + dt * v, v, state), None

    (y, _, state), _ = jax.lax.scan(tick, (yg, jnp.zeros(2), smc.init()), None, length=ticks)
    return r - float(y[0]), np.asarray(state.law)


def _obs_planes(y, r):
    z = jnp.zeros(2)
    return Observation(
        reference=jnp.full(2, r),
        reference_rate=z,
        reference_accel=z,
        reference_angle=z,
        measurement=y,
    )


def test_smc_adaptation_takes_up_a_model_error_beyond_its_switching_gain():
    # a constant model error of 3 k: the switching term alone (gamma 0) leaves the error
    # where (a0 + lam^2) e balances what k cannot cover (s' = -(a0 + lam^2) e - k - D at rest
    # outside the layer); with the adaptation the estimate takes up the
    # excess (|D + d| <= k once s is back in the layer) and the error goes to zero
    kw = dict(dt=1e-3, lam=4.0, k=0.5, eta=4.0, tau_d=0.05, i_max=10.0)
    big = -3.0 * kw["k"]
    off = SlidingMode(CREDIBLE, **kw)
    on = SlidingMode(CREDIBLE, **kw, gamma=30.0)
    a0 = float(off.model.a0)
    e_off, d_off = _smc_on_its_model(off, big, 30000)
    e_on, d_on = _smc_on_its_model(on, big, 30000)
    assert np.all(d_off == 0.0)
    np.testing.assert_allclose(abs(e_off), (abs(big) - kw["k"]) / (a0 + kw["lam"] ** 2), rtol=1e-6)
    assert abs(e_on) < 1e-6 and abs(e_on) < 1e-3 * abs(e_off)
    assert abs(big + d_on[0]) <= kw["k"]


def test_smc_refuses_a_negative_adaptation_gain():
    with pytest.raises(ValueError, match="gamma"):
        SlidingMode(CREDIBLE, gamma=-1.0)


@pytest.mark.parametrize("zeta", [0.0, -0.5])
def test_smc_refuses_a_surface_without_damping(zeta):
    with pytest.raises(ValueError, match="zeta"):
        SlidingMode(CREDIBLE, zeta=zeta)


@pytest.mark.parametrize("dt, delay", [(1e-3, 0), (1e-2, 3)])
def test_lqg_state_space_is_the_lqg_law(dt, delay):
    ctrl = LQG(CREDIBLE, dt=dt, delay=delay)
    ss = lqg_controller(lqg_matrices(CREDIBLE, dt, delay), dt)
    ys = 1e-5 * np.random.default_rng(2).normal(size=25)  # small: no saturation
    s, got = ctrl.init(), []
    for y in ys:
        u, s = ctrl.step(s, _obs(y))
        got.append(float(u[0]))
    np.testing.assert_allclose(got, _run_linear(ss, -ys), rtol=1e-8, atol=1e-12)


@pytest.mark.parametrize("dt, delay", [(1e-3, 0), (1e-2, 3)])
def test_lqg_margins_against_python_control(dt, delay):
    k = lqg_controller(lqg_matrices(CREDIBLE, dt, delay), dt)
    p = discretise(plane_model(CREDIBLE), dt, delay)
    m = loop_margins(k, p)
    loop = control.ss(k.a, k.b, k.c, k.d, dt) * control.ss(p.a, p.b, p.c, p.d, dt)
    # python-control's own grid misses a crossover near the 107 rad/s mode (its GM comes out
    # 5 % high, disproved by the closed-loop poles at 1.5x the gain): give it a dense one
    w = np.logspace(-3, math.log10(math.pi / dt * (1 - 1e-6)), 20000)
    gm, pm, sm, _wpc, _wgc, _ = control.stability_margins(control.frd(loop, w))
    assert m.stable
    np.testing.assert_allclose(m.gain_margin, gm, rtol=1e-4)
    np.testing.assert_allclose(m.phase_margin_deg, pm, rtol=1e-4)
    np.testing.assert_allclose(1.0 / m.ms, sm, rtol=1e-3)
    cl = control.feedback(loop, 1)
    np.testing.assert_allclose(np.sort_complex(m.poles_z), np.sort_complex(cl.poles()), atol=1e-7)
    # the gain margin is where the closed loop really goes unstable
    for factor, stable in ((0.99, True), (1.01, False)):
        g = m.gain_margin * factor
        scaled = type(k)(a=k.a, b=k.b, c=k.c * g, d=k.d * g, dt=dt)
        assert loop_margins(scaled, p).stable is stable


def test_step_iae_of_an_unstable_loop_is_inf():
    p = discretise(plane_model(CREDIBLE), 1e-3)
    assert _step_iae(pid_controller(1e3, 1.0, 0.0, 0.01, 1e-3), p, 1.0) == math.inf
    assert math.isfinite(_step_iae(pid_controller(1.06, 88.6, 1.34, 0.0299, 1e-3), p, 6.0, 1.0))


def test_plant_is_finite_at_the_rig_tick():
    # the stiff axial mode of the credible spring (omega 9 krad/s, c 16e3 1/s) needs more than
    # the 16 squarings of jax's default expm at a 10 ms tick (the plant's _expm does up to 64)
    plant = sw.WristPlant(CREDIBLE, dt=0.01)
    assert np.all(np.isfinite(np.asarray(plant.disc.e))) and np.all(
        np.isfinite(np.asarray(plant.disc.g_exp))
    )


def test_lqg_closed_loop_on_the_nonlinear_plant():
    # 30 deg ulnar step of the marker, gravity on, straight start held by static currents
    ctrl = LQG(CREDIBLE, dt=1e-3)
    fig = step_figures(marker_loop(CREDIBLE, ctrl, hold=1.0, duration=4.0))
    # measured: settling 0.91 s, steady-state error 5e-8 m, overshoot 0.04 %
    assert fig["settling_s"] < 1.2
    assert fig["ss_error_m"] < 1e-6
    assert fig["overshoot"] < 0.01


def _smc_step_1khz(**kw):
    c = sw.make_controller("smc", CREDIBLE, dt=1e-3)
    return step_figures(marker_loop(CREDIBLE, c, output="deflection", hold=1.0, duration=4.0, **kw))


def test_smc_switching_acts_at_1khz():
    # the shipped 1 kHz SMC (zeta 0.05, gamma 30; 2026-12-25) leaves its layer on 14 % of the
    # ticks after a 30 deg step (the design before it: 0.025 %, the switching idle) and
    # settles within the 3 s; measured 1.48 s, 2.3e-5 m, 94 % overshoot (the price
    # of the lightly damped surface, docs/controllers.md)
    fig = _smc_step_1khz()
    assert 0.5 < fig["inside_layer_fraction_after_step"] < 0.95
    assert fig["settling_s"] < 3.0 and fig["ss_error_m"] < 1e-4


@pytest.mark.xfail(
    strict=True,
    reason="the shipped 1 kHz SMC settles the 30 deg step in 1.48 s with 2.3e-5 m left and 94 % "
    "overshoot (measured 2026-12-25; the zeta-1 design before it: 0.85 s, 1.8e-4 m, 28 %)",
)
def test_smc_settles_the_nominal_step_within_a_second_at_1khz():
    fig = _smc_step_1khz()
    assert fig["settling_s"] < 1.0 and fig["ss_error_m"] < 1e-5


@pytest.mark.slow
@pytest.mark.parametrize("dt, delay", [(1e-3, 0), (1e-2, 3)])
def test_design_pid_meets_its_constraints(dt, delay):
    from softwrist._design import design_pid

    d = design_pid(CREDIBLE, dt, delay)
    m = d.margins
    assert m.stable and m.ms <= 2.0 and m.gain_margin >= 2.0 and abs(m.phase_margin_deg) >= 45.0
    # the reported figures are python-control's on the same loop
    k = pid_controller(d.kp, d.ki, d.kd, d.tau_d, dt)
    p = discretise(plane_model(CREDIBLE), dt, delay)
    loop = control.ss(k.a, k.b, k.c, k.d, dt) * control.ss(p.a, p.b, p.c, p.d, dt)
    w = np.logspace(-3, math.log10(math.pi / dt * (1 - 1e-6)), 20000)
    gm, pm, sm, *_ = control.stability_margins(control.frd(loop, w))
    np.testing.assert_allclose(
        [m.gain_margin, m.phase_margin_deg, 1 / m.ms], [gm, pm, sm], rtol=1e-3
    )


def test_design_cli_refuses_bad_loops(capsys):
    from softwrist.cli import main

    assert main(["design", "--rate", "0"]) == 2
    assert "--rate" in capsys.readouterr().err
    assert main(["design", "--rate", "100", "--delay", "-1"]) == 2


def test_shipped_margins_without_search_meet_the_design_criteria():
    # what `reproduce`'s compare stage reports: the shipped SMC (its layer's interior) and LQG
    # designs, taken as they are, still meet the criteria they were searched under (Ms <= 2,
    # GM >= 6 dB, PM >= 45 deg) on the full model at both loops; a shipped design edited
    # without re-designing would show here
    from softwrist.figures import design_margin_rows, design_margins

    loops = design_margins(CREDIBLE, search=False)
    assert [lp["dt"] for lp in loops] == [1e-3, 1e-2]
    for lp in loops:
        designs = {k for k, v in lp.items() if isinstance(v, dict)}
        # the rig's PID and LQG regulate a point on the hand (softwrist.controllers._designs)
        rig = lp["dt"] != 1e-3
        lqg = "lqg_default_point" if rig else "lqg_default_deflection"
        pids = {"pid_default_point"} if rig else {"pid_default_marker", "pid_default_deflection"}
        # the rig's LM network regulates its PID's point too
        nn_lm = "nn_lm_linearised_point" if rig else "nn_lm_linearised_deflection"
        assert designs == {*pids, "smc_default_deflection", lqg, nn_lm,
                           "nn_e2e_linearised_deflection"}  # fmt: skip
        names = ["smc_default_deflection", lqg] + (["pid_default_point"] if rig else [])
        for name in names:
            m = lp[name]
            assert m["stable"], (lp["dt"], name)
            assert m["ms"] <= 2.0 + 1e-6, (lp["dt"], name, m["ms"])
            assert m["gain_margin_db"] >= 20 * math.log10(2.0) - 1e-6, (lp["dt"], name)
            assert abs(m["phase_margin_deg"]) >= 45.0 - 1e-6, (lp["dt"], name)
        # the networks are reported, not held to the criteria (measured 2026-12-23, least GM of
        # the operating points): the 1 kHz nn_e2e, trained with the margin term, 7.60 dB (the
        # network before it: 0.98 dB); the rig's, trained without it, 1.63 dB
        e2e = lp["nn_e2e_linearised_deflection"]
        assert len(e2e["operating_points"]) == 6 and e2e["stable"]
        assert e2e["gain_margin_db"] == min(m["gain_margin_db"] for m in e2e["operating_points"])
        expect = {1e-3: 7.60, 1e-2: 1.63}[lp["dt"]]
        assert e2e["gain_margin_db"] == pytest.approx(expect, abs=0.01)
        if rig:  # the rig's LM network copies its PID of the point: its margins, 10.25 dB
            lm = lp[nn_lm]
            assert lm["stable"] and lm["ms"] <= 2.0 and lm["gain_margin_db"] >= 6.0
            assert lm["gain_margin_db"] == pytest.approx(
                lp["pid_default_point"]["gain_margin_db"], abs=0.05
            )
    _, rows = design_margin_rows(loops)
    assert len(rows) == 11 and all(r[3] is not None for r in rows)


def test_design_margins_refuse_float32():
    # without float64 the modal model would be float32 and the margins move in the third digit
    import jax

    from softwrist.figures import design_margins

    jax.config.update("jax_enable_x64", False)
    try:
        with pytest.raises(ValueError, match="float64 is off"):
            design_margins(CREDIBLE, search=False)
    finally:
        jax.config.update("jax_enable_x64", True)


def _rig_lqg(weights=None):
    """The linear loop of a rig LQG design (default the shipped one) and its model's output."""
    from softwrist.controllers._designs import LQG_DESIGNS, RIG_DELAY_TICKS, RIG_DT

    d = dict(LQG_DESIGNS[RIG_DT]) if weights is None else weights
    out = d.get("output", "deflection")
    mats = lqg_matrices(CREDIBLE, RIG_DT, RIG_DELAY_TICKS, output=out, offset=d.get("offset"),
                        noise=d.get("noise", 2e-4), q_y=d["q_y"], q_i=d["q_i"], w=d["w"])  # fmt: skip
    return lqg_controller(mats, RIG_DT)


def _rig_plant(params, offset=None):
    """The rig loop's plant: disc 5's deflection, or the point `offset` m beyond it."""
    if offset is None:
        return discretise(plane_model(params, output="deflection"), 1e-2, 3)
    return discretise(plane_model(params, output="marker", offset=offset), 1e-2, 3)


def _disc5():
    from softwrist.controllers._designs import RIG_LQG_DISC5

    return RIG_LQG_DISC5


def test_step_settling_against_python_control():
    from softwrist._design import _step_responses, step_settling
    from softwrist._lti import closed_loop

    k, p = _rig_lqg(_disc5()), _rig_plant(CREDIBLE)
    cl = closed_loop(k, p)
    t = np.arange(800) * 1e-2
    resp = control.step_response(control.ss(cl.a, cl.b, cl.c, cl.d, 1e-2), T=t)
    y = np.squeeze(resp.outputs)
    e_ref, _, slowest = _step_responses(k, p, 8.0)
    # the eigen-decomposition against a time loop: measured 1.2e-11
    np.testing.assert_allclose(e_ref, 1.0 - y, atol=5e-11)
    outside = np.nonzero(np.abs(1.0 - y) > 0.02)[0]
    assert step_settling(k, p, 8.0) == pytest.approx((outside[-1] + 1) * 1e-2)
    poles = control.ss(cl.a, cl.b, cl.c, cl.d, 1e-2).poles()
    assert slowest == pytest.approx(-math.log(np.max(np.abs(poles))) / 1e-2)
    # unstable: inf; still outside at the horizon: the horizon
    assert step_settling(pid_controller(1e3, 1.0, 0.0, 0.05, 1e-2), p) == math.inf
    assert step_settling(k, p, horizon=0.5) == 0.5


def test_rig_disc5_lqg_holds_on_the_design_set():
    # the rig's disc-5 LQG (shipped 2026-12-23 to 2026-12-24) was chosen for the least worst
    # settling over the nominal plant and design_set (training-set plants only): every loop
    # stable, the worst 3.08 s; the first design (least nominal IAE) was unstable on 2 of the 12
    from softwrist._design import design_set, step_settling

    plants = [CREDIBLE, *design_set(CREDIBLE)]
    new = [step_settling(_rig_lqg(_disc5()), _rig_plant(q)) for q in plants]
    assert max(new) == pytest.approx(3.08, abs=0.015), new
    assert new[0] == pytest.approx(1.95, abs=0.015)
    first = dict(q_y=31.622776601683796, q_i=3162.2776601683795, w=1.0)
    old = [step_settling(_rig_lqg(first), _rig_plant(q)) for q in plants]
    assert sum(math.isinf(s) for s in old) == 2 and old[0] == pytest.approx(1.27, abs=0.015)
    # off the training range (held out, looked at after the choice): stable at 0.5x and 1.5x
    for scale, measured in ((0.5, 8.0), (1.5, 3.38)):
        q = CREDIBLE.replace(spring_stiffness=CREDIBLE.spring_stiffness * scale)
        assert step_settling(_rig_lqg(_disc5()), _rig_plant(q)) == pytest.approx(
            measured, abs=0.015
        )


def test_shipped_rig_point_lqg_holds_on_the_design_set():
    # the shipped rig LQG regulates the point 70 mm beyond disc 5 (design_point_lqg): worst
    # linear settling over the nominal plant and design_set 1.80 s, against 3.08 s for the
    # disc-5 design above; its noise drives 2.7 mA rms (bound 25 mA)
    from softwrist._design import NOISE_CURRENT_MAX, design_set, noise_current_rms, step_settling
    from softwrist.controllers._designs import LQG_DESIGNS, RIG_DT

    d = LQG_DESIGNS[RIG_DT]
    assert d["output"] == "point" and d["offset"] == 0.07
    k = _rig_lqg()
    plants = [CREDIBLE, *design_set(CREDIBLE)]
    got = [step_settling(k, _rig_plant(q, d["offset"])) for q in plants]
    assert max(got) == pytest.approx(1.80, abs=0.015), got
    assert got[0] == pytest.approx(1.21, abs=0.015)
    current = noise_current_rms(k, _rig_plant(CREDIBLE, d["offset"]), d["noise"])
    assert current == pytest.approx(2.73e-3, rel=0.01) and current <= NOISE_CURRENT_MAX
    # held out (looked at after the choice): 0.5x and 1.5x springs settle (disc 5: 8.0, 3.38 s)
    for scale, measured in ((0.5, 2.11), (1.5, 2.07)):
        q = CREDIBLE.replace(spring_stiffness=CREDIBLE.spring_stiffness * scale)
        assert step_settling(k, _rig_plant(q, d["offset"])) == pytest.approx(measured, abs=0.015)


def test_noise_current_against_a_simulated_loop():
    # the H2 norm from the measurement noise to the current (discrete Lyapunov) against the
    # rms current of the linear loop driven by 2e5 samples of white noise (scipy's dlsim)
    import scipy.signal

    from softwrist._design import noise_current_rms
    from softwrist._lti import closed_loop

    for weights, offset in ((None, 0.07), (_disc5(), None)):
        k, p = _rig_lqg(weights), _rig_plant(CREDIBLE, offset)
        cl = closed_loop(k, p)  # from the reference; the noise enters where it does, sign aside
        n = cl.a.shape[0]
        np_ = p.a.shape[0]
        c_u = np.hstack([-k.d @ p.c, k.c])  # the current: u = d_k e + c_k x_k
        assert c_u.shape == (1, n)
        noise = 2.5e-4
        e = noise * np.random.default_rng(0).normal(size=200_000)
        _, _, x = scipy.signal.dlsim((cl.a, cl.b, np.eye(n), np.zeros((n, 1)), 1e-2), e)
        u = x @ c_u[0] + k.d[0, 0] * e
        got = float(np.sqrt(np.mean(u[1000:] ** 2)))
        want = noise_current_rms(k, p, noise)
        assert got == pytest.approx(want, rel=0.03), (got, want, np_)
    unstable = pid_controller(1e3, 1.0, 0.0, 0.05, 1e-2)
    assert noise_current_rms(unstable, _rig_plant(CREDIBLE), 1e-4) == math.inf


def test_point_lqg_regulates_the_point_it_forms():
    # LQG(output="point") on disc 5 and the seen orientation is LQG(output="marker") at the
    # same offset fed the model's point itself (deflection + offset angle): the same law
    from softwrist.controllers.base import Observation

    a = 0.07
    point = LQG(CREDIBLE, dt=1e-2, delay=3, output="point", offset=a)
    marker = LQG(CREDIBLE, dt=1e-2, delay=3, output="marker", offset=a)
    rng = np.random.default_rng(1)
    sp, sm = point.init(), marker.init()
    ang_ref = jnp.array([-0.5, 0.1])
    r5 = jnp.array([-0.02, 0.001])
    for _ in range(20):
        y5 = jnp.asarray(1e-4 * rng.normal(size=2))
        th = jnp.asarray(1e-3 * rng.normal(size=2))
        z = jnp.zeros(2)
        up, sp = point.step(sp, Observation(reference=r5, reference_rate=z, reference_accel=z,
                                            reference_angle=ang_ref, measurement=y5,
                                            orientation=th))  # fmt: skip
        um, sm = marker.step(sm, Observation(reference=r5 + a * ang_ref,
                                             reference_rate=z, reference_accel=z,
                                             reference_angle=ang_ref,
                                             measurement=y5 + a * th))  # fmt: skip
        np.testing.assert_allclose(np.asarray(up), np.asarray(um), rtol=1e-12, atol=1e-15)
    with pytest.raises(ValueError, match="orientation"):
        point.step(point.init(), _obs(0.0))
    with pytest.raises(ValueError, match="output must be"):
        LQG(CREDIBLE, dt=1e-2, output="hand")


def test_point_output_feeds_its_controller_the_point():
    # PointOutput(inner, a) is inner fed point_observation: the shipped rig PID on the point
    # against the same PID fed the point by hand; and the registry builds it at the rig's loop
    from softwrist.controllers import PointOutput, make_controller, point_observation
    from softwrist.controllers._designs import PID_DESIGNS, RIG_DT

    ctrl = make_controller("pid", CREDIBLE, dt=RIG_DT)
    assert isinstance(ctrl, PointOutput) and isinstance(ctrl.inner, PID)
    assert float(ctrl.offset) == PID_DESIGNS[RIG_DT]["offset"] and ctrl.dt == RIG_DT
    assert not isinstance(make_controller("pid", CREDIBLE, dt=1e-3), PointOutput)
    a = float(ctrl.offset)
    rng = np.random.default_rng(3)
    s1, s2 = ctrl.init(), ctrl.inner.init()
    z = jnp.zeros(2)
    for _ in range(15):
        y5, th = jnp.asarray(1e-3 * rng.normal(size=2)), jnp.asarray(1e-2 * rng.normal(size=2))
        obs = Observation(reference=jnp.array([-0.02, 0.0]), reference_rate=z,
                          reference_accel=z, reference_angle=jnp.array([-0.5, 0.0]),
                          measurement=y5, orientation=th)  # fmt: skip
        seen = point_observation(obs, a)
        np.testing.assert_allclose(np.asarray(seen.measurement), np.asarray(y5 + a * th))
        u1, s1 = ctrl.step(s1, obs)
        u2, s2 = ctrl.inner.step(s2, seen)
        np.testing.assert_array_equal(np.asarray(u1), np.asarray(u2))
    with pytest.raises(ValueError, match="orientation"):
        ctrl.step(ctrl.init(), _obs(0.0))
    with pytest.raises(ValueError, match="offset"):
        PointOutput(ctrl.inner, -0.01)


def test_shipped_rig_point_pid_holds_on_the_design_set():
    # the rig's PID on the point 90 mm out (design_point_pid): worst linear settling over the
    # nominal plant and design_set 1.92 s, against 8.0 s (the horizon) for the disc-5 PID, whose
    # nominal step took 7.39 s; margins within the design criteria on its own loop
    from softwrist._design import design_set, pid_margins, step_settling
    from softwrist.controllers._designs import PID_DESIGNS, RIG_DT, RIG_PID_DISC5

    d = PID_DESIGNS[RIG_DT]
    g = [d[k] for k in ("kp", "ki", "kd", "tau_d")]
    plants = [CREDIBLE, *design_set(CREDIBLE)]
    k = pid_controller(*g, RIG_DT)
    got = [step_settling(k, _rig_plant(q, d["offset"])) for q in plants]
    assert max(got) == pytest.approx(1.92, abs=0.015) and got[0] == pytest.approx(1.04, abs=0.015)
    old = pid_controller(*[RIG_PID_DISC5[n] for n in ("kp", "ki", "kd", "tau_d")], RIG_DT)
    assert step_settling(old, _rig_plant(CREDIBLE)) == pytest.approx(7.39, abs=0.015)
    m = pid_margins(CREDIBLE, *g, RIG_DT, 3, "marker", d["offset"])
    assert m.stable and m.ms <= 2.0 and m.gain_margin >= 2.0 and m.phase_margin_deg >= 45.0


@pytest.mark.slow
def test_design_point_pid_gives_the_shipped_rig_design():
    # 30 s: design_pid at six points
    from softwrist._design import design_point_pid
    from softwrist.controllers._designs import PID_DESIGNS, RIG_DT

    d, rows = design_point_pid(CREDIBLE)
    shipped = PID_DESIGNS[RIG_DT]
    np.testing.assert_allclose([d.kp, d.ki, d.kd, d.tau_d, d.offset],
                               [shipped[k] for k in ("kp", "ki", "kd", "tau_d", "offset")],
                               rtol=1e-6)  # fmt: skip
    assert [r["worst_settling_s"] for r in rows] == pytest.approx(
        [8.0, 5.51, 2.83, 1.96, 1.92, 1.94], abs=0.015
    )


@pytest.mark.slow
def test_design_smc_gives_the_shipped_1khz_design():
    # 1-4 min: the search of the shipped 1 kHz SMC (zeta 0.05; its gamma is chosen by
    # simulation, benchmarks/smc_surface.py)
    from softwrist._design import design_smc
    from softwrist.controllers._designs import SMC_DESIGNS

    d = design_smc(CREDIBLE, 1e-3, 0, output="deflection", zeta=0.05)
    shipped = SMC_DESIGNS[1e-3]
    keys = ("lam", "eta", "k", "tau_d", "i_max", "zeta")
    np.testing.assert_allclose([getattr(d, k) for k in keys], [shipped[k] for k in keys], rtol=1e-6)
    assert d.margins.ms <= 2.0 and d.margins.gain_margin >= 2.0


@pytest.mark.slow
def test_design_point_lqg_gives_the_shipped_rig_design():
    # 171 s: the robust grid at six points
    from softwrist._design import design_point_lqg
    from softwrist.controllers._designs import LQG_DESIGNS, RIG_DT

    d, rows = design_point_lqg(CREDIBLE)
    shipped = LQG_DESIGNS[RIG_DT]
    np.testing.assert_allclose([d.q_y, d.q_i, d.w, d.noise, d.offset],
                               [shipped[k] for k in ("q_y", "q_i", "w", "noise", "offset")])  # fmt: skip
    assert [r["worst_settling_s"] for r in rows] == pytest.approx(
        [3.08, 2.79, 2.15, 1.80, 1.93, 2.30], abs=0.015
    )
    assert d.margins.stable and d.margins.ms <= 2.0 and abs(d.margins.phase_margin_deg) >= 45


@pytest.mark.slow
def test_design_lqg_robust_gives_the_disc5_rig_weights():
    from softwrist._design import design_lqg, design_set

    d = design_lqg(CREDIBLE, 1e-2, 3, output="deflection", noise=2e-4,
                   robust_to=design_set(CREDIBLE))  # fmt: skip
    assert d.worst_settling_s == pytest.approx(3.08, abs=0.015)
    np.testing.assert_allclose([d.q_y, d.q_i, d.w], [_disc5()[k] for k in ("q_y", "q_i", "w")])
    assert d.margins.stable and d.margins.ms <= 2.0 and abs(d.margins.phase_margin_deg) >= 45


@pytest.mark.parametrize("dt, delay", [(1e-3, 0), (1e-2, 3)])
def test_network_linearisation_against_finite_differences_and_python_control(dt, delay):
    from softwrist._design import network_linearisation, network_margins
    from softwrist.controllers._adaptive import load_shipped_network

    nn = load_shipped_network("nn_e2e", CREDIBLE, dt)
    lin = network_linearisation(nn, 0.4)
    x0 = np.array([0.0, lin["integral_m_s"], 0.0])

    def law(x):
        return float(nn.network(jnp.asarray(x) / nn.scales))

    assert law(x0) == pytest.approx(0.4, abs=1e-12)
    h = np.array([1e-7, 1e-8, 1e-6])  # about 1e-5 of each feature's scale
    fd = [(law(x0 + h[i] * np.eye(3)[i]) - law(x0 - h[i] * np.eye(3)[i])) / (2 * h[i])
          for i in range(3)]  # fmt: skip
    np.testing.assert_allclose([lin["kp"], lin["ki"], lin["kd"]], fd, rtol=1e-6)
    with pytest.raises(ValueError, match="current"):
        network_linearisation(nn, 2.0)  # beyond the 1.5 A the network can command
    # the margins of one operating point are python-control's on the same linear loop
    m = network_margins(nn, CREDIBLE, delay)[0]
    k = pid_controller(m["kp"], m["ki"], m["kd"], m["tau_d"], dt)
    p = discretise(plane_model(CREDIBLE, output="deflection"), dt, delay)
    loop = control.ss(k.a, k.b, k.c, k.d, dt) * control.ss(p.a, p.b, p.c, p.d, dt)
    w = np.logspace(-3, math.log10(math.pi / dt * (1 - 1e-6)), 20000)
    gm, pm, sm, *_ = control.stability_margins(control.frd(loop, w))
    np.testing.assert_allclose([m["gain_margin"], m["phase_margin_deg"], 1 / m["ms"]], [gm, pm, sm],
                               rtol=1e-3)  # fmt: skip
