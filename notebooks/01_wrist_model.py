# ---
# jupyter:
#   jupytext:
#     formats: py:percent
# ---

# %% [markdown]
# # The wrist model against beam theory
#
# The plant (`softwrist.WristPlant`) is a small-strain Timoshenko model of the five springs with
# exact constant-curvature kinematics for the disc poses. Here we compare it with the
# geometrically exact planar beam (`softwrist.beam.static_shape`) of the same equivalent
# backbone, under a pure end moment (where both should give the same circular arc) and under a
# transverse tip force (where the small-strain model departs as the deflection grows).
#
# Run as a script or open with jupytext. `SOFTWRIST_FIGS` sets where the figure goes
# (default `paper_figs/`); `SOFTWRIST_QUICK=1` uses fewer load cases (as `tests/test_notebooks.py`
# does). Measured: the pure-moment arcs coincide to rounding; under a tip force the difference
# is ~3e-4 at 0.2 N and ~2 % at 3 N (geometric nonlinearity the small-strain model leaves out).

# %%
import os

import jax
import jax.numpy as jnp
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import softwrist as sw

jax.config.update("jax_enable_x64", True)
out_dir = os.environ.get("SOFTWRIST_FIGS", "paper_figs")
quick = os.environ.get("SOFTWRIST_QUICK") == "1"
os.makedirs(out_dir, exist_ok=True)

params = sw.WristParams()
seg = sw.segment_properties(params)
length = float(params.length)
ei = float(seg["EI"][0])
kga = float(seg["kGA"][0])
ea = float(seg["EA"][0])
# the equivalent uniform backbone of the five equal springs (softwrist.beam takes E, G, A, I)
second = float(params.second_moment)
area = ea / (ei / second)
beam = sw.beam.UniformBeam(
    length=length,
    youngs_modulus=ei / second,
    shear_modulus=kga / area,
    area=area,
    second_moment=second,
    shear_coefficient=1.0,
    density=1.0,
)

# %% [markdown]
# ## Pure end moment: the same arc
# The tip angle of the spring chain is `M * sum(1/k)`; the exact beam gives `M L / EI`.

# %%
plant = sw.WristPlant(params)
compliance = float(np.sum(1 / np.asarray(params.spring_stiffness)))
angles = [30.0, 90.0] if quick else [30.0, 60.0, 90.0]
moment_rows = []
fig, ax = plt.subplots(1, 2, figsize=(10, 4))
for deg in angles:
    moment = np.deg2rad(deg) / compliance
    state = plant.static_state(jnp.zeros(4), jnp.array([0.0, 0.0, moment, 0.0]))
    pos, _ = plant.disc_poses(state)
    xy, th = sw.beam.static_shape(beam, moment, n_elements=20)
    pos, xy = np.asarray(pos), np.asarray(xy)
    moment_rows.append(
        (deg, float(np.rad2deg(th[-1])), float(np.linalg.norm(pos[-1, :2] - xy[-1])))
    )
    ax[0].plot(
        xy[:, 1] * 1e3, xy[:, 0] * 1e3, "-", lw=3, alpha=0.3, label=f"exact beam, {deg:.0f} deg"
    )
    ax[0].plot(pos[:, 1] * 1e3, pos[:, 0] * 1e3, "o", ms=4, label=f"plant discs, {deg:.0f} deg")
ax[0].set_aspect("equal")
ax[0].set_xlabel("y [mm]")
ax[0].set_ylabel("x [mm]")
ax[0].set_title("pure end moment")
ax[0].legend(fontsize=7)
for deg, exact_deg, gap in moment_rows:
    print(
        f"{deg:5.1f} deg: exact beam tip angle {exact_deg:7.3f} deg, tip distance plant-exact {gap * 1e6:.3f} um"
    )

# %% [markdown]
# ## Tip force: where small strain stops being enough
# A transverse force at disc 5 (the hand's offset set to zero): relative difference of the
# tip deflection between the plant and the geometrically exact beam as the load grows.

# %%
flat = params.replace(hand_com_offset=np.asarray(1e-12))
flat_plant = sw.WristPlant(flat)
forces = np.linspace(0.2, 3.0, 4 if quick else 10)
rel = []
for f in forces:
    state = flat_plant.static_state(jnp.zeros(4), jnp.array([f, 0.0, 0.0, 0.0]))
    y_plant = float(flat_plant.disc_poses(state)[0][-1, 1])
    xy, _ = sw.beam.static_shape(beam, 0.0, tip_force=jnp.array([0.0, f]), n_elements=40)
    rel.append(abs(y_plant - float(xy[-1, 1])) / abs(float(xy[-1, 1])))
ax[1].semilogy(forces, rel, "o-")
ax[1].set_xlabel("tip force [N]")
ax[1].set_ylabel("|y_plant - y_exact| / y_exact")
ax[1].set_title("transverse tip force")
fig.tight_layout()
fig.savefig(os.path.join(out_dir, "model_vs_exact_beam.png"), dpi=120)
for f, r in zip(forces, rel):
    print(f"F = {f:4.2f} N: relative tip-deflection difference {r:.2e}")
