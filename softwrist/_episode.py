"""The one step-metric function, for simulation, hardware-in-the-loop and rig records alike.

[`episode_metrics`][] of one episode, on the plane of motion, from [`softwrist.metrics.step_info`][]
(MATLAB `stepinfo` definitions, 2 % band of the step size): `rmse_m` (RMS of `y_d - y` over the
record, tip deflection, m), `tracking_rmse_m` (RMS of `y_m - y`, the second-order reference model
of `softwrist._simulate`, m; `None` for records without it, e.g. a rig log), `settling_time_s`,
`settling_time_own_final_s` (the same 2 % band, but around the response's *own* final value, the
mean of its last 5 %: MATLAB `stepinfo`'s default for data, and what the paper's settling times
imply; a response that settles with an offset settles here but not in `settling_time_s`),
`settling_time_angle_s` (the same 2 % band on the bending angle about the target angle, the
step from the first sample's angle: what a user who asked for an angle sees; it differs from
`settling_time_s` off the nominal springs, where the nominal deflection of the target is
another angle, most of all for a loop that corrects its measurement by the marker's
orientation, `Scenario.orientation_tau`),
`rise_time_s` (10-90 %), `overshoot_pct`, `steady_state_error_m` (tip deflection) and
`steady_state_error_rad` (bending angle; both `|reference - output|` averaged over the final 5 %
of the record), `other_plane_peak_error_rad` and `other_plane_steady_state_error_rad` (the
other plane, the one not scored above: the largest `|reference - output|` bending angle over the
record and its mean over the final 5 %; it shows a controller that lets the hand sag or couples
the planes, which the step metrics of the plane of motion cannot see), and `status`. The settling band and the rise levels are placed on the
*reference* (`y_final` = the final reference deflection, `y_init` = the first sample), so a
response with a steady-state error above 2 % of the step never counts as settled. A response
that never settles or never reaches 90 % has `settling_time_s` / `rise_time_s` = `None` (JSON
`null`); a reference that returns to its start (the "-2" motions) has `None` for settling, rise
and overshoot. An episode whose `status` is not `successful` (diverged or non-finite) has `None`
for every metric and says so in `status`; a record that holds NaN or inf without saying so is a
`ValueError`: no NaN turns silently into `None`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ._metrics import step_info
from ._simulate import SimulationResult, status_names
from ._trajlog import Trajectory

__all__ = ["METRIC_KEYS", "episode_metrics"]

METRIC_KEYS = (
    "rmse_m",
    "tracking_rmse_m",
    "settling_time_s",
    "settling_time_own_final_s",
    "settling_time_angle_s",
    "rise_time_s",
    "overshoot_pct",
    "steady_state_error_m",
    "steady_state_error_rad",
    "other_plane_peak_error_rad",
    "other_plane_steady_state_error_rad",
)


def _finite_or_none(x: float | None) -> float | None:
    if x is None or not math.isfinite(x):
        return None
    return float(x)


def episode_metrics(record: SimulationResult | Trajectory, plane: int) -> dict[str, Any]:
    """The `METRIC_KEYS` and `status` of one (unbatched) episode in `plane` (0 or 1); see the
    module docstring. `record` is a `SimulationResult` or a `Trajectory` carrying the extra
    `reference_deflection` (every record softwrist writes does). **Raises** `ValueError` for a
    batched result, a bad plane, a record without `reference_deflection`, or non-finite values in
    a record whose status does not account for them."""
    if plane not in (0, 1):
        raise ValueError(f"plane must be 0 or 1, got {plane!r}")
    # only the fields the metrics read: a sweep need not transfer currents or tensions
    if isinstance(record, SimulationResult):
        if np.asarray(record.time).ndim != 1:
            raise ValueError(
                f"episode_metrics takes one episode, got time of shape {np.shape(record.time)}"
            )
        status = str(status_names(record.status))
        t = np.asarray(record.time, dtype=float)
        tip, angles, reference = (
            np.asarray(x, dtype=float)
            for x in (record.tip_deflection, record.angles, record.reference)
        )
        ref_defl, ref_model = (
            np.asarray(record.reference_deflection, dtype=float),
            np.asarray(record.reference_model, dtype=float),
        )
    elif isinstance(record, Trajectory):
        status = str(record.header.get("metadata", {}).get("status", "successful"))
        if "reference_deflection" not in record.extras:
            raise ValueError(
                "the record has no `reference_deflection` extra (m), which the metrics are measured against"
            )
        t, tip, angles, reference = (
            record.time,
            record.tip_deflection,
            record.angles,
            record.reference,
        )
        ref_defl = np.asarray(record.extras["reference_deflection"], dtype=float)
        ref_model = record.extras.get("reference_model")
        ref_model = None if ref_model is None else np.asarray(ref_model, dtype=float)
    else:
        raise ValueError(
            f"record must be a SimulationResult or a Trajectory, got {type(record).__name__}"
        )
    if status != "successful":
        return {**dict.fromkeys(METRIC_KEYS), "status": status}
    y, r, ang = tip[:, plane], ref_defl[:, plane], angles[:, plane]
    ym = None if ref_model is None else ref_model[:, plane]
    for name, a in (("tip_deflection", y), ("angles", ang), ("reference_deflection", r)):
        if not np.all(np.isfinite(a)):
            raise ValueError(f"the record's `{name}` holds NaN or inf but its status is {status!r}")
    window = t >= t[-1] - 0.05 * (t[-1] - t[0])
    final = abs(float(np.mean(r[window]) - np.mean(y[window])))

    def rms(e):
        return float(np.sqrt(np.mean(e**2)))

    no_step = abs(float(r[-1]) - float(y[0])) <= 1e-12
    if no_step:
        # no net step (a there-and-back motion): the step metrics are undefined
        info: dict[str, Any] = {"rmse": rms(r - y), "tracking_rmse": None if ym is None else rms(ym - y),
                "settling_time": None, "rise_time": None, "overshoot": None}  # fmt: skip
        own = None
    else:
        info = step_info(t, y, r, y_init=float(y[0]), y_final=float(r[-1]), reference_model=ym)
        own_final = float(np.mean(y[window]))
        own = (
            step_info(t, y, r, y_init=float(y[0]), y_final=own_final)["settling_time"]
            if abs(own_final - y[0]) > 1e-12
            else None
        )
    ref_ang = reference[:, plane]
    ss_rad = abs(float(np.mean(ref_ang[window]) - np.mean(ang[window])))
    if no_step or abs(float(ref_ang[-1]) - float(ang[0])) <= 1e-12:
        angle_settling = None  # no net step (see above)
    else:
        angle_settling = step_info(
            t, ang, ref_ang, y_init=float(ang[0]), y_final=float(ref_ang[-1])
        )["settling_time"]
    other = 1 - plane
    other_err = reference[:, other] - angles[:, other]
    if not np.all(np.isfinite(other_err)):
        raise ValueError(f"the record's `angles` hold NaN or inf but its status is {status!r}")
    return {
        "rmse_m": float(info["rmse"]),
        "tracking_rmse_m": _finite_or_none(info.get("tracking_rmse")),
        "settling_time_s": _finite_or_none(info["settling_time"]),
        "settling_time_own_final_s": _finite_or_none(own),
        "settling_time_angle_s": _finite_or_none(angle_settling),
        "rise_time_s": _finite_or_none(info["rise_time"]),
        "overshoot_pct": _finite_or_none(info["overshoot"]),
        "steady_state_error_m": float(final),
        "steady_state_error_rad": ss_rad,
        "other_plane_peak_error_rad": float(np.max(np.abs(other_err))),
        "other_plane_steady_state_error_rad": abs(float(np.mean(other_err[window]))),
        "status": status,
    }
