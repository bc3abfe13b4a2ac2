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
# # 01 — The wrist model: beam checks, the eight motions, the measured output's zeros
#
# The plant (`sw.WristPlant`) is a small-strain Timoshenko model of the five springs with exact
# constant-curvature kinematics for the disc poses. This notebook checks the beam code against
# independent solutions, draws the paper's eight motions (Fig. 5) as discs and backbone, and
# looks at the zeros of the output the camera measures (the marker beyond disc 5), which decide
# how fast any controller can be.
#
# Writes into `paper_figs/` (or `$SOFTWRIST_FIGS`) the files `sw.figures.NOTEBOOK_OUTPUTS`
# lists for `01_model`; `SOFTWRIST_QUICK=1` uses small sizes (as the tests do). Every number
# below is computed from the model: the default parameters may change.

# %%
import jax
import jax.numpy as jnp
import numpy as np
import scipy.linalg
import scipy.optimize

import softwrist as sw

jax.config.update("jax_enable_x64", True)
quick = sw.figures.quick_mode()
out = sw.figures.notebook_outputs("01_model")
params = sw.WristParams()
plant = sw.WristPlant(params)
print(f"quick = {quick}; writing {sorted(out)} into {sw.figures.figures_folder()}")

# %% [markdown]
# ## 1. Beam checks
# The equivalent uniform backbone of the five springs (`sw.segment_properties`: `EI`, `kGA`,
# `EA` of a segment; `sw.beam` takes `E, G, A, I`), with the wrist's disc mass smeared along it
# for the frequencies.
#
# **Static tip load.** The analytic Timoshenko cantilever gives `δ = F L³/(3EI) + F L/(kGA)`;
# the finite elements (`sw.beam.static_tip`) should match it to rounding for any mesh.

# %%
seg = sw.segment_properties(params)
length = float(params.length)
ei, kga, ea = (float(seg[k][0]) for k in ("EI", "kGA", "EA"))
second = float(params.second_moment)
area = ea / (ei / second)
mass = 5 * float(params.disc_mass)  # smeared: kg over the length
beam = sw.beam.UniformBeam(
    length=length, youngs_modulus=ei / second, shear_modulus=kga / area, area=area,
    second_moment=second, shear_coefficient=1.0, density=mass / (area * length),
)  # fmt: skip
forces = np.linspace(0.0, 2.0, 5 if quick else 11)
tip_analytic = forces * length**3 / (3 * ei) + forces * length / kga
tip_fem = np.array([float(sw.beam.static_tip(beam, f, 0.0, n_elements=4)[0]) for f in forces])
print(f"max |FEM - analytic| tip deflection: {np.max(np.abs(tip_fem - tip_analytic)):.2e} m "
      f"(largest deflection {tip_analytic.max() * 1e3:.2f} mm)")  # fmt: skip


# %% [markdown]
# **Natural frequencies.** For a trial frequency the Timoshenko equations (shear and rotary
# inertia) are a linear ODE with constant coefficients in `(w, ψ, M, V)`; clamped at the root
# and free at the tip, the frequencies are the zeros of a 2×2 determinant of the transfer matrix
# `expm(A(Ω))` — no elements involved. Made non-dimensional with `Ω² = ρA ω² L⁴/EI`,
# `φ = EI/(kGA L²)`, `r² = I/(A L²)`.


# %%
def transfer_matrix_frequencies(n_modes, phi, r2):
    """Non-dimensional clamped-free Timoshenko frequencies by scanning the determinant."""

    def det(om):
        o2 = om**2
        a = np.array([[0, 1, 0, phi], [0, 0, 1, 0], [0, -o2 * r2, 0, -1], [-o2, 0, 0, 0]])
        t = scipy.linalg.expm(a)
        return float(np.linalg.det(t[2:4, 2:4]))  # M(1) = V(1) = 0 from the free M(0), V(0)

    roots, om, step = [], 0.2, 0.01
    f0 = det(om)
    while len(roots) < n_modes:
        f1 = det(om + step)
        if np.sign(f1) != np.sign(f0):
            roots.append(scipy.optimize.brentq(det, om, om + step))
        om, f0 = om + step, f1
    return np.array(roots)


n_modes = 3 if quick else 5
phi = ei / (kga * length**2)
r2 = second / (area * length**2)
rho_a = mass / length
freq_ref = transfer_matrix_frequencies(n_modes, phi, r2) * np.sqrt(ei / (rho_a * length**4))
freq_ref /= 2 * np.pi
freq_fem = np.asarray(sw.beam.natural_frequencies(beam, n_modes, n_elements=20 if quick else 60))
for k, (a, b) in enumerate(zip(freq_ref, freq_fem), start=1):
    print(f"mode {k}: transfer matrix {a:9.3f} Hz, finite elements {b:9.3f} Hz, "
          f"relative difference {abs(b - a) / a:.1e}")  # fmt: skip
f_bend, f_axial = (np.asarray(f) for f in plant.natural_frequencies())
print(f"the plant itself (lumped discs, hand and springs): first bending modes "
      f"{np.round(f_bend[:3], 2)} Hz, axial {np.round(f_axial[:1], 1)} Hz")  # fmt: skip

# %% [markdown]
# **Large deflection.** A transverse force at disc 5 (the hand's offset set to zero): the
# relative difference of the tip deflection between the plant and the geometrically exact beam
# (`sw.beam.static_shape`) as the load grows — the geometric nonlinearity the small-strain
# plant leaves out.

