"""The 1 kHz sliding-mode law's surface damping `zeta`, adaptation `gamma` and switching
amplitude, chosen on training-set plants only (benchmarks/smc-surface-2026-12-25.md).

Stages (each prints its table; float64):

- `--designs`: `design_smc(WristParams(), 1e-3, output="deflection", zeta=z)` for each `z` of
  `--zetas` (the search of the shipped designs, seed 0; ~1-4 min each on 2 cores): `lam`,
  `eta`, `tau_d`, the interior's `ki/kp`, its step IAE, margins and slowest closed-loop pole.
- default: every (`zeta`, `gamma`, switching current, `omega`) of the grids on the design set
  of the orientation trim (`rig_point_lqg.DESIGN_CASES`, 12 episodes, tau 0.5 s); each `zeta`
  is designed first (as above). `omega` > 0 wraps the law in `SmoothedReference(omega)`.
- `--held-out`: the first point of the grids on the held-out set, once.

Run: `python benchmarks/smc_surface.py --zetas 1 0.2 0.05 --gammas 0 30` (about 1 min per
grid point after its design).
"""

from __future__ import annotations

import argparse
import itertools
import math

import jax

jax.config.update("jax_enable_x64", True)

from rig_point_lqg import DESIGN_CASES  # noqa: E402

from softwrist import WristParams  # noqa: E402
from softwrist._design import _plant_response, _step_iae, design_smc, pid_controller  # noqa: E402
from softwrist._robust import HELD_OUT_CASES, robust_summary, run_robust  # noqa: E402
from softwrist.controllers import SlidingMode, SmoothedReference  # noqa: E402

DT = 1e-3


def design(zeta: float):
    """The 1 kHz SMC design with the surface damping `zeta` and a row describing it."""
    p = WristParams()
    d = design_smc(p, DT, 0, output="deflection", zeta=zeta)
    kp, ki, kd = d.pid_gains
    pr = _plant_response(p, DT, 0, "deflection", 0.0)
    iae = _step_iae(pid_controller(kp, ki, kd, d.tau_d, DT), pr.plant, 6.0, 1.0)
    m = d.margins.summary()
    slow = max(complex(*q).real for q in m["closed_loop_poles_s"])
    row = (f"| {zeta:g} | {d.lam:.4g} | {d.eta:.4g} | {1e3 * d.tau_d:.1f} | {ki / kp:.3g} | "
           f"{iae:.3g} | {m['ms']:.2f} | {m['gain_margin_db']:.1f} | {m['phase_margin_deg']:.1f} | "
           f"{slow:.3g} |")  # fmt: skip
    return d, row


def build(d, params, gamma: float, switching: float, omega: float):
    k = switching * float(SlidingMode(params, dt=DT).model.b)
    smc = SlidingMode(params, dt=DT, lam=d.lam, eta=d.eta, k=k, tau_d=d.tau_d,
                      i_max=d.i_max, zeta=d.zeta, gamma=gamma)  # fmt: skip
    return smc if omega == 0 else SmoothedReference(smc, omega=omega)


def evaluate(d, cases, gamma, switching, omega) -> str:
    make = lambda n, p, dt: build(d, p, gamma, switching, omega)
    res = run_robust(["smc"], loops=("1kHz",), cases=cases, make=make, orientation_tau=0.5)
    s = robust_summary(res)["1kHz"]["smc"]
    f = s["failing"]
    rows = res["1kHz"]["smc"]["cases"]
    over = max(r["overshoot_pct"] for r in rows if r["case"] == rows[0]["case"])
    worst = s["settling_time_angle_s"]["worst"]
    return (f"| {d.zeta:g} | {gamma:g} | {switching:g} | {omega:g} | {s['met']} "
            f"of {s['episodes']} | {len(f['diverged'])} | "
            f"{'never' if worst is None else f'{worst:.2f}'} | {over:.1f} | "
            f"{', '.join(sorted(s['missed']))} |")  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--zetas", type=float, nargs="*", default=[1.0, 0.5, 0.2, 0.1, 0.05])
    ap.add_argument("--gammas", type=float, nargs="*", default=[0.0])
    ap.add_argument("--switching", type=float, nargs="*", default=[0.1], metavar="A")
    ap.add_argument("--omegas", type=float, nargs="*", default=[0.0])
    ap.add_argument("--designs", action="store_true")
    ap.add_argument("--held-out", action="store_true")
    a = ap.parse_args()
    print(
        "| zeta | lam | eta | tau_d (ms) | ki/kp (1/s) | IAE | Ms | GM (dB) | PM (deg) | "
        "slowest pole (1/s) |\n|---|---|---|---|---|---|---|---|---|---|",
        flush=True,
    )
    designs = {}
    for z in a.zetas:
        designs[z], row = design(z)
        print(row, flush=True)
    if a.designs:
        return
    cases = HELD_OUT_CASES if a.held_out else DESIGN_CASES
    print(f"\n{'held-out' if a.held_out else 'design'} set, 1 kHz, tau 0.5 s:\n"
          "| zeta | gamma (1/s) | switching (A) | omega (rad/s) | met | diverged | worst "
          "settling (s) | nominal overshoot (%) | missed |\n|---|---|---|---|---|---|---|---|---|",
          flush=True)  # fmt: skip
    grid = itertools.product(a.zetas, a.gammas, a.switching, a.omegas)
    for z, g, sc, w in [next(grid)] if a.held_out else grid:
        if not math.isfinite(g):
            raise ValueError(f"gamma must be finite, got {g}")
        print(evaluate(designs[z], cases, g, sc, w), flush=True)


if __name__ == "__main__":
    main()
