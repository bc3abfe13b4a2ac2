"""`softwrist reproduce`: the main job on the built-in simulated wrist.

Runs the simulations behind the paper's figures and Table 2 and writes figures (PNG) and a
results file (JSON, written atomically) into one folder. Each part says what it regenerates.
"""

from __future__ import annotations

import json
import os
import time
from typing import Any

import numpy as np
from tqdm import tqdm

from ._atomic import atomic_open
from ._conventions import DIRECTIONS


def _atomic_json(path, obj):
    with atomic_open(path, "w") as f:
        json.dump(obj, f, indent=2, allow_nan=False)
        f.write("\n")


def _savefig(fig, path):
    with atomic_open(path) as f:
        fig.savefig(f, format="png", dpi=130, bbox_inches="tight")


def plant_figures(out: str, quick: bool = False) -> dict:
    """The wrist model itself: bending shapes in the four directions (the paper's Fig. 1c) and
    the open-loop response to held tendon currents; natural frequencies."""
    import equinox as eqx
    import jax
    import jax.numpy as jnp
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ._params import WristParams
    from ._plant import WristPlant, currents_for
    from ._tendon import plane_to_motor

    params = WristParams()
    plant = WristPlant(params)
    f_bend, f_ax = (np.asarray(f) for f in plant.natural_frequencies())

    @eqx.filter_jit
    def static_poses(params, angles):
        plant = WristPlant(params)
        return plant.disc_poses(plant.static_state(currents_for(params, angles)))

    fig, axes = plt.subplots(1, 2, figsize=(9, 4))
    colours = dict(zip(DIRECTIONS, ["C0", "C1", "C2", "C3"]))
    for name, (plane, sign) in DIRECTIONS.items():
        for deg in (15.0, 30.0, 45.0):
            angles = jnp.zeros(2).at[plane].set(sign * np.deg2rad(deg))
            pos, _ = static_poses(params, angles)
            pos = np.asarray(pos) * 1e3
            ax = axes[plane]
            ax.plot(
                pos[:, 1 + plane],
                pos[:, 0],
                "o-",
                ms=3,
                color=colours[name],
                alpha=0.3 + deg / 70,
                label=f"{name} {deg:.0f} deg" if deg == 30.0 else None,
            )
    for plane, ax in enumerate(axes):
        ax.set_xlabel(["y (radial +) [mm]", "z (dorsal +) [mm]"][plane])
        ax.set_ylabel("x along the wrist [mm]")
        ax.set_aspect("equal")
        ax.set_title(["radial / ulnar deviation", "extension / flexion"][plane])
        ax.legend(fontsize=8)
    fig.suptitle("Static disc poses held by inverse-statics currents (15, 30, 45 deg)")
    _savefig(fig, os.path.join(out, "wrist_shapes.png"))
    plt.close(fig)

    duration = 2.0 if quick else 5.0
    n = int(duration / plant.dt)

    @eqx.filter_jit
    def open_loop(params, command):
        plant = WristPlant(params)
        currents = jnp.broadcast_to(plane_to_motor(command), (n, 4))
        states = plant.rollout(plant.init(), currents)
        return jax.vmap(plant.angles)(states)

    t = np.arange(1, n + 1) * plant.dt
    fig, ax = plt.subplots(figsize=(7, 3.5))
    finals = {}
    for name, (plane, sign) in DIRECTIONS.items():
        command = jnp.zeros(2).at[plane].set(sign * 0.2)
        angles = np.asarray(open_loop(params, command))
        finals[name] = float(np.rad2deg(angles[-1, plane]))
        ax.plot(t, np.rad2deg(angles[:, plane]), label=name)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("bending angle [deg]")
    ax.set_title("Open loop: 0.2 A held on each motor of one tendon pair")
    ax.legend()
    _savefig(fig, os.path.join(out, "open_loop_step.png"))
    plt.close(fig)
    return {
        "bending_frequencies_hz": f_bend.tolist(),
        "axial_frequencies_hz": f_ax.tolist(),
        "open_loop_final_angle_deg_at_0.2A": finals,
        "wrist_length_m": float(params.length),
    }


