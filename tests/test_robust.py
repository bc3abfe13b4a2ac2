"""The held-out robustness set (`softwrist compare --robust`) and the shipped loop designs."""

import json

import numpy as np
import pytest
from helpers import (
    COMPARE_DURATION,
    COMPARE_WIDTH,
    LOOP_DURATION,
    LOOP_WIDTH,
    first_ticks,
    simulate_padded,
)

import softwrist as sw
from softwrist import _robust as R
from softwrist import _simulate as S
from softwrist.controllers import _designs as D
from softwrist.training import E2EConfig


def test_rig_loop_constants_agree_with_the_simulator():
    assert D.RIG_DT == S.RIG_DT and D.RIG_DELAY_TICKS == S.RIG_DELAY_TICKS
    assert R.ROBUST_LOOPS["rig"] == (S.RIG_DT, S.RIG_DELAY_TICKS, S.RIG_NOISE_STD)


def test_held_out_cases_lie_outside_the_training_set():
    cfg = E2EConfig()
    lo = (1 - cfg.stiffness_spread) * (1 - cfg.spring_spread)
    hi = (1 + cfg.stiffness_spread) * (1 + cfg.spring_spread)
    ratio_max = (1 + cfg.spring_spread) / (1 - cfg.spring_spread)
    for case in R.HELD_OUT_CASES:
        k = np.asarray(case.stiffness_scale)
        uniform = np.all(k == k[0])
        outside = (
            (uniform and not (1 - cfg.stiffness_spread <= k[0] <= 1 + cfg.stiffness_spread))
            or k.max() / k.min() > ratio_max
            or case.payload > cfg.payload_max
            or (case.push is not None and (case.push[0], case.push[2])
                != (cfg.push_force, cfg.push_length))
            or case.drift > 0  # training: springs constant over an episode
        )  # fmt: skip
        assert outside, case.name
        assert lo <= k.min() or not uniform or k[0] < 1 - cfg.stiffness_spread
        assert k.max() <= hi or uniform


def test_robust_run_and_summary_small():
    # one case, three times: a batch of the comparison's width and length (tests/helpers.py),
    # so the closed loops compiled for Table 2 (`softwrist reproduce`) run it
    # a controller that cannot be built for a loop is reported as unavailable there, with why
    # (every shipped one now has both loops: this one refuses the rig's)
    def make(name, p, dt):
        if name == "nn_lm" and dt != 1e-3:
            raise ValueError(f"no network for dt = {dt} s")
        return sw.make_controller(name, p, dt=dt)

    case = R.HeldOutCase("scale_0.5", stiffness_scale=(0.5,) * 5)
    res = R.run_robust(("pid", "nn_lm"), loops=("1kHz", "rig"), cases=(case,) * COMPARE_WIDTH,
                       directions=(("ulnar", 20.0),), duration=COMPARE_DURATION, make=make)  # fmt: skip
    assert res["rig"]["nn_lm"]["available"] is False
    assert "dt" in res["rig"]["nn_lm"]["reason"]
    rows = res["1kHz"]["pid"]["cases"]
    assert [(r["case"], r["direction"]) for r in rows] == [("scale_0.5", "ulnar")] * COMPARE_WIDTH
    assert all(r == rows[0] for r in rows)  # the same episode
    summ = R.robust_summary(res)
    s = summ["1kHz"]["pid"]
    assert s["episodes"] == COMPARE_WIDTH and s["diverged"] == 0
    # the summary's worst is the (one) episode's metric, and the criteria are applied to it
    assert s["settling_time_s"]["worst"] == rows[0]["settling_time_s"]
    # settling is judged on the bending angle (the target), the deflection's is reported
    assert s["settling_time_angle_s"]["worst"] == rows[0]["settling_time_angle_s"]
    ok = (rows[0]["settling_time_angle_s"] is not None and rows[0]["settling_time_angle_s"] <= 3.0
          and rows[0]["steady_state_error_rad"] <= 1e-3)  # fmt: skip
    assert s["meets_all"] == ok
    # met + missed cover the episodes; missed is the union of the failing lists
    assert s["met"] == (COMPARE_WIDTH if ok else 0)
    assert s["missed"] == ([] if ok else ["scale_0.5/ulnar"] * COMPARE_WIDTH)
    json.dumps(summ, allow_nan=False)
    text = R.format_robust(summ)
    assert "| pid |" in text and "n/a" in text


