"""The rig's networks on a point of the hand (benchmarks/rig-point-networks-2026-12-24.md).

1. The shipped `nn_lm_rig.eqx`: Levenberg-Marquardt on the data of the rig loop's PID of the
   point 90 mm out (`PID_DESIGNS[RIG_DT]`), as `softwrist train --rig` makes it; refitted here
   and compared with the shipped file. Then, at the rig's loop with `orientation_tau` 0.5 s,
   the design set of the orientation trim (`rig_point_lqg.DESIGN_CASES`) and, after it, the
   held-out set.
2. With `--model`: the model-based law on the same point with that PID as its feedback
   (`ModelBased(offset=0.09)`), its feed-forward filter `feedforward_omega` in 3-8 rad/s on the
   design set, then the shipped `MODEL_DESIGNS[RIG_DT]` on the held-out set.
3. With `--e2e`: the LM network trained further end to end on the point (the loss tracks the
   point; rig delay and noise, 6 s episodes), for the settings tried, each on the design set
   only (none was kept: every one met fewer design-set episodes than its start).

Run: `python benchmarks/rig_point_networks.py [--model] [--e2e]` (about 2 min; `--model`
about 3 min more, `--e2e` about 15 min more on 2 cores). Float64.
"""

from __future__ import annotations

import sys

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402
from rig_point_lqg import DESIGN_CASES  # noqa: E402

from softwrist import WristParams  # noqa: E402
from softwrist._robust import HELD_OUT_CASES, robust_summary, run_robust  # noqa: E402
from softwrist._simulate import RIG_DELAY_TICKS, RIG_DT, RIG_NOISE_STD  # noqa: E402
from softwrist.controllers import PID, ModelBased, load_shipped_network  # noqa: E402
from softwrist.controllers._designs import MODEL_DESIGNS, PID_DESIGNS  # noqa: E402
from softwrist.training import E2EConfig, fit_lm, make_pid_dataset, train_e2e  # noqa: E402

#: the end-to-end settings tried (reference model rad/s, steps, batch, learning rate).
E2E_SETTINGS = ((3.0, 100, 8, 3e-3), (3.0, 500, 32, 3e-3), (3.0, 500, 32, 1e-3),
                (5.0, 300, 32, 1e-3), (2.0, 300, 32, 1e-3))  # fmt: skip


def _met(cases, controller) -> str:
    res = run_robust(["nn"], loops=("rig",), cases=cases, make=lambda n, p, dt: controller,
                     orientation_tau=0.5)  # fmt: skip
    s = robust_summary(res)["rig"]["nn"]
    return (f"{s['met']} of {s['episodes']}, worst settling "
            f"{s['settling_time_angle_s']['worst']}, worst ss {s['steady_state_error_rad']['worst']}, "
            f"failing {sorted(s['missed'])}")  # fmt: skip


def main() -> None:
    p = WristParams()
    gains = dict(PID_DESIGNS[RIG_DT])
    offset = gains.pop("offset")
    ds = make_pid_dataset(seed=0, params=p, dt=RIG_DT, pid=PID(p, dt=RIG_DT, **gains), stride=1,
                          offset=offset)  # fmt: skip
    nn, hist = fit_lm(ds, features="pid", seed=0, params=p)
    shipped = load_shipped_network("nn_lm", dt=RIG_DT)
    same = all(np.array_equal(a, b) for a, b in zip(jax.tree.leaves(nn), jax.tree.leaves(shipped)))
    print(
        f"LM on the {offset * 1e3:g} mm point's PID data: R {hist.r_all:.10f}, "
        f"{ds.n_samples} samples; the shipped nn_lm_rig.eqx is this fit: {same}",
        flush=True,
    )
    print(f"design set: {_met(DESIGN_CASES, shipped)}", flush=True)
    print(f"held-out set: {_met(HELD_OUT_CASES, shipped)}", flush=True)
    if "--model" in sys.argv[1:]:
        for omega in (3.0, 4.0, 5.0, 6.0, 8.0):
            law = ModelBased(p, dt=RIG_DT, gains=gains, feedforward_omega=omega, offset=offset)
            print(f"model-based, feedforward_omega {omega:g}: design set {_met(DESIGN_CASES, law)}",
                  flush=True)  # fmt: skip
        law = ModelBased(p, dt=RIG_DT, **MODEL_DESIGNS[RIG_DT])
        print(f"model-based, shipped (feedforward_omega {MODEL_DESIGNS[RIG_DT]['feedforward_omega']:g}):"
              f" held-out set {_met(HELD_OUT_CASES, law)}", flush=True)  # fmt: skip
    if "--e2e" not in sys.argv[1:]:
        return
    for omega, steps, batch, lr in E2E_SETTINGS:
        cfg = E2EConfig(seed=0, steps=steps, batch=batch, learning_rate=lr, duration=6.0,
                        reference_omega=omega, delay=RIG_DELAY_TICKS, noise_std=RIG_NOISE_STD)  # fmt: skip
        trained, h = train_e2e(shipped, p, config=cfg)
        print(f"e2e omega {omega:g} rad/s, {steps} steps, batch {batch}, lr {lr:g}: loss "
              f"{h.loss[0]:.1f} -> {h.loss[-1]:.1f}; design set {_met(DESIGN_CASES, trained)}",
              flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
