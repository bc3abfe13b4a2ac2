"""`softwrist identify` / `excite`: recovery of a hidden stiffness from noisy synthetic logs,
interval coverage, identifiability warnings, refusal of bad logs, the parameter file, the
commands. The fast tests share one compiled fit (1 s closed-loop PID logs, global scale)."""

import argparse
import json
import math

import numpy as np
import pytest
from helpers import COMPARE_DURATION, first_ticks

import softwrist as sw
from softwrist.identify import (
    _command,
    excitation_plan,
    identifiability,
    identify,
    load_params_json,
    load_plan,
    log_data,
    measured_log,
    profile_interval,
    read_logs,
    save_measured_log,
    save_params_json,
    save_plan,
    simulate_plan,
)
from softwrist.sweep._controllers import make_controller

NOISE = 5e-4  # m, the target's marker noise
HIDDEN = 0.85


# the identification's forward model starts each log at rest with slack tendons; a closed-loop
# log under gravity starts held (after the pre-roll), which it does not model yet, so these
# checks run on the credible wrist without gravity
P0 = sw.WristParams.preset("credible", forearm="none")


@pytest.fixture(scope="module")
def episode():
    # the 1 s 30 deg ulnar step on springs at HIDDEN, as the identify stage of `softwrist
    # reproduce --quick` makes its log: the first second of member 0 of the comparison's 3 s
    # batch (one compiled loop and one compiled fit for both; the loop is causal)
    params = P0
    batch = sw.comparison_scenarios(
        "ulnar", 30.0, stiffness_scale=HIDDEN, duration=COMPARE_DURATION
    )
    res = sw.simulate_many(params, make_controller("pid", params), batch).member(0)
    assert sw.status_names(res.status) == "successful"
    return first_ticks(res, 1000)


def _fit(episode, seed, noise=NOISE):
    return identify([log_data(measured_log(episode, noise, seed))], base=P0)


def test_recovers_hidden_scale(episode):
    ident = _fit(episode, 0)
    s = ident.factors["stiffness_scale"]
    assert abs(s / HIDDEN - 1) < 0.01
    lo, hi = ident.ci95["stiffness_scale"]
    assert lo < s < hi and hi / lo - 1 < 0.02
    assert ident.converged and ident.identifiable["stiffness_scale"]
    assert abs(ident.noise_std_m / NOISE - 1) < 0.1  # the residual is the noise


def test_coverage_small_seed_set(episode):
    covered = []
    for seed in range(1, 11):
        lo, hi = _fit(episode, seed).ci95["stiffness_scale"]
        covered.append(lo <= HIDDEN <= hi)
    assert sum(covered) >= 7  # P(<= 6 of 10 | p = 0.95) ~ 1e-4


def test_warns_when_the_log_cannot_separate(episode, tmp_path, capsys):
    # marker noise 50 mm: the 1 s response (~15 mm) is buried, nothing is identifiable
    ident = _fit(episode, 0, noise=5e-2)
    report = identifiability([log_data(measured_log(episode, 5e-2, 0))], ident)
    assert not any(report["identifiable"].values())
    assert report["warnings"] and "not identifiable" in report["warnings"][0]
    assert report["weak_directions"]
    # the command still prints valid JSON (unbounded intervals as null) and writes the file
    save_measured_log(tmp_path / "noisy.npz", episode, 5e-2, seed=0)
    parser = argparse.ArgumentParser()
    _command.add_arguments(parser)
    args = parser.parse_args(
        [str(tmp_path / "noisy.npz"), "--json", "--out", str(tmp_path / "p.json")]
    )
    assert _command.run(args) == 0
    s = json.loads(capsys.readouterr().out)
    assert not any(s["identifiable"].values()) and s["report"]["warnings"]
    load_params_json(tmp_path / "p.json")


# ------------------------------------------------------------------------------ bad logs
def _traj(n=500, dt=1e-3, **override):
    t = dt * np.arange(n)
    cur = np.zeros((n, 4))
    cur[:, 2:] = 0.2
    fields = dict(time=t, reference=np.zeros((n, 2)), angles=np.zeros((n, 2)), tip_deflection=np.zeros((n, 2)),
                  currents=cur, tensions=np.zeros((n, 4)), header={"source": "simulation"})  # fmt: skip
    fields.update(override)
    return sw.Trajectory(**fields)


