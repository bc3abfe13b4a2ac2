"""The linear modal model of one bending plane, its discretisation, zeros, and loop margins.

**Continuous model** (per plane; the two planes are identical and uncoupled for the
axisymmetric springs). State `x = (q_1..q_10, v_1..v_10, m)`: the 10 M-orthonormal bending
modes of [`softwrist.WristPlant`][] (coordinates and velocities) and the plane moment `m` (N m)
of the tendons on disc 5, which follows the signed plane current command `u` (A) through the
motor lag:

    q_n'' + c_n q_n' + omega_n^2 q_n = phi_n(theta_5) m,     tau m' = g u - m,

with `c_n = alpha + beta omega_n^2` (Rayleigh), `g = plane_moment_per_amp` (N m/A) and
`phi_n(theta_5)` mode `n`'s rotation at disc 5. Outputs (m): the marker at offset `a` beyond
disc 5 (`y = w_5 + a theta_5`, what the camera measures), the disc-5 deflection (`a = 0`) or
the disc-5 rotation (rad). Linear in `u` of either sign: the antagonistic pairs make the plane
moment `g u` for both signs, as long as no tendon saturates. Gravity and pretension are
constant inputs and do not enter the transfer function.

**Discrete model** at a loop period `dt` with a delay of `d` ticks: zero-order hold of `u`
(exact, `expm` of the augmented matrix), then `d` shift registers on the input (a delay
anywhere in a SISO loop gives the same loop transfer function).

**Loop** `L(z) = K(z) P(z)` of a discrete controller `K` (error -> current, as the controllers
act: `e = r - y`) and the plant `P`; [`loop_margins`][] gives the peak sensitivity
`Ms = max |1/(1 + L)|`, the gain margin (the factor, and dB), the phase margin (deg), the delay
margin (s, `PM / omega_c` at each gain crossover, the smallest) and the closed-loop poles
(z-plane, and their `log(z)/dt` s-plane equivalents).

**Zeros of the measured output** (`output_zeros`, checked against python-control and
`scipy.signal.ss2zpk` in tests/test_lti.py). The tendons act on disc 5 as a moment; the heavy
hand rotates about a point beyond its centre of mass in the second bending mode, so a point on
the axis close to disc 5 first moves *against* the moment: a right-half-plane zero, which caps
the loop bandwidth near a quarter of it (Åström & Murray, *Feedback Systems*, 2nd ed.,
section 14.4). Further out along the hand the zero moves up and, past the critical offset
(`critical_marker_offset`), leaves through infinity into the left half plane:

| output | seed preset | credible preset |
|---|---|---|
| disc 5 deflection | +34.5 rad/s | +38.4 rad/s |
| marker at 20 mm | +53.8 rad/s | +55.6 rad/s |
| marker at 30 mm (the rig's, `marker_offset`) | +67.0 rad/s | +67.8 rad/s |
| marker at 50 mm | +118.5 rad/s | +115.5 rad/s |
| critical offset (no RHP zero beyond) | 68.5 mm | 68.6 mm |

Everything here is numpy/scipy (design-time analysis in float64, not traced).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from ._params import WristParams

__all__ = [
    "DiscreteSS",
    "LoopMargins",
    "StateSpace",
    "critical_marker_offset",
    "discretise",
    "loop_margins",
    "output_zeros",
    "pid_controller",
    "plane_model",
    "series",
]


@dataclass(frozen=True)
class StateSpace:
    """A continuous SISO state space `x' = A x + B u`, `y = C x + D u` (numpy arrays, `B`
    (n, 1), `C` (1, n), `D` (1, 1))."""

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    d: np.ndarray


@dataclass(frozen=True)
class DiscreteSS:
    """A discrete SISO state space `x+ = A x + B u`, `y = C x + D u` with period `dt` (s)."""

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    d: np.ndarray
    dt: float

    def freqresp(self, omega: np.ndarray) -> np.ndarray:
        """Frequency response at `omega` (rad/s), complex, shape like `omega`."""
        w = np.asarray(omega, dtype=float)
        z = np.exp(1j * w.ravel() * self.dt)
        n = self.a.shape[0]
        if n == 0:
            return np.full(w.shape, self.d[0, 0], dtype=complex)
        out = np.empty(z.shape, dtype=complex)
        eye = np.eye(n)
        for lo in range(0, z.size, 256):  # batched solves of (z I - A) x = B, in chunks
            zz = z[lo : lo + 256]
            x = np.linalg.solve(zz[:, None, None] * eye[None] - self.a[None], self.b[None])
            out[lo : lo + 256] = (self.c[None] @ x)[:, 0, 0] + self.d[0, 0]
        return out.reshape(w.shape)


_OUTPUTS = ("marker", "deflection", "rotation")


def plane_model(
    params: WristParams, output: str = "marker", offset: float | None = None, lag: bool = True
) -> StateSpace:
    """The continuous modal model of one plane (module docstring), input the signed plane
    current (A).

    **Arguments:** `params`; `output` `"marker"` (m, at `offset`, default
    `params.marker_offset`), `"deflection"` (disc 5, m) or `"rotation"` (disc 5, rad); `lag`:
    include the motor lag state (the current-driven mode); without it `m = g u` acts at
    once (a tension-driven input, as in the position-driven mode once the stepper has moved).
    """
    from ._plant import build_plant  # one floor below in the import order
    from ._tendon import plane_moment_per_amp

    if output not in _OUTPUTS:
        raise ValueError(f"output must be one of {_OUTPUTS}, got {output!r}")
    plant = build_plant(params)
    omega = np.asarray(plant.bend.omega, dtype=float)
    damping = np.asarray(plant.bend.damping, dtype=float)
    phi = np.asarray(plant.bend.shapes, dtype=float)  # (10 dof, 10 modes)
    n = omega.size
    a_off = float(params.marker_offset) if offset is None else float(offset)
    if output == "marker":
        if not math.isfinite(a_off) or a_off < 0:
            raise ValueError(f"offset must be finite and >= 0 (m), got {offset!r}")
        row = phi[-2] + a_off * phi[-1]
    elif output == "deflection":
        row = phi[-2]
    else:
        row = phi[-1]
    g = float(plane_moment_per_amp(params))
    tau = float(params.motor_time_constant)
    size = 2 * n + (1 if lag else 0)
    a = np.zeros((size, size))
    a[:n, n : 2 * n] = np.eye(n)
    a[n : 2 * n, :n] = -np.diag(omega**2)
    a[n : 2 * n, n : 2 * n] = -np.diag(damping)
    b = np.zeros((size, 1))
    if lag:
        a[n : 2 * n, -1] = phi[-1]
        a[-1, -1] = -1.0 / tau
        b[-1, 0] = g / tau
    else:
        b[n : 2 * n, 0] = g * phi[-1]
    c = np.zeros((1, size))
    c[0, :n] = row
    return StateSpace(a=a, b=b, c=c, d=np.zeros((1, 1)))


def output_zeros(
    params: WristParams, offset: float | None = None, output: str = "marker"
) -> np.ndarray:
    """Finite transmission zeros (rad/s, complex, sorted by real part, largest first) of the
    plane current -> `output` transfer function of [`plane_model`][]: the finite generalised
    eigenvalues of the Rosenbrock pencil `[[A, B], [C, D]] - s [[I, 0], [0, 0]]`. The motor lag
    adds a pole, no zero. A zero with positive real part limits the loop's bandwidth."""
    ss = plane_model(params, output=output, offset=offset)
    n = ss.a.shape[0]
    m = np.block([[ss.a, ss.b], [ss.c, ss.d]])
    e = np.zeros_like(m)
    e[:n, :n] = np.eye(n)
    w = scipy.linalg.eigvals(m, e)
    w = w[np.isfinite(w)]
    w = w[np.abs(w) < 1e12]
    return w[np.argsort(-w.real)]  # pyright: ignore[reportAttributeAccessIssue]


