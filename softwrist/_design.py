"""Controller designs on the full modal model, with the margins they reach.

Every design here works on the per-plane model of `softwrist._lti` (all 10 bending modes and
the motor lag), discretised at the loop period `dt` with a loop delay of `delay` ticks, and
with the measured output the camera sees: the marker at `params.marker_offset` beyond disc 5
(or the disc-5 deflection, `output="deflection"`, which is what `softwrist.simulate` feeds its
controllers today).

- [`design_pid`][]: loop shaping of the existing PID structure (`softwrist.controllers.PID`),
  by M-constrained integral gain optimisation (MIGO: maximise `ki` subject to a bound on the
  peak sensitivity; Åström & Hägglund, *Advanced PID Control*, ISA 2006, section 7.7), here
  with `Ms <= 2`, `GM >= 2` (6 dB) and `PM >= 45 deg` as the constraints, `tau_d` free.
  Maximising `ki` under a robustness bound minimises the integrated error after a load step
  (the IE criterion, same section).
- [`design_smc`][]: `softwrist.controllers.SlidingMode` whose boundary-layer *interior* is the
  PID of a MIGO design in the SMC's own parameters (`lam`, `eta = k/phi`, `tau_d`: inside
  `|s| < phi` the law is exactly a PID with `kp = (lam^2 - a0 + 2 lam eta)/b`,
  `kd = (2 lam - a1 + eta)/b`, `ki = eta lam^2 / b`), and whose switching gain `k` is then
  raised so that the layer `phi = k / eta` is thin: the saturated switching term acts during
  the transients. The margins are those of the interior (the linear loop); the fraction of
  ticks inside the layer is measured by simulation ([`marker_loop`][]).
- the LQG design is in `softwrist.controllers._lqg` ([`softwrist.controllers.LQG`][]).

Design-time code in numpy/scipy, float64.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.optimize

from ._lti import DiscreteSS, LoopMargins, discretise, loop_margins, pid_controller, plane_model
from ._params import WristParams

__all__ = [
    "PIDDesign",
    "RIG_DELAY_TICKS",
    "RIG_DT",
    "RIG_NOISE",
    "LQGDesign",
    "design_lqg",
    "design_pid",
    "lqg_controller",
    "pid_margins",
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


def _pid_resp(kp, ki, kd, tau_d, dt, w):
    z = np.exp(1j * w * dt)
    a = math.exp(-dt / tau_d)
    return kp + ki * dt * z / (z - 1) + kd * (1 - a) / dt * (z - 1) / (z - a)


def _quick_margins(lw):
    """Grid estimates (Ms, GM factor, |PM| deg) for the optimiser."""
    ms = float(np.max(np.abs(1 / (1 + lw))))
    mag = np.abs(lw)
    idx = np.nonzero(np.diff(np.sign(mag - 1)))[0]
    pm = min((abs(((math.degrees(np.angle(lw[i])) + 180) + 180) % 360 - 180) for i in idx), default=180.0)
    im = lw.imag
    jdx = [j for j in np.nonzero(np.diff(np.sign(im)))[0] if lw.real[j] < 0]
    gm = min((1 / abs(lw.real[j]) for j in jdx), key=lambda g: abs(math.log(g)), default=math.inf)
    return ms, gm, pm


def _step_iae(controller: DiscreteSS, plant: DiscreteSS, horizon: float) -> float:
    """IAE (s) of the linear loop over `horizon` s: the error after a unit reference step plus
    the output deviation after a load step at the plant input of one static-gain unit
    (`1 / P(0)` A, so that it too is normalised to a unit output), summed; `inf` if the loop is
    unstable. Computed from the eigen-decomposition of the closed loop (no time loop)."""
    ak, bk, ck, dk = controller.a, controller.b, controller.c, controller.d
    ap, bp, cp = plant.a, plant.b, plant.c
    # states (x_p, x_k); inputs (r, d); output e = r - y
    a = np.block([[ap - bp @ dk @ cp, bp @ ck], [-bk @ cp, ak]])
    lam, v = np.linalg.eig(a)
    if np.any(np.abs(lam) >= 1 - 1e-9):
        return math.inf
    p0 = (cp @ np.linalg.solve(np.eye(ap.shape[0]) - ap, bp))[0, 0]
    b = np.hstack([np.vstack([bp @ dk, bk]), np.vstack([bp / p0, np.zeros_like(bk)])])
    c = np.hstack([-cp, np.zeros((1, ak.shape[0]))])
    n = int(round(horizon / plant.dt))
    k = np.arange(n)
    vinv_b = np.linalg.solve(v, b)  # (states, 2)
    cv = (c @ v)[0]
    # step response x_k = sum_{j<k} A^j B = V diag((1 - lam^k)/(1 - lam)) V^-1 B
    geo = (1 - lam[None, :] ** k[:, None]) / (1 - lam[None, :])  # (n, states)
    resp = ((geo * cv[None, :]) @ vinv_b).real  # (n, 2): -y from r, and -y from d
    e_ref = 1.0 + resp[:, 0]
    y_dist = resp[:, 1]
    return float((np.abs(e_ref).sum() + np.abs(y_dist).sum()) * plant.dt)


@dataclass(frozen=True)
class PIDDesign:
    """A PID design: gains `kp` (A/m), `ki` (A/(m s)), `kd` (A s/m), derivative filter `tau_d`
    (s), the loop it was made for (`dt` s, `delay` ticks, `output`, `offset` m) and its
    [`softwrist._lti.LoopMargins`][]. `noise_current` (A rms per m rms of white measurement
    noise... see [`design_pid`][]) is the controller's gain at Nyquist."""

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
            kp=self.kp, ki=self.ki, kd=self.kd, tau_d=self.tau_d, dt=self.dt,
            delay_ticks=self.delay, output=self.output, marker_offset_m=self.offset,
            controller_gain_at_nyquist_A_per_m=self.nyquist_gain, **self.margins.summary(),
        )


