"""Robustness on cases the training never saw: the held-out set of `softwrist compare --robust`.

**Training set** (what the end-to-end network is randomised over, `E2EConfig` defaults, and
what the baselines were designed for): steps of 5-45 deg in the four directions; every spring
scaled by one factor uniform in 0.7-1.3 and then each spring by its own factor uniform in
0.8-1.2 (so the ratio of the stiffest to the weakest spring of a draw is at most 1.2/0.8 = 1.5);
a payload uniform in 0-0.2 kg; one push shape (2 N for 0.3 s, at a time uniform in 1.5-2.5 s,
against the motion) on half of the episodes; at the rig's rate also its delay and noise.

**Held-out set** ([`HELD_OUT_CASES`][]), disjoint from it by construction:

- `scale_0.5`, `scale_1.5`: every spring at 0.5 or 1.5 times nominal (training: 0.7-1.3 times
  at most 1.2, i.e. >= 0.56 and <= 1.56 only with an extreme per-spring draw on top, never all
  five springs there at once);
- `springs_alternating_30pct` (1.3, 0.7, 1.3, 0.7, 1.3) and `springs_base_weak_30pct`
  (0.7, 0.7, 1.0, 1.3, 1.3): per-spring patterns of +-30 %, whose stiffest-to-weakest ratio 1.86
  no training draw reaches (<= 1.5);
- `payload_0.3kg`: 0.3 kg added to the hand (training <= 0.2 kg);
- `push_3N_0.5s_at_1.2s`: a 3 N push for 0.5 s at 1.2 s, while the step is still moving
  (training: 2 N, 0.3 s, after 1.5 s);
- `drift_30pct_20s`: every spring weakening linearly by 30 % over a 20 s episode
  (`Scenario.drift`; training: constant springs);

each on a 30 deg ulnar step (across gravity) and a 30 deg extension step (against gravity with
the credible preset's palm-down forearm), 5 s (the drift: 20 s, so its steady state is that of
the weakened wrist). The cases of one length and drift run as one vmapped batch.

**Loops** ([`ROBUST_LOOPS`][]): `1kHz` (dt = 1 ms, no delay, no noise) and `rig` (the rig's
100 Hz, 30 ms delay, 0.2 mm noise of `softwrist.rig_scenario`). A controller that has no
variant for a loop (a shipped network trained at another `dt`) is reported as unavailable with
the reason, not skipped silently.

**Criteria** (issue 9): never diverges, settles within 3 s (2 % band about the reference),
steady-state error <= 1e-3 rad; [`robust_summary`][] gives worst and median of each metric per
controller and loop and which cases fail which criterion.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from ._conventions import DIRECTIONS, OPPOSITE_DIRECTIONS
from ._episode import episode_metrics
from ._params import WristParams
from ._simulate import (
    DEFAULT_DURATION,
    RIG_DELAY_TICKS,
    RIG_DT,
    RIG_NOISE_STD,
    make_scenario,
    pulse_wrench,
    simulate_many,
    stack_scenarios,
    step_reference,
)
from .controllers import CONTROLLER_NAMES, make_controller

__all__ = [
    "ADAPTATION_CASES",
    "HELD_OUT_CASES",
    "ROBUST_CRITERIA",
    "ROBUST_DIRECTIONS",
    "ROBUST_LOOPS",
    "HeldOutCase",
    "adaptation_effect",
    "format_adaptation",
    "format_robust",
    "robust_rows",
    "robust_scenarios",
    "robust_summary",
    "run_robust",
]


@dataclasses.dataclass(frozen=True)
class HeldOutCase:
    """One held-out case: a name, the per-spring stiffness factors (5,), the payload (kg), an
    optional push `(force N, start s, length s)` against the motion, the stiffness `drift` (the
    fraction lost linearly over the episode, `softwrist.Scenario`) and the episode's `duration`
    (s; None = the run's)."""

    name: str
    stiffness_scale: tuple[float, ...] = (1.0,) * 5
    payload: float = 0.0
    push: tuple[float, float, float] | None = None
    drift: float = 0.0
    duration: float | None = None


#: The held-out set (module docstring).
HELD_OUT_CASES: tuple[HeldOutCase, ...] = (
    HeldOutCase("scale_0.5", stiffness_scale=(0.5,) * 5),
    HeldOutCase("scale_1.5", stiffness_scale=(1.5,) * 5),
    HeldOutCase("springs_alternating_30pct", stiffness_scale=(1.3, 0.7, 1.3, 0.7, 1.3)),
    HeldOutCase("springs_base_weak_30pct", stiffness_scale=(0.7, 0.7, 1.0, 1.3, 1.3)),
    HeldOutCase("payload_0.3kg", payload=0.3),
    HeldOutCase("push_3N_0.5s_at_1.2s", push=(3.0, 1.2, 0.5)),
    HeldOutCase("drift_30pct_20s", drift=0.3, duration=20.0),
)
#: The steps every case is run on: (direction, angle deg).
ROBUST_DIRECTIONS: tuple[tuple[str, float], ...] = (("ulnar", 30.0), ("extension", 30.0))
#: The loops: name -> (dt s, delay ticks, noise m rms).
ROBUST_LOOPS: dict[str, tuple[float, int, float]] = {
    "1kHz": (1e-3, 0, 0.0),
    "rig": (RIG_DT, RIG_DELAY_TICKS, RIG_NOISE_STD),
}
#: Issue 9's targets on the held-out set.
ROBUST_CRITERIA = {"max_settling_time_s": 3.0, "max_steady_state_error_rad": 1e-3}


#: The held-out cases of the run's own length and without drift: one batch.
_PLAIN_CASES = tuple(c for c in HELD_OUT_CASES if c.duration is None and c.drift == 0)


def robust_scenarios(
    loop: str = "1kHz",
    *,
    cases: Sequence[HeldOutCase] = _PLAIN_CASES,
    directions: Sequence[tuple[str, float]] = ROBUST_DIRECTIONS,
    duration: float = DEFAULT_DURATION,
    seed: int = 0,
    orientation_tau: float = 0.0,
):
    """The held-out `cases` at one loop (a key of `ROBUST_LOOPS`) as one batched `Scenario`, in
    the order `[(case, direction) for direction in directions for case in cases]`; the noise
    of member `i` is seeded `seed + i`; `orientation_tau` (s, 0 = off) is the loops' correction
    of their measurement by the marker's orientation (`Scenario.orientation_tau`). The cases must share their drift and their duration
    (`case.duration`, else `duration`): one batch (default: every held-out case but the drift,
    which [`run_robust`][] runs as its own batch). **Returns** `(scenarios, labels)` with
    `labels` a list of `(case name, direction)`."""
    if loop not in ROBUST_LOOPS:
        raise ValueError(f"loop must be one of {sorted(ROBUST_LOOPS)}, got {loop!r}")
    if not (isinstance(duration, (int, float)) and math.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be a positive number of seconds, got {duration!r}")
    dt, delay, noise = ROBUST_LOOPS[loop]
    for direction, _ in directions:
        if direction not in DIRECTIONS:
            raise ValueError(f"direction must be one of {sorted(DIRECTIONS)}, got {direction!r}")
    kinds = {(c.duration or duration, c.drift) for c in cases}
    if len(kinds) != 1:
        raise ValueError(
            "cases of one batch must share duration and drift, got (duration, drift) "
            f"{sorted(kinds)}: run them as separate batches (run_robust does)"
        )
    ((duration, _),) = kinds
    members, labels = [], []
    for direction, angle in directions:
        if direction not in DIRECTIONS:
            raise ValueError(f"direction must be one of {sorted(DIRECTIONS)}, got {direction!r}")
        ref = step_reference(direction, angle, duration=duration, dt=dt)
        for case in cases:
            wrench = None
            if case.push is not None:
                force, start, length = case.push
                wrench = pulse_wrench(
                    ref.shape[0], dt, force=force, direction=OPPOSITE_DIRECTIONS[direction],
                    start=start, length=length,
                )  # fmt: skip
            members.append(
                make_scenario(
                    ref,
                    wrench=wrench,
                    stiffness_scale=np.asarray(case.stiffness_scale),
                    payload=case.payload,
                    noise_std=noise,
                    delay=delay,
                    seed=seed + len(members),
                    drift=case.drift,
                    orientation_tau=orientation_tau,
                )
            )
            labels.append((case.name, direction))
    return stack_scenarios(members), labels


def run_robust(
    controllers: Sequence[str] = CONTROLLER_NAMES,
    *,
    loops: Sequence[str] = tuple(ROBUST_LOOPS),
    params: WristParams | None = None,
    duration: float = DEFAULT_DURATION,
    cases: Sequence[HeldOutCase] = HELD_OUT_CASES,
    directions: Sequence[tuple[str, float]] = ROBUST_DIRECTIONS,
    make: Callable[[str, WristParams, float], Any] | None = None,
    progress: bool = False,
    orientation_tau: float = 0.0,
) -> dict[str, dict[str, Any]]:
    """Every controller on the held-out set at every loop (one vmapped batch per controller
    and loop). Controllers are designed on the nominal `params` (default `WristParams()`) and
    built by `make(name, params, dt)` (default `make_controller`); one that cannot be built for
    a loop (`ValueError`, e.g. a network shipped for another `dt`) is recorded as
    `{"available": False, "reason": ...}`. `orientation_tau` (s; 0 = off): every loop corrects
    its deflection measurement by the marker's orientation (`Scenario.orientation_tau`).

    **Returns** `{loop: {controller: {"available": True, "cases": [{"case", "direction",
    **episode_metrics}]}}}`.
    """
    params = WristParams() if params is None else params
    build = make or (lambda name, p, dt: make_controller(name, p, dt=dt))
    out: dict[str, dict[str, Any]] = {}
    jobs = [(loop, name) for loop in loops for name in controllers]
    if progress:
        from tqdm import tqdm

        jobs = tqdm(jobs, desc="held-out set", leave=False)
    # one batch per (duration, drift) group of cases; rows in the order of robust_scenarios
    groups: dict[tuple[float, float], list[HeldOutCase]] = {}
    for case in cases:
        groups.setdefault((case.duration or duration, case.drift), []).append(case)
    order = {
        (c.name, d): (i, j) for i, (d, _) in enumerate(directions) for j, c in enumerate(cases)
    }
    batches = {}
    for loop, name in jobs:
        if loop not in batches:
            batches[loop] = [
                robust_scenarios(
                    loop,
                    cases=g,
                    directions=directions,
                    duration=duration,
                    orientation_tau=orientation_tau,
                )
                for g in groups.values()
            ]
        try:
            ctrl = build(name, params, ROBUST_LOOPS[loop][0])
        except ValueError as err:
            out.setdefault(loop, {})[name] = {"available": False, "reason": str(err)}
            continue
        rows = []
        for scen, labels in batches[loop]:
            res = simulate_many(params, ctrl, scen)
            for i, (case, direction) in enumerate(labels):
                plane = DIRECTIONS[direction][0]
                rows.append({"case": case, "direction": direction,
                             **episode_metrics(res.member(i), plane)})  # fmt: skip
        rows.sort(key=lambda r: order[(r["case"], r["direction"])])
        out.setdefault(loop, {})[name] = {"available": True, "cases": rows}
    return out


def _worst(values):
    # None (never settled / not measured) ranks as the worst
    return None if any(v is None for v in values) or not values else float(max(values))


def _median(values):
    # None ranks above every number: the median is "never" only if most episodes never settle
    ranked = sorted(values, key=lambda v: (v is None, v if v is not None else 0.0))
    n = len(ranked)
    if n == 0:
        return None
    lo, hi = ranked[(n - 1) // 2], ranked[n // 2]
    if lo is None or hi is None:
        return None
    return float((lo + hi) / 2)


def _both_planes(row: dict[str, Any]) -> float | None:
    a, b = row["steady_state_error_rad"], row.get("other_plane_steady_state_error_rad")
    if a is None:
        return None
    return a if b is None else max(a, b)


def robust_summary(results: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Worst and median settling time (s; of the deflection the controllers regulate, and of
    the bending angle), steady-state error (rad: the bending angle; m: the disc-5 deflection)
    and RMSE (m) per loop and controller of [`run_robust`][]'s results, the number of diverged
    episodes and the failing cases of each criterion (`ROBUST_CRITERIA`). Settling is judged
    on the bending angle (`settling_time_angle_s`): the target is an angle, and off the nominal
    springs a loop can settle its deflection at another angle. The steady-state error in rad is the larger of
    the two planes' (`steady_state_error_rad` and `other_plane_steady_state_error_rad`): a hand
    left sagging in the plane not stepped fails the criterion too. A metric that is `None` in
    some episode (never settled, diverged) makes its worst `None` ("never"). `met` counts the
    episodes that meet all three criteria, `missed` lists the others (`case/direction`)."""
    crit = ROBUST_CRITERIA
    summary: dict[str, dict[str, Any]] = {}
    for loop, per in results.items():
        for name, entry in per.items():
            if not entry["available"]:
                summary.setdefault(loop, {})[name] = entry
                continue
            rows = entry["cases"]
            ts = [r["settling_time_s"] for r in rows]
            ts_angle = [r["settling_time_angle_s"] for r in rows]
            ss = [_both_planes(r) for r in rows]
            ss_m = [r["steady_state_error_m"] for r in rows]
            rmse = [r["rmse_m"] for r in rows]
            label = lambda r: f"{r['case']}/{r['direction']}"
            diverged = [label(r) for r in rows if r["status"] != "successful"]
            slow = [label(r) for r, t in zip(rows, ts_angle)
                    if t is None or t > crit["max_settling_time_s"]]  # fmt: skip
            off = [label(r) for r, e in zip(rows, ss)
                   if e is None or e > crit["max_steady_state_error_rad"]]  # fmt: skip
            failing = set(diverged) | set(slow) | set(off)
            missed = [label(r) for r in rows if label(r) in failing]
            summary.setdefault(loop, {})[name] = {
                "available": True,
                "episodes": len(rows),
                "met": len(rows) - len(missed),
                "diverged": len(diverged),
                "settling_time_s": {"worst": _worst(ts), "median": _median(ts)},
                "settling_time_angle_s": {"worst": _worst(ts_angle), "median": _median(ts_angle)},
                "steady_state_error_rad": {"worst": _worst(ss), "median": _median(ss)},
                "steady_state_error_m": {"worst": _worst(ss_m), "median": _median(ss_m)},
                "rmse_m": {"worst": _worst(rmse), "median": _median(rmse)},
                "failing": {
                    "diverged": diverged,
                    "settling_over_3s": slow,
                    "steady_state_over_1e-3rad": off,
                },
                "missed": missed,
                "meets_all": not missed,
            }
    return summary


#: The held-out cases on which adaptation has to show (issue 9): the scales and the drift.
ADAPTATION_CASES = ("scale_0.5", "scale_1.5", "drift_30pct_20s")


def adaptation_effect(
    results: dict[str, dict[str, Any]],
    adaptive: str = "nn_adaptive",
    fixed: str = "nn_ff",
    cases: Sequence[str] = ADAPTATION_CASES,
) -> dict[str, list[dict[str, Any]]]:
    """Does adaptation help? Per loop where both are available, for each episode of `cases` in
    [`run_robust`][]'s `results`: the RMSE (m) and the steady-state error (rad, the larger of
    the two planes) of `adaptive` (the shipped network's feed-forward loop with its model
    estimated online) over those of `fixed` (the same loop, adaptation off): a ratio below 1
    means adaptation helped.
    `None` where either episode diverged. **Returns** `{loop: [{"case", "direction",
    "adaptive_status", "fixed_status", "rmse_ratio", "steady_state_ratio"}]}`."""
    out: dict[str, list[dict[str, Any]]] = {}
    for loop, per in results.items():
        a, b = per.get(adaptive), per.get(fixed)
        if not (a and b and a["available"] and b["available"]):
            continue
        fixed_rows = {(r["case"], r["direction"]): r for r in b["cases"]}
        rows = []
        for ra in a["cases"]:
            rb = fixed_rows.get((ra["case"], ra["direction"]))
            if ra["case"] not in cases or rb is None:
                continue
            ok = ra["status"] == rb["status"] == "successful"
            rows.append({
                "case": ra["case"], "direction": ra["direction"],
                "adaptive_status": ra["status"], "fixed_status": rb["status"],
                "rmse_ratio": _ratio(ra["rmse_m"], rb["rmse_m"]) if ok else None,
                "steady_state_ratio": _ratio(_both_planes(ra), _both_planes(rb)) if ok else None,
            })  # fmt: skip
        out[loop] = rows
    return out


def _ratio(x: float | None, y: float | None) -> float | None:
    return None if x is None or y is None or y == 0 else x / y


def format_adaptation(
    effect: dict[str, list[dict[str, Any]]], adaptive: str = "nn_adaptive", fixed: str = "nn_ff"
) -> str:
    """[`adaptation_effect`][] (of `adaptive` against `fixed`) as Markdown, one table per
    loop."""
    lines: list[str] = []
    for loop, rows in effect.items():
        lines += [
            f"### adaptation on/off, loop `{loop}` ({adaptive} / {fixed}; < 1: adaptation helps)",
            "",
            "| case | direction | RMSE ratio | steady-state ratio | status (on / off) |",
            "|---|---|---|---|---|",
        ]
        for r in rows:
            f = lambda x: "-" if x is None else f"{x:.3g}"
            lines.append(
                f"| {r['case']} | {r['direction']} | {f(r['rmse_ratio'])} | "
                f"{f(r['steady_state_ratio'])} | {r['adaptive_status']} / {r['fixed_status']} |"
            )
        lines.append("")
    return "\n".join(lines)


def format_robust(summary: dict[str, dict[str, Any]]) -> str:
    """[`robust_summary`][] as Markdown: one table per loop, a row per controller."""

    def f(x, kind):
        if x is None:
            return "never"
        return f"{x:.2f}" if kind == "t" else f"{x:.1e}"

    lines = [
        "Held-out set (softwrist._robust): "
        + ", ".join(c.name for c in HELD_OUT_CASES)
        + " x "
        + ", ".join(f"{d} {a:g} deg" for d, a in ROBUST_DIRECTIONS),
        "",
    ]
    for loop, per in summary.items():
        lines += [f"### loop `{loop}`", ""]
        lines.append(
            "| controller | diverged | settling, angle worst / median (s) | settling, deflection "
            "worst / median (s) | ss error worst / median (rad) | ss error worst / median (m) | "
            "RMSE worst / median (m) | meets all |"
        )
        lines.append("|---|---|---|---|---|---|---|---|")
        for name, s in per.items():
            if not s["available"]:
                lines.append(f"| {name} | n/a: {s['reason']} | | | | | | |")
                continue
            t, e, r = s["settling_time_s"], s["steady_state_error_rad"], s["rmse_m"]
            em, ta = s["steady_state_error_m"], s["settling_time_angle_s"]
            lines.append(
                f"| {name} | {s['diverged']}/{s['episodes']} | {f(ta['worst'], 't')} / "
                f"{f(ta['median'], 't')} | {f(t['worst'], 't')} / "
                f"{f(t['median'], 't')} | {f(e['worst'], 'e')} / {f(e['median'], 'e')} | "
                f"{f(em['worst'], 'e')} / {f(em['median'], 'e')} | "
                f"{f(r['worst'], 'e')} / {f(r['median'], 'e')} | "
                f"{'yes' if s['meets_all'] else 'no'} |"
            )
        lines.append("")
    return "\n".join(lines)


def robust_rows(summary: dict[str, dict[str, Any]]) -> tuple[list[str], list[list[Any]]]:
    """[`robust_summary`][] as `(header, rows)` for a table (one row per loop and controller;
    `None` = never settled / diverged / unavailable)."""
    header = ["loop", "controller", "diverged", "angle settling worst (s)",
              "angle settling median (s)", "deflection settling worst (s)",
              "deflection settling median (s)", "ss error worst (rad)", "ss error median (rad)",
              "ss error worst (m)", "ss error median (m)", "meets all"]  # fmt: skip
    rows: list[list[Any]] = []
    for loop, per in summary.items():
        for name, s in per.items():
            if not s["available"]:
                rows.append([loop, name, "n/a", *[None] * 8, "n/a"])
                continue
            ta, t = s["settling_time_angle_s"], s["settling_time_s"]
            e, m = s["steady_state_error_rad"], s["steady_state_error_m"]
            rows.append([loop, name, f"{s['diverged']}/{s['episodes']}", ta["worst"],
                         ta["median"], t["worst"], t["median"], e["worst"], e["median"],
                         m["worst"], m["median"], "yes" if s["meets_all"] else "no"])  # fmt: skip
    return header, rows
