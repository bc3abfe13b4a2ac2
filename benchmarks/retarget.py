"""`AdaptiveFeedforward(retarget=True)` (the target deflection placed for the estimated springs)
against the same loop without it and with adaptation off, on the design set (the
training-set plants and pushes of `ADAPTIVE_FF_DESIGNS`' choice) and on the whole held-out set, at both loops
(benchmarks/retarget-2026-12-24.md).

Run: `python benchmarks/retarget.py [out.json]`. The loops are those of
`benchmarks/adaptive_ff.py` (`nn_ff` / `nn_adaptive` as registered); `retarget` is
`nn_adaptive` with retargeting on and its default window. Float64, as the softwrist command.
"""

from __future__ import annotations

import json
import sys

import jax
import numpy as np

import softwrist as sw
from softwrist._design import design_set
from softwrist._robust import HELD_OUT_CASES, ROBUST_LOOPS, HeldOutCase, run_robust
from softwrist.controllers import make_controller


def design_cases() -> tuple[HeldOutCase, ...]:
    """The design set of `ADAPTIVE_FF_DESIGNS`' rig choice: the nominal plant, the 12 plants
    of `softwrist._design.design_set` and the training's 2 N push for 0.3 s at 1.5 s and at
    2 s, 6 s each."""
    p = sw.WristParams()
    k, m = np.asarray(p.spring_stiffness), float(p.hand_mass)
    cases = [HeldOutCase("nominal", duration=6.0)]
    for i, q in enumerate(design_set(p)):
        scale = tuple(float(v) for v in np.asarray(q.spring_stiffness) / k)
        cases.append(HeldOutCase(f"design_{i}", stiffness_scale=scale,
                                 payload=float(q.hand_mass) - m, duration=6.0))  # fmt: skip
    for t in (1.5, 2.0):
        cases.append(HeldOutCase(f"push_2N_0.3s_at_{t}s", push=(2.0, t, 0.3), duration=6.0))
    return tuple(cases)


VARIANTS = ("off", "adaptive", "retarget")
METRICS = (
    "rmse_m", "settling_time_angle_s", "steady_state_error_m", "steady_state_error_rad",
    "other_plane_steady_state_error_rad",
)  # fmt: skip


def make(name: str, params, dt: float):
    """The registry's loops: `nn_ff`, `nn_adaptive`, and `nn_adaptive` with retargeting."""
    ctrl = make_controller("nn_ff" if name == "off" else "nn_adaptive", params, dt=dt)
    return ctrl.with_retarget(params) if name == "retarget" else ctrl


def main(out: str | None = None) -> dict:
    jax.config.update("jax_enable_x64", True)  # as the softwrist command runs
    record: dict = {"what": __doc__.splitlines()[0], "variants": VARIANTS, "sets": {}}
    for label, cases in (("design", design_cases()), ("held_out", HELD_OUT_CASES)):
        res = run_robust(VARIANTS, loops=tuple(ROBUST_LOOPS), params=sw.WristParams(),
                         cases=cases, make=make)  # fmt: skip
        rows = []
        for loop, per in res.items():
            for rs in zip(*(per[v]["cases"] for v in VARIANTS), strict=True):
                row = {"loop": loop, "case": rs[0]["case"], "direction": rs[0]["direction"]}
                row.update({v: {k: r[k] for k in METRICS} for v, r in zip(VARIANTS, rs)})
                rows.append(row)

                def f(k, rs=rs):
                    return " / ".join("never" if r[k] is None else f"{r[k]:.2g}" for r in rs)

                print(f"{label:>8} {loop:>4} {row['case']:>26} {row['direction']:>9}: "
                      f"ss {f('steady_state_error_rad')} rad, RMSE {f('rmse_m')} m, "
                      f"settling {f('settling_time_angle_s')} s")  # fmt: skip
        record["sets"][label] = rows
    if out:
        from softwrist._atomic import atomic_open

        with atomic_open(out, "w") as fh:
            json.dump(record, fh, indent=1)
    return record


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else None)