def critical_marker_offset(params: WristParams, hi: float = 0.5, tol: float = 1e-7) -> float:
    """The smallest marker offset (m) beyond disc 5 at which the marker output has no
    right-half-plane zero (by bisection on [`output_zeros`][] between 0 and `hi`, to `tol` m).
    The zero runs off to infinity there and comes back in the left half plane."""

    def rhp(a):
        return bool(np.any(output_zeros(params, offset=a).real > 0))  # pyright: ignore[reportAttributeAccessIssue]

    if not rhp(0.0):
        return 0.0
    if rhp(hi):
        raise ValueError(f"hi: the marker output still has a right-half-plane zero at {hi} m")
    lo = 0.0
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if rhp(mid) else (lo, mid)
    return hi


def discretise(ss: StateSpace, dt: float, delay: int = 0) -> DiscreteSS:
    """Zero-order-hold discretisation at period `dt` (s), then `delay` (ticks) shift registers on
    the input (module docstring)."""
    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a positive finite float (s), got {dt!r}")
    if isinstance(delay, bool) or not isinstance(delay, int) or delay < 0:
        raise ValueError(f"delay must be an integer number of ticks >= 0, got {delay!r}")
    n = ss.a.shape[0]
    aug = np.zeros((n + 1, n + 1))
    aug[:n, :n], aug[:n, n:] = ss.a, ss.b
    f = scipy.linalg.expm(aug * dt)
    ad, bd = f[:n, :n], f[:n, n:]
    cd, dd = ss.c, ss.d
    for _ in range(delay):
        # new state: the input of the previous tick, which now drives the plant
        m = ad.shape[0]
        a2 = np.zeros((m + 1, m + 1))
        a2[:m, :m], a2[:m, m:] = ad, bd
        b2 = np.zeros((m + 1, 1))
        b2[m, 0] = 1.0
        c2 = np.concatenate([cd, np.zeros((1, 1))], axis=1)
        ad, bd, cd = a2, b2, c2
    return DiscreteSS(a=ad, b=bd, c=cd, d=dd.copy(), dt=float(dt))


