"""Figures and tables of the controller comparison: the step response (the paper's Fig. 6),
Table 2 at both loop rates beside the paper's numbers, the design margins and the stiffness
sweep; plus the rig-rate comparison the tables need."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from .._compare import _PAPER_NAMES, PAPER_TABLE2, SCENARIO_NAMES
from .._simulate import RIG_DELAY_TICKS, RIG_DT, RIG_NOISE_STD
from ._save import new_figure

__all__ = [
    "RATES",
    "design_margin_rows",
    "design_margins",
    "rate_comparison",
    "rates_figure",
    "step_response_figure",
    "stiffness_sweep_figure",
    "table2_rows",
]

#: the two loops of the comparison: label -> (controller period s, measurement delay ticks,
#: measurement noise m rms). `"rig"` is the camera loop of `softwrist.rig_scenario`.
RATES: dict[str, tuple[float, int, float]] = {
    "1 kHz": (1e-3, 0, 0.0),
    f"rig {1 / RIG_DT:g} Hz": (RIG_DT, RIG_DELAY_TICKS, RIG_NOISE_STD),
}


def step_response_figure(results: Mapping[str, Any], *, plane: int, title: str = "") -> Figure:
    """Fig. 6: (a) the tip deflection (mm) of each controller against the reference, (b) the
    error `y_d - y` (mm), against time (s).

    **Arguments:** `results`: controller name -> an unbatched `softwrist.SimulationResult`
    (all on the same reference); `plane`: 0 (radial/ulnar) or 1 (extension/flexion); `title`.
    """
    fig = new_figure((8.0, 6.0))
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    for k, (name, res) in enumerate(results.items()):
        t = np.asarray(res.time)
        y = np.asarray(res.tip_deflection)[:, plane] * 1e3
        yd = np.asarray(res.reference_deflection)[:, plane] * 1e3
        if k == 0:
            ax1.plot(t, yd, "k--", lw=1, label="reference")
        ax1.plot(t, y, label=name)
        ax2.plot(t, yd - y, label=name)
    ax1.set_ylabel("tip deflection [mm]")
    ax1.set_title(f"(a) response and reference{': ' + title if title else ''}")
    ax1.legend(fontsize=8)
    ax2.axhline(0.0, color="k", lw=0.6, label="zero error")
    ax2.set_ylabel("error y_d - y [mm]")
    ax2.set_xlabel("time [s]")
    ax2.set_title("(b) error in deflection")
    ax2.legend(fontsize=8)
    return fig


def rate_comparison(
    rate: str,
    *,
    direction: str = "ulnar",
    angle_deg: float = 30.0,
    duration: float = 5.0,
    controllers: Sequence[str] | None = None,
    params=None,
    scenarios: Sequence[str] = SCENARIO_NAMES,
    records: dict[str, Any] | None = None,
) -> dict[str, dict[str, dict[str, Any]]]:
    """Table 2 at one loop of [`RATES`][]: every controller on the scenarios of
    `softwrist.comparison_scenarios` sampled at that loop's period, with its measurement delay
    and noise (`"1 kHz"` is exactly `softwrist.run_comparison`). If `records` is a dict it
    receives, per controller that ran, the unbatched `SimulationResult` of the first scenario
    (`scenarios[0]`), e.g. for [`step_response_figure`][].

    **Returns** `{scenario: {controller: metrics}}` as `run_comparison`; a controller that cannot
    run at the loop (a shipped network made for another period) gets
    `{"status": "unavailable", "reason": ...}` instead of metrics.
    """
    from .._compare import comparison_scenarios
    from .._conventions import DIRECTIONS
    from .._episode import episode_metrics
    from .._params import WristParams
    from .._simulate import Scenario, simulate_many
    from ..controllers import CONTROLLER_NAMES, make_controller

    if rate not in RATES:
        raise ValueError(f"rate must be one of {list(RATES)}, got {rate!r}")
    dt, delay, noise = RATES[rate]
    params = WristParams() if params is None else params
    names = tuple(CONTROLLER_NAMES if controllers is None else controllers)
    batch = comparison_scenarios(direction, angle_deg, duration=duration, dt=dt)
    if delay or noise:  # the rig's camera: rebuild the batch (`delay` is a static field)
        import jax.numpy as jnp

        b = batch.reference.shape[0]
        batch = Scenario(
            reference=batch.reference, wrench=batch.wrench,
            stiffness_scale=batch.stiffness_scale, payload=batch.payload,
            noise_std=jnp.full((b,), noise), prefilter=batch.prefilter,
            prefilter_omega=batch.prefilter_omega, prefilter_zeta=batch.prefilter_zeta,
            key=batch.key, delay=delay, hold=batch.hold, drift=batch.drift,
            orientation_tau=batch.orientation_tau,
        )  # fmt: skip
    keep = [SCENARIO_NAMES.index(s) for s in scenarios]
    plane = DIRECTIONS[direction][0]
    out: dict[str, dict[str, dict[str, Any]]] = {s: {} for s in scenarios}
    for name in names:
        try:
            ctrl = make_controller(name, params, dt=dt)
        except ValueError as err:
            for s in scenarios:
                out[s][name] = {"status": "unavailable", "reason": str(err)}
            continue
        res = simulate_many(params, ctrl, batch)
        for s, i in zip(scenarios, keep):
            out[s][name] = episode_metrics(res.member(i), plane)
        if records is not None:
            records[name] = res.member(keep[0])
    return out


_TABLE2_COLUMNS = (
    ("rmse_m", "RMSE (m)"),
    ("settling_time_s", "settling time (s)"),
    ("steady_state_error_m", "steady-state error (m)"),
    ("steady_state_error_rad", "steady-state error (rad)"),
)


def table2_rows(
    tables: Mapping[str, Mapping[str, Mapping[str, Mapping[str, Any]]]],
) -> tuple[list[str], list[list[Any]]]:
    """Table 2 as one long table: a row per (rate, scenario, controller) with our RMSE,
    settling time and steady-state errors, the episode status, and the paper's Table 2 value
    for that controller where the paper has one (its own, unpublished model: a reference).

    **Arguments:** `tables`: rate label -> `{scenario: {controller: metrics}}` (as
    [`rate_comparison`][] or `softwrist.run_comparison` returns it).

    **Returns:** `(header, rows)` for `save_table`.
    """
    header = ["rate", "scenario", "controller", *(label for _, label in _TABLE2_COLUMNS),
              "status", "paper controller", "paper RMSE", "paper settling time (s)",
              "paper steady-state error"]  # fmt: skip
    rows: list[list[Any]] = []
    for rate, table in tables.items():
        for scenario, per in table.items():
            for name, m in per.items():
                paper = PAPER_TABLE2.get(name)
                ours = [m.get(key) for key, _ in _TABLE2_COLUMNS]
                ref = (
                    [_PAPER_NAMES[name], paper["rmse"], paper["settling_time_s"],
                     paper["steady_state_error"]]
                    if paper is not None and scenario == "nominal"
                    else [None, None, None, None]
                )  # fmt: skip
                rows.append([rate, scenario, name, *ours, m.get("status"), *ref])
    return header, rows


def rates_figure(
    tables: Mapping[str, Mapping[str, Mapping[str, Mapping[str, Any]]]],
    *,
    scenarios: Sequence[str] = ("nominal", "disturbance"),
) -> Figure:
    """Settling time (s) and steady-state error (rad, log) of every controller, grouped bars
    per loop rate, one row per scenario; a missing bar: the controller is unavailable at that
    rate or never settled (its Table-2 cell says which)."""
    fig = new_figure((12.0, 3.4 * len(scenarios)))
    axes = np.asarray(fig.subplots(len(scenarios), 2, squeeze=False))
    rates = list(tables)
    width = 0.8 / max(1, len(rates))
    for r, scenario in enumerate(scenarios):
        names = list(dict.fromkeys(n for t in tables.values() for n in t[scenario]))
        x = np.arange(len(names))
        for j, rate in enumerate(rates):
            per = tables[rate][scenario]
            for c, (key, label, log) in enumerate(
                (("settling_time_s", "settling time [s]", False),
                 ("steady_state_error_rad", "steady-state error [rad]", True))
            ):  # fmt: skip
                vals = np.array([
                    np.nan if per.get(n, {}).get(key) is None else float(per[n][key])
                    for n in names
                ])  # fmt: skip
                ax = axes[r, c]
                ax.bar(x + (j - (len(rates) - 1) / 2) * width, vals, width, label=rate)  # fmt: skip
                ax.set_xticks(x, names, rotation=30, fontsize=8)
                ax.set_ylabel(label)
                if log:
                    ax.set_yscale("log")
                ax.set_title(f"{scenario}: {label.split(' [')[0]}", fontsize=10)
                ax.legend(fontsize=7)
    return fig


def design_margin_rows(loops: Sequence[Mapping[str, Any]]) -> tuple[list[str], list[list[Any]]]:
    """The margins of `softwrist design` (`softwrist._design.design_all`, one dict per loop) as
    a table: a row per (loop, design) with Ms, gain margin (dB), phase margin (deg), delay
    margin (ms), the slowest closed-loop pole (rad/s) and the settling time / steady-state
    error of its nonlinear 30 deg step."""
    header = ["loop", "design", "stable", "Ms", "GM (dB)", "PM (deg)", "delay margin (ms)",
              "slowest pole (rad/s)", "settling (s)", "ss error (m)"]  # fmt: skip
    rows: list[list[Any]] = []
    for loop in loops:
        label = f"{1 / loop['dt']:g} Hz, {loop['delay_ticks']} ticks, {loop['noise_m'] * 1e3:g} mm"
        for key, d in loop.items():
            if not isinstance(d, dict):
                continue
            poles = d.get("closed_loop_poles_s") or []
            slow = f"{poles[0][0]:.3g}{poles[0][1]:+.3g}j" if poles else None
            step = d.get("step", {})
            rows.append([label, key, d.get("stable"), d.get("ms"), d.get("gain_margin_db"),
                         d.get("phase_margin_deg"), 1e3 * d["delay_margin_s"]
                         if d.get("delay_margin_s") is not None else None, slow,
                         step.get("settling_s"), step.get("ss_error_m")])  # fmt: skip
    return header, rows


def stiffness_sweep_figure(scales: Sequence[float], results: Mapping[str, Sequence[Any]]) -> Figure:
    """Steady-state error (rad, log) and settling time (s) of every controller against a common
    spring-stiffness scale; `results` controller -> one metrics dict (or `None`) per scale; gaps:
    never settled or unavailable."""
    fig = new_figure((10.0, 4.0))
    ax1, ax2 = fig.subplots(1, 2)
    s = np.asarray(scales, float)

    def col(rows: Sequence[Any], key: str) -> np.ndarray:
        return np.array([np.nan if (r is None or r.get(key) is None) else r[key] for r in rows])

    for name, rows in results.items():
        ax1.semilogy(s, col(rows, "steady_state_error_rad"), "o-", ms=3, label=name)
        ax2.plot(s, col(rows, "settling_time_s"), "o-", ms=3, label=name)
    ax1.set_xlabel("spring stiffness scale s")
    ax1.set_ylabel("steady-state error [rad]")
    ax1.set_title("steady-state error")
    ax2.set_xlabel("spring stiffness scale s")
    ax2.set_ylabel("settling time (2 %) [s]")
    ax2.set_title("settling time")
    ax1.legend(fontsize=8)
    return fig


def design_margins(params=None, *, search: bool = True) -> list[dict[str, Any]]:
    """The loop margins behind `softwrist design`, at 1 kHz and at the rig's loop.

    **Arguments:** `params` (default `WristParams()`); `search`: `True` runs every design of
    `softwrist design` (`softwrist._design.design_all`: PID on the marker and on disc 5, SMC,
    LQG, each with a nonlinear 30 deg step; minutes); `False` takes the margins of the
    registry's shipped designs as they are (no search, no simulation; seconds): the PID on the
    marker and on disc 5 (`pid_default_*`), the SMC's boundary-layer interior on disc 5
    (`smc_default_deflection`) and the LQG on the output it was designed for
    (`lqg_default_<output>`), and the shipped networks linearised at the holding currents of
    the nominal poses (`<name>_linearised_deflection`, or `_point` for a network of a point on
    the hand: the operating point of least gain margin, all of them under `operating_points`;
    `softwrist._design.network_margins`). MRAC
    has no fixed linear loop to take margins of.

    **Returns:** one dict per loop with `dt` (s), `delay_ticks`, `noise_m` and one entry per
    design (the `summary()` of its margins, plus `step` figures when searched), as
    [`design_margin_rows`][] reads it.

    **Raises** `ValueError` when float64 is off: the modal model would be built in float32,
    and the margins move in their third digit (the 1 kHz PID's phase margin 45.30 deg against
    45.32, measured 2026-12-23).
    """
    from .._x64 import require_float64

    require_float64()
    from .._design import (
        design_all,
        lqg_controller,
        pid_margins,
        shipped_network_margins,
        smc_interior_gains,
    )
    from .._lti import DiscreteSS, loop_margins
    from .._params import WristParams
    from ..controllers import PointOutput, SlidingMode, SmoothedReference, make_controller
    from ..controllers._designs import LQG_DESIGNS, design_for
    from ..controllers._lqg import LQG_DEFAULTS, lqg_matrices

    params = WristParams() if params is None else params
    loops = []
    for dt, delay, noise in RATES.values():
        if search:
            loops.append(design_all(params, dt, delay, noise))
            continue
        pid = make_controller("pid", params, dt=dt)
        entry: dict[str, Any] = {"dt": dt, "delay_ticks": delay, "noise_m": noise}
        if isinstance(pid, PointOutput):  # the rig's: on a point of the hand, its own loop
            gains = [float(getattr(pid.inner, k)) for k in ("kp", "ki", "kd", "tau_d")]
            m = pid_margins(params, *gains, dt, delay, "marker", float(pid.offset))
            entry["pid_default_point"] = m.summary()
        else:
            gains = [float(getattr(pid, k)) for k in ("kp", "ki", "kd", "tau_d")]
            for output in ("marker", "deflection"):
                m = pid_margins(params, *gains, dt, delay, output)
                entry[f"pid_default_{output}"] = m.summary()
        smc = make_controller("smc", params, dt=dt)
        if isinstance(smc, SmoothedReference):  # the rig's: the reference path, not the loop
            smc = smc.inner
        assert isinstance(smc, SlidingMode)
        eta = float(smc.k) / float(smc.phi)  # the layer's bandwidth, phi = k / eta
        interior = smc_interior_gains(smc.model, float(smc.lam), eta, float(smc.zeta))
        entry["smc_default_deflection"] = pid_margins(
            params, *interior, float(smc.tau_d), dt, delay, "deflection"
        ).summary()
        lqg = design_for(LQG_DESIGNS, dt)
        if lqg is not None:
            w = {**LQG_DEFAULTS, **lqg}  # the weights the registry's LQG is built with
            out = w.get("output", "marker")
            mats = lqg_matrices(params, dt, w.get("delay", 0), out, w.get("offset"), w["q_y"],
                                w["q_i"], w["r"], w["w"], w["noise"])  # fmt: skip
            plant = DiscreteSS(a=mats["a"], b=mats["b"], c=mats["c"], d=np.zeros((1, 1)), dt=dt)
            entry[f"lqg_default_{out}"] = loop_margins(lqg_controller(mats, dt), plant).summary()
        # linearised at each holding current of the nominal poses; the table shows the
        # operating point of least gain margin, the entry keeps them all
        entry.update(shipped_network_margins(params, dt, delay))
        loops.append(entry)
    return loops
