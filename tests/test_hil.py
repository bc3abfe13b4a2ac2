"""softwrist.hil: tendon model, the spec controller, the tanh-PID, and the closed HIL loop with
the real firmware in simavr (skipped, with the reason, where simavr/avr-gcc are missing)."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import firmware_too_slow, host_silence_s, skip_if_simavr_slow

from softwrist import Trajectory, episode_metrics
from softwrist._export import controller_to_spec
from softwrist._params import WristParams
from softwrist._plant import currents_for
from softwrist._simulate import make_scenario, simulate, step_reference
from softwrist._trajlog import load_trajectory
from softwrist.controllers import load_neuro_controller
from softwrist.controllers._designs import HIL_PID_DESIGNS
from softwrist.controllers.base import Observation, plane_commands_from_motor
from softwrist.hil import (
    HIL_HOLD_S,
    HIL_RATE_HZ,
    HILDiverged,
    HILUnavailable,
    SpecController,
    hil_available,
    holding_integral,
    run_hil,
    tanh_pid_spec,
    tension_from_steps,
)
from softwrist_rig.controller import ControllerState, MLPController, random_spec
from softwrist_rig.protocol import WATCHDOG_MS
from softwrist_rig.stepper import TendonStepperMap

NO_HIL = hil_available()


def test_tension_from_steps_inverts_the_stepper_map():
    m = TendonStepperMap(direction=(1, -1, 1, -1), zero_steps=(10, -20, 0, 5))
    rng = np.random.default_rng(0)
    half_step = 0.5 * m.tendon_stiffness / m.steps_per_mm  # N per half step
    for _ in range(50):
        t = rng.uniform(0, m.max_tension, 4)
        back = tension_from_steps(m, m.steps_from_tension(t))
        assert np.max(np.abs(back - t)) <= half_step + 1e-12
    np.testing.assert_array_equal(tension_from_steps(m, m.zero_steps), np.zeros(4))  # slack
    assert np.all(tension_from_steps(m, [10**6, -(10**6), 10**6, -(10**6)]) == m.max_tension)
    with pytest.raises(ValueError, match="shape"):
        tension_from_steps(m, [0, 0, 0])


@pytest.mark.parametrize("spec_fn", [lambda: random_spec(3, seed=2), lambda: random_spec(1, seed=5),
                                     lambda: controller_to_spec(load_neuro_controller())])  # fmt: skip
def test_spec_controller_matches_numpy_runtime(spec_fn):
    spec = spec_fn()
    c = SpecController(spec)
    rng = np.random.default_rng(1)
    errors = 0.02 * rng.normal(size=(200, 2))
    errors[50:120] = 0.3  # clamps the integral

    def body(s, e):
        z = jnp.zeros(2)
        u, s = c.step(
            s,
            Observation(
                reference=e, reference_rate=z, reference_accel=z, reference_angle=z, measurement=z
            ),
        )
        return s, u

    u_j = np.asarray(jax.lax.scan(body, c.init(), jnp.asarray(errors))[1])
    ctrl, s = MLPController(spec), MLPController(spec).init()
    u_n = []
    for e in errors:
        u, s = ctrl.step(s, e)
        u_n.append(u)
    np.testing.assert_allclose(np.array(u_n), u_j, rtol=0, atol=1e-12)


def test_tanh_pid_is_the_pid_near_zero_and_settles_in_pure_simulation():
    """The default spec is the loop-shaped HIL design at 100 Hz; from the held start (bumpless
    integral, 1 s pre-roll) it settles the 30 deg radial step in the pure simulation (measured
    4.37 s, 0.14 mm; the closed loop's slowest poles are near -1 rad/s)."""
    spec = tanh_pid_spec()
    assert spec.dt == 1.0 / HIL_RATE_HZ == 0.01
    kp, ki, kd = (spec.metadata[k] for k in ("kp_A_per_m", "ki_A_per_m_s", "kd_A_s_per_m"))
    assert (kp, ki, kd) == tuple(HIL_PID_DESIGNS[0.01][k] for k in ("kp", "ki", "kd"))
    x = np.array([1e-4, 2e-5, 1e-3]) / spec.input_scales  # small raw features -> linear region
    np.testing.assert_allclose(spec.forward(x), kp * 1e-4 + ki * 2e-5 + kd * 1e-3, rtol=1e-6)
    p = WristParams()
    held = np.asarray(plane_commands_from_motor(currents_for(p, jnp.zeros(2))))
    ref = step_reference("radial", 30.0, duration=6.0, dt=spec.dt)
    ctrl = SpecController(spec, holding_integral(spec, held))
    r = simulate(p, ctrl, make_scenario(ref, hold=HIL_HOLD_S), substeps=10)
    m = episode_metrics(Trajectory.from_simulation(r), 0)
    assert m["settling_time_s"] < 4.8 and m["overshoot_pct"] < 5.0
    assert m["steady_state_error_m"] < 0.3e-3
    # the bumpless start holds the gravity-loaded plane from the first tick
    assert np.max(np.abs(np.degrees(np.asarray(r.angles)[:5, 1]))) < 0.5


def test_emulated_wrist_step_is_the_plant_advance():
    """`EmulatedWrist.step`, the real-time path (one compiled program, flat vectors in and out),
    gives the states and outputs of the plant's own advance (`_advance`, filter_jit over the
    module) over irregular ticks, from the held start, with a disturbance on the hand."""
    from softwrist.hil import EmulatedWrist
    from softwrist.hil._bridge import _advance

    wrench = np.zeros((200, 4))
    wrench[40:90, 1] = 1.5  # N along z on the hand
    wrist = EmulatedWrist(WristParams(), wrench=wrench)
    t0 = np.array([5.0, 4.0, 3.0, 2.0])
    state = wrist.init(t0)
    ref, t_prev = state.plant, t0
    rng = np.random.default_rng(0)
    uptime = 7
    for k in range(12):
        tension = t0 + rng.normal(0.0, 1.0, 4)
        n = int(rng.integers(0, 15)) if k else 0
        uptime += n
        state, out = wrist.step(state, tension, uptime)
        if k:
            ref, want = _advance(wrist, ref, jnp.asarray(t_prev), jnp.asarray(tension),
                                 jnp.asarray(n, jnp.int32))  # fmt: skip
        else:  # the first status only sets the clock
            want = wrist.plant.observe(ref)
        t_prev = tension
        for a, b in ((state.plant.q, ref.q), (state.plant.v, ref.v), (out.angles, want.angles),
                     (out.tip_position, want.tip_position), (out.tension, want.tension)):  # fmt: skip
            np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-12, atol=1e-15)
        assert state.uptime_ms == uptime
    assert state.time == pytest.approx(float(ref.time), abs=1e-12) and state.time > 0.05


