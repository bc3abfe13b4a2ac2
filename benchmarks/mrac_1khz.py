"""The 1 kHz MRAC's settings, chosen on training-set plants only
(benchmarks/mrac-1khz-2026-12-25.md).

Every point of the grid (`--sigma`, `--adapt-feedback`, `--gamma`, `--omega`, `--tau-d`) on the
design set of the orientation trim (`rig_point_lqg.DESIGN_CASES`: nominal, 0.7x and 1.3x
springs, 0.2 kg, the training's 2 N push, a 15 % drift; ulnar and extension 30 deg; correction
at tau 0.5 s; 12 episodes), or with `--held-out` the held-out set. Prints, per point, the
episodes that meet the criteria of `compare --robust`, the divergences, the worst settling and
steady-state error and the episodes missed.

Run: `python benchmarks/mrac_1khz.py --gamma 30 40 60 --omega 8 10 --adapt-feedback 0` (about
45 s per point on 2 cores). Float64.
"""

from __future__ import annotations

import argparse
import itertools

import jax

jax.config.update("jax_enable_x64", True)

from rig_point_lqg import DESIGN_CASES  # noqa: E402

from softwrist._robust import HELD_OUT_CASES, robust_summary, run_robust  # noqa: E402
from softwrist.controllers import MRAC  # noqa: E402


def evaluate(cases, kw: dict) -> str:
    def make(name, p, dt):
        return MRAC(p, dt=dt, **kw)

    res = run_robust(["mrac"], loops=("1kHz",), cases=cases, make=make, orientation_tau=0.5)
    s = robust_summary(res)["1kHz"]["mrac"]
    f = s["failing"]
    rows = res["1kHz"]["mrac"]["cases"]
    ss = max(max(r["steady_state_error_rad"] or 0, r["other_plane_steady_state_error_rad"] or 0)
             for r in rows)  # fmt: skip
    worst = s["settling_time_angle_s"]["worst"]
    return (f"{kw}: {s['met']} of {s['episodes']} met; diverged "
            f"{len(f['diverged'])}; worst settling {'never' if worst is None else f'{worst:.2f} s'}; "
            f"worst ss {ss:.2e} rad; missed {sorted(s['missed'])}")  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sigma", type=float, nargs="*", default=[0.01])
    ap.add_argument("--adapt-feedback", type=int, nargs="*", default=[0], choices=(0, 1))
    ap.add_argument("--gamma", type=float, nargs="*", default=[40.0])
    ap.add_argument("--omega", type=float, nargs="*", default=[10.0])
    ap.add_argument("--tau-d", type=float, nargs="*", default=[0.05])
    ap.add_argument("--held-out", action="store_true")
    a = ap.parse_args()
    cases = HELD_OUT_CASES if a.held_out else DESIGN_CASES
    for sg, af, g, w, td in itertools.product(a.sigma, a.adapt_feedback, a.gamma, a.omega, a.tau_d):
        kw = dict(sigma=sg, adapt_feedback=bool(af), gamma=g, omega=w, tau_d=td)
        print(evaluate(cases, kw), flush=True)


if __name__ == "__main__":
    main()