def pid_controller(kp: float, ki: float, kd: float, tau_d: float, dt: float) -> DiscreteSS:
    """The discrete PID of `softwrist.controllers.PID` (error in m -> plane current in A) as a
    state space, without saturation or the integral clamp:

        I_k = I_{k-1} + e_k dt,   D_k = a D_{k-1} + (1 - a)(e_k - e_{k-1})/dt,  a = e^{-dt/tau_d},
        u_k = kp e_k + ki I_k + kd D_k.

    States `(I_{k-1}, D_{k-1}, e_{k-1})`."""
    a = math.exp(-dt / tau_d)
    k = (1.0 - a) / dt
    am = np.array([[1.0, 0.0, 0.0], [0.0, a, -k], [0.0, 0.0, 0.0]])
    bm = np.array([[dt], [k], [1.0]])
    # u = kp e + ki (I + e dt) + kd (a D + k (e - e_prev))
    cm = np.array([[ki, kd * a, -kd * k]])
    dm = np.array([[kp + ki * dt + kd * k]])
    return DiscreteSS(a=am, b=bm, c=cm, d=dm, dt=float(dt))


def series(first: DiscreteSS, second: DiscreteSS) -> DiscreteSS:
    """`second(first(.))`: the series connection, input of `first` to output of `second`."""
    if abs(first.dt - second.dt) > 1e-15:
        raise ValueError(f"dt differs: {first.dt} and {second.dt}")
    n1, n2 = first.a.shape[0], second.a.shape[0]
    a = np.block([[first.a, np.zeros((n1, n2))], [second.b @ first.c, second.a]])
    b = np.vstack([first.b, second.b @ first.d])
    c = np.hstack([second.d @ first.c, second.c])
    d = second.d @ first.d
    return DiscreteSS(a=a, b=b, c=c, d=d, dt=first.dt)


@dataclass(frozen=True)
class LoopMargins:
    """Stability margins of a discrete loop `L` under unit negative feedback.

    - `stable`: all closed-loop poles strictly inside the unit circle.
    - `ms`: peak sensitivity `max |1/(1 + L(e^{j w dt}))|`; `ms_frequency` (rad/s).
    - `gain_margin`: factor by which the loop gain may grow before instability (`inf` if the
      phase never crosses -180 deg); `gain_margin_db`; `phase_crossover` (rad/s).
    - `phase_margin_deg`, `gain_crossover` (rad/s): at the gain crossover whose phase margin
      is smallest in size (python-control's convention; a resonance can cross more than once).
    - `delay_margin`: extra loop delay (s) that destabilises a stable loop,
      `min (PM_i mod 360 deg) / omega_c,i` over the gain crossovers.
    - `poles_z`: closed-loop poles (z-plane); `poles_s`: `log(z) / dt` (rad/s).
    """

    stable: bool
    ms: float
    ms_frequency: float
    gain_margin: float
    gain_margin_db: float
    phase_crossover: float
    phase_margin_deg: float
    gain_crossover: float
    delay_margin: float
    poles_z: np.ndarray
    poles_s: np.ndarray

    def summary(self) -> dict:
        """JSON-friendly figures (poles as `[re, im]` pairs, s-plane, rad/s)."""
        slow = sorted(self.poles_s, key=lambda p: -p.real)
        return dict(
            stable=bool(self.stable),
            ms=float(self.ms),
            gain_margin=float(self.gain_margin),
            gain_margin_db=float(self.gain_margin_db),
            phase_margin_deg=float(self.phase_margin_deg),
            gain_crossover_rad_s=float(self.gain_crossover),
            delay_margin_s=float(self.delay_margin),
            closed_loop_poles_s=[[float(p.real), float(p.imag)] for p in slow if p.imag >= -1e-12],
        )


