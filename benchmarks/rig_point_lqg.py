"""The rig's LQG on a point of the hand against the disc-5 design it replaced
(benchmarks/rig-point-lqg-2026-12-24.md).

1. The choice: `softwrist._design.design_point_lqg` on the credible preset (the robust grid of
   `design_lqg` for each point of `POINT_OFFSETS`, training-set plants only, the 0.025 A
   noise-current bound), checked against the shipped `LQG_DESIGNS[RIG_DT]`.
2. The nonlinear design set of the orientation trim (nominal, 0.7x, 1.3x, 0.2 kg, the
   training's 2 N push, a 15 % drift over 20 s; 30 deg ulnar and extension steps) at the
   rig's loop with `orientation_tau` 0.5 s: the episodes that meet both criteria.
3. The held-out set (`softwrist._robust.HELD_OUT_CASES`), run after the choice, with the
   correction (tau 0.5 s) and without it.

Run: `python benchmarks/rig_point_lqg.py [out.json]` (about 10 min on 2 cores). Float64.
"""

from __future__ import annotations

import json
import sys

import jax

jax.config.update("jax_enable_x64", True)

from softwrist import WristParams  # noqa: E402
from softwrist._atomic import atomic_open  # noqa: E402
from softwrist._design import design_point_lqg  # noqa: E402
from softwrist._robust import HELD_OUT_CASES, HeldOutCase, robust_summary, run_robust  # noqa: E402
from softwrist.controllers import LQG  # noqa: E402
from softwrist.controllers._designs import LQG_DESIGNS, RIG_DT, RIG_LQG_DISC5  # noqa: E402

DESIGN_CASES = (
    HeldOutCase("nominal"),
    HeldOutCase("scale_0.7", stiffness_scale=(0.7,) * 5),
    HeldOutCase("scale_1.3", stiffness_scale=(1.3,) * 5),
    HeldOutCase("payload_0.2kg", payload=0.2),
    HeldOutCase("push_2N_0.3s_at_1.5s", push=(2.0, 1.5, 0.3)),
    HeldOutCase("drift_15pct_20s", drift=0.15, duration=20.0),
)
DESIGNS = {"lqg_point": LQG_DESIGNS[RIG_DT], "lqg_disc5": RIG_LQG_DISC5}


def _rows(cases, tau: float) -> dict:
    def make(name, p, dt):
        return LQG(p, dt=dt, **DESIGNS[name])

    res = run_robust(list(DESIGNS), loops=("rig",), cases=cases, make=make, orientation_tau=tau)
    out = {}
    for name, s in robust_summary(res)["rig"].items():
        f = s["failing"]
        out[name] = {
            "met": s["met"], "episodes": s["episodes"], "failing": sorted(s["missed"]),
            "diverged": f["diverged"],
            "worst_settling_s": s["settling_time_angle_s"]["worst"],
            "median_settling_s": s["settling_time_angle_s"]["median"],
            "worst_steady_state_rad": s["steady_state_error_rad"]["worst"],
            "median_steady_state_rad": s["steady_state_error_rad"]["median"],
            "cases": res["rig"][name]["cases"],
        }  # fmt: skip
        print(f"  {name}: {out[name]['met']}/{out[name]['episodes']}, worst settling "
              f"{out[name]['worst_settling_s']}, worst ss {out[name]['worst_steady_state_rad']}, "
              f"failing {out[name]['failing']}", flush=True)  # fmt: skip
    return out


def main(out: str | None = None) -> dict:
    record: dict = {"what": __doc__.splitlines()[0]}
    design, rows = design_point_lqg(WristParams())
    shipped = LQG_DESIGNS[RIG_DT]
    record["choice"] = {"rows": rows, "chosen": design.summary(),
                        "matches_shipped": all(abs(getattr(design, k) - shipped[k])
                                               <= 1e-9 * abs(shipped[k])
                                               for k in ("q_y", "q_i", "w", "offset", "noise"))}  # fmt: skip
    print(f"choice: {design.offset * 1e3:g} mm, worst linear settling {design.worst_settling_s} s; "
          f"matches the shipped design: {record['choice']['matches_shipped']}", flush=True)  # fmt: skip
    print("design set, tau 0.5 s:", flush=True)
    record["design_set_tau0.5"] = _rows(DESIGN_CASES, 0.5)
    for tau in (0.5, 0.0):
        print(f"held-out set, tau {tau:g} s:", flush=True)
        record[f"held_out_tau{tau:g}"] = _rows(HELD_OUT_CASES, tau)
    if out:
        with atomic_open(out, "w") as f:
            json.dump(record, f, indent=1)
    return record


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else None)
