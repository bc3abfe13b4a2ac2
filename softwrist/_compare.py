"""The Table-2 comparison of every controller on the same scenarios.

**Metrics**: [`softwrist.episode_metrics`][] (`softwrist._episode`), the one step-metric
function of simulation and rig alike; every cell also says the episode's `status`.

**Scenarios** ([`comparison_scenarios`][]): `nominal` (the step), `stiffness_minus_30pct`
(every spring at 0.7 times its stiffness; the controllers keep their nominal models: the
paper's explanation of its rig errors, "reduced stiffness of the springs"), `disturbance`
(the step plus a force pulse on the hand against the motion, `pulse_wrench` defaults: 2 N,
0.3 s at t = 2 s).

**Reference column**: the seed paper's Table 2 (simulation): SMC 6.0e-3 / 1.5 s / 1.3e-3 rad,
MRAC 1.2e-3 / 2.8 s / 1.3e-3 rad, GVSC 2.9e-2 / 3.18 s / 1.4e-2 m, neuro-controller
5.0e-2 m / 1 s / 1.9e-2 m — on the paper's own (unpublished) model, so a reference, not a target.
"""

from __future__ import annotations

import math
from typing import Any

from ._conventions import DIRECTIONS, OPPOSITE_DIRECTIONS
from ._episode import METRIC_KEYS, episode_metrics
from ._params import WristParams
from ._simulate import (
    DEFAULT_DURATION,
    make_scenario,
    pulse_wrench,
    simulate_many,
    stack_scenarios,
    step_reference,
)
from .controllers import CONTROLLER_NAMES, make_controller

__all__ = [
    "CONTROLLER_NAMES",
    "METRIC_KEYS",
    "PAPER_TABLE2",
    "SCENARIO_NAMES",
    "comparison_scenarios",
    "episode_metrics",
    "format_table",
    "make_controller",
    "run_comparison",
]

SCENARIO_NAMES = ("nominal", "stiffness_minus_30pct", "disturbance")
OPPOSITE = OPPOSITE_DIRECTIONS  # old name

#: The seed paper's Table 2 (simulation), as printed; `None` where it gives nothing.
PAPER_TABLE2: dict[str, dict[str, Any]] = {
    "smc": {"rmse": "6.0e-3", "settling_time_s": 1.5, "steady_state_error": "1.3e-3 rad"},
    "mrac": {"rmse": "1.2e-3", "settling_time_s": 2.8, "steady_state_error": "1.3e-3 rad"},
    "model": {"rmse": "2.9e-2", "settling_time_s": 3.18, "steady_state_error": "1.4e-2 m"},
    "nn": {"rmse": "5.0e-2 m", "settling_time_s": 1.0, "steady_state_error": "1.9e-2 m"},
}
_PAPER_NAMES = {"smc": "SMC", "mrac": "MRAC", "model": "GVSC", "nn": "Neuro-controller"}


def comparison_scenarios(
    direction: str = "ulnar",
    angle_deg: float = 30.0,
    *,
    stiffness_scale: float = 1.0,
    duration: float = DEFAULT_DURATION,
    dt: float = 1e-3,
    disturbance_force: float = 2.0,
    orientation_tau: float = 0.0,
):
    """The three scenarios of `SCENARIO_NAMES` (module docstring) as a batched `Scenario`
    (in that order). `stiffness_scale` multiplies the springs of all three (the "-30 %" one
    gets `0.7 * stiffness_scale`); `orientation_tau` (s, 0 = off): the loops' correction of
    their measurement by the marker's orientation (`Scenario.orientation_tau`)."""
    if direction not in DIRECTIONS:
        raise ValueError(f"direction must be one of {sorted(DIRECTIONS)}, got {direction!r}")
    if not (
        isinstance(stiffness_scale, (int, float))
        and math.isfinite(stiffness_scale)
        and stiffness_scale > 0
    ):
        raise ValueError(f"stiffness_scale must be a positive number, got {stiffness_scale!r}")
    ref = step_reference(direction, angle_deg, duration=duration, dt=dt)
    n = ref.shape[0]
    push = pulse_wrench(n, dt, force=disturbance_force, direction=OPPOSITE[direction])
    return stack_scenarios(
        [
            make_scenario(ref, stiffness_scale=stiffness_scale, orientation_tau=orientation_tau),
            make_scenario(
                ref, stiffness_scale=0.7 * stiffness_scale, orientation_tau=orientation_tau
            ),
            make_scenario(
                ref, stiffness_scale=stiffness_scale, wrench=push, orientation_tau=orientation_tau
            ),
        ]
    )