@pytest.mark.slow  # a benchmark's smoke test (4.5 s); `softwrist bench hil_emulation` runs it
def test_hil_emulation_benchmark_runs():
    """`softwrist bench hil_emulation` at a small size: both paths run over the same ticks and
    the parts add up to the tick (the figures themselves are benchmarks/README.md's)."""
    from softwrist.hil import bench_hil_emulation

    r = bench_hil_emulation(ticks=12)
    assert {"cold_s", "warm_s", "baseline_s", "ratio", "p99_s", "parts"} <= set(r)
    assert r["cold_s"] > r["warm_s"] > 0 and r["baseline_s"] > 0
    assert r["ratio"] == pytest.approx(r["baseline_s"] / r["warm_s"])
    parts = r["parts"]
    assert set(parts) == {"plant", "render"}
    assert all(v["ours_s"] > 0 and v["baseline_s"] > 0 for v in parts.values())


def test_the_200_hz_hil_design_has_the_margins_it_states():
    """`tanh_pid_spec(dt=0.005)` is the 200 Hz HIL design (4 ticks of delay,
    `HIL_DESIGN_DELAY_TICKS`), and its loop on the full model has the figures its docstring
    states (Ms 1.98, GM 12.7 dB, PM 43.0 deg, delay margin 6.9 ms, slowest poles -1.24 +-
    10.8j rad/s), recomputed here with the refined margins of `softwrist._lti`."""
    from softwrist._lti import discretise, loop_margins, pid_controller, plane_model
    from softwrist.controllers._designs import HIL_DESIGN_DELAY_TICKS

    spec = tanh_pid_spec(dt=0.005)
    g = HIL_PID_DESIGNS[0.005]
    assert spec.metadata["kp_A_per_m"] == g["kp"] and "4 ticks" in spec.metadata["design"]
    assert HIL_DESIGN_DELAY_TICKS[0.005] == 4
    p = WristParams()
    m = loop_margins(
        pid_controller(g["kp"], g["ki"], g["kd"], g["tau_d"], 0.005),
        discretise(plane_model(p, output="deflection"), 0.005, 4),
    )
    assert m.stable
    np.testing.assert_allclose(
        [m.ms, m.gain_margin_db, m.phase_margin_deg, m.delay_margin],
        [1.98, 12.7, 43.0, 6.9e-3],
        rtol=0.01,
    )
    slowest = m.poles_s[np.argmax(m.poles_s.real)]
    np.testing.assert_allclose([slowest.real, abs(slowest.imag)], [-1.24, 10.8], rtol=0.01)


