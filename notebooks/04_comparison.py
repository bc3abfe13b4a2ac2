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
# Every shipped controller has a variant for both rates (the networks: `softwrist train` and
# `softwrist train --rig`); one that cannot run at a rate is listed as `unavailable` with the
# reason.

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
# ## Held-out robustness set (`softwrist compare --robust`)
# Cases the training never saw (`sw.HELD_OUT_CASES`: every spring at 0.5 or 1.5, per-spring
# +-30 % patterns whose stiffest-to-weakest ratio no training draw reaches, a 0.3 kg payload, a
# 3 N push for 0.5 s during the step, and every spring weakening by 30 % over a 20 s episode),
# on a 30 deg ulnar and a 30 deg extension step, at both loops. Criteria (`sw.ROBUST_CRITERIA`): never diverge, settle within 3 s, steady-state error
# <= 1e-3 rad. The steady-state error is given in rad (the bending angle) and in m (the disc-5
# deflection the controllers regulate): off the nominal springs the deflection that the
# nominal model maps to 30 deg is another angle, so a loop with zero deflection error can
# still miss the angle. Quick mode: Table 2's two controllers, three cases, one direction: a
# batch of three episodes of the same length as Table 2's, so the closed loops compiled above
# are reused (a new compile per controller and loop would double the notebook's time).

# %%
if quick:
    robust = sw.run_robust(controllers, cases=sw.HELD_OUT_CASES[:3],
                           directions=sw.ROBUST_DIRECTIONS[:1], duration=duration,
                           params=params)  # fmt: skip
else:
    robust = sw.run_robust(params=params, duration=duration)
summary = sw.robust_summary(robust)
header, rows = sw.robust_rows(summary)
sw.figures.save_table(header, rows, out["table2_robust"],
                      title="Held-out robustness set, both loops")  # fmt: skip
print(sw.format_robust(summary))
# adaptation on (nn_adaptive) against off (nn_ff) on the scales and the drift: ratios < 1 mean
# adaptation helped (empty in quick mode, which runs neither network)
print(sw.format_adaptation(sw.adaptation_effect(robust)))

# %% [markdown]
# The same set with the loops correcting their deflection measurement by the marker's
# orientation (`orientation_tau` 0.5 s, `sw.Scenario`): at steady state they then hold the
# target angle on any springs (docs/controllers.md, "Orientation correction"). Full size only
# (a new compile per controller and loop).

# %%
if not quick:
    corrected = sw.robust_summary(sw.run_robust(params=params, duration=duration,
                                                orientation_tau=0.5))  # fmt: skip
    print(sw.format_robust(corrected))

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
