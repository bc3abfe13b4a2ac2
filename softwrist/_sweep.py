"""The old stiffness-sweep entry points (`sweep`, `plot`), kept for `softwrist reproduce`, now a
thin layer over [`softwrist.sweep`][]: one vmapped, sharded batch per controller of the 30 deg
step with all springs scaled by `s`; the controllers keep their nominal designs.
"""

from __future__ import annotations

import numpy as np

from ._atomic import atomic_open

DEFAULT_CONTROLLERS = ("pid", "nn_lm", "nn_e2e", "nn_adaptive", "smc", "mrac", "model")


def sweep(
    scales, controllers=DEFAULT_CONTROLLERS, *, duration=5.0, direction="ulnar", angle_deg=30.0
):
    """Metrics `{controller: [metrics per scale]}` (keys as `softwrist compare`; `None` where a
    metric is undefined)."""
    from .sweep import METRICS, make_plan, parse_config, run_group_chunk
    from .sweep._run import score

    cfg = parse_config({
        "study": {"name": "stiffness_sweep", "duration_s": float(duration), "controllers": list(controllers),
                  "scenarios": ["step"], "metrics": list(METRICS), "chunk_size": max(1, len(scales))},
        "parameters": {"stiffness_scale": {"values": [float(s) for s in scales]}},
        "scenario": {"direction": direction, "angle_deg": float(angle_deg)},
    })  # fmt: skip
    plan = make_plan(cfg)
    out = {name: [None] * len(scales) for name in controllers}
    for g, members in plan.chunks:
        group = plan.groups[g]
        scored = score(plan, group, members, run_group_chunk(plan, group, members))
        for row, m in enumerate(members):
            metrics = {k: (float(scored["values"][row, j]) if scored["valid"][row, j] else None)
                       for j, k in enumerate(METRICS) if k != "max_angle_deg"}  # fmt: skip
            out[group.controller][int(plan.sample_of[m])] = metrics
    return out


def plot(scales, results, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    for name, rows in results.items():
        ss = [
            np.nan if r["steady_state_error_rad"] is None else r["steady_state_error_rad"]
            for r in rows
        ]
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
