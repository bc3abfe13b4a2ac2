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
# # 04 — The controller comparison (Table 2) at both loop rates, and the design margins
#
# Every controller of `sw.CONTROLLER_NAMES` on the 30° ulnar step, nominal and with a push on
# the hand against the motion (and with the springs at −30 % at full size), at the simulator's
# 1 kHz and at the rig's camera loop (`sw.figures.RATES`: its period, delay and marker noise),
# beside the paper's Table 2 (on the paper's own model: a reference, not a target). Then the
# margins behind `softwrist design`.
#
# Writes the files `sw.figures.NOTEBOOK_OUTPUTS["04_comparison"]` lists; `SOFTWRIST_QUICK=1`
# runs a few controllers, short episodes and the margins without the design searches.

# %%
import jax

import softwrist as sw

jax.config.update("jax_enable_x64", True)
quick = sw.figures.quick_mode()
out = sw.figures.notebook_outputs("04_comparison")
params = sw.WristParams()
duration = 3.0 if quick else 5.0
controllers = ("pid", "nn") if quick else sw.CONTROLLER_NAMES
scenarios = ("nominal", "disturbance") if quick else sw.SCENARIO_NAMES
print("rates:", list(sw.figures.RATES), "| controllers:", controllers)

# %% [markdown]
# ## Table 2 at both rates
# A controller that cannot run at a rate (the shipped networks are trained for 1 kHz) is
# listed as `unavailable` with the reason.

# %%
tables = {
    rate: sw.figures.rate_comparison(rate, duration=duration, controllers=controllers,
                                     scenarios=scenarios, params=params)
    for rate in sw.figures.RATES
}  # fmt: skip
header, rows = sw.figures.table2_rows(tables)
sw.figures.save_table(header, rows, out["table2"],
                      title="Table 2: 30 deg ulnar step, our plant, both rates")  # fmt: skip
print(sw.figures.markdown_table(header, rows))

# %%
fig = sw.figures.rates_figure(tables, scenarios=[s for s in ("nominal", "disturbance")
                                                 if s in scenarios])  # fmt: skip
sw.figures.save_figure(fig, out["table2_rates"])
fig  # noqa: B018  (a notebook shows the figure)

# %% [markdown]
# ## Held-out robustness set
# **Placeholder.** `softwrist compare --robust` (a held-out set of plants) is being added on
# `main`; until its public function exists this cell repeats the nominal comparison at 1 kHz
# for the controllers above, so that the notebook's structure is in place. Replace it by the
# robust comparison when it lands.

# %%
robust_placeholder = sw.run_comparison("ulnar", 30.0, duration=duration,
                                       controllers=tuple(controllers), params=params)  # fmt: skip
for name, m in robust_placeholder["nominal"].items():
    print(f"{name:12s} nominal settling {m['settling_time_s']} s, status {m['status']}")

# %% [markdown]
# ## Design margins (`softwrist design`)
# Peak sensitivity Ms, gain and phase margins, delay margin and the slowest closed-loop pole
# on the full modal model (all bending modes, motor lag, the loop's delay). At full size every
# design of `softwrist design` is searched and checked on a nonlinear step (minutes); in quick
# mode only the registry PID's margins are computed.

# %%
loops = sw.figures.design_margins(params, search=not quick)
header, rows = sw.figures.design_margin_rows(loops)
sw.figures.save_table(header, rows, out["design_margins"],
                      title="Loop margins on the full modal model")  # fmt: skip
print(sw.figures.markdown_table(header, rows))