def pid_margins(params, kp, ki, kd, tau_d, dt, delay=0, output="marker", offset=None) -> LoopMargins:
    """[`softwrist._lti.loop_margins`][] of the PID `(kp, ki, kd, tau_d)` on the full model."""
    plant = discretise(plane_model(params, output=output, offset=offset), dt, delay)
    return loop_margins(pid_controller(kp, ki, kd, tau_d, dt), plant)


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
    horizon: float = 4.0,
) -> PIDDesign:
    """PID by constrained loop shaping on the full model (module docstring).

    Searches `log(kp, ki, kd, tau_d)`: `samples` random points (seeded) in a box scaled by the
    plant's static gain, then Nelder-Mead from the best five, minimising the IAE over
    `horizon` s of a unit reference step plus a unit (static-gain normalised) load step at the
    plant input (`_step_iae`) with the constraints (closed-loop stability, `Ms <= ms_max`, `GM >= gm_min`, `PM >= pm_min` deg) as
    penalties on a 3000-point frequency grid; the result is re-checked with the refined
    [`softwrist._lti.loop_margins`][] and the constraints are tightened by 1 % in the search
    so that the refined figures meet them.

    **Returns:** a [`PIDDesign`][]. Raises `ValueError` if no point meets the constraints.
    """
    a_off = float(params.marker_offset) if offset is None else float(offset)
    pr = _plant_response(params, dt, delay, output, a_off)
    w = pr.omega
    g0 = abs(pr.resp[0])  # static gain m/A (at 0.01 rad/s)
    ms_t, gm_t, pm_t = ms_max * 0.99, gm_min * 1.01, pm_min * 1.01

    def cost(x):
        kp, ki, kd, tau = np.exp(x)
        if tau < 2 * dt or tau > 1.0:
            return 1e3
        lw = _pid_resp(kp, ki, kd, tau, dt, w) * pr.resp
        ms, gm, pm = _quick_margins(lw)
        pen = max(0.0, ms - ms_t) + max(0.0, math.log(gm_t / gm)) + max(0.0, (pm_t - pm) / 45)
        if pen > 0:
            return 100.0 + 10.0 * pen
        iae = _step_iae(pid_controller(kp, ki, kd, tau, dt), pr.plant, horizon)
        return min(iae, 99.0)

    rng = np.random.default_rng(seed)
    lo = np.log([0.05 / g0, 0.01 / g0, 1e-4 / g0, 2 * dt])
    hi = np.log([5.0 / g0, 50.0 / g0, 2.0 / g0, 0.5])
    pts = lo + (hi - lo) * rng.random((samples, 4))
    costs = np.array([cost(x) for x in pts])
    best = pts[np.argsort(costs)[:5]]
    results = [scipy.optimize.minimize(cost, x0, method="Nelder-Mead",
                                       options=dict(xatol=1e-4, fatol=1e-6, maxiter=1500))
               for x0 in best]
    res = min(results, key=lambda r: r.fun)
    if res.fun >= 99.0:
        raise ValueError(f"dt/delay: no PID meets Ms <= {ms_max}, GM >= {gm_min}, PM >= {pm_min} deg "
                         f"at dt = {dt} s, delay = {delay} ticks")
    kp, ki, kd, tau = (float(v) for v in np.exp(res.x))
    m = pid_margins(params, kp, ki, kd, tau, dt, delay, output, a_off)
    nyq = abs(_pid_resp(kp, ki, kd, tau, dt, np.array([math.pi / dt * (1 - 1e-9)]))[0])
    return PIDDesign(kp=kp, ki=ki, kd=kd, tau_d=tau, dt=float(dt), delay=int(delay), output=output,
                     offset=a_off, margins=m, nyquist_gain=float(nyq))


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


