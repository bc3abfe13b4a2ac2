"""The rig's LQG on disc 5 and on the point 70 mm out, in time, on three held-out cases
(docs/img/rig_point_lqg.png, and its data as .csv beside it, not kept in the repository;
benchmarks/rig-point-lqg-2026-12-24.md).

The rig's loop (100 Hz, 3 ticks, 0.2 mm noise), the orientation correction at tau 0.5 s: the
bending angle's error on the held-out 0.5x springs (ulnar), the 0.3 kg payload (extension)
and the 3 N push (ulnar), with the criteria's 2 % band (0.0105 rad) and 3 s.

Run: `python benchmarks/rig_point_lqg_figure.py [out_stem]` (about 1 min). Float64.
"""

from __future__ import annotations

import math
import sys

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

from softwrist import WristParams  # noqa: E402
from softwrist._conventions import DIRECTIONS  # noqa: E402
from softwrist._robust import HELD_OUT_CASES, robust_scenarios  # noqa: E402
from softwrist._simulate import simulate_many  # noqa: E402
from softwrist.controllers import LQG  # noqa: E402
from softwrist.controllers._designs import LQG_DESIGNS, RIG_DT, RIG_LQG_DISC5  # noqa: E402
from softwrist.figures import new_figure, save_figure  # noqa: E402

PANELS = (("scale_0.5", "ulnar"), ("payload_0.3kg", "extension"), ("push_3N_0.5s_at_1.2s", "ulnar"))
DESIGNS = (("disc 5 (before)", RIG_LQG_DISC5), ("point 70 mm (shipped)", LQG_DESIGNS[RIG_DT]))


def main(stem: str = "docs/img/rig_point_lqg") -> None:
    p = WristParams()
    cases = {c.name: c for c in HELD_OUT_CASES}
    fig = new_figure((11.0, 3.4))
    axes = fig.subplots(1, len(PANELS), sharey=True)
    band = 0.02 * math.radians(30.0)
    for ax, (case, direction) in zip(axes, PANELS):
        scen, _ = robust_scenarios("rig", cases=[cases[case]], directions=[(direction, 30.0)],
                                   orientation_tau=0.5)  # fmt: skip
        plane = DIRECTIONS[direction][0]
        for label, design in DESIGNS:
            res = simulate_many(p, LQG(p, dt=RIG_DT, **design), scen).member(0)
            err = np.asarray(res.angles)[:, plane] - np.asarray(res.reference)[:, plane]
            ax.plot(np.asarray(res.time), err, lw=1.0, label=label)
        ax.axhspan(-band, band, color="0.85", lw=0)
        ax.axvline(3.0, color="0.5", lw=0.8, ls="--")
        ax.set_ylim(-0.12, 0.12)
        ax.set_xlabel("time [s]")
        ax.set_title(f"{case}, {direction}")
    axes[0].set_ylabel("bending-angle error [rad]")
    axes[0].legend(fontsize=8, loc="lower right")
    save_figure(fig, stem)


if __name__ == "__main__":
    main(*sys.argv[1:2])
