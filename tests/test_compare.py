"""The comparison: metric keys and values cross-checked with step_info, JSON without NaN,
determinism, the Markdown table."""

import json

import numpy as np
import pytest
from helpers import COMPARE_DURATION

from softwrist import (
    CONTROLLER_NAMES,
    METRIC_KEYS,
    RESULTS,
    SCENARIO_NAMES,
    SimulationResult,
    Trajectory,
    episode_metrics,
    format_table,
    run_comparison,
)
from softwrist.metrics import step_info


def test_episode_metrics_cross_check():
    t = np.linspace(0.0, 5.0, 5001)
    r = np.full_like(t, -0.01)
    y = -0.01 * (1 - np.exp(-3 * t))
    ym = -0.01 * (1 - np.exp(-5 * t))
    z = np.zeros((t.size, 2))
    res = SimulationResult(
        time=t,
        reference=np.stack([r * 30, 0 * t], -1),
        reference_deflection=np.stack([r, 0 * t], -1),
        reference_model=np.stack([ym, 0 * t], -1),
        angles=np.stack([y * 30, 0 * t], -1),
        tip_deflection=np.stack([y, 0 * t], -1),
        measurement=z,
        plane_current=z,
        currents=np.zeros((t.size, 4)),
        tensions=np.zeros((t.size, 4)),
        status=RESULTS.successful,
    )
    m = episode_metrics(res, 0)
    assert set(m) == set(METRIC_KEYS) | {"status"} and m["status"] == "successful"
    # the same episode as a trajectory record (what a log or a rig run gives) measures the same
    assert episode_metrics(Trajectory.from_simulation(res), 0) == m
    ref = step_info(t, y, r, y_init=0.0, y_final=-0.01, reference_model=ym)
    assert m["rmse_m"] == pytest.approx(ref["rmse"]) and m["tracking_rmse_m"] == pytest.approx(
        ref["tracking_rmse"]
    )
    assert m["settling_time_s"] == pytest.approx(
        np.log(50) / 3, rel=1e-3
    )  # 2 % of a first-order lag
    # settled on the reference, so the band round its own final value gives the same time
    assert m["settling_time_own_final_s"] == pytest.approx(m["settling_time_s"], rel=1e-3)
    assert m["rise_time_s"] == pytest.approx(np.log(9) / 3, rel=1e-3)
    window = t >= 4.75
    assert m["steady_state_error_m"] == pytest.approx(abs(np.mean(y[window]) + 0.01))
    assert m["steady_state_error_rad"] == pytest.approx(30 * m["steady_state_error_m"])
    with pytest.raises(ValueError):
        episode_metrics(res, 2)


def test_comparison_short_pid_json_and_table():
    # 3 s: the quick comparison's episodes (tests/helpers.py), on its compiled PID loop
    out = run_comparison(duration=COMPARE_DURATION, controllers=("pid",))
    assert list(out) == list(SCENARIO_NAMES)
    for s in SCENARIO_NAMES:
        assert list(out[s]) == ["pid"] and list(out[s]["pid"]) == [*METRIC_KEYS, "status"]
    json.dumps(out, allow_nan=False)  # never NaN or inf; None for "never settled"
    table = format_table(out)
    assert "| RMSE (m) |" in table and "seed paper's Table 2" in table and "GVSC" in table


@pytest.mark.slow
def test_full_comparison_deterministic():
    a = run_comparison()
    b = run_comparison()
    assert a == b
    assert set(a) == set(SCENARIO_NAMES) and all(set(a[s]) == set(CONTROLLER_NAMES) for s in a)
    json.dumps(a, allow_nan=False)
    # the known shortfalls on the nominal credible wrist (README "Main results"): none since
    # 2026-12-25. The SMC's slow sliding-surface integral left 3.5e-3 rad after 5 s until its
    # 1 kHz redesign (1.31 s, 2.2e-5 rad); the MRAC with the class defaults settled in 3.2 s
    # (its 1 kHz settings: 0.67 s). Asserted as misses, so that this fails when one is mended
    # or lost and the set is updated.
    known: set[str] = set()
    for name in CONTROLLER_NAMES:  # issue 3, section 5: every baseline on the nominal plant
        m = a["nominal"][name]
        ok = (m["settling_time_s"] is not None and m["settling_time_s"] < 3.0
              and m["steady_state_error_rad"] <= 1e-3)  # fmt: skip
        assert ok != (name in known), (name, m)