def test_tanh_pid_never_makes_a_destabilising_design():
    # on the credible wrist first-mode pole placement below the first mode gives kp < 0
    with pytest.raises(ValueError, match=r"pole placement.*kp = -9\.6.*kp > 0"):
        tanh_pid_spec(bandwidth=4.0)
    with pytest.raises(ValueError, match=r"kp = -1 A/m"):
        tanh_pid_spec(gains={"kp": -1.0, "ki": 5.0, "kd": 0.1, "tau_d": 0.05})
    with pytest.raises(ValueError, match=r"kp = 0 A/m"):
        tanh_pid_spec(gains={"kp": 0.0, "ki": 5.0, "kd": 0.1, "tau_d": 0.05})
    with pytest.raises(ValueError, match="no loop-shaped HIL design for dt = 0.02 s"):
        tanh_pid_spec(dt=0.02)
    with pytest.raises(ValueError, match="missing tau_d"):
        tanh_pid_spec(gains={"kp": 1.0, "ki": 5.0, "kd": 0.1})
    # (the 50 Hz default of before was one on the seed wrist too: kp = -6.8 A/m)
    # pole placement above the first mode (9.7 rad/s) gives kp > 0 and is still available
    pp = tanh_pid_spec(dt=0.02, bandwidth=8.0, integral_pole=4.0, tau_d=0.05)
    assert pp.metadata["kp_A_per_m"] > 0 and pp.metadata["design"].startswith("pole placement")


def test_holding_integral_commands_the_holding_current():
    spec = tanh_pid_spec()
    ctrl = MLPController(spec)
    target = np.array([0.0, 0.4554])
    i0 = holding_integral(spec, target)
    u, _ = ctrl.step(ControllerState(np.zeros(2), i0, np.zeros(2), False), np.zeros(2))
    np.testing.assert_allclose(u, target, atol=1e-9)
    # an error-only network has no integral to preload
    assert np.all(holding_integral(random_spec(1, seed=0), target) == 0)
    # out of reach: the nearest the clamped integral gets
    assert np.all(np.abs(holding_integral(spec, np.array([5.0, -5.0]))) == spec.integral_limit)


def test_missing_tools_give_a_clear_error(monkeypatch):
    import softwrist_rig.emulator as emu

    monkeypatch.setattr(emu, "missing_tools", lambda: ["avr-gcc (Debian package gcc-avr)"])
    with pytest.raises(
        HILUnavailable, match=r"avr-gcc \(Debian package gcc-avr\).*install-system-deps"
    ):
        run_hil(duration=1.0)


def test_wrong_rate_is_refused():
    if NO_HIL:
        pytest.skip(NO_HIL)
    with pytest.raises(ValueError, match="made for dt = 0.01 s but the HIL runs at 50"):
        run_hil(spec=tanh_pid_spec(dt=0.01), rate_hz=50.0)


