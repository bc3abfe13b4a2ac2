# ---
# jupyter:
#   jupytext:
#     formats: py:percent
# ---

# %% [markdown]
# # Spring stiffness from logs: simulated and hardware-in-the-loop
#
# `softwrist.identify` fits factors on the nominal springs (and on the damping) to a trajectory
# log by Levenberg-Marquardt through the plant, with Gauss-Newton 95 % intervals and an
# identifiability report. Here we check it where the truth is known:
#
# 1. **Simulated logs**: the excitation plan of `softwrist excite` run open loop on wrists with
#    hidden stiffness factors, with camera-like white noise on the tip deflection (what
#    `softwrist excite --simulate` and `softwrist simulate --noise-std ... --save` write): one
#    global factor, repeated over noise draws (do the intervals cover the truth?), then one
#    factor per spring, with the identifiability spectrum.
# 2. **A hardware-in-the-loop log**: the real firmware in simavr, the rig's host software and a
#    rendered camera around a plant with hidden stiffness (`softwrist rig sim --log`), identified
#    from the camera's measurement. The HIL plant is driven by the tendon tension that the
#    stepper positions give, sampled at the loop rate on the firmware's clock:
#    `softwrist.identify.hil_log_data` puts such a log on the plant's 1 ms grid.
#
# `SOFTWRIST_QUICK=1`: a short excitation plan (7 s instead of 24 s), two hidden factors x two
# noise draws, one 3 s HIL run; otherwise five factors x ten draws and four HIL runs.
# Almost all of the time is compilation (one per kind of fit).
#
# Measured (2026-12-15, full size, seed preset, 2-core CPU shared with other jobs): 50 simulated
# fits of the global factor, relative error RMS 8e-5 (max 2e-4), 95 % intervals +-1.6e-4, coverage
# 96 %; five springs from one log not identifiable (condition number ~1e5, two weak directions).
# HIL camera fits of four steps: relative errors 2e-4 to 3e-4 for radial, flexion and ulnar steps,
# 1 % for the extension step (the tracker's mean error in plane 1 was -0.13 mm there), coverage 3
# of 4; from the plant's own deflection the factor comes back to 1e-11. 22 min at full size; the
# quick size 93 s (2-core CPU shared with one other job, the HIL runs on the seed wrist then).
# Since the HIL's held start the HIL runs are on the default (credible) wrist; measured then
# (2026-12-15, quick size, 2-core CPU shared with other jobs): one radial step (2.5 s after the
# 1 s held pre-roll, hidden factor 0.8) gave a camera fit of 0.7996 [0.7994, 0.7998] (relative
# error 5e-4; the interval misses 0.8, the camera's error is not white) and a plant-truth fit
# of 0.8 to 3e-12; 101 s at the quick size (36 of 350 HIL ticks overran).

# %%
OUTPUTS = [
    "identify_global.png", "identify_global.csv",
    "identify_per_spring.png", "identify_per_spring.csv",
    "identify_spectrum.png", "identify_spectrum.csv",
    "identify_hil.png", "identify_hil.csv",
    "identify_hil_fit.png", "identify_hil_fit.csv",
]  # fmt: skip

# %%
import os
import tempfile
import time

import jax
import jax.numpy as jnp
import matplotlib

matplotlib.use("Agg")
import numpy as np

import softwrist as sw
import softwrist.figures as swf

jax.config.update("jax_enable_x64", True)
out_dir = os.environ.get("SOFTWRIST_FIGS", "paper_figs")
quick = os.environ.get("SOFTWRIST_QUICK") == "1"
os.makedirs(out_dir, exist_ok=True)
work = tempfile.mkdtemp(prefix="softwrist-06-")
t_start = time.perf_counter()

base = sw.WristParams()  # the nominal wrist the factors apply to
NOISE_STD = 5e-4  # m: camera-like marker noise (the README's `simulate --noise-std 5e-4`)
if quick:
    plan = sw.identify.excitation_plan(chirp_s=1.5, hold=0.3)
    global_truths, seeds = [0.8, 1.2], [0, 1]
else:
    plan = sw.identify.excitation_plan()
    global_truths, seeds = [0.6, 0.8, 1.0, 1.2, 1.4], list(range(10))
print(f"excitation plan: {plan['time'].size} samples of {plan['header']['dt']} s; segments "
      + ", ".join(s["name"] for s in plan["header"]["segments"]))  # fmt: skip


