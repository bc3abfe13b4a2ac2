"""`softwrist identify` of a `rig run` log: the position-driven rig identified through its step
positions and the firmware's clock (`softwrist.identify.rig_log_data`), not through the
currents its controller asked for.

The log is made without hardware, as the hardware would make it: an excitation plan's
currents become step targets through the tendon map, the firmware reaches each target by the
next reply, and the wrist between replies is the HIL's plant (`softwrist.hil.EmulatedWrist`,
the tension ramped between replies on the firmware's millisecond clock); the camera sees its
tip with white noise and loses the marker now and then. The firmware's clock starts just
before its 32-bit wrap and its replies come 8-12 ms apart."""

import json

import numpy as np
import pytest

import softwrist as sw
from softwrist.identify import excitation_plan, identify, read_logs, rig_log_data
from softwrist_rig.controller import plane_to_motor
from softwrist_rig.stepper import TendonStepperMap

HIDDEN = 0.9
NOISE = 2e-4  # m, the rig loop's marker noise (softwrist.RIG_NOISE_STD)


def _rig_arrays(params, stepper, seed=0):
    from softwrist.hil import EmulatedWrist

    plan = excitation_plan(params=params, dt=0.01, chirp_s=1.0, f_high=15.0, hold=0.4)
    n = len(plan["time"])
    rng = np.random.default_rng(seed)
    targets = np.array(
        [stepper.current_to_steps(plane_to_motor(u))[0] for u in plan["plane_current"]]
    )
    # each reply holds the positions of the targets sent a tick before (the first: where the
    # steppers stood, the plan's first targets), on a clock about to wrap
    positions = np.concatenate([targets[:1], targets[:-1]])
    clock = 2**32 - 300 + np.concatenate([[0], np.cumsum(rng.integers(8, 13, n - 1))])
    uptime = clock % 2**32  # what the firmware reports; the emulated wrist runs on `clock`
    wrist = EmulatedWrist(params)
    state = wrist.init(stepper.tension_from_steps(positions[0]))
    tips, angles = [], []
    for k in range(n):
        state, out = wrist.step(state, stepper.tension_from_steps(positions[k]), int(clock[k]))
        tips.append(np.asarray(out.tip_deflection))
        angles.append(np.asarray(out.angles))
    tip = np.array(tips) + NOISE * rng.standard_normal((n, 2))
    tip[rng.random(n) < 0.05] = np.nan  # the marker lost on ~5 % of the frames
    motor = np.array([plane_to_motor(u) for u in plan["plane_current"]])
    return {
        "time": 0.01 * np.arange(n),
        "reference": np.zeros((n, 2)),
        "angles": np.array(angles),
        "tip_deflection": tip,
        "currents": motor,
        # the tensions the controller asked for: not what the tendons carried
        "tensions": np.array([stepper.tension(i) for i in motor]),
        "targets": targets,
        "positions": positions,
        "uptime_ms": uptime.astype(np.int64),
    }


@pytest.fixture(scope="module")
def rig_log(tmp_path_factory):
    base = sw.WristParams()
    hidden = base.replace(spring_stiffness=base.spring_stiffness * HIDDEN)
    stepper = TendonStepperMap()
    arrays = _rig_arrays(hidden, stepper)
    header = {"dt": 0.01, "stepper": stepper.to_dict()}
    path = tmp_path_factory.mktemp("rig") / "run.npz"
    traj = sw.Trajectory.from_rig_run(arrays, header, source="rig", metadata={"command": "test"})
    sw.save_trajectory(path, traj, allow_nonfinite=True)
    return path, arrays


def test_the_log_keeps_the_firmware_replies(rig_log):
    path, arrays = rig_log
    traj = sw.load_trajectory(path)
    np.testing.assert_array_equal(traj.extras["step_positions"], arrays["positions"])
    np.testing.assert_array_equal(traj.extras["firmware_uptime_ms"], arrays["uptime_ms"])
    assert traj.header["units"]["step_positions"] == "steps"
    data = rig_log_data(traj, "run")
    # the 1 ms grid of the unwrapped clock, the tension of the positions at each reply
    ms = np.concatenate([[0], np.cumsum(np.diff(arrays["uptime_ms"]) % 2**32)])
    assert data.currents.shape == (ms[-1], 4) and data.dt == 1e-3 and data.actuation == "tension"
    stepper = TendonStepperMap()
    np.testing.assert_allclose(
        data.currents[ms[1:] - 1], stepper.tension_from_steps(arrays["positions"][1:])
    )
    np.testing.assert_allclose(data.start, stepper.tension_from_steps(arrays["positions"][0]))
    seen = np.all(np.isfinite(arrays["tip_deflection"]), axis=1)
    assert data.mask.sum() == np.sum(seen[1:]) and np.sum(~seen) > 0


def test_identify_recovers_the_hidden_scale_from_a_rig_log(rig_log, capsys):
    path, _ = rig_log
    ident = identify(read_logs([str(path)]))
    s = ident.factors["stiffness_scale"]
    lo, hi = ident.ci95["stiffness_scale"]
    assert abs(s / HIDDEN - 1) < 0.01 and lo <= HIDDEN <= hi, (s, lo, hi)
    assert abs(ident.noise_std_m / NOISE - 1) < 0.15  # the residual is the camera's noise
    # the command reads it the same way
    from softwrist.cli import main

    assert main(["identify", str(path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["stiffness_scale"] == pytest.approx(s, rel=1e-6)


def test_rig_logs_without_what_identification_needs_are_refused(rig_log):
    path, arrays = rig_log
    traj = sw.load_trajectory(path)

    def variant(**changes):
        extras = {k: v for k, v in traj.extras.items() if k not in changes.get("drop", ())}
        extras.update(changes.get("extras", {}))
        header = changes.get("header", traj.header)
        return sw.Trajectory(
            time=traj.time, reference=traj.reference, angles=traj.angles,
            tip_deflection=traj.tip_deflection, currents=traj.currents,
            tensions=traj.tensions, header=header, extras=extras,
        )  # fmt: skip

    meta = traj.header["metadata"]
    no_stepper = {**traj.header, "metadata": {**meta, "runtime": {"dt": 0.01}}}
    bad_stepper = {
        **traj.header,
        "metadata": {**meta, "runtime": {"stepper": {**meta["runtime"]["stepper"], "gear": 3}}},
    }
    back = arrays["uptime_ms"].copy()
    back[100:] -= 500
    cases = [
        (variant(drop=("step_positions",)), r"^run: step_positions: missing \(a rig log"),
        (variant(drop=("firmware_uptime_ms",)), r"^run: firmware_uptime_ms: missing"),
        (variant(header=no_stepper), r"^run: metadata: runtime.stepper missing"),
        (variant(header=bad_stepper), r"unknown tendon_stepper field\(s\) gear"),
        (variant(extras={"firmware_uptime_ms": back}), r"firmware_uptime_ms: must start at 0 and never decrease"),
        (variant(extras={"step_positions": arrays["positions"][:, :3]}), r"step_positions: shape"),
        (variant(extras={"step_positions": np.zeros_like(arrays["positions"])}), r"every tendon slack"),
    ]  # fmt: skip
    for log, match in cases:
        with pytest.raises(ValueError, match=match):
            rig_log_data(log, "run")
