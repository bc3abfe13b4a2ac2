# ---
# jupyter:
#   jupytext:
#     formats: py:percent
# ---

# %% [markdown]
# # Controllers against spring stiffness: the sweep studies
#
# The paper blames its rig errors on weak springs. Here every controller (with its nominal
# design) runs on wrists whose springs are stiffer or softer than the model's: first all five
# springs scaled by one factor (`sweeps/stiffness_global.toml`), then each spring on its own
# (a Latin hypercube over the five factors, `sweeps/stiffness_per_spring.toml`). The studies
# run through `softwrist.sweep` (the engine behind `softwrist sweep`), which writes a Parquet
# table with one row per episode and its status (`successful`, `diverged`: the wrist bent past
# the study's limit, `nonfinite`); the figures below are drawn from that table read back.
#
# `SOFTWRIST_QUICK=1` runs a reduced version of the two studies (two controllers, the step
# scenario, 3 s episodes, 9 stiffness values and 18 hypercube samples); otherwise the full
# config files run (588 + 1536 episodes; minutes: each controller x scenario is one
# compilation). `SOFTWRIST_FIGS` sets where the figures go (default `paper_figs/`),
# `SOFTWRIST_WORK` where the sweep tables and chunks go (default a fresh temporary folder; give
# one to resume an interrupted full-size run).
#
# Measured (2026-12-15, full size, seed preset, 2-core CPU shared with other jobs): global study
# 588 members, 563 successful, 25 diverged (pid and nn_lm at factors 0.5 and 0.55); at factor
# 0.5 the steady-state errors of the others were 4e-2 (nn_e2e), 8e-2 (nn_adaptive, the last-layer
# law of then), 6e-3 (smc),
# 4e-3 (mrac), 3e-2 rad (model). Per-spring study 1536 members, 6 diverged; for smc and model
# the base spring (1) matters most (halving it alone adds ~0.35 mm RMSE), for pid the hand-side
# spring (5). 26 min at full size (compilation-bound), ~90 s at the quick size.

# %%
OUTPUTS = ["sweep_global.png", "sweep_global.csv", "sweep_per_spring.png", "sweep_per_spring.csv"]

# %%
import os
import pathlib
import tempfile
import time

import jax
import matplotlib
import tomllib

matplotlib.use("Agg")
import numpy as np

import softwrist as sw
import softwrist.figures as swf

jax.config.update("jax_enable_x64", True)
out_dir = os.environ.get("SOFTWRIST_FIGS", "paper_figs")
quick = os.environ.get("SOFTWRIST_QUICK") == "1"
work = os.environ.get("SOFTWRIST_WORK") or tempfile.mkdtemp(prefix="softwrist-05-")
os.makedirs(out_dir, exist_ok=True)
# the study files ship with the repository, next to the package
sweeps_dir = pathlib.Path(sw.__file__).resolve().parent.parent / "sweeps"
t_start = time.perf_counter()


def study(file_name: str):
    """The study of a config file, or at the quick size a reduced copy of it (same parameters,
    fewer values, two controllers, the step scenario)."""
    with open(sweeps_dir / file_name, "rb") as f:
        doc = tomllib.load(f)
    if quick:
        doc["study"].update(
            name=doc["study"]["name"] + "_quick",
            duration_s=3.0,
            chunk_size=9,  # both quick studies then share one compiled episode per controller
            controllers=["pid", "smc"],
            scenarios=["step"],
        )
        if doc.get("sampling", {}).get("method") == "lhs":
            doc["sampling"]["samples"] = 18
        else:
            doc["parameters"]["stiffness_scale"]["num"] = 9
    return sw.sweep.parse_config(doc, source=file_name)


def run(config):
    summary = sw.sweep.run_sweep(config, os.path.join(work, config.name), progress=False)
    print(
        f"{config.name}: {summary['members']} members, {summary['chunks']} chunks, "
        f"{summary['seconds']:.1f} s; status {summary['status']}"
    )
    return sw.sweep.read_table(summary["table"]).to_pydict()


# %% [markdown]
# ## All springs scaled together
# The steady-state error, settling time and tip RMSE of the 30 deg ulnar step against the
# factor on all five springs. A line joins only the members that succeeded; the right panel shows
# every member's status, so a gap in a line is a diverged (or nonfinite) episode, never a
# silently dropped number. An open circle on the axis floor marks a successful member whose
# metric does not exist (e.g. it never settled within the episode).