@pytest.mark.slow  # 16-22 s of compiling two batch shapes and a single episode
def test_robust_cases_of_other_lengths_and_drifts_run_as_their_own_batches():
    """A drift case (its own length) beside a plain one: two batches, rows in the documented
    order (direction-major, then case), each the episode `simulate` gives alone."""
    plain = R.HeldOutCase("scale_1.2", stiffness_scale=(1.2,) * 5)
    drift = R.HeldOutCase("drift", drift=0.2, duration=2.5)
    dirs = (("ulnar", 20.0), ("extension", 10.0))
    res = R.run_robust(("pid",), loops=("1kHz",), cases=(drift, plain), directions=dirs,
                       duration=2.0)  # fmt: skip
    rows = res["1kHz"]["pid"]["cases"]
    assert [(r["case"], r["direction"]) for r in rows] == [
        ("drift", "ulnar"), ("scale_1.2", "ulnar"), ("drift", "extension"), ("scale_1.2", "extension")
    ]  # fmt: skip
    p = sw.WristParams()
    ref = sw.step_reference("extension", 10.0, duration=2.5, dt=1e-3)
    alone = sw.simulate(p, sw.make_controller("pid", p), sw.make_scenario(ref, drift=0.2, seed=1))
    m = sw.episode_metrics(alone, 1)
    assert rows[2]["rmse_m"] == pytest.approx(m["rmse_m"], rel=1e-9)
    with pytest.raises(ValueError, match="share duration and drift"):
        R.robust_scenarios("1kHz", cases=(drift, plain))


def test_robust_scenarios_bad_input():
    with pytest.raises(ValueError, match="loop"):
        R.robust_scenarios("10Hz")
    with pytest.raises(ValueError, match="direction"):
        R.robust_scenarios("1kHz", directions=(("up", 10.0),))


# (controller, loop) pairs that miss the mark on the nominal credible wrist (measured
# 2026-12-15): the rig-rate disc-5 PID (RIG_PID_DISC5) has its slowest closed-loop pole at
# -0.52 rad/s and is 0.05 rad off after 5 s. The 1 kHz SMC of zeta 1 (SMC_1KHZ_ZETA1) settled
# (0.85 s) but left 1.4e-4 m (3.5e-3 rad) after 5 s, against the 4.3e-5 m that 1e-3 rad of bend
# is: the integral of its sliding surface (interior ki/kp = eta lam / (lam + 2 zeta eta) = 0.98
# 1/s) was too slow; the shipped one (zeta 0.05, ki/kp 6.25 1/s, 2026-12-25) meets it.
# The model-based law at the rig's loop (its design of 2026-12-20) settles in 1.63 s but leaves
# 8.8e-5 m after 5 s, against 4.3e-5 m: the rig PID that is its feedback integrates slowly.
# The rig SMC meets it since it follows a smoothed reference (2026-12-24, SMC_REFERENCE_OMEGA):
# 2.09 s, 4.1e-5 m (9.0e-4 rad), 0.4 % overshoot; on the raw step it overshot 83 % and did not
# settle. (The extension step settles in 2.03 s but leaves 2.1e-4 m: not met there.)
# The rig PID meets it since it regulates a point on the hand (2026-12-24, PID_DESIGNS).
_MISSED = {("model", "rig")}


@pytest.mark.parametrize(
    "name, loop",
    [
        pytest.param(n, lp, marks=pytest.mark.xfail(strict=True, reason="measured shortfall"))
        if (n, lp) in _MISSED
        else (n, lp)
        for n in ("pid", "lqg", "smc")
        for lp in ("1kHz", "rig")
    ]
    # the rig-loop designs of MRAC and the model-based law (2026-12-20; both diverged there
    # before): measured 1.40 s and 1.63 s on this step
    # (the model law's known miss is checked with the slow set: 9 s of compiling)
    + [
        pytest.param(
            n,
            "rig",
            marks=[pytest.mark.xfail(strict=True, reason="measured shortfall"), pytest.mark.slow],
        )
        if (n, "rig") in _MISSED
        else (n, "rig")
        for n in ("mrac", "model")
    ],
)
def test_shipped_designs_hold_the_nominal_step_at_both_loops(name, loop):
    """Each baseline with a shipped design settles a 30 deg ulnar step on the nominal credible
    wrist (gravity, pre-roll) within 3 s with a steady-state deflection error below what 1e-3
    rad of bend is, at 1 kHz and at the rig's loop (100 Hz, 30 ms, 0.2 mm noise)."""
    p = sw.WristParams()
    dt, delay, noise = R.ROBUST_LOOPS[loop]
    ctrl = sw.make_controller(name, p, dt=dt)
    if loop == "1kHz":
        # the 5 s episode as the first 5 s of one in the batch of tests/test_controllers.py,
        # on the loops compiled there (the loop is causal: the same samples)
        ref = sw.step_reference("ulnar", 30.0, duration=LOOP_DURATION, dt=dt)
        res = simulate_padded(p, ctrl, [sw.make_scenario(ref)], LOOP_WIDTH).member(0)
        res = first_ticks(res, round(5.0 / dt))
    else:
        ref = sw.step_reference("ulnar", 30.0, duration=5.0, dt=dt)
        scen = sw.make_scenario(ref, delay=delay, noise_std=noise)
        res = sw.simulate(p, ctrl, scen, throw=False)
    m = sw.episode_metrics(res, 0)
    assert m["status"] == "successful"
    assert m["settling_time_s"] is not None and m["settling_time_s"] < 3.0, m
    step_m = abs(float(np.asarray(sw.reference_deflection(p, np.array([np.deg2rad(-30), 0.0])))[0]))
    assert m["steady_state_error_m"] < 1e-3 * step_m / np.deg2rad(30), m


