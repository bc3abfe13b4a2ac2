"""The rig's PID on a point of the hand (benchmarks/rig-point-lqg-2026-12-24.md, "The rig's PID
on the same point").

For each point of `softwrist._design.POINT_OFFSETS`, `design_pid` at the rig's loop (nominal
IAE under Ms <= 2, GM >= 6 dB, PM >= 45 deg), then the worst linear settling over the nominal
plant and `design_set`, and the noise current. Nonlinear, at the rig's loop with
`orientation_tau` 0.5 s: the trim's design set at 70 and 90 mm, and the held-out set at the
point of least worst linear settling (`design_point_pid`'s choice, the shipped
`PID_DESIGNS[RIG_DT]`), run as `PointOutput(PID(...), offset)`.

Run: `python benchmarks/rig_point_pid.py` (about 5 min on 2 cores). Float64.
"""

from __future__ import annotations

import jax

jax.config.update("jax_enable_x64", True)

from rig_point_lqg import DESIGN_CASES  # noqa: E402

from softwrist import WristParams  # noqa: E402
from softwrist._design import (  # noqa: E402
    POINT_OFFSETS,
    design_pid,
    design_set,
    noise_current_rms,
    point_noise,
    step_settling,
)
from softwrist._lti import discretise, pid_controller, plane_model  # noqa: E402
from softwrist._robust import HELD_OUT_CASES, robust_summary, run_robust  # noqa: E402
from softwrist.controllers import PID, PointOutput  # noqa: E402


def _model(q, out: str, a: float):
    return discretise(plane_model(q, output=out, offset=a), 0.01, 3)


def _met(cases, a: float, d) -> str:
    def make(name, p, dt):
        pid = PID(p, dt=dt, kp=d.kp, ki=d.ki, kd=d.kd, tau_d=d.tau_d)
        return PointOutput(pid, a) if a > 0 else pid

    res = run_robust(["pid"], loops=("rig",), cases=cases, make=make, orientation_tau=0.5)
    s = robust_summary(res)["rig"]["pid"]
    return (f"{s['met']} of {s['episodes']}, worst settling "
            f"{s['settling_time_angle_s']['worst']}, worst ss {s['steady_state_error_rad']['worst']}, "
            f"failing {sorted(s['missed'])}")  # fmt: skip


def main() -> None:
    p = WristParams()
    plants = [p, *design_set(p)]
    designs = {}
    for a in POINT_OFFSETS:
        out = "deflection" if a == 0 else "marker"
        d = design_pid(p, 0.01, 3, output=out, offset=a)
        k = pid_controller(d.kp, d.ki, d.kd, d.tau_d, 0.01)
        st = [step_settling(k, _model(q, out, a)) for q in plants]
        ma = noise_current_rms(k, _model(p, out, a), point_noise(p, 2e-4, a)) * 1e3
        designs[a] = (max(st), d)
        print(f"{a * 1e3:g} mm: kp {d.kp:.3g} ki {d.ki:.3g} kd {d.kd:.3g} tau_d {d.tau_d:.3g}; "
              f"nominal {st[0]:.2f} s, worst {max(st):.2f} s; noise current {ma:.1f} mA", flush=True)  # fmt: skip
    for a in (0.07, 0.09):
        print(f"design set, {a * 1e3:g} mm: {_met(DESIGN_CASES, a, designs[a][1])}", flush=True)
    a = min(designs, key=lambda x: designs[x][0])
    print(f"held-out set, {a * 1e3:g} mm: {_met(HELD_OUT_CASES, a, designs[a][1])}", flush=True)


if __name__ == "__main__":
    main()