def run_comparison(
    direction: str = "ulnar",
    angle_deg: float = 30.0,
    *,
    stiffness_scale: float = 1.0,
    duration: float = DEFAULT_DURATION,
    controllers: tuple[str, ...] = CONTROLLER_NAMES,
    params: WristParams | None = None,
    progress: bool = False,
    orientation_tau: float = 0.0,
) -> dict[str, dict[str, dict[str, float | None]]]:
    """Run every controller on the three scenarios (one vmapped, jitted episode batch per
    controller). Deterministic (no noise in these scenarios). **Returns**
    `{scenario: {controller: {metric: value}}}` with the names of `SCENARIO_NAMES`,
    `CONTROLLER_NAMES`, `METRIC_KEYS`."""
    params = WristParams() if params is None else params
    scen = comparison_scenarios(
        direction, angle_deg, stiffness_scale=stiffness_scale, duration=duration,
        orientation_tau=orientation_tau,
    )  # fmt: skip
    plane = DIRECTIONS[direction][0]
    out: dict[str, dict[str, dict[str, float | None]]] = {s: {} for s in SCENARIO_NAMES}
    names = controllers
    if progress:
        from tqdm import tqdm

        names = tqdm(controllers, desc="controllers", leave=False)
    for name in names:
        res = simulate_many(params, make_controller(name, params), scen)
        for i, s in enumerate(SCENARIO_NAMES):
            out[s][name] = episode_metrics(res.member(i), plane)
    return out


def _fmt(x: float | None, kind: str) -> str:
    if x is None:
        return "never"
    if kind == "time":
        return f"{x:.2f}"
    if kind == "pct":
        return f"{x:.1f}"
    return f"{x:.2e}"


_ROWS = (
    ("rmse_m", "RMSE (m)", "exp"),
    ("tracking_rmse_m", "tracking RMSE (m)", "exp"),
    ("settling_time_s", "settling time (s)", "time"),
    ("settling_time_own_final_s", "settling time, own final value (s)", "time"),
    ("settling_time_angle_s", "settling time, bending angle (s)", "time"),
    ("rise_time_s", "rise time (s)", "time"),
    ("overshoot_pct", "overshoot (%)", "pct"),
    ("steady_state_error_m", "steady-state error (m)", "exp"),
    ("steady_state_error_rad", "steady-state error (rad)", "exp"),
    ("other_plane_peak_error_rad", "other plane: peak error (rad)", "exp"),
    ("other_plane_steady_state_error_rad", "other plane: steady-state error (rad)", "exp"),
)


def format_table(results: dict[str, dict[str, dict[str, float | None]]], *, title: str = "") -> str:
    """Markdown tables, one per scenario (metrics x controllers), then the paper's Table 2 as a
    separate, labelled reference table."""
    lines: list[str] = []
    if title:
        lines += [f"## {title}", ""]
    for s, per in results.items():
        names = list(per)
        lines += [f"### Scenario `{s}` (this simulation)", ""]
        lines.append("| metric | " + " | ".join(names) + " |")
        lines.append("|---|" + "---|" * len(names))
        for key, label, kind in _ROWS:
            lines.append(
                f"| {label} | " + " | ".join(_fmt(per[n][key], kind) for n in names) + " |"
            )
        lines.append("")
    lines += ["### Reference: the seed paper's Table 2 (simulation on the paper's own model)", ""]
    cols = ["smc", "mrac", "model", "nn"]
    lines.append("| metric | " + " | ".join(f"{_PAPER_NAMES[c]} (`{c}`)" for c in cols) + " |")
    lines.append("|---|" + "---|" * len(cols))
    lines.append("| RMSE | " + " | ".join(PAPER_TABLE2[c]["rmse"] for c in cols) + " |")
    lines.append(
        "| settling time (s) | "
        + " | ".join(f"{PAPER_TABLE2[c]['settling_time_s']}" for c in cols)
        + " |"
    )
    lines.append(
        "| steady-state error | "
        + " | ".join(PAPER_TABLE2[c]["steady_state_error"] for c in cols)
        + " |"
    )
    lines.append("")
    lines.append(
        "`never`: the response does not settle in the 2 % band / reach 90 % within the record."
    )
    return "\n".join(lines)