def test_adaptation_effect_ratios_and_divergence():
    def row(case, rmse, ss, other=0.0, status="successful"):
        return {"case": case, "direction": "ulnar", "status": status, "rmse_m": rmse,
                "steady_state_error_rad": ss, "other_plane_steady_state_error_rad": other}  # fmt: skip

    results = {
        "1kHz": {
            "nn_adaptive": {"available": True, "cases": [
                row("scale_0.5", 2.0, 1e-3), row("scale_1.5", 1.0, 1e-3, other=4e-3),
                row("drift_30pct_20s", None, None, None, status="diverged"), row("payload_0.3kg", 1, 1)]},
            "nn_ff": {"available": True, "cases": [
                row("scale_0.5", 4.0, 4e-3), row("scale_1.5", 1.0, 2e-3),
                row("drift_30pct_20s", 1.0, 1e-3), row("payload_0.3kg", 1, 1)]},
        },
        "rig": {"nn_adaptive": {"available": False, "reason": "dt"},
                "nn_ff": {"available": False, "reason": "dt"}},
    }  # fmt: skip
    eff = R.adaptation_effect(results)
    assert list(eff) == ["1kHz"]
    rows = {r["case"]: r for r in eff["1kHz"]}
    assert set(rows) == set(R.ADAPTATION_CASES)  # payload is not one of them
    assert (
        rows["scale_0.5"]["rmse_ratio"] == 0.5 and rows["scale_0.5"]["steady_state_ratio"] == 0.25
    )
    # the steady state counts the worse plane: 4e-3 (other plane) against 2e-3
    assert rows["scale_1.5"]["steady_state_ratio"] == pytest.approx(2.0)
    assert rows["drift_30pct_20s"]["rmse_ratio"] is None
    assert rows["drift_30pct_20s"]["adaptive_status"] == "diverged"
    text = R.format_adaptation(eff)
    assert "| scale_0.5 | ulnar | 0.5 | 0.25 |" in text and "diverged / successful" in text
    assert "(nn_adaptive / nn_ff;" in text


def test_robust_scenarios_carry_the_orientation_correction():
    scen, labels = R.robust_scenarios("rig", orientation_tau=0.5)
    assert scen.orientation_tau == 0.5 and len(labels) == scen.reference.shape[0]
    assert R.robust_scenarios("rig")[0].orientation_tau == 0.0  # off by default
    with pytest.raises(ValueError, match="orientation_tau"):
        R.robust_scenarios("1kHz", orientation_tau=-1.0)


def test_lqg_integral_reaches_the_holding_current_of_a_heavier_hand():
    """The LQG's anti-windup is conditional integration, not a clamp at `current_limit / |K_i|`:
    that clamp held the 30 deg extension step with a 0.3 kg payload at 0.87 A, short of the
    1.17 A it needs (measured 2026-12-15: 0.48 rad off). Now the deflection settles and the
    command is the static holding current (`currents_for` on the heavier wrist)."""
    p = sw.WristParams()
    ctrl = sw.make_controller("lqg", p)
    # the batch shape of tests/test_controllers.py's closed loops, whose LQG program it reuses
    ref = sw.step_reference("extension", 30.0, duration=LOOP_DURATION, dt=1e-3)
    res = simulate_padded(p, ctrl, [sw.make_scenario(ref, payload=0.3)], LOOP_WIDTH).member(0)
    m = sw.episode_metrics(res, 1)
    assert m["settling_time_s"] is not None and m["settling_time_s"] < 3.0, m
    heavy = p.replace(hand_mass=p.hand_mass + 0.3)
    # the deflection reached is another angle on the heavier wrist (the nominal reference map):
    # the current that holds the angle actually reached
    need = np.asarray(sw.currents_for(heavy, np.asarray(res.angles)[-1]))
    np.testing.assert_allclose(np.asarray(res.currents)[-1], need, rtol=2e-3, atol=1e-3)
    assert np.max(np.asarray(res.currents)[-1]) > 1.0  # beyond the old clamp's 0.87 A