def test_failed_episode_is_a_status_not_a_nan():
    t = np.linspace(0.0, 1.0, 101)
    z = np.zeros((t.size, 2))
    y = np.stack([np.where(t > 0.5, np.nan, 0.01 * t), 0 * t], -1)
    kw = dict(time=t, reference=z + 0.5, reference_deflection=z + 0.01, reference_model=z, angles=y,
              tip_deflection=y, measurement=z, plane_current=z, currents=np.zeros((t.size, 4)),
              tensions=np.zeros((t.size, 4)))  # fmt: skip
    m = episode_metrics(SimulationResult(**kw, status=RESULTS.nonfinite), 0)
    assert m["status"] == "nonfinite" and all(m[k] is None for k in METRIC_KEYS)
    # a record claiming success while holding NaN is refused, not turned into None
    with pytest.raises(ValueError, match="NaN"):
        episode_metrics(SimulationResult(**kw, status=RESULTS.successful), 0)


def test_own_final_settling_counts_an_offset_response_as_settled():
    # a first-order response that ends 10 % short of the reference: never settled on the
    # reference (2 % band), settled on its own final value (stepinfo's default for data)
    t = np.linspace(0.0, 5.0, 5001)
    r = np.full_like(t, 0.01)
    y = 0.009 * (1 - np.exp(-3 * t))
    z = np.zeros((t.size, 2))
    res = SimulationResult(
        time=t, reference=np.stack([r * 30, 0 * t], -1), reference_deflection=np.stack([r, 0 * t], -1),
        reference_model=z, angles=np.stack([y * 30, 0 * t], -1), tip_deflection=np.stack([y, 0 * t], -1),
        measurement=z, plane_current=z, currents=np.zeros((t.size, 4)), tensions=np.zeros((t.size, 4)),
        status=RESULTS.successful,
    )  # fmt: skip
    m = episode_metrics(res, 0)
    assert m["settling_time_s"] is None
    final = np.mean(y[t >= 4.75])
    # own band: |y - final| <= 2 % of |final|, i.e. 0.009 e^{-3 t} <= 0.02 final + (0.009 - final)
    want = -np.log((0.02 * final + (0.009 - final)) / 0.009) / 3
    assert m["settling_time_own_final_s"] == pytest.approx(want, rel=2e-3)


def test_angle_settling_is_measured_on_the_bending_angle():
    """`settling_time_angle_s`: the 2 % band on the angle about the target angle. A response
    whose angle reaches the target while its deflection ends 10 % off the reference deflection
    (a loop that regulates the orientation off the nominal springs) settles in angle only."""
    t = np.linspace(0.0, 5.0, 5001)
    target = 0.5  # rad
    ang = target * (1 - np.exp(-2 * t))
    r = np.full_like(t, 0.01)
    y = 0.009 * (1 - np.exp(-2 * t))  # ends 10 % short: never settled in deflection
    z = np.zeros((t.size, 2))
    res = SimulationResult(
        time=t, reference=np.stack([np.full_like(t, target), 0 * t], -1),
        reference_deflection=np.stack([r, 0 * t], -1), reference_model=z,
        angles=np.stack([ang, 0 * t], -1), tip_deflection=np.stack([y, 0 * t], -1),
        measurement=z, plane_current=z, currents=np.zeros((t.size, 4)), tensions=np.zeros((t.size, 4)),
        status=RESULTS.successful,
    )  # fmt: skip
    m = episode_metrics(res, 0)
    assert m["settling_time_s"] is None
    # |target - ang| = target e^{-2 t} <= 0.02 target  ->  t = ln(50) / 2
    assert m["settling_time_angle_s"] == pytest.approx(np.log(50) / 2, rel=1e-3)
    # no net step: undefined, as the other settling times
    flat = res.__class__(**{**res.__dict__, "reference": np.zeros((t.size, 2)),
                            "angles": np.zeros((t.size, 2))})  # fmt: skip
    assert episode_metrics(flat, 0)["settling_time_angle_s"] is None