def with_springs(factors, nominal=base):
    """`nominal` with its five spring stiffnesses multiplied by `factors` (scalar or (5,))."""
    return nominal.replace(spring_stiffness=nominal.spring_stiffness * jnp.asarray(factors, float))


# %% [markdown]
# ## One global factor from simulated logs
# Each hidden factor is simulated once (noise-free) and measured with several noise draws; each
# draw is identified on its own. `coverage` is the fraction of 95 % intervals that contain the
# hidden factor (95 % expected, if the intervals are right).

# %%
rows = {"true": [], "estimate": [], "low": [], "high": [], "seed": [], "damping": []}
ident_global = None
for truth in global_truths:
    clean = sw.identify.simulate_plan(with_springs(truth), plan)
    for seed in seeds:
        log = sw.identify.measured_log(clean, NOISE_STD, seed)
        ident_global = sw.identify.identify([sw.identify.log_data(log, f"s={truth}, seed {seed}")])
        lo, hi = ident_global.ci95["stiffness_scale"]
        for k, v in zip(rows, (truth, ident_global.factors["stiffness_scale"], lo, hi, seed,
                               ident_global.factors["damping_scale"])):  # fmt: skip
            rows[k].append(v)
g = {k: np.asarray(v, float) for k, v in rows.items()}
rel = (g["estimate"] - g["true"]) / g["true"]
cover_sim = float(np.mean((g["low"] <= g["true"]) & (g["true"] <= g["high"])))
half = (g["high"] - g["low"]) / 2 / g["estimate"]
print(f"global factor, {rel.size} fits at noise {NOISE_STD * 1e3:g} mm: |relative error| max "
      f"{np.abs(rel).max():.2e}, RMS {np.sqrt(np.mean(rel**2)):.2e}; interval half-width "
      f"{half.mean():.2e} (relative); coverage {cover_sim:.0%}")  # fmt: skip
fig = swf.identified_vs_true_figure(
    {f"simulated excitation logs, noise {NOISE_STD * 1e3:g} mm": g},
    xlabel="true global stiffness factor",
    title="global stiffness factor from simulated logs (95 % Gauss-Newton intervals)",
)
swf.save_figure_with_data(
    fig, {**g, "relative_error": rel}, os.path.join(out_dir, "identify_global")
)

# %% [markdown]
# ## One factor per spring
# The same plan on a wrist whose five springs are each off by a different factor, fitted with
# one factor per spring. One tip marker sees the springs in series; the identifiability report
# says which combinations the log resolves.

# %%
spring_truth = np.array([0.7, 1.0, 1.2, 0.9, 1.1])
clean = sw.identify.simulate_plan(with_springs(spring_truth), plan)
log_ps = sw.identify.log_data(sw.identify.measured_log(clean, NOISE_STD, 0), "per-spring log")
ident_ps = sw.identify.identify([log_ps], per_spring=True)
report_ps = sw.identify.identifiability([log_ps], ident_ps)
names = [f"spring_{i}" for i in range(1, 6)]
ps = {
    "true": spring_truth,
    "estimate": np.array([ident_ps.factors[n] for n in names]),
    "low": np.array([ident_ps.ci95[n][0] for n in names]),
    "high": np.array([ident_ps.ci95[n][1] for n in names]),
}
for n, t, e, lo, hi in zip(names, *ps.values()):
    flag = "" if ident_ps.identifiable[n] else "  (not identifiable)"
    print(f"{n}: true {t:.3f}, identified {e:.3f}, 95 % [{lo:.3g}, {hi:.3g}]{flag}")
print("warnings:", report_ps["warnings"])
print("advice:", report_ps["advice"])
print("weak directions:", [w["combination"] for w in report_ps["weak_directions"]])
fig = swf.identified_vs_true_figure(
    {"five springs, one simulated excitation log": ps},
    xlabel="true factor of each spring",
    title=f"per-spring factors (condition number {report_ps['condition_number']:.3g}; "
    "unbounded intervals are clipped by the axes)",
)
fig.axes[0].set_ylim(0, 2.5)  # unbounded intervals would hide the estimates
fig.axes[1].set_ylim(-1.5, 1.5)
swf.save_figure_with_data(
    fig, {"spring": np.arange(1, 6), **ps}, os.path.join(out_dir, "identify_per_spring")
)

