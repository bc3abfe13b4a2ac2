"""`AdaptiveFeedforward` on `nn_e2e` against the same loop with adaptation off, on the design set
(training-set plants) and on the held-out adaptation cases, at both loops
(benchmarks/adaptive-ff-2026-12-24.md).

Run: `python benchmarks/adaptive_ff.py [out.json]`. The loops are the registry's `nn_adaptive`
and `nn_ff` (`ADAPTIVE_FF_DESIGNS`): at 1 kHz the shipped `FEEDFORWARD_REFERENCE` (10 rad/s,
zeta 0.9); at the rig's loop 5 rad/s, zeta 1 (its delay and noise do not allow the faster one),
with the estimator told the rig's delay.
"""

from __future__ import annotations

import json
import sys

import jax

import softwrist as sw
from softwrist._robust import HELD_OUT_CASES, ROBUST_LOOPS, HeldOutCase, run_robust
from softwrist.controllers import make_controller

DESIGN = (
    HeldOutCase("nominal"),
    HeldOutCase("scale_0.7", stiffness_scale=(0.7,) * 5),
    HeldOutCase("scale_1.3", stiffness_scale=(1.3,) * 5),
    HeldOutCase("payload_0.2kg", payload=0.2),
    HeldOutCase("springs_alternating_20pct", stiffness_scale=(1.2, 0.8, 1.2, 0.8, 1.2)),
)
HELD = tuple(c for c in HELD_OUT_CASES if c.name in ("scale_0.5", "scale_1.5", "drift_30pct_20s"))
METRICS = (
    "rmse_m", "tracking_rmse_m", "settling_time_s", "overshoot_pct",
    "steady_state_error_m", "steady_state_error_rad",
)  # fmt: skip


def make(name: str, params, dt: float):
    """The registry's loop with adaptation on (`nn_adaptive`) or off (`nn_ff`)."""
    return make_controller("nn_adaptive" if name == "on" else "nn_ff", params, dt=dt)


def main(out: str | None = None) -> dict:
    jax.config.update("jax_enable_x64", True)  # as the softwrist command runs
    record: dict = {"what": __doc__.splitlines()[0], "sets": {}}
    for label, cases in (("design", DESIGN), ("held_out", HELD)):
        res = run_robust(["off", "on"], loops=tuple(ROBUST_LOOPS), params=sw.WristParams(),
                         cases=cases, make=make)  # fmt: skip
        rows = []
        for loop, per in res.items():
            for a, b in zip(per["off"]["cases"], per["on"]["cases"], strict=True):
                rows.append({"loop": loop, "case": a["case"], "direction": a["direction"],
                             "off": {k: a[k] for k in METRICS}, "on": {k: b[k] for k in METRICS},
                             "status": [a["status"], b["status"]]})  # fmt: skip
                ratio = lambda k, a=a, b=b: (
                    b[k] / a[k] if a[k] and b[k] is not None else float("nan")
                )
                print(
                    f"{label:>8} {loop:>4} {a['case']:>26} {a['direction']:>9}: "
                    f"RMSE x{ratio('rmse_m'):.3f}, ss (m) x{ratio('steady_state_error_m'):.3f}, "
                    f"ss (rad) x{ratio('steady_state_error_rad'):.3f}, settling "
                    f"{a['settling_time_s']} -> {b['settling_time_s']}, overshoot "
                    f"{a['overshoot_pct']:.1f} -> {b['overshoot_pct']:.1f} %, {b['status']}"
                )
        record["sets"][label] = rows
    if out:
        from softwrist._atomic import atomic_open

        with atomic_open(out, "w") as f:
            json.dump(record, f, indent=1)
    return record


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else None)
