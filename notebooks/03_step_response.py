# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 03 — The 30° ulnar step (Fig. 6)
#
# The paper's simulation: the wrist bends from straight to 30° in ulnar deviation; Fig. 6a the
# response against the reference step, Fig. 6b the error in deflection. Here for the three
# networks of the neuro-controller family (`sw.make_controller`): trained by Levenberg–Marquardt
# on PID data (`nn_lm`, the paper's), then end to end through the plant (`nn_e2e`), and the
# latter in its feed-forward loop with the loop's model estimated online (`nn_adaptive`;
# `nn_ff` is the same loop with adaptation off).
#
# Writes the files `sw.figures.NOTEBOOK_OUTPUTS["03_step_response"]` lists;
# `SOFTWRIST_QUICK=1` shortens the episode.

# %%
import jax
import numpy as np

import softwrist as sw

jax.config.update("jax_enable_x64", True)
quick = sw.figures.quick_mode()
out = sw.figures.notebook_outputs("03_step_response")
params = sw.WristParams()
duration = 3.0 if quick else 5.0
direction, angle = "ulnar", 30.0
plane = sw.DIRECTIONS[direction][0]
networks = [n for n in ("nn_lm", "nn_e2e", "nn_adaptive") if n in sw.CONTROLLER_NAMES]
print("controllers:", networks)

# %%
# the step is member 0 of the comparison's batch (nominal, springs -30 %, push): run as that
# batch, each network's closed loop is the one compiled for Table 2 (notebook 04)
batch = sw.comparison_scenarios(direction, angle, duration=duration)
angles = sw.step_reference(direction, angle, duration=duration)[-1]
scenario_ref_tip = sw.reference_deflection(params, angles)[plane]
results, metrics = {}, {}
for name in networks:
    res = sw.simulate_many(params, sw.make_controller(name, params), batch).member(0)
    results[name] = res
    metrics[name] = sw.episode_metrics(res, plane)
for name, m in metrics.items():

    def show(v, unit):
        return "never" if v is None else f"{v:.3g} {unit}"

    print(f"{name:12s} status {m['status']}: RMSE {show(m['rmse_m'], 'm')}, settling "
          f"{show(m['settling_time_s'], 's')}, steady-state error "
          f"{show(m['steady_state_error_m'], 'm')}")  # fmt: skip

# %% [markdown]
# The paper reports RMSE 0.05 m, settling 1 s and a steady-state error of 0.019 m for its
# neuro-controller on its own (unpublished) model — a reference, not a target: compare the
# 5 cm RMSE with the length of our wrist, printed below.

# %%
fig = sw.figures.step_response_figure(
    results, plane=plane, title=f"{angle:g} deg {direction} step, nominal plant"
)
sw.figures.save_figure(fig, out["step_response"])
print(f"wrist length {float(params.length) * 1e3:.1f} mm; reference tip deflection "
      f"{abs(float(scenario_ref_tip)) * 1e3:.1f} mm")  # fmt: skip
peak = {n: float(np.max(np.abs(np.asarray(r.plane_current)[:, plane]))) for n, r in results.items()}
print("peak plane current (A):", {n: round(v, 3) for n, v in peak.items()})
fig  # noqa: B018  (a notebook shows the figure)
