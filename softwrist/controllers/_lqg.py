"""LQG: LQR with integral action and a Kalman filter on the full modal model."""

from __future__ import annotations

import math

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import scipy.linalg
from jaxtyping import Array, Float

from .._params import WristParams
from ._point import point_observation
from .base import AbstractController, Observation, design_point

#: Default weights (see [`LQG`][]): output error (1/m^2), integral (1/(m s)^2), current (1/A^2),
#: input-disturbance intensity (A^2 per tick), measurement noise (m, rms). From
#: `softwrist._design.design_lqg` on the credible preset, marker output, 1 kHz, no delay, with
#: a 0.05 mm noise floor: Ms 1.34, GM 15.4 dB, PM 52.7 deg, delay margin 64 ms.
LQG_DEFAULTS = {"q_y": 31.62, "q_i": 3162.0, "r": 1.0, "w": 316.2, "noise": 5e-5}
#: The same design at the rig's loop (100 Hz, 3 ticks of delay, 0.2 mm noise): Ms 1.44,
#: GM 12.2 dB, PM 58.2 deg, delay margin 87 ms. Use with `dt=0.01, delay=3`.
LQG_RIG = {"q_y": 10.0, "q_i": 1000.0, "r": 1.0, "w": 10.0, "noise": 2e-4}


class LQGState(eqx.Module):
    """Predicted model state `x` (2 planes, n) and the error integral `(2,)` (m s)."""

    x: Float[Array, "2 n"]
    integral: Float[Array, "2"]


def lqg_matrices(
    params: WristParams,
    dt: float,
    delay: int = 0,
    output: str = "marker",
    offset: float | None = None,
    q_y: float = LQG_DEFAULTS["q_y"],
    q_i: float = LQG_DEFAULTS["q_i"],
    r: float = LQG_DEFAULTS["r"],
    w: float = LQG_DEFAULTS["w"],
    noise: float = LQG_DEFAULTS["noise"],
) -> dict[str, np.ndarray]:
    """The discrete model (`a`, `b`, `c`: per plane, input the signed plane current in A,
    output in m, `delay` input shift registers included), the LQR gain `k` on `(x, integral)`
    and the Kalman measurement-update gain `m`, plus the reference feed-forward `nx`, `nu`.

    LQR (discrete Riccati equation) on the model augmented with `i+ = i + dt (r - y)`, cost
    `sum q_y y^2 + q_i i^2 + r u^2`. Kalman filter (the dual equation) with process noise of
    intensity `w` entering where the current does (a disturbance at the plant input: the push,
    gravity, spring error) and measurement noise `noise` (m, rms). Feed-forward from the static
    model: `x_ss = nx y_d`, `u_ss = nu y_d` (Franklin, Powell & Workman, *Digital Control of
    Dynamic Systems*, 3rd ed., section 8.4)."""
    from .._lti import discretise, plane_model

    model_output = "marker" if output == "point" else output  # the same point, seen otherwise
    d = discretise(plane_model(params, output=model_output, offset=offset), dt, delay)
    return lqg_gains(d.a, d.b, d.c, dt, q_y, q_i, r, w, noise)


def lqg_gains(a, b, c, dt, q_y, q_i, r, w, noise) -> dict[str, np.ndarray]:
    """The gains of [`lqg_matrices`][] for a given discrete model `(a, b, c)` (numpy)."""
    n = a.shape[0]
    aa = np.block([[a, np.zeros((n, 1))], [-dt * c, np.ones((1, 1))]])
    ba = np.vstack([b, np.zeros((1, 1))])
    q = np.zeros((n + 1, n + 1))
    q[:n, :n] = q_y * (c.T @ c)
    q[n, n] = q_i
    p = scipy.linalg.solve_discrete_are(aa, ba, q, np.array([[r]]))
    k = np.linalg.solve(r + ba.T @ p @ ba, ba.T @ p @ aa)  # (1, n + 1)
    wq = w * (b @ b.T) + 1e-12 * np.eye(n)
    pk = scipy.linalg.solve_discrete_are(a.T, c.T, wq, np.array([[noise**2]]))
    m = pk @ c.T / (c @ pk @ c.T + noise**2)  # (n, 1): x_{k|k} = x_{k|k-1} + m (y - c x)
    # static feed-forward: (A - I) x + B u = 0, C x = 1
    big = np.block([[a - np.eye(n), b], [c, np.zeros((1, 1))]])
    sol = np.linalg.solve(big, np.concatenate([np.zeros(n), [1.0]]))
    return dict(a=a, b=b, c=c, k=k, m=m, nx=sol[:n], nu=sol[n:])