def test_rig_mrac_survives_the_held_out_payload_and_push():
    """The rig MRAC's design of 2026-12-24 (`MRAC_DESIGNS`: k_y, k_v held at their nominal
    matching values) does not diverge on the two held-out cases that its design of 2026-12-20
    diverged on in both planes, the 0.3 kg payload and the 3 N push (measured: deflection
    settled in 2.11 / 2.38 s and 4.04 / 4.01 s, ulnar / extension), and settles the payload's
    step within 3 s. A measured result on held-out cases, not a tuning target: the design was
    chosen on training-set cases only (softwrist.controllers._designs)."""
    cases = [c for c in R.HELD_OUT_CASES if c.name in ("payload_0.3kg", "push_3N_0.5s_at_1.2s")]
    res = R.run_robust(("mrac",), loops=("rig",), cases=cases)
    rows = {(r["case"], r["direction"]): r for r in res["rig"]["mrac"]["cases"]}
    assert len(rows) == 4 and all(r["status"] == "successful" for r in rows.values()), rows
    for d in ("ulnar", "extension"):
        assert rows[("payload_0.3kg", d)]["settling_time_s"] < 3.0, rows[("payload_0.3kg", d)]
        assert rows[("push_3N_0.5s_at_1.2s", d)]["settling_time_s"] is not None


def test_rig_smc_survives_the_held_out_weak_springs():
    """The rig SMC on its smoothed reference (`SMC_REFERENCE_OMEGA`, chosen on training-set
    cases only) does not diverge on the held-out 0.5x springs, on which the same sliding-mode
    law fed the raw step diverges in both directions (measured 2026-12-24: the bend left 0.44 /
    0.48 rad off after 5 s, ulnar / extension, instead of diverging; it does not settle)."""
    from softwrist.controllers import SlidingMode, SmoothedReference

    cases = [c for c in R.HELD_OUT_CASES if c.name == "scale_0.5"]

    def raw(name, params, dt):
        c = sw.make_controller(name, params, dt=dt)
        assert isinstance(c, SmoothedReference) and isinstance(c.inner, SlidingMode)
        return c.inner

    for make, expected in ((None, "successful"), (raw, "diverged")):
        res = R.run_robust(("smc",), loops=("rig",), cases=cases, make=make)
        rows = res["rig"]["smc"]["cases"]
        assert len(rows) == 2 and all(r["status"] == expected for r in rows), rows


def test_rig_point_lqg_meets_the_criteria_where_the_disc5_lqg_rang():
    """The rig's LQG on the point 70 mm out on the hand (`LQG_DESIGNS`, chosen on training-set
    plants only, softwrist.controllers._designs) on the two held-out cases where the disc-5
    design (`RIG_LQG_DISC5`) rang, with the correction at tau 0.5 s. Measured 2026-12-24
    (benchmarks/rig-point-lqg-2026-12-24.md), angle settling / steady-state error: the 0.5x
    springs 2.16 s / 2.9e-4 rad and the 0.3 kg payload 1.90 s / 2.5e-4 rad (ulnar); the disc-5
    design never settled / 7.7e-2 rad and 3.34 s / 8.2e-3 rad."""
    cases = [c for c in R.HELD_OUT_CASES if c.name in ("scale_0.5", "payload_0.3kg")]
    designs = {"lqg_point": D.LQG_DESIGNS[D.RIG_DT], "lqg_disc5": D.RIG_LQG_DISC5}

    def make(name, params, dt):
        return sw.controllers.LQG(params, dt=dt, **designs[name])

    res = R.run_robust(tuple(designs), loops=("rig",), cases=cases, make=make,
                       directions=(("ulnar", 30.0),), orientation_tau=0.5)  # fmt: skip
    summary = R.robust_summary(res)["rig"]
    point, disc5 = summary["lqg_point"], summary["lqg_disc5"]
    assert point["meets_all"], point["failing"]
    assert point["settling_time_angle_s"]["worst"] == pytest.approx(2.16, abs=0.05)
    assert point["steady_state_error_rad"]["worst"] < 5e-4
    assert not disc5["meets_all"] and disc5["settling_time_angle_s"]["worst"] is None


@pytest.mark.slow  # every controller at both loops on the whole held-out set: ~90 s
def test_no_controller_diverges_on_the_held_out_set():
    """Issue 9's first criterion, on every episode of the held-out set at both loops
    (correction off): measured 2026-12-24 after the rig MRAC's and SMC's changes, 0 of 14
    diverged for each of the 9 controllers at each loop (benchmarks/robust-2026-12-24b.md;
    before them the rig SMC diverged in 2 and the rig MRAC in 4)."""
    res = R.run_robust()
    for loop, ctrls in res.items():
        for name, entry in ctrls.items():
            assert entry["available"], (loop, name, entry)
            bad = [
                (r["case"], r["direction"]) for r in entry["cases"] if r["status"] != "successful"
            ]
            assert not bad, (loop, name, bad)
