"""The sliding-mode law with its model-error adaptation (`SlidingMode(gamma=...)`), chosen on
training-set plants only (benchmarks/smc-adaptation-2026-12-25.md).

For each loop asked (default 1kHz) and each `gamma` of the grid, the `zeta`-1 SMC of that loop
(at 1 kHz `SMC_1KHZ_ZETA1`, the design this record judged; at the rig's loop `SMC_DESIGNS` and
its `SmoothedReference`) with `gamma` set, on the
design set of the orientation trim (`rig_point_lqg.DESIGN_CASES`: nominal, 0.7x, 1.3x, 0.2 kg,
the 2 N push, a 15 % drift; ulnar and extension 30 deg; orientation correction at tau 0.5 s).
With `--held-out G` the held-out set is run once for that `gamma` instead.

Run: `python benchmarks/smc_adaptation.py [--loop 1kHz|rig] [--held-out G]` (about 1 min per
`gamma` at 1 kHz on 2 cores). Float64.
"""

from __future__ import annotations

import argparse

import jax

jax.config.update("jax_enable_x64", True)

from rig_point_lqg import DESIGN_CASES  # noqa: E402

from softwrist._robust import HELD_OUT_CASES, ROBUST_LOOPS, robust_summary, run_robust  # noqa: E402
from softwrist.controllers import SlidingMode, SmoothedReference  # noqa: E402
from softwrist.controllers._designs import (  # noqa: E402
    SMC_1KHZ_ZETA1,
    SMC_DESIGNS,
    SMC_REFERENCE_OMEGA,
    design_for,
)

GAMMAS = (0.0, 3.0, 10.0, 30.0, 100.0, 300.0)


def build(params, dt: float, gamma: float):
    """The `zeta`-1 SMC of loop `dt` (module docstring) with adaptation gain `gamma`."""
    design = SMC_1KHZ_ZETA1 if dt == 1e-3 else SMC_DESIGNS[dt]
    smc = SlidingMode(params, dt=dt, **{**design, "gamma": gamma})
    omega = design_for(SMC_REFERENCE_OMEGA, dt)
    return smc if omega is None else SmoothedReference(smc, omega=omega)


def met(loop: str, cases, gamma: float) -> str:
    res = run_robust(["smc"], loops=(loop,), cases=cases,
                     make=lambda n, p, dt: build(p, dt, gamma), orientation_tau=0.5)  # fmt: skip
    s = robust_summary(res)[loop]["smc"]
    f = s["failing"]
    rows = [f"{c['case']}/{c['direction']}: {c['settling_time_angle_s']} s, "
            f"{max(c['steady_state_error_rad'] or 0, c['other_plane_steady_state_error_rad'] or 0):.2e} rad"
            for c in res[loop]["smc"]["cases"]]  # fmt: skip
    return (f"gamma {gamma:g}: {s['met']} of {s['episodes']} met, diverged "
            f"{f['diverged']}, worst settling {s['settling_time_angle_s']['worst']}, median "
            f"{s['settling_time_angle_s']['median']}\n    " + "\n    ".join(rows))  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--loop", choices=tuple(ROBUST_LOOPS), default="1kHz")
    ap.add_argument("--held-out", type=float, default=None, metavar="G")
    ap.add_argument("--gammas", type=float, nargs="*", default=GAMMAS)
    a = ap.parse_args()
    if a.held_out is not None:
        print("held-out set:", met(a.loop, HELD_OUT_CASES, a.held_out), flush=True)
        return
    print(f"design set, {a.loop}:", flush=True)
    for g in a.gammas:
        print(met(a.loop, DESIGN_CASES, g), flush=True)


if __name__ == "__main__":
    main()
