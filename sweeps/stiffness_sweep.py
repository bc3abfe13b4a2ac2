"""Closed-loop performance against spring stiffness (the paper blames its rig errors on weak
springs): every controller on the 30 deg ulnar step with all springs scaled by s, for s in a
range, one vmapped batch of episodes per controller. The controllers keep their nominal designs.

    python sweeps/stiffness_sweep.py [--scales 0.5 1.5 11] [--controllers pid nn_e2e ...]
                                     [--duration 5] [--out paper_figs]

Writes `stiffness_sweep.png` (steady-state error and settling time against s) and
`stiffness_sweep.json` into `--out` (both atomically).
"""

from __future__ import annotations

import argparse
import json
import os

import jax
import numpy as np

import softwrist as sw


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scales", nargs=3, type=float, default=[0.5, 1.5, 11], metavar=("MIN", "MAX", "N"))
    p.add_argument("--controllers", nargs="+", default=list(sw.STIFFNESS_SWEEP_CONTROLLERS))
    p.add_argument("--duration", type=float, default=5.0)
    p.add_argument("--out", default="paper_figs")
    args = p.parse_args(argv)
    lo, hi, n = args.scales
    if not (0 < lo <= hi and n >= 1 and n == int(n)):
        p.error(f"--scales needs 0 < MIN <= MAX and an integer N >= 1, got {args.scales}")
    jax.config.update("jax_enable_x64", True)
    scales = np.linspace(lo, hi, int(n))
    results = sw.stiffness_sweep(scales, args.controllers, duration=args.duration)
    os.makedirs(args.out, exist_ok=True)
    sw.plot_stiffness_sweep(scales, results, os.path.join(args.out, "stiffness_sweep.png"))
    with sw.atomic_open(os.path.join(args.out, "stiffness_sweep.json"), "w") as f:
        json.dump({"scales": scales.tolist(), "results": results}, f, indent=2, allow_nan=False)
    for name, rows in results.items():
        worst = max(r["steady_state_error_rad"] for r in rows)
        print(f"{name:12s} worst steady-state error over s in [{lo}, {hi}]: {worst:.2e} rad")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
