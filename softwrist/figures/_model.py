"""Figures of the wrist model: beam checks, the paper's eight motions (Fig. 5), the zeros of
the measured output, the bending shapes and the open-loop response."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import ArrayLike
from matplotlib.figure import Figure

from .._conventions import DIRECTIONS
from .._plant import WristPlant, currents_for
from ._save import new_figure

__all__ = [
    "beam_checks_figure",
    "marker_zeros",
    "motion_snapshots",
    "motions_figure",
    "open_loop_figure",
    "output_zeros_figure",
    "static_shapes",
    "wrist_shapes_figure",
]

_PLANE_AXIS = ("y (radial +) [mm]", "z (dorsal +) [mm]")


def beam_checks_figure(
    *,
    force_n: ArrayLike,
    tip_analytic_m: ArrayLike,
    tip_fem_m: ArrayLike,
    mode: ArrayLike,
    freq_reference_hz: ArrayLike,
    freq_fem_hz: ArrayLike,
    load_n: ArrayLike,
    large_deflection_rel: ArrayLike,
) -> Figure:
    """Three checks of the beam code side by side.

    **Arguments** (1-D arrays; equal lengths within each pair):

    - `force_n`, `tip_analytic_m`, `tip_fem_m`: tip force (N) and the tip deflection (m) of
      the analytic Timoshenko cantilever and of the finite elements.
    - `mode`, `freq_reference_hz`, `freq_fem_hz`: mode numbers and natural frequencies (Hz)
      of an independent reference and of the finite elements.
    - `load_n`, `large_deflection_rel`: tip force (N) and the relative tip-deflection
      difference (-) between the small-strain plant and the geometrically exact beam.
    """
    fig = new_figure((13.0, 3.8))
    ax = fig.subplots(1, 3)
    f = np.asarray(force_n, float)
    ax[0].plot(f, np.asarray(tip_analytic_m, float) * 1e3, "-", lw=3, alpha=0.4,
               label="analytic Timoshenko")  # fmt: skip
    ax[0].plot(f, np.asarray(tip_fem_m, float) * 1e3, "o", ms=4, label="finite elements")
    ax[0].set_xlabel("tip force [N]")
    ax[0].set_ylabel("tip deflection [mm]")
    ax[0].set_title("static tip load")
    ax[0].legend(fontsize=8)
    m = np.asarray(mode)
    ref, fem = np.asarray(freq_reference_hz, float), np.asarray(freq_fem_hz, float)
    ax[1].semilogy(m, ref, "s", mfc="none", ms=8, label="transfer matrix (exact ODE)")
    ax[1].semilogy(m, fem, "o", ms=4, label="finite elements")
    ax[1].set_xlabel("mode")
    ax[1].set_ylabel("natural frequency [Hz]")
    ax[1].set_title("clamped-free natural frequencies")
    ax[1].legend(fontsize=8)
    ax[2].semilogy(np.asarray(load_n, float), np.asarray(large_deflection_rel, float), "o-",
                   label="|plant - exact| / exact")  # fmt: skip
    ax[2].set_xlabel("transverse tip force [N]")
    ax[2].set_ylabel("relative tip-deflection difference")
    ax[2].set_title("small strain vs geometrically exact")
    ax[2].legend(fontsize=8)
    return fig


def motions_figure(
    shapes: Mapping[str, Sequence[tuple[float, ArrayLike, ArrayLike]]],
    *,
    disc_radius: float,
) -> Figure:
    """The paper's eight motions (Fig. 5) as discs and backbone, one panel per motion.

    **Arguments:**

    - `shapes`: motion name (`softwrist.MOTIONS`, e.g. `"Radial-1"`) -> a sequence of
      `(time_s, positions (6, 3) m, rotations (6, 3, 3))` snapshots (platform and discs 1-5, as
      `WristPlant.disc_poses` returns them), drawn from light (early) to dark (late).
    - `disc_radius`: m, the half-length of each drawn disc.
    """
    names = list(shapes)
    cols = 4
    rows = max(1, -(-len(names) // cols))
    fig = new_figure((3.0 * cols, 3.2 * rows))
    axes = np.asarray(fig.subplots(rows, cols, squeeze=False)).reshape(-1)
    for ax, name in zip(axes, names):
        plane = DIRECTIONS[name.split("-")[0].lower()][0]
        snaps = list(shapes[name])
        for j, (t, pos, rot) in enumerate(snaps):
            pos = np.asarray(pos, float) * 1e3
            rot = np.asarray(rot, float)
            shade = 0.3 + 0.7 * (j + 1) / len(snaps)
            colour = (0.1, 0.3 * shade, shade)
            ax.plot(pos[:, 1 + plane], pos[:, 0], "-", color=colour, lw=1.5,
                    label=f"t = {t:.2f} s")  # fmt: skip
            for k in range(1, pos.shape[0]):
                across = rot[k, :, 1 + plane] * disc_radius * 1e3
                ends = np.stack([pos[k] - across, pos[k] + across])
                ax.plot(ends[:, 1 + plane], ends[:, 0], "-", color=colour, lw=2.5,
                        label="_disc")  # fmt: skip
        ax.set_title(name, fontsize=10)
        ax.set_xlabel(_PLANE_AXIS[plane], fontsize=8)
        ax.set_ylabel("x along the wrist [mm]", fontsize=8)
        ax.set_aspect("equal", adjustable="datalim")
        ax.legend(fontsize=6, loc="lower left")
    for ax in axes[len(names) :]:
        ax.set_visible(False)
    return fig


def marker_zeros(params, offsets_m: ArrayLike) -> dict[str, np.ndarray | float]:
    """The finite zeros of the plane current -> marker transfer function against the marker's
    offset beyond disc 5 (`softwrist._lti.output_zeros`).

    **Arguments:** `params` (a `WristParams`); `offsets_m` (K,) marker offsets (m, >= 0).

    **Returns:** `offsets_m` (K,); `rightmost_real` (K,) the largest real part of any zero
    (rad/s; > 0: a right-half-plane zero); `zeros` (K, Z) complex zeros (rad/s, NaN-padded);
    `critical_offset_m`, the smallest offset without a right-half-plane zero; `deflection_zeros`
    and `rotation_zeros` (complex, rad/s) of the disc-5 deflection and rotation outputs.
    """
    from .._lti import critical_marker_offset, output_zeros

    offsets = np.asarray(offsets_m, float).reshape(-1)
    zs = [np.asarray(output_zeros(params, offset=float(a))) for a in offsets]
    width = max((z.size for z in zs), default=0)
    table = np.full((offsets.size, width), np.nan + 0j)
    for i, z in enumerate(zs):
        table[i, : z.size] = z
    right = np.array([float(np.max(np.real(z))) if z.size else np.nan for z in zs])
    return {
        "offsets_m": offsets,
        "rightmost_real": right,
        "zeros": table,
        "critical_offset_m": float(critical_marker_offset(params)),
        "deflection_zeros": np.asarray(output_zeros(params, output="deflection")),
        "rotation_zeros": np.asarray(output_zeros(params, output="rotation")),
    }


def output_zeros_figure(zeros: Mapping, *, marker_offset_m: float) -> Figure:
    """Where the measured output's zeros lie as the marker moves out from disc 5.

    **Arguments:** `zeros` as [`marker_zeros`][] returns it; `marker_offset_m` (m) the rig's
    marker offset (marked on the plot).

    Left: the largest real part of the zeros (rad/s, symlog) against the offset (mm), with the
    critical offset beyond which no zero is in the right half plane. Right: the zeros of the
    disc-5 deflection, the disc-5 rotation and the marker at `marker_offset_m` in the s-plane.
    """
    fig = new_figure((11.0, 4.0))
    ax = fig.subplots(1, 2)
    off = np.asarray(zeros["offsets_m"], float) * 1e3
    ax[0].plot(off, np.asarray(zeros["rightmost_real"], float), "o-", ms=3,
               label="max Re(zero)")  # fmt: skip
    ax[0].axhline(0.0, color="k", lw=0.8, label="imaginary axis")
    crit = float(zeros["critical_offset_m"]) * 1e3
    ax[0].axvline(crit, color="tab:red", ls="--", lw=1, label=f"critical {crit:.1f} mm")
    ax[0].axvline(marker_offset_m * 1e3, color="tab:green", ls=":", lw=1.5,
                  label=f"marker {marker_offset_m * 1e3:.0f} mm")  # fmt: skip
    ax[0].set_yscale("symlog", linthresh=1.0)
    ax[0].set_xlabel("marker offset beyond disc 5 [mm]")
    ax[0].set_ylabel("largest real part of a zero [rad/s]")
    ax[0].set_title("right-half-plane zero vs marker offset")
    ax[0].legend(fontsize=7)
    offsets = np.asarray(zeros["offsets_m"], float)
    i = int(np.argmin(np.abs(offsets - marker_offset_m)))
    marker = np.asarray(zeros["zeros"])[i]
    marker = marker[np.isfinite(marker)]
    for z, style, label in (
        (np.asarray(zeros["deflection_zeros"]), "o", "disc-5 deflection"),
        (np.asarray(zeros["rotation_zeros"]), "s", "disc-5 rotation"),
        (marker, "x", f"marker at {offsets[i] * 1e3:.0f} mm"),
    ):
        ax[1].plot(np.real(z), np.imag(z), style, mfc="none", label=label)
    ax[1].axvline(0.0, color="k", lw=0.8, label="imaginary axis")
    ax[1].set_xscale("symlog", linthresh=1.0)
    ax[1].set_xlabel("Re [rad/s]")
    ax[1].set_ylabel("Im [rad/s]")
    ax[1].set_title("zeros in the s-plane")
    ax[1].legend(fontsize=7)
    return fig


def wrist_shapes_figure(
    shapes: Mapping[str, Sequence[tuple[float, ArrayLike]]],
) -> Figure:
    """Static disc poses held by inverse-statics currents, both planes.

    **Arguments:** `shapes`: direction (`softwrist.DIRECTIONS`) -> `(angle_deg, positions
    (6, 3) m)` pairs, drawn with growing opacity.
    """
    fig = new_figure((9.0, 4.0))
    axes = fig.subplots(1, 2)
    for c, (name, poses) in enumerate(shapes.items()):
        plane = DIRECTIONS[name][0]
        poses = list(poses)
        for j, (deg, pos) in enumerate(poses):
            pos = np.asarray(pos, float) * 1e3
            axes[plane].plot(pos[:, 1 + plane], pos[:, 0], "o-", ms=3, color=f"C{c}",
                             alpha=0.3 + 0.7 * (j + 1) / len(poses),
                             label=f"{name} {deg:g} deg")  # fmt: skip
    for plane, ax in enumerate(axes):
        ax.set_xlabel(_PLANE_AXIS[plane])
        ax.set_ylabel("x along the wrist [mm]")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(["radial / ulnar deviation", "extension / flexion"][plane])
        ax.legend(fontsize=7)
    return fig


def open_loop_figure(
    time_s: ArrayLike, angles_deg: Mapping[str, ArrayLike], *, title: str
) -> Figure:
    """Open-loop bending angle (deg) against time (s), one line per direction."""
    fig = new_figure((7.0, 3.5))
    ax = fig.subplots()
    t = np.asarray(time_s, float)
    for name, a in angles_deg.items():
        ax.plot(t, np.asarray(a, float), label=name)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("bending angle [deg]")
    ax.set_title(title)
    ax.legend(fontsize=8)
    return fig


@eqx.filter_jit
def _static_poses(params, angles):
    plant = WristPlant(params)
    return jax.vmap(lambda a: plant.disc_poses(plant.static_state(currents_for(params, a))))(angles)


def static_shapes(params, angles_rad: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Disc poses the springs hold at bending angles `angles_rad` (K, 2) (rad), held by the
    inverse-statics currents of `softwrist.currents_for` (gravity included): positions
    (K, 6, 3) m and rotations (K, 6, 3, 3) of the platform and discs 1-5. One jitted, vmapped
    call (compiled once per `K`)."""
    pos, rot = _static_poses(params, jnp.asarray(np.asarray(angles_rad, float).reshape(-1, 2)))
    return np.asarray(pos), np.asarray(rot)


def motion_snapshots(
    params, result, times_s: ArrayLike, names: Sequence[str] | None = None
) -> dict[str, list[tuple[float, np.ndarray, np.ndarray]]]:
    """Snapshots for [`motions_figure`][]: for each episode of a batched closed-loop `result`
    (`softwrist.simulate_many`, one member per motion of `names`, default `softwrist.MOTIONS`),
    the shape the springs hold ([`static_shapes`][]) at the closed-loop bending angle of each
    time in `times_s` (s)."""
    from .._simulate import MOTIONS

    names = list(MOTIONS if names is None else names)
    out: dict[str, list[tuple[float, np.ndarray, np.ndarray]]] = {}
    t_all = np.asarray(result.time)
    angles = np.asarray(result.angles)
    for i, name in enumerate(names):
        t = t_all[i]
        ticks = np.minimum(np.searchsorted(t, np.asarray(times_s, float)), t.size - 1)
        pos, rot = static_shapes(params, angles[i][ticks])
        out[name] = [(float(t[k]), pos[j], rot[j]) for j, k in enumerate(ticks)]
    return out