def test_bad_logs_are_refused(tmp_path):
    good = tmp_path / "good.npz"
    sw.save_trajectory(good, _traj())
    raw = good.read_bytes()
    (tmp_path / "trunc.npz").write_bytes(raw[: len(raw) // 2])
    (tmp_path / "junk.npz").write_bytes(b"not a zip at all")
    np.savez(tmp_path / "nocur.npz", time=np.arange(3.0))
    sw.save_trajectory(tmp_path / "slow.npz", _traj(dt=1e-2))
    for name, match in (("trunc", "not a readable|corrupt"), ("junk", "not a readable|refused"),
                        ("nocur", "header|missing")):  # fmt: skip
        with pytest.raises(ValueError, match=match):
            read_logs([str(tmp_path / f"{name}.npz")])
    with pytest.raises(ValueError, match=r"slow.npz: time: rate 100 Hz differs"):
        read_logs([str(good), str(tmp_path / "slow.npz")])
    with pytest.raises(ValueError, match=r"time: 50 samples"):
        log_data(_traj(n=50))
    t = 1e-3 * np.arange(500)
    t[300:] += 0.01
    with pytest.raises(ValueError, match=r"time: not uniformly sampled"):
        log_data(_traj(time=t))
    with pytest.raises(ValueError, match=r"time: starts at"):
        log_data(_traj(time=1e-3 * np.arange(500) + 0.5))
    cur = np.full((500, 4), np.nan)
    with pytest.raises(ValueError, match=r"currents: NaN"):
        log_data(_traj(currents=cur))
    with pytest.raises(ValueError, match=r"currents: all zero"):
        log_data(_traj(currents=np.zeros((500, 4))))
    with pytest.raises(ValueError, match=r"^LOG: "):
        read_logs([])


# ------------------------------------------------------------------ files and commands
def test_params_json_round_trip_and_errors(tmp_path):
    p = sw.WristParams().replace(spring_stiffness=np.arange(1.0, 6.0), hand_mass=0.4)
    save_params_json(tmp_path / "p.json", p, metadata={"why": "test"})
    q = load_params_json(tmp_path / "p.json")
    np.testing.assert_array_equal(np.asarray(q.spring_stiffness), np.arange(1.0, 6.0))
    assert float(q.hand_mass) == 0.4
    doc = {"format": "softwrist-params", "version": 1, "params": {"spring_stifness": 1.0}}
    (tmp_path / "bad.json").write_text(json.dumps(doc))
    with pytest.raises(ValueError, match=r"params\.spring_stifness: not a WristParams field"):
        load_params_json(tmp_path / "bad.json")
    doc["params"] = {"hand_mass": -1.0}
    (tmp_path / "neg.json").write_text(json.dumps(doc))
    with pytest.raises(ValueError, match=r"hand_mass"):
        load_params_json(tmp_path / "neg.json")


def test_noise_writer_and_identify_command(tmp_path, episode, capsys):
    log = tmp_path / "run.npz"
    save_measured_log(log, episode, NOISE, seed=3, metadata={"stiffness_scale": HIDDEN})
    traj = sw.load_trajectory(log)
    noise = traj.tip_deflection - np.asarray(episode.tip_deflection)
    assert abs(noise.std() / NOISE - 1) < 0.1
    np.testing.assert_array_equal(traj.currents, np.asarray(episode.currents))
    with pytest.raises(ValueError, match=r"^--noise-std: "):
        save_measured_log(log, episode, -1.0)
    parser = argparse.ArgumentParser()
    _command.add_arguments(parser)
    out = tmp_path / "identified.json"
    base = tmp_path / "base.json"
    sw.save_params_json(base, P0)
    args = [str(log), "--json", "--out", str(out), "--params", str(base)]
    assert _command.run(parser.parse_args(args)) == 0
    s = json.loads(capsys.readouterr().out)
    for key in (
        "stiffness_scale",
        "stiffness",
        "ci95",
        "identifiable",
        "iterations",
        "seconds",
        "residual_rms_m",
    ):
        assert key in s
    assert len(s["stiffness"]) == 5 and abs(s["stiffness_scale"] / HIDDEN - 1) < 0.01
    k = np.asarray(load_params_json(out).spring_stiffness)
    np.testing.assert_allclose(k, s["stiffness"], rtol=1e-12)
    with pytest.raises(ValueError, match=r"^--max-steps: "):
        _command.run(parser.parse_args([str(log), "--max-steps", "0"]))


def test_excitation_plan_file(tmp_path):
    plan = excitation_plan(chirp_s=0.5, hold=0.1)
    assert {s["name"] for s in plan["header"]["segments"]} >= {
        "chirp_plane_0",
        "chirp_plane_1",
        "step_flexion",
    }
    assert np.all(plan["currents"] >= 0) and plan["currents"].shape == (len(plan["time"]), 4)
    save_plan(tmp_path / "plan.npz", plan)
    back = load_plan(tmp_path / "plan.npz")
    np.testing.assert_array_equal(back["currents"], plan["currents"])
    (tmp_path / "bad.npz").write_bytes(b"xx")
    with pytest.raises(ValueError, match="excitation plan"):
        load_plan(tmp_path / "bad.npz")
    with pytest.raises(ValueError, match=r"^--f-high: "):
        excitation_plan(f_high=600.0)


# ---------------------------------------------------------------------------- slow ones
@pytest.mark.slow
def test_profile_likelihood_agrees(episode):
    ident = _fit(episode, 0)
    prof = profile_interval([log_data(measured_log(episode, NOISE, 0))], ident)
    assert prof["agreement"] < 0.2  # endpoints within 20 % of the half-width
    lo, hi = prof["ci95"]
    assert lo < ident.factors["stiffness_scale"] < hi


@pytest.mark.slow
def test_target_5s_log_within_1pct_in_5s_warm():
    params = sw.WristParams()
    ref = sw.step_reference("ulnar", 30.0, duration=5.0)
    res = sw.simulate(
        params, make_controller("pid", params), sw.make_scenario(ref, stiffness_scale=1.17)
    )
    identify([log_data(measured_log(res, NOISE, 100))])  # compile
    ident = identify([log_data(measured_log(res, NOISE, 101))])
    assert abs(ident.factors["stiffness_scale"] / 1.17 - 1) < 0.01
    assert ident.seconds <= 5.0


@pytest.mark.slow
def test_coverage_100_seeds(episode):
    covered = sum(
        (lambda c: c[0] <= HIDDEN <= c[1])(_fit(episode, seed).ci95["stiffness_scale"])
        for seed in range(100, 200)
    )
    assert 90 <= covered <= 98


@pytest.mark.slow
def test_per_spring_from_excitation_plan_reports_why_not():
    base = sw.WristParams()
    true = np.array([0.8, 1.1, 0.95, 1.2, 0.9])
    hidden = base.replace(spring_stiffness=np.asarray(base.spring_stiffness) * true)
    plan = excitation_plan(chirp_s=3.0, hold=0.5)
    logd = log_data(measured_log(simulate_plan(hidden, plan), NOISE, 0))
    ident = identify([logd], per_spring=True)
    report = identifiability([logd], ident)
    est = np.array([ident.factors[f"spring_{i}"] for i in range(1, 6)])
    ok = np.abs(est / true - 1) < 0.05
    flags = np.array([report["identifiable"][f"spring_{i}"] for i in range(1, 6)])
    # every spring is either recovered within 5 % or flagged, with the reason given
    assert np.all(ok | ~flags)
    if not flags.all():
        assert report["weak_directions"] and any("series" in a for a in report["advice"])
    assert math.isfinite(report["singular_values"][0])


def test_jacobian_mode_is_validated():
    from softwrist.identify import _fit as fit

    with pytest.raises(ValueError, match="jacobian must be"):
        fit._solve(np.zeros(2), (), P0, ("stiffness_scale", "damping_scale"), (), None,
                   np.zeros(()), 1e-8, 10, "reverse")  # fmt: skip


@pytest.mark.slow
def test_forward_jacobian_fit_equals_optimistix_linearize(episode):
    # the shipped fit (a materialised forward-mode Jacobian) against optimistix's own
    # jax.linearize path (the baseline of `softwrist bench identify_5s`): the same estimate,
    # residuals and Jacobian (~30 s: the baseline compiles its transposed program)
    from softwrist.identify import _fit as fit

    data, timing = fit._arrays([log_data(measured_log(episode, NOISE, 0))])
    names = fit.parameter_names(False, False)
    args = (np.zeros(2), data, P0, names, timing, None, np.zeros(()), 1e-8, 100)
    ours, theirs = fit._solve(*args, "forward"), fit._solve(*args, "linearize")
    np.testing.assert_allclose(np.asarray(ours[0]), np.asarray(theirs[0]), atol=1e-9)
    np.testing.assert_allclose(np.asarray(ours[1]), np.asarray(theirs[1]), atol=1e-6)
    np.testing.assert_allclose(np.asarray(ours[2]), np.asarray(theirs[2]), rtol=1e-7, atol=1e-6)
    assert bool(ours[4]) and bool(theirs[4])
