"""The orientation correction's trim law on its design set (benchmarks/orientation-trim-2026-12-24.md).

The design set of the trim's gain and band (benchmarks/robust-2026-12-22-orientation-trim.md),
disjoint from the held-out set: the nominal plant, every spring at 0.7 and at 1.3 times
nominal, a 0.2 kg payload, the training's push (2 N for 0.3 s at 1.5 s) and a milder drift
(15 % over 20 s), each on the 30 deg ulnar and extension steps; `orientation_tau` 0.5 s; the
six controllers that have a variant at both loops. For each variant of the law
(`ORIENTATION_TRIM_SHARE`, `ORIENTATION_TRIM_WINDOW`; share 1 is the law before 2026-12-24,
the orientation error alone) the number of episodes that meet both criteria (angle settling
<= 3 s, steady-state error <= 1e-3 rad in both planes), per controller and loop.

Run: `python benchmarks/orientation_trim.py [out.json]` (about 18 min on 2 cores). Each variant
runs in a fresh process: the constants are read when an episode is traced. Float64.
"""

from __future__ import annotations

import json
import math
import sys

from softwrist._atomic import atomic_open
from softwrist._bench import _python_json

#: (share, window s): the law before, the share without a window, and the shipped law.
VARIANTS = ((1.0, math.inf), (0.0, math.inf), (0.125, math.inf), (0.25, math.inf),
            (0.5, math.inf), (0.125, 3.0))  # fmt: skip
CONTROLLERS = ("pid", "lqg", "nn_ff", "nn_adaptive", "model", "nn_e2e")

_ONE = r"""
import json, sys
import jax
jax.config.update("jax_enable_x64", True)
from softwrist import _simulate as S
S.ORIENTATION_TRIM_SHARE, S.ORIENTATION_TRIM_WINDOW = float(sys.argv[1]), float(sys.argv[2])
from softwrist._robust import HeldOutCase, robust_summary, run_robust
cases = (
    HeldOutCase("nominal"),
    HeldOutCase("scale_0.7", stiffness_scale=(0.7,) * 5),
    HeldOutCase("scale_1.3", stiffness_scale=(1.3,) * 5),
    HeldOutCase("payload_0.2kg", payload=0.2),
    HeldOutCase("push_2N_0.3s_at_1.5s", push=(2.0, 1.5, 0.3)),
    HeldOutCase("drift_15pct_20s", drift=0.15, duration=20.0),
)
res = run_robust(sys.argv[3].split(","), loops=("1kHz", "rig"), cases=cases, orientation_tau=0.5)
out = {}
for loop, per in robust_summary(res).items():
    for name, s in per.items():
        f = s["failing"]
        out[f"{loop}/{name}"] = {
            "met": s["met"], "episodes": s["episodes"], "failing": sorted(s["missed"]),
            "worst_settling_s": s["settling_time_angle_s"]["worst"],
            "worst_steady_state_rad": s["steady_state_error_rad"]["worst"],
            "median_steady_state_rad": s["steady_state_error_rad"]["median"],
        }
print(json.dumps(out))
"""


def main(out: str | None = None) -> dict:
    record: dict = {"what": __doc__.splitlines()[0], "variants": []}
    for share, window in VARIANTS:
        rows = _python_json(_ONE, str(share), str(window), ",".join(CONTROLLERS))
        total = sum(r["met"] for r in rows.values())
        record["variants"].append(
            {
                "share": share,
                "window_s": None if math.isinf(window) else window,
                "met": total,
                "rows": rows,
            }
        )
        print(f"share {share:g}, window {window:g} s: {total} of "
              f"{sum(r['episodes'] for r in rows.values())} episodes meet both", flush=True)  # fmt: skip
        for key, r in rows.items():
            print(f"  {key}: {r['met']}/{r['episodes']}", flush=True)
    if out:
        with atomic_open(out, "w") as f:
            json.dump(record, f, indent=1)
    return record


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else None)
