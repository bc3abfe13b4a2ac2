"""Controller designs on the full modal model, with the margins they reach.

Every design here works on the per-plane model of `softwrist._lti` (all 10 bending modes and
the motor lag), discretised at the loop period `dt` with a loop delay of `delay` ticks, and
with the measured output the camera sees: the marker at `params.marker_offset` beyond disc 5
(or the disc-5 deflection, `output="deflection"`, which is what `softwrist.simulate` feeds its
controllers today).

- [`design_pid`][]: loop shaping of the existing PID structure (`softwrist.controllers.PID`,
  `tau_d` free): the least IAE of a reference step plus a load step at the plant input
  (`_step_iae`), subject to `Ms <= 2`, `GM >= 2` (6 dB), `PM >= 45 deg` and a slowest
  closed-loop decay of 1 rad/s. It is the M-constrained design of Åström & Hägglund
  (*Advanced PID Control*, ISA 2006, section 7.7) with IAE in place of their integral gain:
  maximising `ki` alone (tried first) cancels the lightly damped first mode with the PID's
  complex zeros and leaves it ringing (a closed-loop pair at -0.46 +- 10.2j, 4.5 % damped, at
  the rig's loop).
- [`design_smc`][]: `softwrist.controllers.SlidingMode` whose boundary-layer *interior* is the
  PID of the same design in the SMC's own parameters (`lam`, `eta = k/phi`, `tau_d`: inside
  `|s| < phi` the law is exactly a PID with `kp = (lam^2 + 2 lam eta)/b`,
  `kd = (2 lam - a1 + eta)/b`, `ki = eta lam^2 / b`), and whose switching gain `k` comes from
  the reaching condition, so that the layer `phi = k / eta` is thin: the saturated switching
  term acts during the transients. The margins are those of the interior (the linear loop);
  the fraction of ticks inside the layer is measured by simulation ([`marker_loop`][]). Only
  on the deflection output: its internal model (`nominal_model`) is of the deflection, and
  on the marker its `a0 y / b` term over-cancels the springs (the static loop turns positive
  for every interior that meets the margins).
- the LQG design is in `softwrist.controllers._lqg` ([`softwrist.controllers.LQG`][]).

**What the designs reach** on the credible preset (`python -m softwrist._design --json`,
measured 2026-12-15; step = 30 deg ulnar from the straight pose held against gravity, nonlinear
plant, `marker_loop`; "ss" = mean |error| over the last 0.5 s; PM is the crossover of smallest
|PM|, a negative sign meaning a crossover on the mode-2 resonance):

| loop | design | Ms | GM dB | PM deg | delay margin | slowest poles (rad/s) | settling, ss |
|---|---|---|---|---|---|---|---|
| 1 kHz | PID, marker | 1.62 | 11.0 | -46.0 (47.0 at the 17.2 rad/s crossover) | 25.7 ms | -4.45+-6.89j, -13.1+-15.2j | 0.89 s, <1e-5 m |
| 1 kHz | PID, disc 5 | 1.64 | 10.4 | 45.3 | 23.7 ms | -6.11+-10.5j, -8.65+-5.83j | 0.83 s, <1e-5 m |
| 1 kHz | SMC, disc 5 (0.1 A) | 1.80 | 9.4 | 45.2 | 23.4 ms | -2.33+-1.71j | 0.60 s, <1e-5 m; 96.6 % in layer |
| 1 kHz | LQG, marker | 1.34 | 15.4 | 52.7 | 63.6 ms | -3.85+-11.0j, -4.72 | 0.91 s, <1e-5 m |
| 100 Hz, 30 ms, 0.2 mm | PID, marker | 1.74 | 7.6 | 46.6 | 76.3 ms | -0.92, -0.92+-10.7j | 4.74 s, 7e-4 m |
| same | PID, disc 5 | 1.96 | 6.3 | 67.6 | 117 ms | -0.70, -0.70+-10.4j | > 5 s, 1.0e-3 m |
| same | SMC, disc 5 (0.3 A) | 1.59 | 8.7 | 54.3 | 88.8 ms | -1.0+-10.8j, -1.4+-1.28j | 3.35 s, 9e-5 m; 99.8 % in layer |
| same | LQG, marker | 1.44 | 12.2 | 58.2 | 86.9 ms | -2.43+-10.5j, -3.09 | 1.50 s, 8e-5 m |

At the rig's loop no PID found has its slowest pole faster than ~1.0 rad/s under the margin
constraints (with `decay_min` 1.5 or 2 rad/s the search ends at -1.0 rad/s, settling 4.2 s):
the 3-tick delay and the lightly damped first mode (1.55 Hz, 5 %) leave a PID no room; the LQG,
which knows the modes and the delay, settles in 1.5 s. The SMC's thin layer (0.1 A) chatters
with the rig's delay (87 % of the ticks outside the layer, never settles), so the rig design
widens it to 0.3 A; at 1 kHz a 2 N push drives `s` out of the thin layer and the integral
inside `s` winds up (37 % of the ticks inside after the step, 1.2 mm off 3 s after the push):
`SlidingMode` would need conditional integration outside the layer.

Design-time code in numpy/scipy, float64.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.optimize

from ._lti import (
    DiscreteSS,
    LoopMargins,
    closed_loop,
    discretise,
    loop_margins,
    pid_controller,
    plane_model,
)
from ._params import WristParams

__all__ = [
    "NOISE_CURRENT_MAX",
    "OPERATING_POSES_DEG",
    "POINT_OFFSETS",
    "RIG_DELAY_TICKS",
    "RIG_DT",
    "RIG_NOISE",
    "LQGDesign",
    "PIDDesign",
    "SMCDesign",
    "design_lqg",
    "design_pid",
    "design_point_lqg",
    "design_point_pid",
    "design_set",
    "design_smc",
    "holding_currents",
    "holding_integral",
    "lqg_controller",
    "marker_loop",
    "network_linearisation",
    "network_margins",
    "noise_current_rms",
    "pid_frequency_response",
    "pid_margins",
    "point_noise",
    "shipped_network_margins",
    "smc_interior_gains",
    "step_figures",
    "step_settling",
]

#: The rig's loop (issue 9): 100 Hz, 30 ms delay (3 ticks: camera exposure, detection, serial),
#: 0.2 mm measurement noise (rig/TRACKING.md's marker position error, rounded up).
RIG_DT = 0.01
RIG_DELAY_TICKS = 3
RIG_NOISE = 2e-4


@dataclass(frozen=True)
class _PlantResponse:
    plant: DiscreteSS  # with the delay states
    omega: np.ndarray  # grid (rad/s)
    resp: np.ndarray  # P(e^{j w dt}), delay included


def _plant_response(params, dt, delay, output, offset, points=3000) -> _PlantResponse:
    ss = plane_model(params, output=output, offset=offset)
    p0 = discretise(ss, dt)
    p = discretise(ss, dt, delay)
    w = np.logspace(-2, math.log10(math.pi / dt * (1 - 1e-6)), points)
    lam, v = np.linalg.eig(p0.a)
    cv = p0.c @ v
    vb = np.linalg.solve(v, p0.b)[:, 0]
    z = np.exp(1j * w * dt)
    resp = ((cv[0][None, :] * vb[None, :]) / (z[:, None] - lam[None, :])).sum(axis=1)
    resp = resp * z ** (-delay)
    return _PlantResponse(plant=p, omega=w, resp=resp)


def pid_frequency_response(kp, ki, kd, a, dt, z):
    """The discrete PID of the shared filters (`softwrist.controllers.base`: integral
    `I_k = I_{k-1} + dt e_k`, derivative filter `a = exp(-dt / tau_d)`) at the points `z` of the
    unit circle: `kp + ki dt z/(z-1) + kd (1-a)/dt (z-1)/(z-a)`. Plain arithmetic, so numpy and
    JAX arrays alike (the end-to-end margin term differentiates it)."""
    return kp + ki * dt * z / (z - 1) + kd * (1 - a) / dt * (z - 1) / (z - a)


def _pid_resp(kp, ki, kd, tau_d, dt, w):
    return pid_frequency_response(kp, ki, kd, math.exp(-dt / tau_d), dt, np.exp(1j * w * dt))


def _quick_margins(lw):
    """Grid estimates (Ms, GM factor, |PM| deg) for the optimiser."""
    ms = float(np.max(np.abs(1 / (1 + lw))))
    mag = np.abs(lw)
    idx = np.nonzero(np.diff(np.sign(mag - 1)))[0]
    pm = min(
        (abs(((math.degrees(np.angle(lw[i])) + 180) + 180) % 360 - 180) for i in idx), default=180.0
    )
    im = lw.imag
    jdx = [j for j in np.nonzero(np.diff(np.sign(im)))[0] if lw.real[j] < 0]
    gm = min((1 / abs(lw.real[j]) for j in jdx), key=lambda g: abs(math.log(g)), default=math.inf)
    return ms, gm, pm


def _step_responses(controller: DiscreteSS, plant: DiscreteSS, horizon: float):
    """The linear loop's responses over `horizon` s (`round(horizon / dt)` samples): the error
    after a unit reference step, and the output deviation after a load step at the plant input
    of one static-gain unit (`1 / P(0)` A, so that it too is normalised to a unit output); with
    the slowest closed-loop decay rate (1/s). None if the loop is unstable. From the
    eigen-decomposition of the closed loop (no time loop)."""
    ak, bk, ck, dk = controller.a, controller.b, controller.c, controller.d
    ap, bp, cp = plant.a, plant.b, plant.c
    # states (x_p, x_k); inputs (r, d); output e = r - y
    a = np.block([[ap - bp @ dk @ cp, bp @ ck], [-bk @ cp, ak]])
    lam, v = np.linalg.eig(a)
    if np.any(np.abs(lam) >= 1 - 1e-9):
        return None
    slowest = -math.log(float(np.max(np.abs(lam)))) / plant.dt  # decay rate (1/s)
    p0 = (cp @ np.linalg.solve(np.eye(ap.shape[0]) - ap, bp))[0, 0]
    b = np.hstack([np.vstack([bp @ dk, bk]), np.vstack([bp / p0, np.zeros_like(bk)])])
    c = np.hstack([-cp, np.zeros((1, ak.shape[0]))])
    n = round(horizon / plant.dt)
    k = np.arange(n)
    vinv_b = np.linalg.solve(v, b)  # (states, 2)
    cv = (c @ v)[0]
    # step response x_k = sum_{j<k} A^j B = V diag((1 - lam^k)/(1 - lam)) V^-1 B
    geo = (1 - lam[None, :] ** k[:, None]) / (1 - lam[None, :])  # (n, states)
    resp = ((geo * cv[None, :]) @ vinv_b).real  # (n, 2): -y from r, and -y from d
    return 1.0 + resp[:, 0], resp[:, 1], slowest


def _step_iae(
    controller: DiscreteSS, plant: DiscreteSS, horizon: float, decay_min: float = 0.0
) -> float:
    """IAE (s) of the linear loop over `horizon` s: the error after a unit reference step plus
    the output deviation after a unit load step at the plant input ([`_step_responses`][]),
    summed; `inf` if the loop is unstable; plus a penalty `20 (decay_min - sigma) / decay_min`
    if the slowest closed-loop pole decays at `sigma < decay_min` (rad/s)."""
    out = _step_responses(controller, plant, horizon)
    if out is None:
        return math.inf
    e_ref, y_dist, slowest = out
    penalty = 20.0 * max(0.0, decay_min - slowest) / decay_min if decay_min > 0 else 0.0
    return float((np.abs(e_ref).sum() + np.abs(y_dist).sum()) * plant.dt) + penalty


def step_settling(
    controller: DiscreteSS, plant: DiscreteSS, horizon: float = 8.0, band: float = 0.02
) -> float:
    """Settling time (s) of the linear loop's unit reference step: the time after which the
    error stays within `band` of the step for good (sample `k` is at `k dt`, so a loop that
    never leaves the band settles at 0); `horizon` if it is still outside at the end, `inf` if
    the loop is unstable."""
    out = _step_responses(controller, plant, horizon)
    if out is None:
        return math.inf
    outside = np.nonzero(np.abs(out[0]) > band)[0]
    return float((outside[-1] + 1) * plant.dt) if outside.size else 0.0


def design_set(params: WristParams, draws: int = 6, seed: int = 123) -> list[WristParams]:
    """Plants drawn from the end-to-end training's randomisation (`softwrist.E2EConfig`
    defaults; `softwrist._robust`'s training set), for designs that must hold off the nominal
    point without seeing the held-out set: every spring at 0.7 and at 1.3 times `params`, a
    0.2 kg payload, three per-spring patterns of +-20 % ((1.2, 0.8, 1.2, 0.8, 1.2),
    (0.8, 0.8, 1, 1.2, 1.2) and its mirror) and `draws` seeded draws of the training's
    distribution (one factor uniform in 0.7-1.3 times each spring's own uniform in 0.8-1.2,
    payload uniform in 0-0.2 kg). The nominal plant is not in the set."""
    k = np.asarray(params.spring_stiffness, dtype=float)
    m = float(params.hand_mass)
    cases: list[tuple[np.ndarray, float]] = [
        (np.full(5, 0.7), 0.0),
        (np.full(5, 1.3), 0.0),
        (np.ones(5), 0.2),
        (np.array([1.2, 0.8, 1.2, 0.8, 1.2]), 0.0),
        (np.array([0.8, 0.8, 1.0, 1.2, 1.2]), 0.0),
        (np.array([1.2, 1.2, 1.0, 0.8, 0.8]), 0.0),
    ]
    rng = np.random.default_rng(seed)
    for _ in range(draws):
        factor = rng.uniform(0.7, 1.3) * rng.uniform(0.8, 1.2, 5)
        cases.append((factor, float(rng.uniform(0.0, 0.2))))
    return [params.replace(spring_stiffness=k * f, hand_mass=m + pay) for f, pay in cases]


@dataclass(frozen=True)
class PIDDesign:
    """A PID design: gains `kp` (A/m), `ki` (A/(m s)), `kd` (A s/m), derivative filter `tau_d`
    (s), the loop it was made for (`dt` s, `delay` ticks, `output`, `offset` m) and its
    [`softwrist._lti.LoopMargins`][]; `nyquist_gain` (A/m) is the controller's gain at the
    Nyquist frequency, what white measurement noise sees (0.2 mm rms times it, roughly, in
    current)."""

    kp: float
    ki: float
    kd: float
    tau_d: float
    dt: float
    delay: int
    output: str
    offset: float
    margins: LoopMargins
    nyquist_gain: float

    def summary(self) -> dict:
        return dict(
            kp=self.kp,
            ki=self.ki,
            kd=self.kd,
            tau_d=self.tau_d,
            dt=self.dt,
            delay_ticks=self.delay,
            output=self.output,
            marker_offset_m=self.offset,
            controller_gain_at_nyquist_A_per_m=self.nyquist_gain,
            **self.margins.summary(),
        )


def pid_margins(
    params, kp, ki, kd, tau_d, dt, delay=0, output="marker", offset=None
) -> LoopMargins:
    """[`softwrist._lti.loop_margins`][] of the PID `(kp, ki, kd, tau_d)` on the full model."""
    plant = discretise(plane_model(params, output=output, offset=offset), dt, delay)
    return loop_margins(pid_controller(kp, ki, kd, tau_d, dt), plant)


def _optimise(pr, to_gains, lo, hi, dt, ms_max, gm_min, pm_min, seed, samples, horizon, decay_min):
    """Minimise the IAE of [`_step_iae`][] over `x` (PID gains `to_gains(x) = (kp, ki, kd,
    tau_d)`) under the margin constraints: `samples` seeded random points in the box
    `[lo, hi]`, then Nelder-Mead from the best five. Returns the best `x`."""
    w = pr.omega
    ms_t, gm_t, pm_t = ms_max * 0.99, gm_min * 1.01, pm_min * 1.01

    def cost(x):
        kp, ki, kd, tau = to_gains(x)
        if tau < 2 * dt or tau > 1.0 or ki <= 0:
            return 1e3
        lw = _pid_resp(kp, ki, kd, tau, dt, w) * pr.resp
        ms, gm, pm = _quick_margins(lw)
        pen = max(0.0, ms - ms_t) + max(0.0, math.log(gm_t / gm)) + max(0.0, (pm_t - pm) / 45)
        if pen > 0:
            return 100.0 + 10.0 * pen
        return min(
            _step_iae(pid_controller(kp, ki, kd, tau, dt), pr.plant, horizon, decay_min), 99.0
        )

    rng = np.random.default_rng(seed)
    pts = lo + (hi - lo) * rng.random((samples, lo.size))
    costs = np.array([cost(x) for x in pts])
    best = pts[np.argsort(costs)[:5]]
    results = [
        scipy.optimize.minimize(
            cost, x0, method="Nelder-Mead", options={"xatol": 1e-4, "fatol": 1e-6, "maxiter": 1500}
        )
        for x0 in best
    ]
    res = min(results, key=lambda r: r.fun)
    if res.fun >= 99.0:
        raise ValueError(
            f"dt/delay: no design meets Ms <= {ms_max}, GM >= {gm_min}, "
            f"PM >= {pm_min} deg at dt = {dt} s"
        )
    return res.x


def design_pid(
    params: WristParams,
    dt: float = 1e-3,
    delay: int = 0,
    output: str = "marker",
    offset: float | None = None,
    ms_max: float = 2.0,
    gm_min: float = 2.0,
    pm_min: float = 45.0,
    seed: int = 0,
    samples: int = 1500,
    horizon: float = 6.0,
    decay_min: float = 1.0,
) -> PIDDesign:
    """PID by constrained loop shaping on the full model (module docstring).

    Searches `log(kp, ki, kd, tau_d)`: `samples` random points (seeded) in a box scaled by the
    plant's static gain, then Nelder-Mead from the best five, minimising the IAE over
    `horizon` s of a unit reference step plus a unit (static-gain normalised) load step at the
    plant input (`_step_iae`) with the constraints (closed-loop stability with every pole
    decaying at `decay_min` rad/s or faster, default 1 rad/s so that the slowest mode is within
    2 % after ~4 s; `Ms <= ms_max`, `GM >= gm_min`, `PM >= pm_min` deg) as penalties on a 3000-point frequency grid; the result is re-checked with the refined
    [`softwrist._lti.loop_margins`][] and the constraints are tightened by 1 % in the search
    so that the refined figures meet them.

    **Returns:** a [`PIDDesign`][]. Raises `ValueError` if no point meets the constraints.
    """
    a_off = float(params.marker_offset) if offset is None else float(offset)
    pr = _plant_response(params, dt, delay, output, a_off)
    g0 = abs(pr.resp[0])  # static gain m/A (at 0.01 rad/s)
    lo = np.log([0.05 / g0, 0.01 / g0, 1e-4 / g0, 2 * dt])
    hi = np.log([5.0 / g0, 50.0 / g0, 2.0 / g0, 0.5])
    x = _optimise(pr, np.exp, lo, hi, dt, ms_max, gm_min, pm_min, seed, samples, horizon, decay_min)
    kp, ki, kd, tau = (float(v) for v in np.exp(x))
    m = pid_margins(params, kp, ki, kd, tau, dt, delay, output, a_off)
    nyq = abs(_pid_resp(kp, ki, kd, tau, dt, np.array([math.pi / dt * (1 - 1e-9)]))[0])
    return PIDDesign(
        kp=kp,
        ki=ki,
        kd=kd,
        tau_d=tau,
        dt=float(dt),
        delay=int(delay),
        output=output,
        offset=a_off,
        margins=m,
        nyquist_gain=float(nyq),
    )


# ----------------------------------------------------------------------------------------- LQG
def lqg_controller(mats: dict, dt: float) -> DiscreteSS:
    """The linear part of `softwrist.controllers.LQG` (no saturation or clamp) as a discrete
    state space from the error `e = -y` (reference zero) to the plane current, states
    `(x_{k|k-1}, i_{k-1})`, so that [`softwrist._lti.loop_margins`][] applies to it."""
    a, b, c, k, m = mats["a"], mats["b"], mats["c"], mats["k"], mats["m"]
    n = a.shape[0]
    kx, ki = k[:, :n], k[0, n]
    imc = np.eye(n) - m @ c
    cy = np.hstack([-kx @ imc, [[-ki]]])
    dy = -kx @ m + ki * dt
    ay = np.block([[a @ imc + b @ cy[:, :n], b * cy[0, n]], [np.zeros((1, n)), np.ones((1, 1))]])
    by = np.vstack([a @ m + b @ dy, [[-dt]]])
    return DiscreteSS(a=ay, b=-by, c=cy, d=-dy, dt=float(dt))


def point_noise(params: WristParams, noise: float, offset: float) -> float:
    """The rms noise (m) of the point `offset` (m) beyond disc 5 on the hand's axis, formed
    from the camera's disc-5 deflection (noise `noise` m rms) and its orientation (noise
    `noise / L` rad, `L` the wrist's length, as `softwrist.simulate` draws it), independent:
    `hypot(noise, offset noise / L)`."""
    length = float(np.sum(np.asarray(params.disc_spacing, dtype=float)))
    return float(math.hypot(noise, offset * noise / length))


def noise_current_rms(controller: DiscreteSS, plant: DiscreteSS, noise: float) -> float:
    """The rms plane current (A) that white measurement noise of `noise` (m rms per sample)
    drives through the closed loop (H2 norm from the measurement noise to the current, from
    the discrete Lyapunov equation); `inf` if the loop is unstable."""
    # the noise enters where the reference does (e = r - y - n, sign irrelevant to the rms)
    cl = closed_loop(controller, plant)
    if np.any(np.abs(np.linalg.eigvals(cl.a)) >= 1 - 1e-9):
        return math.inf
    dk = controller.d
    c = np.hstack([-dk @ plant.c, controller.c])  # the current, u = d_k e + c_k x_k
    x = scipy.linalg.solve_discrete_lyapunov(cl.a, cl.b @ cl.b.T)
    return float(noise * math.sqrt(float((c @ x @ c.T + dk @ dk.T)[0, 0])))


@dataclass(frozen=True)
class LQGDesign:
    """An LQG design: the weights (see `softwrist.controllers.LQG`), the loop, the margins,
    the rms current the measurement noise drives (A, [`noise_current_rms`][]) and, for a
    robust choice, the worst linear settling time over the plants it was chosen on (s)."""

    q_y: float
    q_i: float
    w: float
    noise: float
    dt: float
    delay: int
    output: str
    offset: float
    margins: LoopMargins
    noise_current: float = math.nan
    worst_settling_s: float | None = None

    def summary(self) -> dict:
        return dict(
            q_y=self.q_y,
            q_i=self.q_i,
            w=self.w,
            noise=self.noise,
            dt=self.dt,
            delay_ticks=self.delay,
            output=self.output,
            marker_offset_m=self.offset,
            noise_current_rms_a=self.noise_current,
            worst_settling_s=self.worst_settling_s,
            **self.margins.summary(),
        )

    def controller(self, params: WristParams):
        from .controllers._lqg import LQG

        return LQG(
            params,
            dt=self.dt,
            delay=self.delay,
            output=self.output,
            offset=self.offset,
            q_y=self.q_y,
            q_i=self.q_i,
            w=self.w,
            noise=self.noise,
        )


def design_lqg(
    params: WristParams,
    dt: float = 1e-3,
    delay: int = 0,
    output: str = "marker",
    offset: float | None = None,
    noise: float = RIG_NOISE,
    ms_max: float = 2.0,
    gm_min: float = 2.0,
    pm_min: float = 45.0,
    horizon: float = 6.0,
    decay_min: float = 1.0,
    robust_to: Sequence[WristParams] = (),
    noise_current_max: float | None = None,
) -> LQGDesign:
    """LQG weights by a decade grid over `q_y` (1-1e8 1/m^2), `q_i / q_y` (0.1-1000 1/s^2) and
    `w` (1e-4-1e2 A^2), then a half-decade grid around the best point, keeping the designs
    whose loop (broken at the measurement) has `Ms <= ms_max`, `GM >= gm_min`,
    `PM >= pm_min` deg on the full model of `params`, and choosing the least IAE (the criterion
    of [`design_pid`][]). LQG itself guarantees no margins (Doyle, "Guaranteed margins for LQG
    regulators", IEEE TAC 1978): they are checked, not assumed.

    With `robust_to` (plants the design must also hold on, e.g. [`design_set`][]`(params)`),
    the choice is instead the least worst [`step_settling`][] (8 s horizon) over `params` and
    every plant of `robust_to`, the controller designed on `params` alone (a design unstable
    on any of them is out), ties broken by the nominal IAE; the margins are those of `params`.

    `output="point"`: the point `offset` beyond disc 5 that `LQG(output="point")` forms from
    the deflection and the orientation; `noise` is then the camera's deflection noise and the
    filter assumes the point's ([`point_noise`][]). With `noise_current_max` (A), designs
    whose measurement noise drives more rms current than that ([`noise_current_rms`][]) are
    out: the loop margins say nothing of it, and a point far out on the hand sees the
    orientation's noise magnified (a search without the bound chose 0.79 A rms at 70 mm).
    """
    from .controllers._lqg import lqg_gains

    a_off = float(params.marker_offset) if offset is None else float(offset)
    model_output = "marker" if output == "point" else output
    if output == "point":
        noise = point_noise(params, noise, a_off)

    def model(p):
        return discretise(plane_model(p, output=model_output, offset=a_off), dt, delay)

    plant = model(params)
    others = [model(p) for p in robust_to]
    best: tuple | None = None

    def gains(q_y, q_i, w):
        return lqg_gains(plant.a, plant.b, plant.c, dt, q_y, q_i, 1.0, w, noise)

    def visit(q_y, ratio, w):
        nonlocal best
        k = lqg_controller(gains(q_y, q_y * ratio, w), dt)
        iae = _step_iae(k, plant, horizon, decay_min)
        if not math.isfinite(iae):
            return
        score = (iae,)
        if others:
            score = (max(step_settling(k, p) for p in [plant, *others]), iae)
        if not math.isfinite(score[0]) or (best is not None and score >= best[0]):
            return
        if noise_current_max is not None and noise_current_rms(k, plant, noise) > noise_current_max:
            return
        m = loop_margins(k, plant, points=1500)
        if m.ms <= ms_max and m.gain_margin >= gm_min and abs(m.phase_margin_deg) >= pm_min:
            best = (score, q_y, ratio, w)

    # decade grid, then a half-decade grid around the best point
    for q_y in np.logspace(0, 8, 9):
        for ratio in np.logspace(-1, 3, 5):
            for w in np.logspace(-4, 2, 7):
                visit(q_y, ratio, w)
    if best is not None:
        _, q0, r0, w0 = best
        for fq in (10**-0.5, 1.0, 10**0.5):
            for fr in (10**-0.5, 1.0, 10**0.5):
                for fw in (10**-0.5, 1.0, 10**0.5):
                    visit(q0 * fq, r0 * fr, w0 * fw)
    if best is None:
        raise ValueError(
            f"dt/delay: no LQG weights meet the margins at dt = {dt} s, delay = {delay}"
        )
    score, q_y, ratio, w = best
    q_i = q_y * ratio
    k = lqg_controller(gains(q_y, q_i, w), dt)
    m = loop_margins(k, plant)
    return LQGDesign(
        q_y=float(q_y),
        q_i=float(q_i),
        w=float(w),
        noise=float(noise),
        dt=float(dt),
        delay=int(delay),
        output=output,
        offset=a_off,
        margins=m,
        noise_current=noise_current_rms(k, plant, noise),
        worst_settling_s=float(score[0]) if others else None,
    )


#: The points (m beyond disc 5 on the hand's axis) among which [`design_point_lqg`][] and
#: [`design_point_pid`][] choose: disc 5 itself, the marker (30 mm) and on to past the node of
#: mode 2 (92 mm).
POINT_OFFSETS = (0.0, 0.03, 0.05, 0.07, 0.09, 0.11)
#: The rms current (A) that the measurement noise may drive in [`design_point_lqg`][] and
#: [`design_point_pid`][]: 1.7 % of the 1.5 A limit, so that three sigma of noise stay within
#: 5 % of it (an engineering bound; the rig's disc-5 LQG drives 0.0098 A).
NOISE_CURRENT_MAX = 0.025


def design_point_lqg(
    params: WristParams,
    dt: float = RIG_DT,
    delay: int = RIG_DELAY_TICKS,
    noise: float = RIG_NOISE,
    offsets: Sequence[float] = POINT_OFFSETS,
    noise_current_max: float = NOISE_CURRENT_MAX,
    robust_to: Sequence[WristParams] | None = None,
) -> tuple[LQGDesign, list[dict]]:
    """The LQG of the point on the hand that holds best off the nominal plant: for each of
    `offsets`, [`design_lqg`][] with `output="point"`, `robust_to` (default
    [`design_set`][]`(params)`, training-set plants only) and the noise-current bound; the
    choice is the least worst linear settling over the nominal plant and `robust_to` (ties to
    the first in `offsets`).

    Why a point on the hand: disc 5's deflection has a right-half-plane zero (+34.5 rad/s,
    `softwrist._lti.output_zeros`) and mode 2 (107 rad/s) shows in it at 8 times mode 1's
    residue (the product of its input and output weights). Through the rig's 30 ms the loop
    cannot act on mode 2, so the disc-5 design has to stay slow enough to leave it alone: its
    mode 1 keeps a damping ratio of 0.16, and on springs at half stiffness mode 2 sits on the
    edge of stability. Farther out on the hand
    the zero moves away (none beyond 68.5 mm) and mode 2 fades (its node is at 92 mm; a
    uniform change of the springs keeps the mode shapes, so the node stays there).

    **Returns** `(design, rows)`: the chosen design and one `summary()` per offset tried
    (`{"offset_m": a, "error": ...}` where no design met the bounds).
    """
    others = design_set(params) if robust_to is None else list(robust_to)
    rows: list[dict] = []
    best: LQGDesign | None = None
    for a in offsets:
        try:
            d = design_lqg(params, dt, delay, output="point", offset=float(a), noise=noise,
                           robust_to=others, noise_current_max=noise_current_max)  # fmt: skip
        except ValueError as err:
            rows.append({"offset_m": float(a), "error": str(err)})
            continue
        rows.append({"offset_m": float(a), **d.summary()})
        assert d.worst_settling_s is not None
        if best is None or d.worst_settling_s < (best.worst_settling_s or math.inf):
            best = d
    if best is None:
        raise ValueError(f"offsets: no point among {list(offsets)} m has an LQG within the bounds")
    return best, rows


def design_point_pid(
    params: WristParams,
    dt: float = RIG_DT,
    delay: int = RIG_DELAY_TICKS,
    noise: float = RIG_NOISE,
    offsets: Sequence[float] = POINT_OFFSETS,
    noise_current_max: float = NOISE_CURRENT_MAX,
    robust_to: Sequence[WristParams] | None = None,
) -> tuple[PIDDesign, list[dict]]:
    """The PID of the point on the hand that holds best off the nominal plant, the choice of
    [`design_point_lqg`][] for the PID: for each of `offsets` (0 = disc 5), [`design_pid`][]
    on that output (least nominal IAE under its margins), then the least worst linear settling
    ([`step_settling`][]) over the nominal plant and `robust_to` (default
    [`design_set`][]`(params)`), among the designs whose noise (the point's,
    [`point_noise`][]) drives at most `noise_current_max` A rms. Run the chosen design as
    `PointOutput(PID(...), offset)` (`softwrist.controllers.PointOutput`) where `offset > 0`.

    **Returns** `(design, rows)`: the chosen design and one row per offset (`summary()` with
    `worst_settling_s` and `noise_current_rms_a`)."""
    others = design_set(params) if robust_to is None else list(robust_to)
    rows: list[dict] = []
    best: tuple[float, PIDDesign] | None = None
    for a in offsets:
        out = "deflection" if a == 0 else "marker"
        d = design_pid(params, dt, delay, output=out, offset=float(a))
        k = pid_controller(d.kp, d.ki, d.kd, d.tau_d, dt)
        plants = [discretise(plane_model(q, output=out, offset=float(a)), dt, delay)
                  for q in [params, *others]]  # fmt: skip
        worst = max(step_settling(k, q) for q in plants)
        current = noise_current_rms(k, plants[0], point_noise(params, noise, float(a)))
        rows.append({"offset_m": float(a), **d.summary(), "worst_settling_s": worst,
                     "noise_current_rms_a": current})  # fmt: skip
        if current <= noise_current_max and (best is None or worst < best[0]):
            best = (worst, d)
    if best is None:
        raise ValueError(f"offsets: no point among {list(offsets)} m has a PID within the bounds")
    return best[1], rows


# ------------------------------------------------------------------------------------ networks
#: The poses whose holding currents [`network_margins`][] linearises a network at (deg, the two
#: planes' bending angles): straight, and the 30 deg targets of the four directions.
OPERATING_POSES_DEG = ((0.0, 0.0), (-30.0, 0.0), (30.0, 0.0), (0.0, 30.0), (0.0, -30.0))


def holding_currents(params: WristParams, poses_deg=OPERATING_POSES_DEG) -> list[float]:
    """The distinct plane currents (A, sorted) that hold `params` in the poses `poses_deg` (the
    plant's inverse statics, gravity included): the operating points of [`network_margins`][]
    and of the end-to-end training's margin term."""
    from ._plant import currents_for
    from .controllers.base import plane_commands_from_motor

    currents: list[float] = []
    for pose in poses_deg:
        for c in np.asarray(plane_commands_from_motor(currents_for(params, np.radians(pose)))):
            if not any(abs(c - d) < 1e-9 for d in currents):
                currents.append(float(c))
    return sorted(currents)


def _raw_law(controller):
    """The network's law of one plane on raw features `(e, I, D)` (m, m s, m/s) -> A."""
    return lambda x: controller.network(x / controller.scales)


def _features_at(integral):
    import jax.numpy as jnp

    return jnp.stack([jnp.zeros_like(integral), integral, jnp.zeros_like(integral)])


def holding_integral(controller, current):
    """The error integral (m s) at which a network on `(e, I, D)` features commands `current`
    (A) with zero error and error rate: 60 bisection steps within the clamp `+-i_max` (on
    whichever side the law rises; an unreachable current gives the nearer end), then one
    Newton step, which leaves the value and gives the implicit derivative `dI/dw = -(dN/dw) /
    (dN/dI)` of how the operating point moves with the weights. Traceable (JAX)."""
    import jax
    import jax.numpy as jnp

    law = _raw_law(controller)

    def n_at(i):
        return law(_features_at(i))

    i_max = jnp.asarray(controller.i_max)
    rises_at_hi = n_at(i_max) > current

    def body(_, bracket):
        lo, hi = bracket
        mid = 0.5 * (lo + hi)
        up = (n_at(mid) > current) == rises_at_hi
        return jnp.where(up, lo, mid), jnp.where(up, mid, hi)

    lo, hi = jax.lax.fori_loop(0, 60, body, (-i_max, i_max))
    i0 = jax.lax.stop_gradient(0.5 * (lo + hi))
    slope = jax.lax.stop_gradient(jax.grad(n_at)(i0))
    return i0 - (n_at(i0) - current) / slope


def network_linearisation(controller, current: float) -> dict[str, float]:
    """The neuro-controller's law `u = N(e, I, D)` of one plane linearised at zero error and
    error rate, with the error integral `I` at which it commands `current` (A): the integral
    (m s, [`holding_integral`][], within the clamp `+-i_max`) and the Jacobian `(kp, ki, kd)`
    of `N` there (A/m, A/(m s), A s/m; forward mode), so that with the network's `tau_d` the
    linear law is [`softwrist._lti.pid_controller`][]. An error-only network has `ki = kd =
    0`. **Raises** `ValueError` if no integral within the clamp commands `current`."""
    import jax
    import jax.numpy as jnp

    n_in = int(controller.scales.shape[0])
    law = _raw_law(controller)
    if n_in > 1:
        i_max = float(controller.i_max)
        ends = [float(law(_features_at(jnp.asarray(i)))) - current for i in (-i_max, i_max)]
        if ends[0] * ends[1] > 0:
            raise ValueError(
                f"current: the network commands {current} A at no integral within +-{i_max} m s"
            )
        integral = float(holding_integral(controller, current))
        x = _features_at(jnp.asarray(integral))
    else:
        integral, x = 0.0, jnp.zeros(1)
    g = [float(v) for v in jax.jacfwd(law)(x)] + [0.0, 0.0]
    return dict(integral_m_s=integral, kp=g[0], ki=g[1], kd=g[2], current_A=float(law(x)))


def network_margins(
    controller,
    params: WristParams,
    delay: int = 0,
    output: str | None = None,
    poses_deg=OPERATING_POSES_DEG,
) -> list[dict]:
    """Loop margins of a trained neuro-controller on the full model, linearised
    ([`network_linearisation`][]) at each plane current that holds `params` in the poses
    `poses_deg` (the plant's inverse statics, gravity included): one dict per distinct current
    with `holding_current_A`, the linear gains and the [`softwrist._lti.LoopMargins`][] summary
    of that PID on the loop of `controller.dt` with `delay` ticks. A network's loop is
    nonlinear (its gains change with the integral it holds the load with), so the margins are
    those of each operating point, not a guarantee between them. `output`: the plant's output
    the loop is closed on (`softwrist._lti.plane_model`); default the one the network
    regulates, disc 5's deflection or its point on the hand (`controller.offset`)."""
    out = []
    dt, tau_d = float(controller.dt), float(controller.tau_d)
    offset = float(getattr(controller, "offset", 0.0))
    if output is None:
        output = "marker" if offset > 0 else "deflection"
    for c in holding_currents(params, poses_deg):
        lin = network_linearisation(controller, c)
        m = pid_margins(params, lin["kp"], lin["ki"], lin["kd"], tau_d, dt, delay, output,
                        offset if output == "marker" and offset > 0 else None)  # fmt: skip
        out.append(dict(holding_current_A=c, **lin, tau_d=tau_d, **m.summary()))
    return out


# ----------------------------------------------------------------------------------------- SMC
@dataclass(frozen=True)
class SMCDesign:
    """A sliding-mode design for `softwrist.controllers.SlidingMode`: `lam` (rad/s), `eta`
    (rad/s, `k / phi`), `k` (m/s^2), `phi = k / eta` (m/s), `tau_d` (s), `i_max` (m s); the
    switching amplitude `k / b` (A); the margins of the boundary layer's interior (a PID,
    module docstring) and that PID's gains."""

    lam: float
    eta: float
    k: float
    phi: float
    tau_d: float
    i_max: float
    zeta: float
    switching_current: float
    pid_gains: tuple[float, float, float]
    dt: float
    delay: int
    output: str
    offset: float
    margins: LoopMargins

    def summary(self) -> dict:
        return dict(
            lam=self.lam,
            eta=self.eta,
            k=self.k,
            phi=self.phi,
            tau_d=self.tau_d,
            i_max=self.i_max,
            zeta=self.zeta,
            switching_current_A=self.switching_current,
            interior_pid_kp_ki_kd=list(self.pid_gains),
            dt=self.dt,
            delay_ticks=self.delay,
            output=self.output,
            marker_offset_m=self.offset,
            **self.margins.summary(),
        )

    def controller(self, params: WristParams):
        from .controllers import SlidingMode

        return SlidingMode(
            params,
            dt=self.dt,
            lam=self.lam,
            k=self.k,
            eta=self.eta,
            tau_d=self.tau_d,
            i_max=self.i_max,
            zeta=self.zeta,
        )


def smc_interior_gains(model, lam, eta, zeta=1.0):
    """PID gains `(kp, ki, kd)` of `SlidingMode`'s law inside the boundary layer, on its
    nominal model `model` (`a0`, `a1`, `b`) with `eta = k / phi` and the surface's damping
    `zeta` (module docstring)."""
    a0, a1, b = float(model.a0), float(model.a1), float(model.b)
    del a0  # compensated at the reference: feed-forward, not in the loop (`SlidingMode`)
    c1 = 2 * zeta * lam
    return ((lam**2 + c1 * eta) / b, eta * lam**2 / b, (c1 - a1 + eta) / b)


def design_smc(
    params: WristParams,
    dt: float = 1e-3,
    delay: int = 0,
    output: str = "marker",
    offset: float | None = None,
    switching_current: float = 0.1,
    ms_max: float = 2.0,
    gm_min: float = 2.0,
    pm_min: float = 45.0,
    seed: int = 0,
    samples: int = 800,
    horizon: float = 6.0,
    decay_min: float = 1.0,
    zeta: float = 1.0,
) -> SMCDesign:
    """`SlidingMode` by loop shaping its boundary-layer interior (`lam`, `eta`, `tau_d`, the
    optimiser of [`design_pid`][]), then the switching gain from a stated switching amplitude:
    `k = switching_current * b` (default 0.1 A: Slotine & Li's reaching condition needs `k`
    above the model error, for springs +-30 % at a 30 deg bend `0.3 a0 |y| ~ 0.42 m/s^2` on the
    credible preset's deflection model (a0 = 94.4 1/s^2, y = 15 mm); 0.1 A gives
    `k = 0.1 b = 0.65 m/s^2`, 1.5 times that), so that the layer is `phi = k / eta`. Inside
    the layer the s-term is `eta s / b` A, so the switching acts wherever that would exceed
    0.1 A; the 0.3 A tried first kept `|s| < phi` on 99.99 % of the ticks of a 30 deg step. The integral clamp `i_max` lets the integral alone command the
    full current (`current_limit / ki`). `zeta` (default 1) is the sliding surface's damping,
    held fixed in the search ([`SlidingMode`][softwrist.controllers.SlidingMode]: below 1 it
    lets the interior's integral be faster than `lam / 2`)."""
    from .controllers import SlidingMode

    if not zeta > 0:
        raise ValueError(f"zeta must be positive, got {zeta!r}")
    a_off = float(params.marker_offset) if offset is None else float(offset)
    model = SlidingMode(params, dt=dt).model
    pr = _plant_response(params, dt, delay, output, a_off)

    def to_gains(x):
        lam, eta, tau = np.exp(x)
        kp, ki, kd = smc_interior_gains(model, lam, eta, zeta)
        return kp, ki, kd, tau

    lo = np.log([0.3, 0.3, 2 * dt])
    hi = np.log([30.0, 100.0, 0.5])
    x = _optimise(
        pr, to_gains, lo, hi, dt, ms_max, gm_min, pm_min, seed, samples, horizon, decay_min
    )
    lam, eta, tau = (float(v) for v in np.exp(x))
    kp, ki, kd = smc_interior_gains(model, lam, eta, zeta)
    k = switching_current * float(model.b)
    m = pid_margins(params, kp, ki, kd, tau, dt, delay, output, a_off)
    return SMCDesign(
        lam=lam,
        eta=eta,
        k=k,
        phi=k / eta,
        tau_d=tau,
        i_max=float(params.current_limit) / ki,
        zeta=float(zeta),
        switching_current=switching_current,
        pid_gains=(kp, ki, kd),
        dt=float(dt),
        delay=int(delay),
        output=output,
        offset=a_off,
        margins=m,
    )


# ------------------------------------------------------------------------- closed-loop check
def marker_loop(
    params: WristParams,
    controller,
    angle: float = math.radians(-30.0),
    plane: int = 0,
    hold: float = 3.0,
    duration: float = 5.0,
    delay: int = 0,
    noise: float = 0.0,
    push: float = 0.0,
    seed: int = 0,
    output: str = "marker",
) -> dict[str, np.ndarray]:
    """A nonlinear closed-loop episode with the measured output the camera sees: the marker
    ([`softwrist.WristOutputs`][]`.marker_deflection`, exact kinematics), `delay` ticks late,
    with white noise of `noise` m rms. The wrist starts straight and at rest, held by the
    static currents of `currents_for(params, 0)` (gravity included), the reference is the
    straight pose for `hold` s and then a step to `angle` (rad) in `plane` for `duration` s;
    `push` (N) is a 0.3 s push on the hand along the step's direction, opposing it, 2 s after
    the step. `output="deflection"` measures disc 5's deflection instead (as `softwrist.simulate`
    does). Plant tick = controller tick (`controller.dt`; the plant's discretisation is
    exact for any tick).

    **Returns** numpy arrays: `time` (s), `reference` and `marker` (T, 2) m (true), `u` (T, 2)
    A, and `sliding` (T, 2): `|s| / phi` for a `SlidingMode` (else NaN).
    """
    import jax
    import jax.numpy as jnp

    from ._plant import build_plant, currents_for
    from ._tendon import plane_to_motor
    from .controllers import SlidingMode
    from .controllers.base import Observation

    if output not in ("marker", "deflection"):
        raise ValueError(f"output must be 'marker' or 'deflection', got {output!r}")
    field = "marker_deflection" if output == "marker" else "tip_deflection"
    dt = controller.dt
    plant = build_plant(params, dt)
    n_hold, n = round(hold / dt), round((hold + duration) / dt)
    target = jnp.zeros(2).at[plane].set(angle)
    s_hold = plant.static_state(currents_for(params, jnp.zeros(2)))
    r0 = getattr(plant.observe(s_hold), field)
    r1 = getattr(plant.observe(plant.static_state(currents_for(params, target))), field)
    ref = jnp.where((jnp.arange(n) >= n_hold)[:, None], r1[None, :], r0[None, :])
    wrench = jnp.zeros((n, 4))
    k0 = n_hold + round(2.0 / dt)
    on = (jnp.arange(n) >= k0) & (jnp.arange(n) < k0 + round(0.3 / dt))
    wrench = wrench.at[:, plane].set(jnp.where(on, -jnp.sign(angle) * push, 0.0))
    nz = noise * jax.random.normal(jax.random.PRNGKey(seed), (n, 2))
    slots = delay + 1
    is_smc = isinstance(controller, SlidingMode)

    def tick(carry, xs):
        state, cstate, buf, k = carry
        r, w, e = xs
        y = getattr(plant.observe(state), field)
        buf = buf.at[k % slots].set(y + e)
        meas = buf[(k + 1) % slots]
        r_prev = jnp.where(k == n_hold, r0, r)
        obs = Observation(
            reference=r,
            reference_rate=(r - r_prev) / dt,
            reference_accel=jnp.zeros(2),
            reference_angle=jnp.zeros(2),
            measurement=meas,
        )
        u, cstate = controller.step(cstate, obs)
        if is_smc:
            sl = (
                obs.reference_rate
                - cstate.output.derivative
                + 2 * controller.lam * obs.error
                + controller.lam**2 * cstate.error.integral
            )
            sl = jnp.abs(sl) / controller.phi
        else:
            sl = jnp.full(2, jnp.nan)
        state = plant.step(state, plane_to_motor(u), wrench=w)
        return (state, cstate, buf, k + 1), (y, u, sl)

    buf0 = jnp.broadcast_to(r0, (slots, 2))
    carry = (s_hold, controller.init(), buf0, jnp.zeros((), jnp.int32))
    run = jax.jit(lambda c, xs: jax.lax.scan(tick, c, xs))
    _, (y, u, sl) = run(carry, (ref, wrench, nz))
    return {
        "time": np.arange(n) * dt,
        "reference": np.asarray(ref),
        "marker": np.asarray(y),
        "u": np.asarray(u),
        "sliding": np.asarray(sl),
        "step_tick": n_hold,
    }


def step_figures(run: dict, plane: int = 0, band: float = 0.02) -> dict[str, float]:
    """Settling time (s after the step; last exit from the band `band` x step size around the
    reference), steady-state error (m, mean |e| over the last 0.5 s), overshoot (fraction of
    the step) of a [`marker_loop`][] run, and for a `SlidingMode` the fraction of ticks with
    `|s| < phi` (inside the boundary layer) over the whole run and after the step."""
    t, r, y = run["time"], run["reference"][:, plane], run["marker"][:, plane]
    k0 = run["step_tick"]
    dt = t[1] - t[0]
    step = r[-1] - r[k0 - 1]
    err = r - y
    after = np.abs(err[k0:]) > band * abs(step)
    idx = np.nonzero(after)[0]
    settle = (idx[-1] + 1) * dt if idx.size else 0.0
    if idx.size and idx[-1] == after.size - 1:
        settle = math.inf
    tail = max(1, round(0.5 / dt))
    over = float(np.max(np.sign(step) * (y[k0:] - r[-1])) / abs(step))
    out = {
        "settling_s": float(settle),
        "ss_error_m": float(np.mean(np.abs(err[-tail:]))),
        "overshoot": max(over, 0.0),
        "peak_current_A": float(np.max(np.abs(run["u"]))),
    }
    sl = run["sliding"][:, plane]
    if np.all(np.isfinite(sl)):
        out["inside_layer_fraction"] = float(np.mean(sl < 1.0))
        out["inside_layer_fraction_after_step"] = float(np.mean(sl[k0:] < 1.0))
    return out


# ------------------------------------------------------------------------------------ report
def design_all(params: WristParams, dt: float, delay: int, noise: float) -> dict:
    """Every design at one loop (`dt` s, `delay` ticks, measurement `noise` m rms): PID on the
    marker and on the disc-5 deflection, SMC on the deflection (its internal first-mode model
    is of the deflection, `softwrist.controllers.base.nominal_model`), LQG on the marker; each
    with its margins and closed-loop poles (`summary()`) and the figures of a nonlinear
    30 deg ulnar step ([`marker_loop`][], [`step_figures`][]) without and with a 2 N push;
    with loop delay, the LQG of a point on the hand ([`design_point_lqg`][], the rig's shipped
    design; its margins, and the worst linear settling over the design set of every point
    tried, about 3 min more); and the shipped networks' linearised margins where they exist
    for `dt` ([`shipped_network_margins`][])."""
    out = {"dt": dt, "delay_ticks": delay, "noise_m": noise}
    from .controllers import PID

    def check(ctrl, output):
        a = step_figures(marker_loop(params, ctrl, delay=delay, noise=noise, output=output))
        b = step_figures(
            marker_loop(params, ctrl, delay=delay, noise=noise, push=2.0, output=output)
        )
        return {"step": a, "step_with_push": b}

    for output in ("marker", "deflection"):
        d = design_pid(params, dt, delay, output=output)
        ctrl = PID(params, dt=dt, kp=d.kp, ki=d.ki, kd=d.kd, tau_d=d.tau_d)
        out[f"pid_{output}"] = {**d.summary(), **check(ctrl, output)}
    # with loop delay the thin layer chatters (measured at 100 Hz, 3 ticks, 0.2 mm: with 0.1 A
    # the sliding variable stays outside the layer on 87 % of the ticks after a 30 deg step
    # and the wrist never settles, 0.83 mm off); there the layer is widened to 0.3 A. Without
    # delay the surface's damping is 0.05, as shipped at 1 kHz (`SMC_DESIGNS`: with 1 its
    # interior's integral is too slow to take up model error; with delay the shipped design
    # keeps 1)
    d = design_smc(
        params,
        dt,
        delay,
        output="deflection",
        switching_current=0.1 if delay == 0 else 0.3,
        zeta=0.05 if delay == 0 else 1.0,
    )
    out["smc_deflection"] = {**d.summary(), **check(d.controller(params), "deflection")}
    d = design_lqg(params, dt, delay, output="marker", noise=max(noise, 5e-5))
    out["lqg_marker"] = {**d.summary(), **check(d.controller(params), "marker")}
    if delay > 0:  # the rig's design: the point on the hand that holds best off nominal
        d, rows = design_point_lqg(params, dt, delay, noise=max(noise, 5e-5))
        out["lqg_point"] = {**d.summary(), "points_tried": rows}
    out.update(shipped_network_margins(params, dt, delay))
    return out


def shipped_network_margins(params: WristParams, dt: float, delay: int) -> dict[str, dict]:
    """The shipped networks' [`network_margins`][] at the loop of `dt` (s) with `delay`
    ticks, as `{"<name>_linearised_deflection": {...}}` (`<name>_linearised_point` for a
    network of a point on the hand, on that point's loop): the operating point of least gain
    margin, with every point under `operating_points`. Empty where no network is shipped for
    that `dt`: they are trained, not designed, so `softwrist design` reports them and
    designs nothing."""
    from .controllers._adaptive import SHIPPED_NETWORKS, load_shipped_network

    out: dict[str, dict] = {}
    for name in SHIPPED_NETWORKS:
        try:
            nn = load_shipped_network(name, params, dt)
        except ValueError:
            continue
        points = network_margins(nn, params, delay)
        worst = min(points, key=lambda m: m["gain_margin"])
        kind = "point" if nn.offset > 0 else "deflection"
        out[f"{name}_linearised_{kind}"] = {**worst, "operating_points": points}
    return out


def add_design_arguments(parser) -> None:
    """The arguments of `softwrist design` (see [`run_design`][])."""
    from ._params import PRESETS

    parser.add_argument(
        "--preset",
        default="credible",
        choices=sorted(PRESETS),
        help="plant parameters (default credible)",
    )
    parser.add_argument(
        "--rate",
        type=float,
        default=None,
        help="loop rate (Hz); default: 1 kHz and the rig's 100 Hz",
    )
    parser.add_argument("--delay", type=float, default=0.0, help="loop delay (s, with --rate)")
    parser.add_argument(
        "--noise", type=float, default=0.0, help="measurement noise (m rms, with --rate)"
    )
    parser.add_argument("--json", action="store_true", help="indented JSON")


def run_design(args) -> int:
    """`softwrist design [--preset P] [--rate HZ --delay S --noise M] [--json]`: every design
    ([`design_all`][]) at 1 kHz (no delay, no noise) and at the rig's loop (100 Hz, 30 ms,
    0.2 mm), or at the loop given; prints JSON. Takes minutes (the searches)."""
    import json
    import sys

    if args.rate is None:
        loops = [(1e-3, 0, 0.0), (RIG_DT, RIG_DELAY_TICKS, RIG_NOISE)]
    else:
        bad = [
            n
            for n, v, ok in (
                ("--rate", args.rate, args.rate > 0),
                ("--delay", args.delay, args.delay >= 0),
                ("--noise", args.noise, args.noise >= 0),
            )
            if not (math.isfinite(v) and ok)
        ]
        if bad:
            print(f"softwrist design: {bad[0]} out of range", file=sys.stderr)
            return 2
        dt = 1.0 / args.rate
        loops = [(dt, round(args.delay / dt), args.noise)]
    params = WristParams.preset(args.preset)
    result = {"preset": args.preset, "loops": [design_all(params, *lp) for lp in loops]}
    print(json.dumps(result, indent=1 if args.json else None, default=float))
    return 0


def main(argv=None) -> int:
    """`python -m softwrist._design`, the same as `softwrist design`."""
    import argparse

    ap = argparse.ArgumentParser(prog="python -m softwrist._design")
    add_design_arguments(ap)
    return run_design(ap.parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(main())
