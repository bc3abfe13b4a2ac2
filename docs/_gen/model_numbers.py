"""Print the model numbers quoted in docs/model.md, for both presets, as Markdown tables.

    PYTHONPATH=.:rig python docs/_gen/model_numbers.py

Takes ~1 min on a 2-core CPU. Every number comes from the public API and `softwrist._lti`.
"""

from __future__ import annotations

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import softwrist as sw  # noqa: E402
from softwrist import _lti  # noqa: E402
from softwrist._tendon import plane_moment_per_amp  # noqa: E402

rows: dict[str, list[str]] = {}


def add(name, seed, credible):
    rows[name] = [seed, credible]


results = {}
for preset in ("seed", "credible"):
    p = sw.WristParams.preset(preset)
    plant = sw.WristPlant(p, dt=1e-3)
    fb, fa = (np.asarray(f) for f in plant.natural_frequencies())
    seg = sw.segment_properties(p)
    sag = np.rad2deg(np.asarray(sw.gravity_sag(p)))
    hold = {k: float(v) for k, v in sw.holding_currents(p).items()}
    zeros = {a: _lti.output_zeros(p, offset=a) for a in (0.0, 0.02, 0.03, 0.05)}
    rhp = {a: [z for z in zs if z.real > 0] for a, zs in zeros.items()}
    crit = _lti.critical_marker_offset(p)
    i30 = np.asarray(sw.currents_for(p, np.array([-np.deg2rad(30.0), 0.0])))
    results[preset] = dict(
        length_mm=float(p.length) * 1e3,
        k_b=float(np.asarray(p.spring_stiffness)[0]),
        phi=float(12 * seg["EI"][0] / (seg["kGA"][0] * seg["length"][0] ** 2)),
        fb=fb,
        fa=fa,
        sag=sag,
        hold=hold,
        rhp=rhp,
        crit=crit,
        g=float(plane_moment_per_amp(p)),
        tmax=float(p.max_tension),
        i30=i30,
        gravity=np.asarray(p.gravity),
        alpha=float(p.damping_alpha),
    )


def both(fmt, key):
    return [fmt(results[k][key]) for k in ("seed", "credible")]


def fmt_rhp(zs):
    return ", ".join(f"+{z.real:.1f}" for z in zs) if zs else "none"


print("| quantity | seed | credible |")
print("|---|---|---|")
table = [
    ("wrist length (platform to disc 5)", both(lambda v: f"{v:.0f} mm", "length_mm")),
    ("spring bending stiffness `k_b`", both(lambda v: f"{v:.3g} N m/rad", "k_b")),
    ("shear parameter `phi = 12 EI / (kGA l^2)` per segment", both(lambda v: f"{v:.3g}", "phi")),
    ("gravity (wrist frame)", both(lambda v: f"({v[0]:g}, {v[1]:g}, {v[2]:g}) m/s^2", "gravity")),
    ("Rayleigh `alpha` (beta = 2e-4 s)", both(lambda v: f"{v:.4g} 1/s", "alpha")),
    ("bending modes 1-3", both(lambda v: ", ".join(f"{x:.4g}" for x in v[:3]) + " Hz", "fb")),
    ("first axial mode", both(lambda v: f"{v[0]:.4g} Hz", "fa")),
    ("highest bending mode", both(lambda v: f"{v[-1]:.4g} Hz", "fb")),
    ("plane moment per ampere `g`", both(lambda v: f"{v:.3g} N m/A", "g")),
    ("tendon tension at the current limit", both(lambda v: f"{v:.1f} N", "tmax")),
    (
        "currents holding 30 deg ulnar (motors 1, 2, 4, 5)",
        both(lambda v: "(" + ", ".join(f"{x:.3f}" for x in v) + ") A", "i30"),
    ),
    (
        "sag with slack tendons (planes 0, 1)",
        both(lambda v: f"({v[0]:.1f}, {v[1]:.1f}) deg", "sag"),
    ),
    (
        "largest holding current, +-45 deg against gravity and a 2 N push",
        both(lambda v: f"{max(v.values()):.2f} A", "hold"),
    ),
]
for name, (a, b) in table:
    print(f"| {name} | {a} | {b} |")
for off in (0.0, 0.02, 0.03, 0.05):
    label = "disc-5 deflection" if off == 0 else f"marker at {off * 1e3:.0f} mm"
    a, b = (fmt_rhp(results[k]["rhp"][off]) for k in ("seed", "credible"))
    print(f"| right-half-plane zero, {label} | {a} rad/s | {b} rad/s |")
a, b = (f"{results[k]['crit'] * 1e3:.1f} mm" for k in ("seed", "credible"))
print(f"| critical marker offset (no RHP zero beyond) | {a} | {b} |")
