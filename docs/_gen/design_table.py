"""Turn the JSON of `softwrist design --json` into the Markdown table of docs/controllers.md.

softwrist design --preset credible --json > design.json
python docs/_gen/design_table.py design.json
"""

from __future__ import annotations

import json
import math
import sys

LABELS = {
    "pid_marker": "PID, marker",
    "pid_deflection": "PID, disc 5",
    "smc_deflection": "SMC, disc 5",
    "lqg_marker": "LQG, marker",
}


def poles(ps, n=3):
    out = []
    for re, im in ps[:n]:
        out.append(f"{re:.3g}" if abs(im) < 1e-9 else f"{re:.3g}±{abs(im):.3g}j")
    return ", ".join(out)


def seconds(v):
    return "never" if not math.isfinite(v) else f"{v:.2f} s"


def main(path):
    with open(path) as f:
        result = json.load(f)
    print(f"Preset `{result['preset']}`.\n")
    print(
        "| loop | design | gains | Ms | GM (dB) | PM (deg) | crossover (rad/s) | delay margin "
        "| slowest closed-loop poles (rad/s) | step: settling, ss error, overshoot "
        "| with 2 N push: settling, ss error |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for loop in result["loops"]:
        rate = 1.0 / loop["dt"]
        lp = f"{rate:.0f} Hz, {loop['delay_ticks']} ticks delay, {loop['noise_m'] * 1e3:.1f} mm noise"
        for key, label in LABELS.items():
            d = loop[key]
            if key.startswith("pid"):
                gains = f"kp {d['kp']:.3g}, ki {d['ki']:.3g}, kd {d['kd']:.3g}, τd {d['tau_d']:.3g}"
            elif key.startswith("smc"):
                gains = (
                    f"λ {d['lam']:.3g}, η {d['eta']:.3g}, k {d['k']:.3g}, layer "
                    f"{d['switching_current_A']:.2g} A"
                )
            else:
                gains = f"q_y {d['q_y']:.3g}, q_i {d['q_i']:.3g}, w {d['w']:.3g}"
            st, sp = d["step"], d["step_with_push"]
            extra = ""
            if "inside_layer_fraction" in st:
                extra = f", {100 * st['inside_layer_fraction']:.1f} % in layer"
            gm = "∞" if not math.isfinite(d["gain_margin_db"]) else f"{d['gain_margin_db']:.1f}"
            print(
                f"| {lp} | {label} | {gains} | {d['ms']:.2f} | {gm} | "
                f"{d['phase_margin_deg']:.1f} | {d['gain_crossover_rad_s']:.3g} | "
                f"{1e3 * d['delay_margin_s']:.1f} ms | {poles(d['closed_loop_poles_s'])} | "
                f"{seconds(st['settling_s'])}, {st['ss_error_m']:.1e} m, "
                f"{100 * st['overshoot']:.1f} %{extra} | "
                f"{seconds(sp['settling_s'])}, {sp['ss_error_m']:.1e} m |"
            )


if __name__ == "__main__":
    main(sys.argv[1])