def _run_or_skip_when_overloaded(attempts: int = 2, **kwargs) -> dict:
    """`run_hil`, skipped (not failed) when the host could not keep real time: real-time HIL on
    an overloaded host measures the host, not the loop (simavr needs a free core).

    - Skipped when more than 5 % of the ticks overran, never for one overrun that happens to
      coincide with a divergence.
    - Skipped before the run when simavr alone runs under 90 % of real time on this host
      (`skip_if_simavr_slow`), and a finished run when the firmware kept under 90 % of real
      time in it (`firmware_too_slow`): the plant then follows a slower clock than the loop's.
    - A run the firmware's watchdog ended is run again (up to `attempts` runs in all) only when
      the host really went silent for 80 % of the watchdog's horizon (a stall of the test
      machine: the firmware was right to halt); a trip without such a stall fails, since
      then the firmware or the link is at fault. If every run stalled, the test is skipped.
    """
    skip_if_simavr_slow()
    stalls = []
    for _ in range(attempts):
        try:
            r = run_hil(**kwargs)
        except HILDiverged as e:
            if e.overruns > 0.05 * max(e.n_ticks, 1):
                pytest.skip(f"host too loaded for real-time HIL: {e}")
            raise
        rt = r["runtime"]
        if rt["overruns"] > 0.05 * rt["n_ticks"]:
            pytest.skip(
                f"host too loaded for real-time HIL: {rt['overruns']} of {rt['n_ticks']} ticks "
                "overran"
            )
        if rt["stop_reason"] != "watchdog_tripped":
            if (why := firmware_too_slow(rt)) is not None:
                pytest.skip(why)
            return r
        silent = host_silence_s(rt)
        assert silent >= 0.8e-3 * WATCHDOG_MS, (
            f"the watchdog tripped although the host never went {0.8 * WATCHDOG_MS:g} ms "
            f"without a frame (longest {1e3 * silent:.1f} ms): {rt}"
        )
        stalls.append(f"tick {rt['n_ticks']}: {1e3 * silent:.0f} ms without a frame")
    pytest.skip(f"the host stalled past the firmware watchdog in every run: {stalls}")