# %% [markdown]
# ## A hardware-in-the-loop log
# The 100 Hz tanh-PID of `softwrist rig sim` makes a step on a plant whose springs are all off
# by a hidden factor; the run's log holds the camera's tip deflection (extra
# `measured_tip_deflection`), the plant's own (the core column) and the tension the stepper
# positions gave. We identify the global factor from the camera, and, to separate the camera's
# error from the rest, from the plant's own deflection. The HIL runs are on the default
# (credible) wrist, gravity on: each starts held (the plant at rest in the equilibrium of the
# firmware's holding positions, which the log says, `plant_start` "static", so the fit starts
# there too) and holds the straight pose for 1 s before the step. The fits take the credible
# wrist as their nominal.

# %%
import softwrist.hil as hil

why = hil.hil_available()
if why is not None:
    raise RuntimeError(f"the HIL part needs the firmware emulator (simavr, avr-gcc): {why}")
if quick:
    hil_runs = [(0.8, "radial", 0)]
    hil_duration = 2.5  # plus the 1 s held pre-roll, which the log holds too
else:
    hil_runs = [(0.75, "radial", 0), (0.9, "flexion", 1), (1.15, "ulnar", 2), (1.3, "extension", 3)]
    hil_duration = 5.0
hil_base = sw.WristParams()
hil_rows = {k: [] for k in ("true", "estimate", "low", "high", "truth_estimate", "residual_rms_m",
                             "noise_std_m", "overruns", "ticks")}  # fmt: skip
hil_last = None
for truth, direction, seed in hil_runs:
    path = os.path.join(work, f"hil_{truth}.npz")
    rep = hil.run_hil(duration=hil_duration, direction=direction, params=with_springs(truth, hil_base),
                      seed=seed, log=path, compare=False)  # fmt: skip
    traj = sw.load_trajectory(path)
    cam = sw.identify.hil_log_data(traj, path, signal="measured")
    ident_cam = sw.identify.identify([cam], base=hil_base)
    ident_truth = sw.identify.identify([sw.identify.hil_log_data(traj, path, signal="truth")],
                                       base=hil_base)  # fmt: skip
    lo, hi = ident_cam.ci95["stiffness_scale"]
    vals = (truth, ident_cam.factors["stiffness_scale"], lo, hi, ident_truth.factors["stiffness_scale"],
            ident_cam.residual_rms_m, ident_cam.noise_std_m, rep["runtime"]["overruns"], rep["runtime"]["n_ticks"])  # fmt: skip
    for k, v in zip(hil_rows, vals):
        hil_rows[k].append(v)
    cam_err = traj.extras["measured_tip_deflection"] - traj.tip_deflection
    print(f"HIL {direction} step, hidden factor {truth}: camera fit {vals[1]:.4f} [{lo:.4f}, {hi:.4f}], "
          f"plant-truth fit {vals[4]:.6f}; residual RMS {1e6 * vals[5]:.1f} um; camera error RMS "
          f"{1e6 * np.sqrt(np.nanmean(cam_err**2)):.1f} um, mean {np.round(1e6 * np.nanmean(cam_err, 0), 1)} um; "
          f"{vals[7]} of {vals[8]} ticks overran")  # fmt: skip
    hil_last = (traj, cam, ident_cam)
h = {k: np.asarray(v, float) for k, v in hil_rows.items()}
rel_hil = (h["estimate"] - h["true"]) / h["true"]
cover_hil = float(np.mean((h["low"] <= h["true"]) & (h["true"] <= h["high"])))
print(f"HIL camera fits: |relative error| max {np.abs(rel_hil).max():.2e}; coverage {cover_hil:.0%} "
      f"of {rel_hil.size}; plant-truth fits: |relative error| max "
      f"{np.abs((h['truth_estimate'] - h['true']) / h['true']).max():.1e}")  # fmt: skip
fig = swf.identified_vs_true_figure(
    {
        "simulated excitation logs": g,
        "HIL step, camera": {k: h[k] for k in ("true", "estimate", "low", "high")},
        "HIL step, plant's own deflection (noise-free, no interval)": {
            "true": h["true"],
            "estimate": h["truth_estimate"],
        },
    },
    xlabel="true global stiffness factor",
    title="global stiffness factor: simulated logs and hardware-in-the-loop logs",
)
swf.save_figure_with_data(fig, {**{f"hil_{k}": v for k, v in h.items()}, "hil_relative_error": rel_hil},
                          os.path.join(out_dir, "identify_hil"))  # fmt: skip