# %%
flat = params.replace(hand_com_offset=np.asarray(1e-12))
flat_plant = sw.WristPlant(flat)
loads = np.linspace(0.2, 3.0, 4 if quick else 10)
rel = []
for f in loads:
    state = flat_plant.static_state(jnp.zeros(4), jnp.array([f, 0.0, 0.0, 0.0]))
    y_plant = float(flat_plant.disc_poses(state)[0][-1, 1])
    xy, _ = sw.beam.static_shape(beam, 0.0, tip_force=jnp.array([0.0, f]), n_elements=40)
    rel.append(abs(y_plant - float(xy[-1, 1])) / abs(float(xy[-1, 1])))
rel = np.array(rel)
print(f"relative difference {rel[0]:.1e} at {loads[0]:.1f} N, {rel[-1]:.1e} at {loads[-1]:.1f} N")
fig = sw.figures.beam_checks_figure(
    force_n=forces, tip_analytic_m=tip_analytic, tip_fem_m=tip_fem,
    mode=np.arange(1, n_modes + 1), freq_reference_hz=freq_ref, freq_fem_hz=freq_fem,
    load_n=loads, large_deflection_rel=rel,
)  # fmt: skip
sw.figures.save_figure(fig, out["model_beam_checks"])
fig  # noqa: B018  (a notebook shows the figure)

# %% [markdown]
# ## 2. The eight motions (Fig. 5)
# Radial, ulnar, flexion and extension, each as "-1" (a step to 30° and hold) and "-2" (there
# and back along a minimum-jerk path), under the PID in closed loop. The wrist's shape at a few
# instants is drawn as its discs (width `2 × disc_radius`) and backbone: the shape the springs
# hold at the closed-loop bending angle of that instant (inverse statics, gravity included).

# %%
duration = 3.0 if quick else 5.0
scenarios = [sw.make_scenario(sw.motion_reference(m, duration=duration)) for m in sw.MOTIONS]
pid = sw.make_controller("pid", params)
# in batches of three (the comparison's width; the last padded with its final motion), so that
# the closed loop compiled for Table 2 (notebook 04, `softwrist reproduce`) runs these too
chunks = [scenarios[i : i + 3] for i in range(0, len(scenarios), 3)]
parts = [
    sw.simulate_many(params, pid, sw.stack_scenarios(c + c[-1:] * (3 - len(c)))) for c in chunks
]
res = jax.tree.map(lambda *x: np.concatenate([np.asarray(a) for a in x])[: len(scenarios)], *parts)
print("episode status:", dict(zip(sw.MOTIONS, sw.status_names(res.status))))


times = np.array([0.3, 0.6, 1.0, duration - 0.05]) if quick else np.array(
    [0.2, 0.4, 0.7, 1.0, 2.0, 2.5, duration - 0.05]
)  # fmt: skip
shapes = sw.figures.motion_snapshots(params, res, times)
for i, name in enumerate(sw.MOTIONS):
    plane = sw.DIRECTIONS[name.split("-")[0].lower()][0]
    final = np.rad2deg(np.asarray(res.angles[i])[-1, plane])
    print(f"{name:12s} final angle {final:7.2f} deg")
fig = sw.figures.motions_figure(shapes, disc_radius=float(params.disc_radius))
sw.figures.save_figure(fig, out["model_motions"])
fig  # noqa: B018  (a notebook shows the figure)

# %% [markdown]
# ## 3. The measured output's zeros and what they mean for control
# The camera tracks a marker `marker_offset` beyond disc 5. The current → marker transfer
# function of one plane (all bending modes and the motor lag) has finite zeros that move with
# that offset. A zero in the right half plane (non-minimum phase) bounds the bandwidth any
# linear controller can reach — roughly below its real part — and makes the marker first move
# the wrong way; past a critical offset the zero leaves through infinity and comes back in the
# left half plane. The disc-5 deflection and rotation outputs are shown for comparison.

# %%
marker_offset = float(params.marker_offset)
zeros0 = sw.figures.marker_zeros(params, [0.0])
critical = float(zeros0["critical_offset_m"])
top = max(2.0 * marker_offset, 1.5 * critical, 0.01)
offsets = np.linspace(0.0, top, 12 if quick else 40)
offsets = np.unique(np.append(offsets, marker_offset))
zeros = sw.figures.marker_zeros(params, offsets)
i_marker = int(np.argmin(np.abs(offsets - marker_offset)))
right = float(zeros["rightmost_real"][i_marker])
print(f"critical marker offset: {critical * 1e3:.2f} mm; the rig's marker sits at "
      f"{marker_offset * 1e3:.1f} mm")  # fmt: skip
if right > 0:
    print(f"at the rig's offset a right-half-plane zero at {right:.3g} rad/s limits the "
          f"marker loop's bandwidth to well below it")  # fmt: skip
else:
    print(f"at the rig's offset every zero is in the left half plane (largest real part "
          f"{right:.3g} rad/s): the marker loop is minimum phase")  # fmt: skip
for name in ("deflection_zeros", "rotation_zeros"):
    z = np.asarray(zeros[name])
    print(f"{name}: {z.size} zeros, largest real part {np.max(z.real):.3g} rad/s")
fig = sw.figures.output_zeros_figure(zeros, marker_offset_m=marker_offset)
sw.figures.save_figure(fig, out["model_output_zeros"])
fig  # noqa: B018  (a notebook shows the figure)