@pytest.mark.firmware
@pytest.mark.skipif(NO_HIL is not None, reason=f"firmware emulator unavailable: {NO_HIL}")
def test_hil_step_settles(tmp_path):
    """The default run (credible wrist, 100 Hz tanh-PID, 1 Mbaud, 1 s held pre-roll): a 30 deg
    radial step for 6 s through the real firmware settles like the pure simulation.

    Measured on the 2-core CPU (runs with at most one overrun): HIL settling 4.29-4.65 s,
    steady-state error 0.16-0.17 mm (0.22 deg); pure simulation 4.37 s, 0.14 mm (0.20 deg); the
    wrist held within 0.2 deg of straight through the pre-roll. Asserted, with room for real-time jitter, the camera's pose noise (~0.1 mm) and
    the stepper's 0.03 N quantisation (seen by the loop but not by the pure simulation):
    settling under 5.5 s in both, steady-state error under 0.45 mm (the 2 % band of the
    22.5 mm step) and 1 deg, the final angle within 1 deg of 30 deg, RMSEs within 20 %.
    """
    log = tmp_path / "hil.npz"
    r = _run_or_skip_when_overloaded(log=str(log))
    rt, h, sim = r["runtime"], r["hil"], r["simulation"]
    assert r["rate_hz"] == 100.0 and r["hold_s"] == HIL_HOLD_S and r["duration_s"] == 6.0
    assert rt["stop_reason"] == "duration" and rt["stop_sent"] and rt["dropped_frames"] == 0
    # the step's first tick is the first with the host's clock at hold (1 s at 100 Hz): tick 100,
    # earlier only where the pre-roll overran (an overrun skips the missed periods; the skip
    # rule above allows 35 overruns: seen once, 11 ticks earlier)
    k0 = rt["n_ticks"] - rt["scored_ticks"]
    assert rt["n_ticks"] == 700 and k0 <= 100, rt
    assert k0 >= 99 or rt["overruns"] > 0, rt
    assert r["wall_s"] < 60.0
    # the held start: the wrist did not drop at the start nor before the step
    assert r["held_start"]["worst_bend_in_pre_roll_deg"] < 1.0
    assert r["held_start"]["plane_current_A"][1] > 0.4  # gravity, taken up by the extensors
    for m in (h, sim):
        assert m["status"] == "successful"
        assert m["settling_time_s"] is not None and m["settling_time_s"] < 5.5, m
        assert m["steady_state_error_m"] < 0.45e-3 and m["steady_state_error_rad"] < math.radians(1)
    assert abs(h["final_angle_deg"] - 30.0) < 1.0
    assert abs(h["rmse_m"] - sim["rmse_m"]) < 0.2 * sim["rmse_m"]
    traj = load_trajectory(log)
    assert traj.header["source"] == "hil"
    meta = traj.header["metadata"]
    assert meta["plant_start"] == "static" and meta["hold_s"] == HIL_HOLD_S
    # the log holds the pre-roll: straight reference before the step, then the step. By tick:
    # the log's time is the plant's (simavr's clock), which falls behind the host's when simavr
    # is short of a core (CI: the step at 0.94 s of plant time), while the host schedules the step
    ref = traj.extras["reference_deflection"][:, 0]
    assert np.all(traj.reference[:k0] == 0) and np.all(traj.reference[k0:, 0] > 0.5), rt
    assert ref[-1] > 0.02
    # the firmware really moved: it held the wrist from the first tick and followed the targets
    pos, tgt = traj.extras["step_positions"], traj.extras["step_targets"]
    np.testing.assert_array_equal(pos[0], r["held_start"]["step_targets"])
    assert np.max(np.abs(pos[-1] - tgt[-1])) <= 5 and np.max(pos[:, 0]) > 400


@pytest.mark.firmware
@pytest.mark.skipif(NO_HIL is not None, reason=f"firmware emulator unavailable: {NO_HIL}")
def test_hil_at_200_hz_settles_the_step():
    """`rig sim --rate 200`: the 200 Hz HIL design (4 ticks of delay) through the pipelined loop
    and the real firmware at 1 Mbaud settles the 30 deg radial step. Measured 2026-12-20 on the
    2-core CPU (CLI runs, 1 s pre-roll): settling 2.44-2.91 s, overshoot 0.2-2.1 %, tick cost
    p50 2.8-4.6 ms and p99 5.0-6.6 ms of the 5 ms period, 0-19 overruns of 1000-1400 ticks.
    Asserted (a 3.5 s run): settling within 3.2 s of the step, overshoot under 5 %, final angle
    within 1 deg; a run where more than 5 % of the ticks overran is skipped (the host, not the
    loop, was measured)."""
    r = _run_or_skip_when_overloaded(rate_hz=200.0, duration=3.5, hold=0.5, compare=False)
    rt, h = r["runtime"], r["hil"]
    assert r["rate_hz"] == 200.0 and rt["stop_reason"] == "duration" and rt["n_ticks"] == 800
    assert "4 ticks" in r["controller_metadata"]["design"]
    assert h["status"] == "successful" and h["settling_time_s"] is not None
    assert h["settling_time_s"] < 3.2 and h["overshoot_pct"] < 5.0, h
    assert abs(h["final_angle_deg"] - 30.0) < 1.0


