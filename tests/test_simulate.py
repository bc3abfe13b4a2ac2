"""Closed loop: references, scenario validation, recompilation guard, determinism, delay,
reference model, jit-free smoke test, vmap shapes."""

import math
from typing import final

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import (
    DATASET_DURATION,
    DATASET_WIDTH,
    LOOP_DURATION,
    LOOP_WIDTH,
    simulate_padded,
)

import softwrist as sw
from softwrist import _simulate as S
from softwrist._plant import WristPlant
from softwrist._simulate import (
    COMPILER_OPTIONS,
    MOTIONS,
    _episode_plants,
    _one,
    _one_built,
    make_scenario,
    motion_reference,
    ramp_reference,
    rig_scenario,
    simulate,
    simulate_many,
    sinusoid_reference,
    stack_scenarios,
    step_reference,
)
from softwrist.controllers import PID, AbstractController
from softwrist.controllers.base import plane_commands_from_motor

# the simulator's mechanics, on the credible wrist without gravity (the default's gravity and
# pre-roll: test_gravity_pre_roll_holds_the_wrist and tests/test_credible.py)
P = sw.WristParams.preset("credible", forearm="none")
DUR = 0.3  # one episode length for all tests: one compilation per configuration


def test_references():
    s = step_reference("ulnar", 30.0, duration=1.0, dt=1e-3)
    assert (
        s.shape == (1000, 2)
        and s[0, 0] == pytest.approx(-math.radians(30))
        and np.all(s[:, 1] == 0)
    )
    r = ramp_reference("extension", 20.0, ramp_time=0.5, duration=1.0)
    assert r[250, 1] == pytest.approx(math.radians(10)) and r[-1, 1] == pytest.approx(
        math.radians(20)
    )
    q = sinusoid_reference("flexion", 30.0, frequency=1.0, duration=1.0)
    assert q[0, 1] == 0 and q[500, 1] == pytest.approx(-math.radians(30))
    assert len(MOTIONS) == 8
    m = motion_reference("Radial-2", duration=4.0)
    assert m[0, 0] == 0 and m[1500, 0] == pytest.approx(math.radians(30)) and abs(m[-1, 0]) < 1e-12
    np.testing.assert_array_equal(
        motion_reference("Flexion-1", duration=1.0), step_reference("flexion", duration=1.0)
    )


@pytest.mark.parametrize(
    "call",
    [
        lambda: step_reference("sideways"),
        lambda: step_reference(angle_deg=95.0),
        lambda: step_reference(duration=-1.0),
        lambda: motion_reference("Radial-3"),
        lambda: make_scenario(np.zeros((10, 3))),
        lambda: make_scenario(np.zeros((10, 2)), stiffness_scale=0.0),
        lambda: make_scenario(np.zeros((10, 2)), delay=-1),
        lambda: make_scenario(np.zeros((10, 2)), wrench=np.zeros((9, 4))),
        lambda: simulate(P, "pid", make_scenario(np.zeros((10, 2)))),
    ],
)
def test_bad_arguments(call):
    with pytest.raises(ValueError):
        call()


def test_no_recompile_for_new_gains_or_scenarios():
    # the two programs `simulate` runs when called from Python, as it jits them: the episode's
    # plants (`_episode_plants`: one program for every controller, length and scenario) and the
    # episode (`_one_built`, with its compiler options: one per controller structure and length)
    build = eqx.filter_jit(eqx.debug.assert_max_traces(_episode_plants, max_traces=1))
    run = eqx.filter_jit(
        eqx.debug.assert_max_traces(_one_built, max_traces=1), compiler_options=COMPILER_OPTIONS
    )
    s1 = make_scenario(step_reference(duration=DUR))
    s2 = make_scenario(
        step_reference("radial", 10.0, duration=DUR),
        stiffness_scale=0.7,
        payload=0.1,
        noise_std=1e-4,
        seed=3,
    )
    s3 = make_scenario(step_reference(duration=2 * DUR))  # another length: the same plants
    cases = [(P, PID(P), s1), (P, PID(P, kp=5.0, ki=1.0, kd=1.0), s2),
             (P.replace(hand_mass=np.asarray(0.4)), PID(P), s1)]  # fmt: skip
    for params, ctrl, scen in cases:
        run(build(params, scen.stiffness_scale, scen.payload, None, ctrl.dt, 1), ctrl, scen, 1)
    build(P, s3.stiffness_scale, s3.payload, None, 1e-3, 1)


