"""What perfect knowledge of the springs buys the shipped 1 kHz `nn_e2e`: an upper bound on what
an adaptation that restores the trained loop can reach (benchmarks/adaptation-bound-2026-12-24.md).

Each compensation is given the true uniform spring scale `s` of the episode (an oracle: no
estimator, no learning time) and is compared with the same loop without it (adaptation off):

- `feedback`: `u = u_nn + (s - 1) a0 y / b`, `y` the measurement: the plant's first mode becomes
  the nominal one the network was trained on (`nominal_model`: `y'' + a1 y' + a0 (y - y_g) = b u`).
- `static`: `u = u_nn + (s - 1) a0 y_d / b`, `y_d` the raw reference: the spring current the
  changed springs need at the target, fed forward.
- `model_ff`: the two-degree-of-freedom loop (`SmoothedReference(nn_e2e, omega=10, zeta=0.9,
  feedforward=...)`) inverting the true plant's first mode instead of the nominal one.

Run: `python benchmarks/adaptation_bound.py [out.json]`. One held-out-style 30 deg step per case
(ulnar, extension; 5 s at 1 kHz; the springs at 0.5 / 0.7 / 1.3 / 1.5 times nominal).
"""

from __future__ import annotations

import json
import sys
from typing import final

import equinox as eqx
import jax
import jax.numpy as jnp

import softwrist as sw
from softwrist._robust import HeldOutCase, run_robust
from softwrist.controllers import SmoothedReference
from softwrist.controllers._registry import make_controller
from softwrist.controllers.base import AbstractController, nominal_model

SCALES = (0.5, 0.7, 1.3, 1.5)
METRICS = ("rmse_m", "tracking_rmse_m", "settling_time_s", "overshoot_pct", "steady_state_error_m")


@final
class OracleStiffness(AbstractController):
    """`inner` plus `(s - 1) a0 x / b`, `x` the measurement (`on="measurement"`) or the raw
    reference (`on="reference"`), for a known spring scale `s`."""

    inner: AbstractController
    scale: float
    a0: jnp.ndarray
    b: jnp.ndarray
    limit: float
    on: str = eqx.field(static=True)
    dt: float = eqx.field(static=True)

    def __init__(self, inner, params, scale, on):
        m = nominal_model(params)
        self.inner, self.dt, self.scale, self.on = inner, inner.dt, float(scale), on
        self.a0, self.b, self.limit = m.a0, m.b, float(params.current_limit)

    def init(self):
        return self.inner.init()

    def step(self, state, obs):
        u, state = self.inner.step(state, obs)
        x = obs.measurement if self.on == "measurement" else obs.reference
        u = u + (self.scale - 1.0) * self.a0 * x / self.b
        return jnp.clip(u, -self.limit, self.limit), state


def _run(scale: float, variant: str, oracle: bool) -> list[dict]:
    params = sw.WristParams()

    def make(name, p, dt):
        nn = make_controller("nn_e2e", p, dt=dt)
        if variant == "model_ff":
            ff = (
                p.replace(spring_stiffness=jnp.asarray(p.spring_stiffness) * scale) if oracle else p
            )
            return SmoothedReference(nn, omega=10.0, zeta=0.9, feedforward=ff)
        if not oracle:
            return nn
        return OracleStiffness(
            nn, p, scale, "measurement" if variant == "feedback" else "reference"
        )

    case = HeldOutCase(f"scale_{scale}", stiffness_scale=(scale,) * 5)
    res = run_robust(["nn_e2e"], loops=("1kHz",), params=params, cases=(case,), make=make)
    return res["1kHz"]["nn_e2e"]["cases"]


def main(out: str | None = None) -> dict:
    jax.config.update("jax_enable_x64", True)  # as the softwrist command runs
    rows = []
    for variant in ("feedback", "static", "model_ff"):
        for scale in SCALES:
            off, on = _run(scale, variant, False), _run(scale, variant, True)
            for a, b in zip(off, on, strict=True):
                rows.append({
                    "variant": variant, "scale": scale, "direction": a["direction"],
                    "off": {k: a[k] for k in METRICS}, "oracle": {k: b[k] for k in METRICS},
                    "status": [a["status"], b["status"]],
                })  # fmt: skip
                f = lambda k, a=a, b=b: (
                    (b[k] / a[k]) if (a[k] and b[k] is not None) else float("nan")
                )
                print(
                    f"{variant:>9} s={scale} {a['direction']:>9}: RMSE x{f('rmse_m'):.3f}, "
                    f"tracking x{f('tracking_rmse_m'):.3f}, settling {a['settling_time_s']} -> "
                    f"{b['settling_time_s']} s, overshoot {a['overshoot_pct']:.1f} -> "
                    f"{b['overshoot_pct']:.1f} %"
                )
    record = {"what": __doc__.splitlines()[0], "rows": rows}
    if out:
        from softwrist._atomic import atomic_open

        with atomic_open(out, "w") as f:
            json.dump(record, f, indent=1)
    return record


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else None)