@pytest.mark.slow  # 9-13 s; the rig side of the correction is replayed in the rig's own tests
@pytest.mark.firmware
@pytest.mark.skipif(NO_HIL is not None, reason=f"firmware emulator unavailable: {NO_HIL}")
def test_hil_with_the_orientation_correction_keeps_real_time(tmp_path):
    """`run_hil(orientation_tau=...)`: the runtime corrects its measurement by the marker's
    orientation with the Jacobian of the HIL's reference map from a table made before the clock
    runs. Computed during the loop, it stalled the first tick past the watchdog (found
    2026-12-15). A short run (0.5 s pre-roll, 1 s of the step, no pure simulation) runs to its
    end with the correction logged; on the nominal plant the correction stays at the camera's
    noise level (measured ~6e-5 m at most)."""
    log = tmp_path / "hil.npz"
    r = _run_or_skip_when_overloaded(log=str(log), duration=1.0, hold=0.5, compare=False,
                                     orientation_tau=0.5)  # fmt: skip
    rt = r["runtime"]
    assert rt["stop_reason"] == "duration", rt
    traj = load_trajectory(log)
    assert traj.header["metadata"]["runtime"]["orientation_tau_s"] == 0.5
    corr = traj.extras["orientation_correction"]
    assert corr.shape == (rt["n_ticks"], 2) and np.all(np.isfinite(corr))
    assert np.max(np.abs(corr)) < 1e-3 and np.any(corr != 0)


@pytest.mark.slow
@pytest.mark.firmware
@pytest.mark.skipif(NO_HIL is not None, reason=f"firmware emulator unavailable: {NO_HIL}")
def test_identify_hidden_scale_from_a_hil_excitation_run(tmp_path, capsys):
    """calibrate -> excite -> run -> identify on the HIL: an excitation plan made for the
    100 Hz loop (`softwrist excite --dt 0.01`) runs open loop through the firmware in simavr
    on a wrist with its springs at 0.9, and `softwrist identify` of its log recovers the
    factor within 3 % (issue 10's HIL target). Overruns do not spoil it: the log holds the
    plant's own clock and the tensions the firmware's positions gave. Measured 2026-12-15
    (8.5 s plan, 361 of 900 ticks overran on a loaded host): 0.8999-0.9000 (95 %). The same
    run read as a hardware log (`rig_log_data`: the camera's tip, the firmware's positions and
    clock, no plant truth) gives the same fit: 0.90024 both ways on 2026-12-24 (6.2 s plan)."""
    import json

    from softwrist.cli import main
    from softwrist.identify import identify, rig_log_data
    from softwrist_rig.plan import load_plan

    plan_file, log = tmp_path / "plan.npz", tmp_path / "hil.npz"
    assert main(["excite", "--out", str(plan_file), "--dt", "0.01", "--chirp-s", "1.0",
                 "--f-high", "15", "--hold", "0.4"]) == 0  # fmt: skip
    base = WristParams()
    truth = 0.9
    hidden = base.replace(spring_stiffness=base.spring_stiffness * truth)
    report = run_hil(plan=load_plan(plan_file, dt=0.01), params=hidden, log=str(log), hold=0.5)
    rt = report["runtime"]
    if rt["stop_reason"] == "watchdog_tripped" and host_silence_s(rt) >= 0.8e-3 * WATCHDOG_MS:
        pytest.skip(f"the host stalled past the firmware watchdog: {rt}")
    assert rt["stop_reason"] == "duration", rt
    assert report["hil"] is None and report["plan"]["duration_s"] == pytest.approx(6.2)
    assert np.all(load_trajectory(log).reference == 0.0)  # no target: nothing to log as one
    capsys.readouterr()
    assert main(["identify", str(log), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert abs(out["stiffness_scale"] / truth - 1) < 0.03, out
    # the same run read as the hardware would log it: the camera's tip as the core column,
    # the firmware's step positions and clock, no plant truth (`rig_log_data`)
    hil = load_trajectory(log)
    as_rig = Trajectory(
        time=hil.time, reference=hil.reference, angles=hil.extras["measured_angles"],
        tip_deflection=hil.extras["measured_tip_deflection"], currents=hil.currents,
        tensions=np.zeros_like(hil.tensions),
        header={"source": "rig", "metadata": {"runtime": hil.header["metadata"]["runtime"]}},
        extras={k: hil.extras[k] for k in ("step_positions", "firmware_uptime_ms")},
    )  # fmt: skip
    ident = identify([rig_log_data(as_rig, "as rig")])
    assert abs(ident.factors["stiffness_scale"] / truth - 1) < 0.03, ident.factors