def test_noise_deterministic_for_seed_and_delay():
    ref = step_reference(duration=DUR)
    a = simulate(P, PID(P), make_scenario(ref, noise_std=1e-4, seed=1))
    b = simulate(P, PID(P), make_scenario(ref, noise_std=1e-4, seed=1))
    c = simulate(P, PID(P), make_scenario(ref, noise_std=1e-4, seed=2))
    np.testing.assert_array_equal(a.tip_deflection, b.tip_deflection)
    assert not np.array_equal(a.measurement, c.measurement)
    d = simulate(P, PID(P), make_scenario(ref, delay=5, hold=0.0))
    # the controller sees the deflection of 5 ticks before (the initial value before that)
    np.testing.assert_allclose(d.measurement[5:], d.tip_deflection[:-5], atol=0)
    np.testing.assert_allclose(d.measurement[:5], 0.0, atol=0)


def test_reference_model_matches_closed_form():
    res = simulate(P, PID(P), make_scenario(step_reference(duration=DUR), prefilter=True))
    t, r, w = np.asarray(res.time), float(res.reference_deflection[-1, 0]), 5.0
    np.testing.assert_allclose(
        res.reference_model[:, 0], r * (1 - (1 + w * t) * np.exp(-w * t)), atol=1e-9
    )
    assert np.allclose(res.reference_deflection[:, 0], r)  # a held step


def test_reference_deflection_and_recorded_currents():
    res = simulate(P, PID(P), make_scenario(step_reference(duration=DUR)))
    want = (
        sw.WristPlant(P)
        .observe(
            sw.WristPlant(P).static_state(sw.currents_for(P, jnp.array([-math.radians(30), 0.0])))
        )
        .tip_deflection
    )
    np.testing.assert_allclose(res.reference_deflection[0], want, rtol=0, atol=1e-12)
    np.testing.assert_allclose(
        res.currents, jax.vmap(sw.plane_to_motor)(res.plane_current), atol=1e-15
    )


@pytest.mark.slow
def test_disable_jit_smoke():
    # 5 ticks un-jitted against the start of the (cached) jitted episode; also a short pre-roll
    # (a 2 s one would be 2000 un-jitted ticks). Slow: un-jitted, every primitive of the plant's
    # construction (beam, modes, exact discretisation) and of the loop compiles on its own, ~750
    # programs of ~35 ms each, 40 s of the fast suite's 10 min on CI (the plant's own un-jitted
    # check, tests/test_plant.py::test_jit_vmap_and_disable_jit, stays in the fast suite).
    pid = PID(P)
    with jax.disable_jit():
        a = _one(P, pid, make_scenario(step_reference(duration=0.005), hold=0.003), 1, None)
    b = simulate(P, PID(P), make_scenario(step_reference(duration=DUR), hold=0.003))
    np.testing.assert_allclose(a.tip_deflection, b.tip_deflection[:5], atol=1e-14)


def test_substeps_change_nothing():
    b = simulate(P, PID(P), make_scenario(step_reference(duration=DUR), hold=0.003))
    c = simulate(P, PID(P), make_scenario(step_reference(duration=DUR), hold=0.003), substeps=4)
    # the plant is exact for held currents, so substeps change nothing
    np.testing.assert_allclose(c.tip_deflection, b.tip_deflection, atol=1e-12)


def test_vmap_shapes_and_rig_mode():
    # 3 s: three members of 300 ticks are the batch of the comparison at the rig's loop
    # (softwrist.figures.rate_comparison, in `softwrist reproduce`), one compiled loop for both
    ref = step_reference(duration=3.0, dt=0.01)
    batch = stack_scenarios([rig_scenario(ref, seed=s) for s in range(3)])
    res = simulate_many(P, PID(P, dt=0.01), batch)
    assert res.tip_deflection.shape == (3, 300, 2) and res.currents.shape == (3, 300, 4)
    assert np.all(np.isfinite(res.angles))
    with pytest.raises(ValueError):
        stack_scenarios([rig_scenario(ref), make_scenario(ref)])


def test_wide_batch_builds_its_plants_one_at_a_time():
    """A batch wider than `_BATCHED_PLANTS_UP_TO` builds its plants one member at a time (the
    batched build can deadlock jaxlib's CPU thread pool, docs/sweeps.md): its members equal
    their single episodes."""
    n = S._BATCHED_PLANTS_UP_TO + 2
    scales = np.linspace(0.7, 1.3, n)
    ref = step_reference(duration=DUR)
    batch = stack_scenarios([make_scenario(ref, stiffness_scale=k) for k in scales])
    res = simulate_many(P, PID(P), batch)
    for i in (0, n - 1):
        one = simulate(P, PID(P), make_scenario(ref, stiffness_scale=scales[i]))
        np.testing.assert_allclose(res.member(i).tip_deflection, one.tip_deflection, atol=1e-14)
    assert np.max(np.ptp(res.tip_deflection[:, -1, :], axis=0)) > 1e-5  # the members differ