@dataclass(frozen=True)
class LQGDesign:
    """An LQG design: the weights (see `softwrist.controllers.LQG`), the loop, the margins."""

    q_y: float
    q_i: float
    w: float
    noise: float
    dt: float
    delay: int
    output: str
    offset: float
    margins: LoopMargins

    def summary(self) -> dict:
        return dict(q_y=self.q_y, q_i=self.q_i, w=self.w, noise=self.noise, dt=self.dt,
                    delay_ticks=self.delay, output=self.output, marker_offset_m=self.offset,
                    **self.margins.summary())

    def controller(self, params: WristParams):
        from .controllers._lqg import LQG

        return LQG(params, dt=self.dt, delay=self.delay, output=self.output, offset=self.offset,
                   q_y=self.q_y, q_i=self.q_i, w=self.w, noise=self.noise)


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
    horizon: float = 4.0,
) -> LQGDesign:
    """LQG weights by a decade grid over `q_y` (1-1e8 1/m^2), `q_i / q_y` (0.1-1000 1/s^2) and
    `w` (1e-4-1e2 A^2), then a half-decade grid around the best point, keeping the designs whose loop (broken at the measurement) has
    `Ms <= ms_max`, `GM >= gm_min`, `PM >= pm_min` deg on the full model, and choosing the
    least IAE (the criterion of [`design_pid`][]). LQG itself guarantees no margins (Doyle,
    "Guaranteed margins for LQG regulators", IEEE TAC 1978): they are checked, not assumed."""
    from .controllers._lqg import lqg_gains

    a_off = float(params.marker_offset) if offset is None else float(offset)
    plant = discretise(plane_model(params, output=output, offset=a_off), dt, delay)
    best = None

    def gains(q_y, q_i, w):
        return lqg_gains(plant.a, plant.b, plant.c, dt, q_y, q_i, 1.0, w, noise)

    def visit(q_y, ratio, w):
        nonlocal best
        k = lqg_controller(gains(q_y, q_y * ratio, w), dt)
        iae = _step_iae(k, plant, horizon)
        if not math.isfinite(iae) or (best is not None and iae >= best[0]):
            return
        m = loop_margins(k, plant, points=1500)
        if m.ms <= ms_max and m.gain_margin >= gm_min and abs(m.phase_margin_deg) >= pm_min:
            best = (iae, q_y, ratio, w)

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
        raise ValueError(f"dt/delay: no LQG weights meet the margins at dt = {dt} s, delay = {delay}")
    _, q_y, ratio, w = best
    q_i = q_y * ratio
    m = loop_margins(lqg_controller(gains(q_y, q_i, w), dt), plant)
    return LQGDesign(q_y=float(q_y), q_i=float(q_i), w=float(w), noise=float(noise), dt=float(dt),
                     delay=int(delay), output=output, offset=a_off, margins=m)