def closed_loop(controller: DiscreteSS, plant: DiscreteSS) -> DiscreteSS:
    """Closed loop from reference `r` to output `y` with `e = r - y`, `u = K e`, `y = P u`
    (the plant must be strictly proper: `D_P = 0`)."""
    if np.any(plant.d != 0):
        raise ValueError("plant must be strictly proper (D = 0)")
    ak, bk, ck, dk = controller.a, controller.b, controller.c, controller.d
    ap, bp, cp = plant.a, plant.b, plant.c
    a = np.block([[ap - bp @ dk @ cp, bp @ ck], [-bk @ cp, ak]])
    b = np.vstack([bp @ dk, bk])
    c = np.hstack([cp, np.zeros((1, ak.shape[0]))])
    return DiscreteSS(a=a, b=b, c=c, d=np.zeros((1, 1)), dt=plant.dt)


def _refine(f, lo, hi, iters=60):
    flo = f(lo)
    for _ in range(iters):
        mid = math.sqrt(lo * hi)
        fm = f(mid)
        if (fm > 0) == (flo > 0):
            lo, flo = mid, fm
        else:
            hi = mid
    return math.sqrt(lo * hi)


def loop_margins(controller: DiscreteSS, plant: DiscreteSS, points: int = 4000) -> LoopMargins:
    """Margins and closed-loop poles of `L = K P` (see [`LoopMargins`][]). The frequency axis is
    a log grid of `points` from 1e-3 rad/s to just below Nyquist `pi / dt`; crossovers are
    refined by bisection to relative 1e-12 and the sensitivity peak by golden-section search."""
    loop = series(controller, plant)
    dt = plant.dt
    nyq = math.pi / dt
    w = np.logspace(-3, math.log10(nyq * (1 - 1e-9)), points)
    lw = loop.freqresp(w)

    def resp(x):
        return complex(loop.freqresp(np.array([x]))[0])

    cl = closed_loop(controller, plant)
    poles = np.linalg.eigvals(cl.a)
    stable = bool(np.all(np.abs(poles) < 1.0 - 1e-12))
    with np.errstate(divide="ignore"):
        poles_s = np.log(poles.astype(complex)) / dt
    # sensitivity peak
    s = np.abs(1.0 / (1.0 + lw))
    i = int(np.argmax(s))
    lo, hi = w[max(i - 1, 0)], w[min(i + 1, w.size - 1)]
    gr = (math.sqrt(5) - 1) / 2
    for _ in range(80):
        x1, x2 = hi - gr * (hi - lo), lo + gr * (hi - lo)
        if abs(1 / (1 + resp(x1))) > abs(1 / (1 + resp(x2))):
            hi = x2
        else:
            lo = x1
    w_ms = 0.5 * (lo + hi)
    ms = max(float(s[i]), abs(1 / (1 + resp(w_ms))))
    # gain crossovers |L| = 1
    mag = np.abs(lw)
    pms, wcs = [], []
    for k in np.nonzero(np.diff(np.sign(mag - 1.0)))[0]:
        wc = _refine(lambda x: abs(resp(x)) - 1.0, w[k], w[k + 1])
        pm = math.degrees(math.pi + np.angle(resp(wc)))  # angle in (-pi, pi]
        pm = (pm + 180.0) % 360.0 - 180.0
        pms.append(pm)
        wcs.append(wc)
    # phase crossovers: Im L = 0 with Re L < 0
    gms, wps = [], []
    im = lw.imag  # pyright: ignore[reportAttributeAccessIssue]
    for k in np.nonzero(np.diff(np.sign(im)))[0]:
        if lw.real[k] >= 0 and lw.real[k + 1] >= 0:  # pyright: ignore[reportAttributeAccessIssue]
            continue
        wp = _refine(lambda x: resp(x).imag, w[k], w[k + 1])
        re = resp(wp).real
        if re < 0:
            gms.append(-1.0 / re)
            wps.append(wp)
    if gms:
        # the margin that matters: the smallest factor above 1 (gain increase), or below 1
        j = int(np.argmin([abs(math.log(g)) for g in gms]))
        gm, wp = gms[j], wps[j]
    else:
        gm, wp = math.inf, math.nan
    if pms:
        # python-control's convention: the crossover whose phase margin is smallest in size
        j = int(np.argmin(np.abs(pms)))
        pm, wc = pms[j], wcs[j]
        # a delay tau turns the phase at each crossover by -omega_c tau; the loop first meets
        # -180 deg at the crossover with the least (PM mod 360) / omega_c
        dm = min(math.radians(p % 360.0) / x for p, x in zip(pms, wcs, strict=True))
    else:
        pm, wc, dm = math.inf, math.nan, math.inf
    return LoopMargins(
        stable=stable,
        ms=ms,
        ms_frequency=w_ms,
        gain_margin=gm,
        gain_margin_db=20 * math.log10(gm) if math.isfinite(gm) else math.inf,
        phase_crossover=wp,
        phase_margin_deg=pm,
        gain_crossover=wc,
        delay_margin=dm,
        poles_z=poles,
        poles_s=poles_s,
    )
