"""softwrist.hil: tendon model, the spec controller, the tanh-PID, and the closed HIL loop with
the real firmware in simavr (skipped, with the reason, where simavr/avr-gcc are missing)."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from softwrist import Trajectory, episode_metrics
from softwrist._export import controller_to_spec
from softwrist._params import WristParams
from softwrist._simulate import make_scenario, simulate, step_reference
from softwrist._trajlog import load_trajectory
from softwrist.controllers import load_neuro_controller
from softwrist.controllers.base import Observation
from softwrist.hil import (
    HILDiverged,
    HILUnavailable,
    SpecController,
    hil_available,
    run_hil,
    tanh_pid_spec,
    tension_from_steps,
)
from softwrist_rig.controller import MLPController, random_spec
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
    spec = tanh_pid_spec()
    kp, ki, kd = (spec.metadata[k] for k in ("kp_A_per_m", "ki_A_per_m_s", "kd_A_s_per_m"))
    x = np.array([1e-4, 2e-5, 1e-3]) / spec.input_scales  # small raw features -> linear region
    np.testing.assert_allclose(spec.forward(x), kp * 1e-4 + ki * 2e-5 + kd * 1e-3, rtol=1e-6)
    ref = step_reference("radial", 30.0, duration=5.0, dt=spec.dt)
    r = simulate(WristParams(), SpecController(spec), make_scenario(ref), substeps=20)
    m = episode_metrics(Trajectory.from_simulation(r), 0)
    # measured 3.65 s on the credible wrist (gravity, pre-roll); 3.4 s on the seed wrist
    assert m["settling_time_s"] < 3.8 and m["overshoot_pct"] < 5.0
    assert m["steady_state_error_rad"] < math.radians(0.1)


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


@pytest.mark.firmware
@pytest.mark.skipif(NO_HIL is not None, reason=f"firmware emulator unavailable: {NO_HIL}")
def test_hil_step_settles(tmp_path):
    """A 30 deg radial step for 5 s through the real firmware settles like the pure simulation.

    Asserted: the plant's tip deflection stays within 5 % of the step (0.73 mm) of its
    reference over the last 1.5 s, the final angle is within 0.5 deg of 30 deg, and the 2 %
    settling time is under 4 s (measured: HIL 2.7 s, pure simulation 3.2 s; the design's
    closed-loop poles (s + 2)(s + 4)^2 give ~3 s). The 5 % band leaves room for the camera's
    pose noise (~0.1 mm) and the stepper's 0.03 N quantisation, both seen by the loop but not
    by the pure simulation; 0.5 deg is twice TRACKING.md's edge-refinement error.
    """
    log = tmp_path / "hil.npz"
    # on the seed wrist (no gravity), where these figures were measured: the HIL path has no
    # pre-roll yet, so on the default credible wrist the hand drops when the run starts
    seed = WristParams.preset("seed")
    try:
        r = run_hil(duration=5.0, angle_deg=30.0, direction="radial", log=str(log), params=seed)
    except HILDiverged as e:
        # real-time HIL on an overloaded host measures the host, not the loop: skip only when
        # many ticks overran, never for one overrun that happens to coincide with a divergence
        if e.overruns > 0.05 * max(e.n_ticks, 1):
            pytest.skip(f"host too loaded for real-time HIL: {e}")
        raise
    rt = r["runtime"]
    if rt["overruns"] > 0.05 * rt["n_ticks"]:
        pytest.skip(
            f"host too loaded for real-time HIL: {rt['overruns']} of {rt['n_ticks']} ticks overran"
        )
    assert rt["stop_reason"] == "duration" and rt["stop_sent"] and rt["dropped_frames"] == 0
    assert rt["n_ticks"] == 250
    assert r["wall_s"] < 45.0
    traj = load_trajectory(log)
    assert traj.header["source"] == "hil"
    t, tip = traj.time, traj.tip_deflection[:, 0]
    ref = traj.extras["reference_deflection"][:, 0]
    late = t >= t[-1] - 1.5
    assert np.max(np.abs(tip[late] - ref[late])) < 0.05 * ref[-1]
    assert abs(r["hil"]["final_angle_deg"] - 30.0) < 0.5
    assert r["hil"]["settling_time_s"] < 4.0 and r["simulation"]["settling_time_s"] < 4.0
    assert abs(r["hil"]["rmse_m"] - r["simulation"]["rmse_m"]) < 0.2 * r["simulation"]["rmse_m"]
    # the firmware really moved: positions in the log follow the targets at the end
    pos, tgt = traj.extras["step_positions"], traj.extras["step_targets"]
    assert np.max(np.abs(pos[-1] - tgt[-1])) <= 5 and np.max(pos[:, 0]) > 100
