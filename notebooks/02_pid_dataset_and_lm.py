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
# # 02 — The PID data set and the Levenberg–Marquardt fit (Fig. 4, Table 1)
#
# The paper trains its 5-7-10 tansig network on "error-current data pairs obtained from the PID
# controller scheme" with Levenberg–Marquardt (MATLAB's `trainlm`). We log the pairs from
# closed-loop PID runs on the simulated wrist (`sw.make_pid_dataset`), fit the neuro-controller's
# own network with our trainlm-like LM (`sw.fit_lm`) and draw the regression plots (Fig. 4a) and
# the per-epoch gradient, μ and validation checks (Fig. 4b), for two input sets
# (`sw.training` feature sets):
#
# - `error`: the paper's input, the deflection error alone;
# - `pid`: (e, ∫e, ė), the PID's own filter signals.
#
# Writes the files `sw.figures.NOTEBOOK_OUTPUTS["02_pid_dataset_and_lm"]` lists;
# `SOFTWRIST_QUICK=1` uses a small data set and few epochs.

# %%
import jax

import softwrist as sw

jax.config.update("jax_enable_x64", True)
quick = sw.figures.quick_mode()
out = sw.figures.notebook_outputs("02_pid_dataset_and_lm")
params = sw.WristParams()
n_episodes = 8 if quick else 48
max_epochs = 15 if quick else 300

# %% [markdown]
# ## The data set
# Closed-loop PID episodes over steps, there-and-back motions and sinusoids in the four
# directions, with springs, payload and pushes drawn at random (see `sw.make_pid_dataset`).

# %%
dataset = sw.make_pid_dataset(seed=0, n_episodes=n_episodes, params=params)
print(f"{dataset.n_samples} samples from {n_episodes} episodes")
for name, col in zip(sw.FEATURE_ORDER, dataset.x.T):
    print(f"  {name:10s} range [{col.min():+.3g}, {col.max():+.3g}]")
print(f"  current    range [{dataset.y.min():+.3g}, {dataset.y.max():+.3g}] A")

# %% [markdown]
# ## Levenberg–Marquardt for both input sets
# 70/15/15 random division, trainlm's μ schedule, stop after 6 validation failures.

# %%
histories, controllers = {}, {}
for features in ("error", "pid"):
    ctrl, hist = sw.fit_lm(dataset, features=features, seed=0, params=params,
                           max_epochs=max_epochs)  # fmt: skip
    histories[features], controllers[features] = hist, ctrl
    print(f"{features:5s}: {hist.n_epochs} epochs, stop = {hist.stop_reason}, "
          f"R_all = {hist.r_all:.4f}, best epoch {hist.best_epoch}")  # fmt: skip

# %% [markdown]
# ## Fig. 4a — regression
# **Read R with care.** With the `pid` inputs the PID's targets are a *clipped linear function
# of the inputs* (`u = sat(Kp e + Ki ∫e + Kd ė)`), so R close to 1 is guaranteed by
# construction: it says the network can represent the PID, not that it controls well. With the
# paper's error-only input the same error comes with different currents (the integral action is
# invisible), so R is bounded well below 1 whatever the training.

# %%
fig = sw.figures.regression_figure(histories)
sw.figures.save_figure(fig, out["training_regression"])
fig  # noqa: B018  (a notebook shows the figure)

# %% [markdown]
# ## Fig. 4b — gradient, μ and validation checks per epoch

# %%
fig = sw.figures.training_state_figure(histories)
sw.figures.save_figure(fig, out["training_state"])
fig  # noqa: B018  (a notebook shows the figure)

# %% [markdown]
# ## Table 1 — training parameters and results
# The paper's column as printed (on its own model and data); ours computed above. LM has no
# learning rate (μ plays its part); "accuracy" is the regression R on all samples; the losses are
# the MSE of the best-validation network in units of `(u / current_limit)²`
# (`sw.figures.table1_rows`).

# %%
header, rows = sw.figures.table1_rows(histories, controllers)
sw.figures.save_table(header, rows, out["table1"], title="Table 1: NN training")
print(sw.figures.markdown_table(header, rows))
print("note: the (e, ∫e, ė) R is high by construction (targets are a clipped linear function "
      "of the inputs)")  # fmt: skip
