"""Fast absolute checks of the shipped networks (issue 9, section 5), on the plant they were
trained on: the default credible wrist (gravity, pre-roll), 30 deg ulnar, 1 kHz, 3 s episodes
(the compare scenarios, shortened). The slow `test_full_comparison_deterministic` covers 5 s."""

import numpy as np
import pytest

from softwrist import WristParams
from softwrist._compare import run_comparison


@pytest.fixture(scope="module")
def results():
    return run_comparison(
        duration=3.0, controllers=("nn_e2e", "nn_ff", "nn_adaptive"), params=WristParams()
    )


# measured on the credible wrist (3 s episodes), with the networks trained with the margin term
# (2026-12-23, benchmarks/e2e-margin-2026-12-23.md): nn_e2e settles in 1.417 s with 4.5e-6 m
# steady-state error at 3 s and a tracking RMSE of 2.03e-3 m (against the scenario's 5 rad/s
# reference model). The network before it (no margin term; Ms up to 12.7) gave 1.178 s /
# 2.4e-5 / 1.14e-3: faster and closer to the reference model, with a loop that ran into a limit
# cycle on 0.5x springs. nn_ff and nn_adaptive (nn_e2e on its 10 rad/s trajectory with the
# feed-forward; measured 2026-12-24): 0.444 / 0.448 s, 2.1e-8 / 8.8e-7 m, and an RMSE against
# the raw step of 4.61e-3 / 4.62e-3 m (nn_e2e 5.86e-3 m); their tracking RMSE against the
# scenario's 5 rad/s model (3.2e-3 m) does not measure them, who follow a faster one.
@pytest.mark.parametrize(
    "name, settling, ss, metric, bound",
    [
        ("nn_e2e", 1.5, 1e-5, "tracking_rmse_m", 2.2e-3),
        ("nn_ff", 0.5, 1e-7, "rmse_m", 4.8e-3),
        ("nn_adaptive", 0.5, 2e-6, "rmse_m", 4.8e-3),
    ],
)
def test_nominal(results, name, settling, ss, metric, bound):
    m = results["nominal"][name]
    assert m["settling_time_s"] is not None and m["settling_time_s"] < settling
    assert m["steady_state_error_m"] < ss
    assert m[metric] < bound


def test_adaptation_shows_at_minus_30pct(results):
    """The springs 30 % weaker (the edge of the training range), 3 s: `nn_adaptive` against the
    same loop with adaptation off (`nn_ff`). Measured 2026-12-24: RMSE 4.49e-3 against 4.73e-3
    m (0.949x), settling 1.30 against 1.62 s. The steady-state error at 3 s is not lower
    (1.6e-5 against 7.1e-6 m): the adapted loop is still converging there."""
    fixed, adapt = (
        results["stiffness_minus_30pct"]["nn_ff"],
        results["stiffness_minus_30pct"]["nn_adaptive"],
    )
    assert adapt["rmse_m"] < 0.97 * fixed["rmse_m"]
    assert adapt["settling_time_s"] < fixed["settling_time_s"] - 0.2


# --- the rig-rate variants (softwrist/data/*_rig.eqx, `softwrist train --rig`) ---------------
# measured 2026-12-15, default credible wrist, the rig loop (100 Hz, 3 ticks of delay, 0.2 mm
# noise), 30 deg ulnar / extension, 5 s: nn_e2e settles (2 % band on the deflection) in 3.90 /
# 4.41 s with 4e-6 / 3e-5 m left; (2026-12-24) nn_ff 1.83 / 2.22 s, 1.8e-5 / 4.8e-6 m,
# nn_adaptive 1.95 / 2.57 s, 2.6e-5 / 5.2e-6 m (the last-layer adaptation of 2026-12-15, gamma
# 0.1: 3.14 / 3.83 s). The
# rig PID and nn_lm (its copy) do not settle in 5 s (2.1e-3 / 3.3e-3 m left); the LQG 1.48 s.
@pytest.mark.parametrize(
    "name, direction, settling, ss",
    [
        ("nn_e2e", "ulnar", 4.3, 2e-5),
        ("nn_e2e", "extension", 4.8, 1e-4),
        ("nn_ff", "ulnar", 2.1, 5e-5),
        ("nn_ff", "extension", 2.6, 2e-5),
        ("nn_adaptive", "ulnar", 2.3, 5e-5),
        ("nn_adaptive", "extension", 3.0, 2e-5),
    ],
)
def test_rig_loop_networks_settle(name, direction, settling, ss):
    import softwrist as sw
    from softwrist._simulate import RIG_DT

    params = WristParams()
    ctrl = sw.make_controller(name, params, dt=RIG_DT)
    assert ctrl.dt == RIG_DT
    ref = sw.step_reference(direction, 30.0, dt=RIG_DT)
    res = sw.simulate(params, ctrl, sw.rig_scenario(ref))
    m = sw.episode_metrics(res, sw.DIRECTIONS[direction][0])
    assert m["settling_time_s"] is not None and m["settling_time_s"] < settling
    assert m["steady_state_error_m"] < ss


def test_shipped_networks_by_loop():
    from softwrist.controllers import load_shipped_network
    from softwrist.controllers._designs import RIG_DT

    for name in ("nn_lm", "nn_e2e"):
        assert load_shipped_network(name).dt == 1e-3
        assert load_shipped_network(name, dt=RIG_DT).dt == RIG_DT
        with pytest.raises(ValueError, match="dt"):
            load_shipped_network(name, dt=0.005)


def test_nn_e2e_with_the_model_feedforward_meets_the_nominal_target():
    """Issue 9's nominal target with a second degree of freedom: the shipped `nn_e2e` behind
    `SmoothedReference(omega=10, zeta=0.9, feedforward=params)` (a reference model that settles
    in 0.470 s, under the 0.5 s the target allows it) on the 30 deg ulnar step, 1 kHz, 5 s, the
    RMSE against that same reference model (`prefilter_omega`, `prefilter_zeta`). Measured:
    0.444 s, 6.4e-10 m, 2.47e-4 m (nn_e2e alone: 1.42 s, 8.2e-9 m, 1.57e-3 m against its 5
    rad/s model; benchmarks/nominal-ff-2026-12-24.md): the target's own bounds, which the
    loop meets with 11 %, 5 orders and 18 % to spare."""
    import softwrist as sw
    from softwrist.controllers import SmoothedReference

    p = WristParams()
    nn = sw.make_controller("nn_e2e", p, dt=1e-3)
    ctrl = SmoothedReference(nn, omega=10.0, zeta=0.9, feedforward=p)
    ref = sw.step_reference("ulnar", 30.0, duration=5.0, dt=1e-3)
    res = sw.simulate(p, ctrl, sw.make_scenario(ref, prefilter_omega=10.0, prefilter_zeta=0.9))
    m = sw.episode_metrics(res, 0)
    assert m["settling_time_s"] is not None and m["settling_time_s"] <= 0.5, m
    assert m["steady_state_error_m"] <= 1e-4, m
    assert m["tracking_rmse_m"] <= 3e-4, m
    # the reference model itself settles inside 0.5 s: its 2 % band about the step
    ym, r = np.asarray(res.reference_model)[:, 0], np.asarray(res.reference_deflection)[:, 0]
    step = r[-1] - ym[0]
    outside = np.nonzero(np.abs(ym - r[-1]) > 0.02 * abs(step))[0]
    assert (outside[-1] + 1) * 1e-3 <= 0.5
