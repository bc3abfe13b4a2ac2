"""The shipped rig LQG's linear loop on weaker and stiffer springs: the slowest closed-loop pole
and mode 1's closed-loop pole (benchmarks/orientation-trim-2026-12-24.md, last section).

The controller is designed on the nominal plant (`LQG_DESIGNS` at the rig's loop: 100 Hz, 3
ticks, disc-5 deflection). The plant is the linear per-plane model with every spring scaled
by `s`, without the orientation correction. Scales 0.5 and 0.6 are held-out territory: for
diagnosis, not for choosing anything.

Run: `python benchmarks/rig_lqg_scales.py` (a few seconds).
"""

from __future__ import annotations

import numpy as np

from softwrist import WristParams
from softwrist._design import lqg_controller
from softwrist._lti import discretise, plane_model
from softwrist.controllers._designs import LQG_DESIGNS, RIG_DT
from softwrist.controllers._lqg import lqg_gains

SCALES = (0.5, 0.6, 0.7, 0.85, 1.0, 1.2, 1.5)


def closed_loop_poles(plant, ctrl) -> np.ndarray:
    """Continuous-time equivalents (1/s) of the closed loop's eigenvalues (plant and controller
    as discrete state spaces, the controller from the error)."""
    ak, bk, ck, dk = ctrl.a, ctrl.b, ctrl.c, ctrl.d
    ap, bp, cp = plant.a, plant.b, plant.c
    a = np.block([[ap - bp @ dk @ cp, bp @ ck], [-bk @ cp, ak]])
    return np.log(np.linalg.eigvals(a).astype(complex)) / plant.dt


def main() -> list[dict]:
    p, d = WristParams(), LQG_DESIGNS[RIG_DT]
    nominal = discretise(plane_model(p, output="deflection"), RIG_DT, d["delay"])
    gains = lqg_gains(nominal.a, nominal.b, nominal.c, RIG_DT, d["q_y"], d["q_i"], 1.0, d["w"],
                      d["noise"])  # fmt: skip
    ctrl = lqg_controller(gains, RIG_DT)
    rows = []
    for s in SCALES:
        q = p.replace(spring_stiffness=np.asarray(p.spring_stiffness) * s)
        model = plane_model(q, output="deflection")
        poles = closed_loop_poles(discretise(model, RIG_DT, d["delay"]), ctrl)
        open_loop = np.log(np.linalg.eigvals(discretise(model, RIG_DT).a).astype(complex)) / RIG_DT
        slowest = max(poles, key=lambda x: x.real)
        mode1 = max((x for x in poles if 3 < x.imag < 20), key=lambda x: x.real)
        ol1 = max((x for x in open_loop if 3 < x.imag < 20), key=lambda x: x.real)
        rows.append({"scale": s, "slowest": slowest, "mode1": mode1,
                     "mode1_zeta": -mode1.real / abs(mode1), "open_loop_mode1_zeta": -ol1.real / abs(ol1)})  # fmt: skip
        print(f"s {s:.2f}: slowest {slowest.real:.3f} +- {abs(slowest.imag):.2f}j; mode 1 "
              f"{mode1.real:.2f} +- {mode1.imag:.2f}j, damping {rows[-1]['mode1_zeta']:.3f} "
              f"(open loop {rows[-1]['open_loop_mode1_zeta']:.3f})")  # fmt: skip
    return rows


if __name__ == "__main__":
    main()