def test_stiffness_drift_is_quasi_static_and_exact_in_its_modes():
    """`Scenario.drift`: a uniform factor on every spring keeps the mode shapes (to rounding) and
    scales the frequencies by its square root, so a drifting episode needs no change of modal
    basis; under held currents the drifting wrist follows the static deflection of the weakened
    wrist (30 % over 6 s, the transient of the step into the hold gone after a 30 s pre-roll:
    measured 0.2 % off halfway, 0.03 % at the end, the lag of the moving equilibrium; 0.7 %
    halfway when the same drift takes 3 s)."""
    p = sw.WristParams()
    a, b = WristPlant(p), WristPlant(p.replace(spring_stiffness=p.spring_stiffness * 0.7))
    np.testing.assert_allclose(np.asarray(b.omega), np.sqrt(0.7) * np.asarray(a.omega), rtol=1e-10)
    np.testing.assert_allclose(np.abs(np.asarray(b.bend.shapes)), np.abs(np.asarray(a.bend.shapes)),
                               rtol=0, atol=1e-9 * float(np.max(np.abs(np.asarray(a.bend.shapes)))))  # fmt: skip
    u = plane_commands_from_motor(sw.currents_for(p, jnp.array([math.radians(-20.0), 0.0])))
    n = 6000
    res = simulate(p, _Hold(u=u, dt=1e-3), make_scenario(np.zeros((n, 2)), drift=0.3, hold=30.0))
    seg_len = -(-n // S.DRIFT_SEGMENTS)
    for k, tol in ((n // 2, 5e-3), (n - 1, 1e-3)):
        f = 1.0 - 0.3 * (k // seg_len + 0.5) * seg_len / n
        plant = WristPlant(p.replace(spring_stiffness=p.spring_stiffness * f))
        static = plant.observe(plant.static_state(sw.plane_to_motor(u))).tip_deflection
        np.testing.assert_allclose(np.asarray(res.tip_deflection)[k], np.asarray(static), rtol=tol)
    # without drift the wrist stays at the initial static deflection
    still = simulate(p, _Hold(u=u, dt=1e-3), make_scenario(np.zeros((n, 2)), hold=30.0))
    first = np.asarray(still.tip_deflection)[-1]
    assert abs(first[0] - float(np.asarray(res.tip_deflection)[-1][0])) > 1e-3  # it did drift
    for bad in (-0.1, 1.0, float("nan"), True):
        with pytest.raises(ValueError, match="drift"):
            make_scenario(np.zeros((10, 2)), drift=bad)
    with pytest.raises(ValueError, match="drift"):
        stack_scenarios(
            [make_scenario(np.zeros((10, 2)), drift=0.1), make_scenario(np.zeros((10, 2)))]
        )


@final
class _Hold(AbstractController):
    """Constant plane commands `u` (2,) A: the open loop, for the drift test."""

    u: jax.Array
    dt: float = eqx.field(static=True)

    def init(self):
        return jnp.zeros(())

    def step(self, state, obs):
        del obs
        return self.u, state


@final
class _EchoOrientation(AbstractController):
    """An open-loop current `k0 theta_r` (the target angle) plus `eps` times the orientation it
    sees, so that the episode's recorded plane current carries `Observation.orientation`."""

    k0: float
    eps: float
    dt: float = eqx.field(static=True)

    def init(self):
        return jnp.zeros(())

    def step(self, state, obs):
        assert obs.orientation is not None
        return self.k0 * obs.reference_angle + self.eps * obs.orientation, state


@pytest.mark.parametrize("noise", [0.0, S.RIG_NOISE_STD])
def test_orientation_channel_is_the_delayed_bending_angle_with_its_noise(noise):
    """`Observation.orientation` on every episode (the correction off): the bending angles of
    `delay` ticks before, exactly without noise, and with noise of `noise_std / L` rad rms (`L`
    the wrist's length), as the module docstring states."""
    p = sw.WristParams()
    k0, eps = 0.2, 1e-3
    ctrl = _EchoOrientation(k0=k0, eps=eps, dt=S.RIG_DT)
    ref = step_reference("ulnar", 30.0, duration=5.0, dt=S.RIG_DT)
    res = sw.simulate(p, ctrl, S.rig_scenario(ref, noise_std=noise, seed=4))
    delay = S.RIG_DELAY_TICKS
    seen = (np.asarray(res.plane_current) - k0 * np.asarray(res.reference)) / eps
    angles = np.asarray(res.angles)
    assert np.ptp(angles[:, 0]) > 0.1  # the wrist moves: the shift is tested, not a constant
    err = seen[delay:] - angles[:-delay]
    if noise == 0.0:
        np.testing.assert_allclose(err, 0.0, atol=1e-9)
    else:
        length = float(np.sum(np.asarray(p.disc_spacing)))
        assert np.std(err) == pytest.approx(noise / length, rel=0.1)
        assert abs(np.mean(err)) < 0.2 * noise / length


def test_gravity_pre_roll_holds_the_wrist():
    """With gravity (the default credible wrist) every baseline and the LM network hold the
    wrist straight after the 2 s pre-roll: at t = 0 both planes are within 0.5 deg of straight.
    SMC and MRAC did not before their laws took the hand's weight into the model (measured then:
    -38.5 / -37.6 deg on the idle plane of the 30 deg step)."""
    params = sw.WristParams()
    assert np.any(np.asarray(params.gravity) != 0)
    # (the episodes run in the batches of tests/test_controllers.py, on its compiled loops)
    ref = np.zeros((round(LOOP_DURATION / 1e-3), 2))
    for name in ("pid", "lqg", "nn_lm", "smc", "mrac", "model"):
        res = simulate_padded(params, sw.make_controller(name, params), [make_scenario(ref)],
                              LOOP_WIDTH)  # fmt: skip
        assert np.max(np.abs(np.asarray(res.angles)[0, 0])) < math.radians(0.5), name
    # without the pre-roll the hand drops: the wrist sags before the loop catches it (in the
    # batch of `softwrist reproduce --quick`'s PID data set, which has no pre-roll either)
    ref = np.zeros((round(DATASET_DURATION / 1e-3), 2))
    res = simulate_padded(params, sw.make_controller("pid", params), [make_scenario(ref, hold=0.0)],
                          DATASET_WIDTH)  # fmt: skip
    assert np.max(np.abs(np.asarray(res.angles)[0, :200])) > math.radians(2.0)  # in 0.2 s


@pytest.mark.parametrize("name", ["smc", "mrac"])
def test_smc_mrac_hold_the_idle_plane_on_a_step(name):
    """On the 30 deg ulnar step of the credible wrist the plane not stepped stays within 0.3 deg
    of straight throughout (measured: SMC 0.14 deg, MRAC 0.16 deg peak) and the metrics report
    it (`other_plane_*`)."""
    params = sw.WristParams()
    ref = sw.step_reference("ulnar", 30.0, duration=LOOP_DURATION, dt=1e-3)
    res = simulate_padded(params, sw.make_controller(name, params), [make_scenario(ref)],
                          LOOP_WIDTH).member(0)  # fmt: skip
    idle = np.abs(np.asarray(res.angles)[:, 1])
    assert np.max(idle) < math.radians(0.3)
    m = sw.episode_metrics(res, 0)
    assert m["other_plane_peak_error_rad"] == pytest.approx(float(np.max(idle)), rel=1e-9)
    assert m["other_plane_steady_state_error_rad"] < math.radians(0.3)


def test_orientation_correction_reaches_the_target_angle_off_the_nominal_springs():
    """`Scenario.orientation_tau`: the loop corrects its deflection measurement by the marker's
    orientation (low-passed mismatch against the nominal statics). The 1 kHz PID, 30 deg
    extension (against gravity), 3 ticks of delay, tau 0.5 s, 5 s:

    - nominal springs: the correction stays at rounding (the nominal statics are right there):
      the angle within 1e-5 rad, the controller's measurement the deflection to 1e-6 m;
    - springs at 0.5: without the correction this loop ends 0.11 rad off the angle (the
      nominal deflection of 30 deg is another angle there; measured 2026-12-15, robust record).
      With it the angle ends within 1e-3 rad (measured 2.1e-4 rad), while the deflection ends
      more than 2 mm off the nominal reference deflection (measured 4.5 mm): the loop regulates
      the orientation, not the nominal deflection."""
    p = sw.WristParams()
    c = sw.controllers.make_controller("pid", p, dt=1e-3)
    ref = step_reference("extension", 30.0, duration=5.0, dt=1e-3)
    batch = stack_scenarios([
        make_scenario(ref, stiffness_scale=s, delay=3, orientation_tau=0.5) for s in (1.0, 0.5)
    ])  # fmt: skip
    res = simulate_many(p, c, batch)
    last = slice(-250, None)
    nominal, weak = res.member(0), res.member(1)
    for r in (nominal, weak):
        assert str(S.status_names(r.status)) == "successful"
    err = lambda r: np.abs(np.mean(r.reference[last, 1] - r.angles[last, 1]))
    assert err(nominal) < 1e-5
    np.testing.assert_allclose(nominal.measurement[-1], nominal.tip_deflection[-4], atol=1e-6)
    assert err(weak) < 1e-3
    assert np.abs(np.mean(weak.reference_deflection[last, 1] - weak.tip_deflection[last, 1])) > 2e-3
    m = sw.episode_metrics(weak, 1)
    assert m["settling_time_angle_s"] is not None and m["settling_time_angle_s"] < 5.0


def test_orientation_trim_holds_the_angle_while_the_springs_drift():
    """The correction's trim (`ORIENTATION_TRIM_GAIN`, `ORIENTATION_TRIM_BAND`): the held-out
    drift (every spring weakening 30 % over 20 s) with the 1 kHz PID, 30 deg extension,
    tau 0.5 s. The low-pass alone lagged the drifting mismatch and left 3.3e-3 rad at the end
    (benchmarks/robust-2026-12-15-orientation.md); with the trim the angle over the last
    0.25 s is within 1e-4 rad of the target (measured 2026-12-22: 1.7e-5 rad). The rig's runtime
    uses the same constants."""
    from softwrist_rig import runtime as rig_runtime

    names = ("GAIN", "BAND", "SHARE", "WINDOW")
    ours = [getattr(S, f"ORIENTATION_TRIM_{n}") for n in names]
    assert ours == [getattr(rig_runtime, f"ORIENTATION_TRIM_{n}") for n in names]
    p = sw.WristParams()
    c = sw.controllers.make_controller("pid", p, dt=1e-3)
    ref = step_reference("extension", 30.0, duration=20.0, dt=1e-3)
    res = sw.simulate(p, c, make_scenario(ref, drift=0.3, orientation_tau=0.5))
    assert str(S.status_names(res.status)) == "successful"
    last = slice(-250, None)
    assert np.abs(np.mean(res.reference[last, 1] - res.angles[last, 1])) < 1e-4


def test_orientation_trim_does_not_wind_up_on_a_slowly_converging_loop():
    """The trim integrates mostly the low-pass's own lag, which goes to zero whatever the loop
    does (`ORIENTATION_TRIM_SHARE`, softwrist._simulate's docstring). On the nominal plant the
    correction has nothing to correct, so the rig's LQG (100 Hz, 3 ticks, noise off, 30 deg ulnar) must end
    where it ends without it. With the orientation error alone integrated (the law before
    2026-12-24) it wound up during the slow approach and ended 4.2e-3 rad off after 5 s
    (swinging); now 4.3e-4 rad (the orientation error alone is integrated only from 3 s,
    `ORIENTATION_TRIM_WINDOW`), against 3.6e-5 without the correction."""
    from softwrist.controllers._designs import RIG_LQG_DISC5

    p = sw.WristParams()
    # the rig's disc-5 LQG (the shipped design before 2026-12-24): the slow loop this is about
    c = sw.controllers.LQG(p, dt=S.RIG_DT, **RIG_LQG_DISC5)
    ref = step_reference("ulnar", 30.0, duration=5.0, dt=S.RIG_DT)
    res = sw.simulate(p, c, S.rig_scenario(ref, noise_std=0.0, orientation_tau=0.5))
    last = slice(-25, None)
    assert abs(np.mean(res.reference[last, 0] - res.angles[last, 0])) < 1e-3


def test_orientation_tau_is_validated():
    ref = step_reference("ulnar", 10.0, duration=0.1, dt=1e-3)
    for bad in (-0.1, float("nan"), float("inf"), True, "0.5"):
        with pytest.raises(ValueError, match="orientation_tau must be a finite number of seconds"):
            make_scenario(ref, orientation_tau=bad)
    with pytest.raises(ValueError, match="orientation_tau"):
        stack_scenarios([make_scenario(ref), make_scenario(ref, orientation_tau=0.5)])