def comparison(out: str, quick: bool = False) -> dict:
    """Table 2 (the controller comparison on the 30 deg ulnar step: nominal, springs at -30 %,
    a push on the hand) as Markdown and JSON, and the step responses and errors of all
    controllers on the nominal plant (the paper's Fig. 6a, 6b)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ._compare import comparison_scenarios, format_table, run_comparison
    from ._params import WristParams
    from ._simulate import simulate
    from .controllers import CONTROLLER_NAMES, make_controller

    duration = 3.0 if quick else 5.0
    table = run_comparison("ulnar", 30.0, duration=duration, progress=True)
    md = format_table(table, title="Controller comparison, 30 deg ulnar step (our plant)")
    with atomic_open(os.path.join(out, "table2.md"), "w") as f:
        f.write(md + "\n")
    _atomic_json(os.path.join(out, "table2.json"), table)

    params = WristParams()
    nominal = comparison_scenarios("ulnar", 30.0, duration=duration)
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    import jax

    first = jax.tree_util.tree_map(
        lambda x: x[0] if hasattr(x, "shape") and x.ndim > 0 else x, nominal
    )
    for k, name in enumerate(CONTROLLER_NAMES):
        res = simulate(params, make_controller(name, params), first)
        t = np.asarray(res.time)
        y = np.asarray(res.tip_deflection)[:, 0] * 1e3
        yd = np.asarray(res.reference_deflection)[:, 0] * 1e3
        if k == 0:
            ax1.plot(t, yd, "k--", lw=1, label="reference")
        ax1.plot(t, y, label=name)
        ax2.plot(t, yd - y, label=name)
    ax1.set_ylabel("tip deflection y [mm]")
    ax1.legend(fontsize=8, ncol=3)
    ax1.set_title("30 deg ulnar step, nominal plant")
    ax2.set_ylabel("error y_d - y [mm]")
    ax2.set_xlabel("time [s]")
    _savefig(fig, os.path.join(out, "step_response.png"))
    plt.close(fig)
    return {"table": table}


def motions(out: str, quick: bool = False) -> dict:
    """The paper's eight motions (Fig. 5: Radial-1/2, Ulnar-1/2, Flexion-1/2, Extension-1/2)
    under the PID controller, as bending-angle trajectories."""
    import jax
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ._params import WristParams
    from ._simulate import MOTIONS, make_scenario, motion_reference, simulate_many, stack_scenarios
    from .controllers import make_controller

    duration = 3.0 if quick else 5.0
    params = WristParams()
    batch = stack_scenarios(
        [make_scenario(motion_reference(m, duration=duration)) for m in MOTIONS]
    )
    res = simulate_many(params, make_controller("pid", params), batch)
    fig, axes = plt.subplots(2, 4, figsize=(12, 5), sharex=True, sharey=True)
    final = {}
    for i, name in enumerate(MOTIONS):
        ax = axes[i % 2, i // 2]
        plane = 0 if name.split("-")[0] in ("Radial", "Ulnar") else 1
        t = np.asarray(res.time[i])
        ax.plot(t, np.rad2deg(np.asarray(res.reference[i])[:, plane]), "k--", lw=1)
        ax.plot(t, np.rad2deg(np.asarray(res.angles[i])[:, plane]))
        ax.set_title(name, fontsize=9)
        final[name] = float(np.rad2deg(np.asarray(res.angles[i])[-1, plane]))
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    for ax in axes[:, 0]:
        ax.set_ylabel("angle [deg]")
    fig.suptitle("The eight motions under PID (dashed: reference)")
    _savefig(fig, os.path.join(out, "motions.png"))
    plt.close(fig)
    del jax
    return {"final_angle_deg": final}


def training(out: str, quick: bool = False) -> dict:
    """The neuro-controller's supervised training (the paper's Fig. 4 and Table 1): PID
    closed-loop data set, Levenberg-Marquardt with trainlm's schedule, regression plots and the
    per-epoch gradient, mu and validation checks; for the paper's error-only input and for the
    (error, integral, derivative) input of the shipped network."""
    from .training import fit_lm, make_pid_dataset, plot_training

    ds = make_pid_dataset(seed=0, n_episodes=16 if quick else 48)
    results = {"samples": int(ds.y.shape[0])}
    for features in ("error", "pid"):
        _, hist = fit_lm(ds, features=features, seed=0, max_epochs=50 if quick else 300)
        plot_training(hist, os.path.join(out, f"training_lm_{features}.png"))
        results[features] = {
            "R_train": hist.r_train,
            "R_val": hist.r_val,
            "R_test": hist.r_test,
            "R_all": hist.r_all,
            "epochs": len(hist.train_mse),
            "stop": str(hist.stop_reason),
        }
    return results


def stiffness_sweep(out: str, quick: bool = False) -> dict:
    """Steady-state error and settling time of every controller against a common spring
    stiffness scale (the paper's explanation of its rig errors: weak springs)."""
    from ._sweep import DEFAULT_CONTROLLERS, plot, sweep

    scales = np.linspace(0.6, 1.4, 3 if quick else 9)
    names = ("pid", "nn_adaptive") if quick else DEFAULT_CONTROLLERS
    results = sweep(scales, names, duration=3.0 if quick else 5.0)
    plot(scales, results, os.path.join(out, "stiffness_sweep.png"))
    return {"scales": scales.tolist(), "results": results}


PARTS = {
    "plant": plant_figures,
    "training": training,
    "comparison": comparison,
    "motions": motions,
    "stiffness_sweep": stiffness_sweep,
}


def reproduce(out: str = "paper_figs", quick: bool = False, parts=None) -> dict:
    """Run every part, write figures and `results.json` into `out`; returns the results."""
    os.makedirs(out, exist_ok=True)
    names = list(PARTS) if parts is None else list(parts)
    unknown = set(names) - set(PARTS)
    if unknown:
        raise ValueError(f"unknown part(s) {sorted(unknown)}; known: {sorted(PARTS)}")
    results: dict[str, Any] = {"quick": quick}
    for name in tqdm(names, desc="softwrist reproduce", unit="part"):
        t0 = time.perf_counter()
        results[name] = PARTS[name](out, quick=quick)
        results[name]["seconds"] = time.perf_counter() - t0
    _atomic_json(os.path.join(out, "results.json"), results)
    print(f"figures and results.json written to {out}/")
    return results
