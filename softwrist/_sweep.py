"""Closed-loop performance against spring stiffness: every controller on the same step with all
springs scaled by `s`, one vmapped, jitted batch of episodes per controller; the controllers keep
their nominal designs (the paper attributes its rig errors to weak springs). Used by
`sweeps/stiffness_sweep.py` and `softwrist reproduce`.
"""

from __future__ import annotations

import numpy as np

from ._atomic import atomic_open

DEFAULT_CONTROLLERS = ("pid", "nn_lm", "nn_e2e", "nn_adaptive", "smc", "mrac", "model")


def sweep(scales, controllers=DEFAULT_CONTROLLERS, *, duration=5.0, direction="ulnar", angle_deg=30.0):
    """Metrics `{controller: [metrics per scale]}` (keys as `softwrist compare`)."""
    from ._conventions import DIRECTIONS
    from ._episode import episode_metrics
    from ._params import WristParams
    from ._simulate import make_scenario, simulate_many, stack_scenarios, step_reference
    from .controllers import make_controller

    params = WristParams()
    plane = DIRECTIONS[direction][0]
    ref = step_reference(direction, angle_deg, duration=duration)
    batch = stack_scenarios([make_scenario(ref, stiffness_scale=float(s)) for s in scales])
    out = {}
    for name in controllers:
        res = simulate_many(params, make_controller(name, params), batch)
        out[name] = [episode_metrics(res.member(i), plane) for i in range(len(scales))]
    return out


def plot(scales, results, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    for name, rows in results.items():
        ss = [r["steady_state_error_rad"] for r in rows]
        ts = [np.nan if r["settling_time_s"] is None else r["settling_time_s"] for r in rows]
        ax1.semilogy(scales, ss, "o-", label=name, ms=3)
        ax2.plot(scales, ts, "o-", label=name, ms=3)
    ax1.set_xlabel("spring stiffness scale s")
    ax1.set_ylabel("steady-state error [rad]")
    ax2.set_xlabel("spring stiffness scale s")
    ax2.set_ylabel("settling time (2 %) [s]; gaps: never settled")
    ax1.legend(fontsize=8)
    fig.suptitle("30 deg ulnar step, controllers designed on the nominal springs (s = 1)")
    with atomic_open(path) as f:
        fig.savefig(f, format="png", dpi=120, bbox_inches="tight")
    plt.close(fig)


# the public names (softwrist.stiffness_sweep, ...)
STIFFNESS_SWEEP_CONTROLLERS = DEFAULT_CONTROLLERS
stiffness_sweep = sweep
plot_stiffness_sweep = plot