# %% [markdown]
# The last HIL run's camera signal against the nominal wrist and the identified one (the model
# driven by the log's tension on the 1 ms grid, sampled at the camera's ticks).

# %%
traj, cam, ident_cam = hil_last


@jax.jit
def tension_response(params, tension):
    plant = sw.WristPlant(params, dt=cam.dt)
    step = lambda s, t: (lambda s1: (s1, plant.observe(s1).tip_deflection))(
        plant.step_tension(s, t)
    )
    # the held start: at rest in the equilibrium of the first tick's tension (cam.start)
    s0 = plant.init() if cam.start is None else plant.static_state_tension(cam.start)
    return jax.lax.scan(step, s0, tension)[1]


at = np.flatnonzero(cam.mask)
t_fit = (at + 1) * cam.dt
preds = {
    "nominal wrist": np.asarray(tension_response(hil_base, cam.currents))[at],
    f"identified (factor {ident_cam.factors['stiffness_scale']:.3f})": np.asarray(
        tension_response(ident_cam.params, cam.currents)
    )[at],
}
fig = swf.identification_fit_figure(
    t_fit, cam.measured[at], preds, title="HIL log: camera tip deflection against the model"
)
swf.save_figure_with_data(
    fig,
    {"time_s": t_fit, "measured_m": cam.measured[at],
     **{f"model_{i}_m": p for i, p in enumerate(preds.values())}},
    os.path.join(out_dir, "identify_hil_fit"),
)  # fmt: skip

# %% [markdown]
# ## The identifiability spectrum
# Singular values of each fit's sensitivity matrix (per unit log-parameter, in noise standard
# deviations). The global fits resolve both of their directions (factor and damping) far
# above the 5 % line; the per-spring fit leaves the directions below it, the combinations of
# springs one tip marker cannot tell apart.

# %%
spectra = {
    "global, simulated": ident_global.singular_values,
    "per spring, simulated": ident_ps.singular_values,
    "global, HIL camera": ident_cam.singular_values,
}
if not quick:  # five springs from one closed-loop step: shown for what it resolves
    ident_hil_ps = sw.identify.identify([cam], per_spring=True, base=hil_base)
    spectra["per spring, HIL camera"] = ident_hil_ps.singular_values
    print("per-spring from the HIL step:", {n: round(v, 3) for n, v in ident_hil_ps.factors.items()},
          "identifiable:", ident_hil_ps.identifiable)  # fmt: skip
fig = swf.identifiability_figure(spectra, title="identifiability spectrum of the fits above")
swf.save_figure_with_data(fig, {k.replace(", ", "_").replace(" ", "_"): v for k, v in spectra.items()},
                          os.path.join(out_dir, "identify_spectrum"))  # fmt: skip
for k, v in spectra.items():
    print(f"{k}: singular values {np.array2string(np.asarray(v), precision=3)}")

# %% [markdown]
# ## What limits identification from a HIL log
#
# - **No model error.** The HIL plant is the identification model itself: from the plant's own
#   deflection the fit returns the hidden factor to rounding, so the HIL part tests the data
#   path (the irregular ~100 Hz firmware clock, the position-driven tension input, the camera),
#   not the model. On the rig the input tension comes through the tendon model
#   (`tendon_stiffness`, the tendon path shortening with the bend), which the HIL takes as exact.
# - **The camera's error is not white.** The tracker's pose error has a pose-dependent mean
#   (printed above per run); the Gauss-Newton intervals assume white noise, so with a bias they
#   are too narrow: compare the HIL coverage with the simulated one.
# - **Rate and excitation.** One closed-loop step in one plane, sampled at ~100 Hz: the fit
#   sees the static gain and the first mode; the second bending mode (~16 Hz) is barely excited
#   by the slow closed loop, so five springs are not separable from it (at full size the per-spring
#   fit of the HIL log is shown in the spectrum).
# - **A loaded host.** The emulated firmware may run slower than real time; the log carries the
#   firmware's clock, so this shortens the record in plant time but does not bias the fit.

# %%
print(f"notebook 06 ({'quick' if quick else 'full'}): {time.perf_counter() - t_start:.1f} s")
for name in OUTPUTS:
    path = os.path.join(out_dir, name)
    assert os.path.getsize(path) > 0, path