# %%
global_cfg = study("stiffness_global.toml")
table = run(global_cfg)
metrics = [m for m in ("settling_time_s", "steady_state_error_rad", "rmse_m") if m in table]
fig = swf.sweep_metric_figure(
    table, x="stiffness_scale", metrics=metrics, scenario="step",
    title=f"{global_cfg.name}: 30 deg ulnar step against the global stiffness factor",
)  # fmt: skip
keep = ["member", "controller", "scenario", "stiffness_scale", *metrics, "status"]
plotted = [i for i, sc in enumerate(table["scenario"]) if sc == "step"]  # the figure's rows
swf.save_figure_with_data(
    fig, {k: [table[k][i] for i in plotted] for k in keep}, os.path.join(out_dir, "sweep_global")
)

# %% [markdown]
# What the table says, per controller: the stiffness factors at which a member did not succeed,
# and the metrics at the softest and the nominal springs.

# %%
ctrl, status = np.asarray(table["controller"]), np.asarray(table["status"])
scale, scen = np.asarray(table["stiffness_scale"]), np.asarray(table["scenario"])


def fmt(v):
    return "null" if v is None else f"{v:.3g}"


lo = float(scale.min())
for c in dict.fromkeys(table["controller"]):
    sel = (ctrl == c) & (scen == "step")
    bad = sorted(float(s) for s in scale[sel & (status != "successful")])
    row = {}
    for s in (lo, 1.0):
        i = np.flatnonzero(sel & np.isclose(scale, s))
        row[s] = (
            "absent"
            if i.size == 0
            else f"{status[i[0]]}, e_ss {fmt(table['steady_state_error_rad'][i[0]])} rad, "
            f"t_s {fmt(table['settling_time_s'][i[0]])} s"
        )
    print(
        f"{c:12s} not successful at scale {bad or 'none'}; at {lo:g}: {row[lo]}; at 1: {row[1.0]}"
    )

# %% [markdown]
# ## One spring at a time
# Each member draws the five spring factors independently (Latin hypercube, 0.5 to 1.5). The
# bars are a linear fit of the metric on the logarithms of the five factors: how much the
# metric changes when that spring alone is halved (positive: weakening it hurts). Members that
# did not succeed are left out of the fit and counted in the status panel. Above the bars, the
# metric of every member against each spring's own factor (the other four vary at the same
# time: the scatter about a trend is their effect).

# %%
spring_cfg = study("stiffness_per_spring.toml")
table_s = run(spring_cfg)
metric_s = "rmse_m" if "rmse_m" in table_s else spring_cfg.metrics[0]
fig = swf.spring_sensitivity_figure(
    table_s, metric_s, scenario="step",
    title=f"{spring_cfg.name}: which spring's weakening hurts the 30 deg step most",
)  # fmt: skip
sens = swf.spring_sensitivity(table_s, metric_s, scenario="step")
halved = -sens["coefficient"] * np.log(2.0)
data = {"controller": sens["controller"], "members_used": sens["members"]}
data.update({f"{metric_s}_change_spring_{i + 1}_halved": halved[:, i] for i in range(5)})
# the scatter panels' points: every member of the step scenario (its own rows, padded)
at = np.flatnonzero(np.asarray(table_s["scenario"]) == "step")
data.update({"member_controller": np.asarray(table_s["controller"])[at],
             "member_status": np.asarray(table_s["status"])[at],
             f"member_{metric_s}": np.asarray(table_s[metric_s], dtype=object)[at]})  # fmt: skip
data.update({f"member_stiffness_factor_{i}": np.asarray(table_s[f"stiffness_factor_{i}"])[at]
             for i in range(1, 6)})  # fmt: skip
swf.save_figure_with_data(fig, data, os.path.join(out_dir, "sweep_per_spring"))
for c, h, n in zip(sens["controller"], halved, sens["members"]):
    worst = int(np.nanargmax(h)) + 1 if np.any(np.isfinite(h)) else None
    print(f"{c:12s} ({n} members): halving spring 1..5 changes {metric_s} by "
          f"{np.array2string(h, formatter={'float_kind': lambda v: f'{v:.2e}'})}; worst: spring {worst}")  # fmt: skip

# %%
print(f"notebook 05 ({'quick' if quick else 'full'}): {time.perf_counter() - t_start:.1f} s")
for name in OUTPUTS:
    path = os.path.join(out_dir, name)
    assert os.path.getsize(path) > 0, path