class LQG(AbstractController):
    """Linear-quadratic-Gaussian control of each plane on the full modal model (all 10 bending
    modes and the motor lag of `softwrist._lti.plane_model`, discretised at `dt` with the loop's
    `delay` ticks), from the measured output (default the marker, `params.marker_offset`
    beyond disc 5; `output="deflection"` for disc 5 as `softwrist.simulate` measures it;
    `output="point"` for the point `offset` beyond disc 5 on the hand's axis, the rig's design
    in `softwrist.controllers._designs`, see below):

        x_{k|k}   = x_{k|k-1} + M (y_k - C x_{k|k-1})                      (Kalman update)
        i_k       = i_{k-1} + dt (y_d,k - y_k), held where it would deepen a saturation
                    (integral action; conditional integration, within +-i_max)
        u_k       = sat( - K_x x_{k|k} - K_i i_k )    [+ nu y_d + K_x nx y_d with feedforward]
        x_{k+1|k} = A x_{k|k} + B u_k                                       (prediction)

    with the gains of [`lqg_matrices`][]. The prediction uses the *saturated* current, so the
    observer stays right when the motors saturate. Anti-windup is conditional integration: the
    integral holds on a tick whose command (with the integral's update) is saturated and whose
    error would drive it further out. A clamp at `current_limit / |K_i|` (the integral alone
    commanding the full current), the law before, held the extension steps with a 0.3 kg payload
    and on 1.5x springs at 0.87 and 0.83 A, short of the 1.17 and 0.95 A they need (the state
    feedback's steady-state share opposes the integral's), 0.48 and 0.12 rad off; `i_max` is
    now only a guard against a runaway observer, at 10 times that. Gravity and the pretension
    are constant loads the model leaves out: the integral takes them up.

    **A point on the hand** (`output="point"`). The law regulates `y = measurement + offset
    orientation` against `y_d = reference + offset reference_angle`
    ([`point_observation`][softwrist.controllers.point_observation]), so it needs
    `Observation.orientation`, which `softwrist.simulate` gives. This is the model's output at
    the point (its row is disc 5's deflection plus `offset` times disc 5's rotation), first
    order in the angle; the hand's true point is `offset sin(angle)` out, 0.7 mm less at 70 mm
    and 30 deg. On the rig's design set the true point did worse: 10 of 12 episodes met both
    criteria (the 2 N push settling in 3.24 s), against 12 of 12
    (benchmarks/rig-point-lqg-2026-12-24.md).

    **Feed-forward off by default** (`feedforward=False`): the static reference feed-forward
    `x_ss = nx y_d`, `u_ss = nu y_d` of [`lqg_matrices`][] gave, on a 30 deg step of the marker
    (credible preset, 1 kHz, `softwrist._design.marker_loop`), 52 % overshoot and 1.22 s
    settling; with `nu` alone 14 % and 0.96 s; with neither (the reference enters through the
    integral only) 0.04 % and 0.91 s. The loop margins do not depend on it.

    **Defaults** (`LQG_DEFAULTS`, the 1 kHz design; `LQG_RIG` for the rig's loop): `q_y`,
    `q_i` against `r = 1 1/A^2` and the disturbance intensity `w` from
    `softwrist._design.design_lqg` (least IAE under Ms <= 2, GM >= 6 dB, PM >= 45 deg on the
    full model), `noise` the measurement noise the filter assumes (0.05 mm at 1 kHz, a floor
    for a simulated camera; 0.2 mm on the rig).

    **Arguments:** `params` (model and current limit; default `WristParams()`), `dt` (s),
    `delay` (ticks), `output`, `offset` (m), the weights above, `feedforward`.
    """

    a: Float[Array, "n n"]
    b: Float[Array, " n"]
    c: Float[Array, " n"]
    kx: Float[Array, " n"]
    ki: Float[Array, ""]
    m: Float[Array, " n"]
    nx: Float[Array, " n"]
    nu: Float[Array, ""]
    i_max: Float[Array, ""]
    current_limit: Float[Array, ""]
    point_offset: Float[Array, ""]
    dt: float = eqx.field(static=True)
    point: bool = eqx.field(static=True)

    def __init__(
        self,
        params: WristParams | None = None,
        *,
        dt: float = 1e-3,
        delay: int = 0,
        output: str = "marker",
        offset: float | None = None,
        q_y: float = LQG_DEFAULTS["q_y"],
        q_i: float = LQG_DEFAULTS["q_i"],
        r: float = LQG_DEFAULTS["r"],
        w: float = LQG_DEFAULTS["w"],
        noise: float = LQG_DEFAULTS["noise"],
        feedforward: bool = False,
    ):
        params, self.dt = design_point(params, dt, q_y=q_y, q_i=q_i, r=r, w=w, noise=noise)
        if output not in ("marker", "deflection", "point"):
            raise ValueError(f"output must be 'marker', 'deflection' or 'point', got {output!r}")
        self.point = output == "point"
        a_off = float(params.marker_offset) if offset is None else float(offset)
        self.point_offset = jnp.asarray(a_off if self.point else 0.0)
        mats = lqg_matrices(params, self.dt, delay, output, offset, q_y, q_i, r, w, noise)
        n = mats["a"].shape[0]
        self.a = jnp.asarray(mats["a"])
        self.b = jnp.asarray(mats["b"][:, 0])
        self.c = jnp.asarray(mats["c"][0])
        self.kx = jnp.asarray(mats["k"][0, :n])
        self.ki = jnp.asarray(mats["k"][0, n])
        self.m = jnp.asarray(mats["m"][:, 0])
        use = 1.0 if feedforward else 0.0
        self.nx = jnp.asarray(use * mats["nx"])
        self.nu = jnp.asarray(use * mats["nu"][0])
        self.current_limit = jnp.asarray(params.current_limit, dtype=float)
        ki = abs(float(mats["k"][0, n]))
        self.i_max = jnp.asarray(10.0 * float(params.current_limit) / ki if ki > 0 else math.inf)

    def init(self) -> LQGState:
        return LQGState(x=jnp.zeros((2, self.a.shape[0])), integral=jnp.zeros(2))

    def step(self, state: LQGState, obs: Observation) -> tuple[Float[Array, "2"], LQGState]:
        if self.point:
            obs = point_observation(obs, self.point_offset)
        y, yd = obs.measurement, obs.reference
        innov = y - state.x @ self.c
        x = state.x + innov[:, None] * self.m[None, :]
        err = yd - y
        dx = x - yd[:, None] * self.nx[None, :]
        u_state = self.nu * yd - dx @ self.kx
        grown = jnp.clip(state.integral + self.dt * err, -self.i_max, self.i_max)
        u_raw = u_state - self.ki * grown
        deeper = (jnp.abs(u_raw) > self.current_limit) & (
            jnp.sign(-self.ki * err) == jnp.sign(u_raw)
        )
        integral = jnp.where(deeper, state.integral, grown)
        u = jnp.clip(u_state - self.ki * integral, -self.current_limit, self.current_limit)
        x_next = x @ self.a.T + u[:, None] * self.b[None, :]
        return u, LQGState(x=x_next, integral=integral)
