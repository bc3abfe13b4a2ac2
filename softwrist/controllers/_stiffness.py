"""The two-degree-of-freedom loop with an online estimate of the plant: `AdaptiveFeedforward`."""

from __future__ import annotations

from typing import final

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int

from .._params import WristParams
from .._plant import WristPlant, build_plant, rotations_from_angles, static_compliance
from .._tendon import motor_from_plane_moment
from ._trajectory import SmoothedReference, SmoothedState
from .base import (
    AbstractController,
    Observation,
    SecondOrderModel,
    as_scalar,
    check_positive,
    nominal_model,
    plane_commands_from_motor,
)

__all__ = ["AdaptiveFeedforward", "AdaptiveFeedforwardState"]


class AdaptiveFeedforwardState(eqx.Module):
    """The estimator's filter states `x` (2 planes, 7: the motor's lagged command `w`, then
    `F[w]` and its first two derivatives, then `F[y]` and its first two derivatives), the
    estimate `theta` (2 planes, `(s, mu, d)`), its covariance `cov`, the commands of the last
    `delay + 1` ticks `history` (oldest first), the ticks seen up to the warm-up (`ticks`; 0
    before the first), the trajectory generator's state (`trajectory`, which carries the
    wrapped controller's), and the retargeting's (`target_spring`, the spring scale the target
    deflection is placed for; `last_angle`, the previous tick's target angles; `since`, ticks
    since they last changed, up to the window)."""

    x: Float[Array, "2 7"]
    theta: Float[Array, "2 3"]
    cov: Float[Array, "2 3 3"]
    history: Float[Array, "n 2"]
    ticks: Int[Array, ""]
    trajectory: SmoothedState
    target_spring: Float[Array, ""]
    last_angle: Float[Array, "2"]
    since: Int[Array, ""]


#: The bends (rad, each plane) at which [`_NominalStatics`][] tabulates the first-mode model's
#: reading of the nominal springs: +-60 deg in 2.5 deg steps, 0 left out (the reading is 0/0
#: there; interpolation bridges it).
_READING_GRID = np.radians(np.concatenate([np.arange(-60.0, 0.0, 2.5), np.arange(2.5, 60.1, 2.5)]))


@final
class _NominalStatics(eqx.Module):
    """The nominal plant's exact statics, for the deflection that holds a bend on springs all
    scaled by one factor, and what the estimator reads of the nominal springs.

    With every spring scaled by `s` the stiffness matrix is `s K`, so the static modal state
    that holds the angles `a` is `q_s(a) = q(a) + (1/s - 1) q(0)`: the tendons' share of the
    state is the same for the same angles, and gravity's share (`q(0)`, the state that holds the
    straight wrist against the hand's weight) is `1/s` times the nominal one (exact to rounding
    on the credible preset at +30, +45 and -30 deg in either plane, s = 0.5 and 1.5, but for
    30 deg of flexion on 1.5x springs, off by 4e-5 m, where the tendons that hold it change).
    [`offset`][] gives the deflection `tip(q_s(a)) - tip(q(a))`.

    The first-mode model's gain is the secant of the 30 deg bend of plane 0; between the
    straight wrist and another bend the nominal statics are not that line (gravity's moment
    changes as the wrist bends, the tip's map is not linear), so an estimate of `s` taken from
    those two poses reads `s` times `b (u(a) - u(0)) / (a0 (y(a) - y(0)))` of the nominal plant
    (0.973 at 15 deg and 0.991 at 30 deg of extension, 1.034 at 45 deg ulnar). [`reading`][]
    gives it, tabulated per plane on `_READING_GRID`, so that an estimate is referred to it."""

    plant: WristPlant
    compliance: Float[Array, ""]
    theta_g: Float[Array, "2"]
    straight: Float[Array, "25"]
    readings: Float[Array, "2 n"]

    def __init__(self, params: WristParams, model: SecondOrderModel):
        # one compiled program: op by op the plant's statics and the 96 static solves of the
        # table took ~17 s
        fields = _statics_jit(params, model)
        self.plant, self.compliance, self.theta_g, self.straight, self.readings = fields

    def held(self, angles: Float[Array, "2"]):
        """The nominal plant's static state that holds `angles` (rad) against gravity, its
        plane commands (A) and its tip deflection (m)."""
        return _held(self.plant, self.compliance, self.theta_g, angles)

    def offset(self, angles: Float[Array, "2"], spring: Float[Array, ""]) -> Float[Array, "2"]:
        """How far (m) the deflection that holds `angles` on springs scaled by `spring` lies from
        the nominal one."""
        state, _, tip = self.held(angles)
        shifted = eqx.tree_at(lambda s: s.q, state, state.q + (1 / spring - 1) * self.straight)
        return self.plant.observe(shifted).tip_deflection - tip

    def reading(self, angles: Float[Array, "2"]) -> Float[Array, "2"]:
        """What the estimator reads of the nominal springs (per plane) for a step to `angles`."""
        grid = jnp.asarray(_READING_GRID)
        return jnp.stack([jnp.interp(angles[p], grid, self.readings[p]) for p in (0, 1)])


def _held(plant: WristPlant, compliance, theta_g, angles):
    moments = (rotations_from_angles(angles) - theta_g) / compliance
    currents = motor_from_plane_moment(plant.params, moments)
    state = plant.static_state(currents)
    return state, plane_commands_from_motor(currents), plant.observe(state).tip_deflection


def _statics(params: WristParams, model: SecondOrderModel):
    plant = build_plant(params)
    compliance, theta_g = static_compliance(params)
    rest, u0, y0 = _held(plant, compliance, theta_g, jnp.zeros(2))

    def reading(a, plane):
        _, u, y = _held(plant, compliance, theta_g, jnp.zeros(2).at[plane].set(a))
        return model.b * (u - u0)[plane] / (model.a0 * (y - y0)[plane])

    grid = jnp.asarray(_READING_GRID)
    readings = jnp.stack([jax.vmap(lambda a, p=p: reading(a, p))(grid) for p in (0, 1)])
    return plant, compliance, theta_g, rest.q, readings


_statics_jit = eqx.filter_jit(_statics)


def _window_ticks(window: float, dt: float) -> Int[Array, ""]:
    check_positive("retarget_window", window)
    return jnp.asarray(max(1, round(window / dt)), dtype=jnp.int32)


def _filter_matrices(lam: float, tau_m: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    # states: w (tau_m w' = u - w), F[w], F[w]', F[w]'', F[y], F[y]', F[y]'' with
    # F = lam^3 / (p + lam)^3; inputs (u, y), held over the tick; exact discretisation
    a = np.zeros((9, 9))
    a[0, 0], a[0, 7] = -1.0 / tau_m, 1.0 / tau_m
    for first, source in ((1, 0), (4, 8)):
        a[first, first + 1] = 1.0
        a[first + 1, first + 2] = 1.0
        a[first + 2, first : first + 3] = (-(lam**3), -3 * lam**2, -3 * lam)
        a[first + 2, source] += lam**3
    f = np.asarray(jax.scipy.linalg.expm(jnp.asarray(a * dt)))
    return f[:7, :7], f[:7, 7:]


@final
class AdaptiveFeedforward(AbstractController):
    """[`SmoothedReference`][]'s feed-forward loop whose model of the plant is estimated online.

    `inner` follows the smooth trajectory `y_d` of [`SmoothedReference`][] (`omega`, `zeta`), and
    the current that makes the *estimated* first-mode model follow it is added,

        u = u_inner + (mu y_d'' + a1 y_d' + s a0 y_d - a0 y_g) / b,

    at the middle of each tick. `a0`, `a1`, `b`, `y_g` are the nominal model's
    ([`nominal_model`][]`(params)`); per plane the estimate scales its spring (`s`, 1 on the
    nominal plant) and its inertia (`mu`, 1 on the nominal plant). With `adapt=False` the
    estimate stays at `(1, 1)` and the loop is `SmoothedReference(inner, omega, zeta,
    feedforward=params)` exactly: the same loop with adaptation off.

    **Estimator** (per plane). The plant's first mode with its springs scaled by `s`, its inertia
    by `mu`, and the hand's weight and any load in `d` (m/s^2):

        mu y'' + a1 y' + s a0 y = b w + d,    tau_m w' = u - w,

    `w` the motor's lagged command (`params.motor_time_constant`). Filtered through
    `F = lam^3 / (p + lam)^3` so that no measured signal is differentiated,
    `z = b F[w] - a1 F[y]' = s (a0 F[y]) + mu F[y]'' + d` is linear in `theta = (s, mu, d)`, which
    a Kalman filter estimates from a random walk of intensity `q` per second (springs that
    fatigue or warm, a load picked up) and a residual variance `r` (what the first mode leaves
    out). It reads the plant's own output (`Observation.plant_output`: the measurement before
    any orientation correction, whose offset is not the plant's), and the command fed to it is
    the one held over the interval the measurement describes, `delay` ticks before it. It starts at the nominal plant (`d = -a0 y_g`) with standard
    deviations `prior` (`s`, `mu`) and `prior_d`, and does not update for the filter's
    warm-up, `ceil(8 / (lam dt))` ticks, while the filters still remember the state they were
    started in (the simulator's 2 s hold covers it). `d` is estimated so that a load does not
    read as a stiffness; it is not fed forward: the network's integral takes up loads as it was
    trained to, and two integrators on one load fight. `s` is kept in `[s_min, s_max]`, `mu`
    in `[mu_min, mu_max]`.

    Why this loop and not another: handed the true spring scale, restoring the trained loop by
    feedback or feeding the spring current forward on the raw step each lose RMSE on some of
    the springs, while this loop gains on every scale (`benchmarks/adaptation-bound-2026-12-24.md`).

    **Retargeting** (`retarget=True`; off by default). The loop regulates the deflection that
    the *nominal* statics give the target angle; on other springs that deflection is another
    angle (the hand's weight bends weaker springs further: 0.11 rad on halved springs, 30 deg
    of extension). With `retarget` the target deflection is moved to the one that holds the
    target angle on springs all scaled by the estimate (`_NominalStatics`: exact for a uniform
    scale), the two planes' estimates of `s` pooled by their variances and each referred to
    what the estimator reads of the nominal springs for that step. The estimate it uses is the
    one the commanded motion identifies: taken until `retarget_window` s after the target
    angle last changed, then held, because a push or a load at rest moves the estimate
    (a 2 N push took `s` 1 -> 0.84) and would move the target with it. It acts only on a loop
    whose measurement is not corrected by the marker's orientation (`Observation.raw_measurement`
    is None): that correction already brings the angle to target, and it would undo the shift.
    What it gains and loses, on the design set and the held-out set:
    `benchmarks/retarget-2026-12-24.md` (angle error at steady state 8-22x smaller on the
    held-out 0.5x and 1.5x springs at 1 kHz; larger on the per-spring patterns, which a uniform
    scale does not describe, and on the rig's 0.5x ulnar step, whose springs the rig's loop reads
    as 0.40 when the window closes).

    **Arguments:** `inner` (any controller), `params` (the nominal plant), `omega` (rad/s),
    `zeta` (the trajectory), `adapt` (default `True`), `lam` (rad/s, default 5), `q` ((3,),
    default `(1e-3, 1e-3, 1e-2)`: a 10 % change of `s` or `mu` within about 10 s), `r`
    ((m/s^2)^2, default 1e-3), `prior` (default 0.3: the training set's springs are 0.7-1.3
    times nominal), `prior_d` (m/s^2, default 1), `delay` (ticks, default 0; the rig's loop:
    `RIG_DELAY_TICKS`), `s_min`, `s_max` (default 0.3, 3), `mu_min`, `mu_max` (default 0.5, 3),
    `retarget` (default `False`), `retarget_window` (s, default 1.5: the 1 kHz loop's
    trajectory settles in about 0.6 s and the estimate in about 1 s after a step; the training
    set's push comes 1.5-2.5 s after it; a target that keeps moving, a ramp or a sinusoid, keeps
    the window open).
    """

    trajectory: SmoothedReference
    model: SecondOrderModel
    phi: Float[Array, "7 7"]
    gam: Float[Array, "7 2"]
    q: Float[Array, "3"]
    r: Float[Array, ""]
    cov0: Float[Array, "3 3"]
    low: Float[Array, "2"]
    high: Float[Array, "2"]
    current_limit: Float[Array, ""]
    statics: _NominalStatics | None
    window: Int[Array, ""]
    adapt: bool = eqx.field(static=True)
    delay: int = eqx.field(static=True)
    warmup: int = eqx.field(static=True)
    dt: float = eqx.field(static=True)

    def __init__(
        self,
        inner: AbstractController,
        params: WristParams,
        *,
        omega: float = 10.0,
        zeta: float = 0.9,
        adapt: bool = True,
        lam: float = 5.0,
        q: tuple[float, float, float] = (1e-3, 1e-3, 1e-2),
        r: float = 1e-3,
        prior: float = 0.3,
        prior_d: float = 1.0,
        delay: int = 0,
        s_min: float = 0.3,
        s_max: float = 3.0,
        mu_min: float = 0.5,
        mu_max: float = 3.0,
        retarget: bool = False,
        retarget_window: float = 1.5,
    ):
        if not isinstance(inner, AbstractController):
            raise ValueError(f"inner must be a controller, got {type(inner).__name__}")
        if not isinstance(params, WristParams):
            raise ValueError(f"params must be WristParams, got {type(params).__name__}")
        for name, v in (("lam", lam), ("r", r), ("prior", prior), ("prior_d", prior_d)):
            check_positive(name, v)
        if len(q) != 3:
            raise ValueError(f"q must be (q_s, q_mu, q_d), got {q!r}")
        for name, v in zip(("q_s", "q_mu", "q_d"), q, strict=True):
            check_positive(name, v, allow_zero=True)
        if isinstance(delay, bool) or not isinstance(delay, int) or delay < 0:
            raise ValueError(f"delay must be a whole number of ticks >= 0, got {delay!r}")
        for lo, hi, what in ((s_min, s_max, "s"), (mu_min, mu_max, "mu")):
            if not 0 < lo < 1 < hi:
                raise ValueError(f"need 0 < {what}_min < 1 < {what}_max, got {lo}, {hi}")
        self.trajectory = SmoothedReference(inner, omega=omega, zeta=zeta)
        self.dt, self.delay, self.adapt = inner.dt, delay, bool(adapt)
        # the filter's initial transient (~ (lam t)^2 exp(-lam t) / 2) is 1 % at lam t = 8
        self.warmup = int(np.ceil(8.0 / (lam * inner.dt)))
        self.model = nominal_model(params)
        tau_m = float(as_scalar("motor_time_constant", params.motor_time_constant))
        phi, gam = _filter_matrices(float(lam), tau_m, inner.dt)
        self.phi, self.gam = jnp.asarray(phi), jnp.asarray(gam)
        self.q = jnp.asarray(q, dtype=float) * inner.dt
        self.r = jnp.asarray(float(r))
        self.cov0 = jnp.diag(jnp.asarray([prior**2, prior**2, prior_d**2], dtype=float))
        self.low = jnp.asarray([s_min, mu_min], dtype=float)
        self.high = jnp.asarray([s_max, mu_max], dtype=float)
        self.current_limit = as_scalar("current_limit", params.current_limit)
        self.statics = _NominalStatics(params, self.model) if retarget and self.adapt else None
        self.window = _window_ticks(retarget_window, inner.dt)

    def with_retarget(self, params: WristParams, window: float = 1.5) -> AdaptiveFeedforward:
        """This loop with retargeting on (as built with `retarget=True, retarget_window=window`);
        `params` the nominal plant it was built on. **Raises** `ValueError` with adaptation off:
        there is no estimate to retarget for."""
        if not self.adapt:
            raise ValueError("retargeting needs adaptation on (adapt=True): nothing is estimated")
        if not isinstance(params, WristParams):
            raise ValueError(f"params must be WristParams, got {type(params).__name__}")
        ticks = _window_ticks(window, self.dt)
        return eqx.tree_at(
            lambda c: (c.statics, c.window),
            self,
            (_NominalStatics(params, self.model), ticks),
            is_leaf=lambda x: x is None,
        )

    def init(self) -> AdaptiveFeedforwardState:
        m = self.model
        theta = jnp.stack([jnp.ones(2), jnp.ones(2), -m.a0 * m.gravity_offset], axis=1)
        return AdaptiveFeedforwardState(
            x=jnp.zeros((2, 7)),
            theta=theta,
            cov=jnp.broadcast_to(self.cov0, (2, 3, 3)),
            history=jnp.zeros((self.delay + 1, 2)),
            ticks=jnp.zeros((), dtype=jnp.int32),
            trajectory=self.trajectory.init(),
            target_spring=jnp.ones(()),
            last_angle=jnp.zeros(2),
            since=self.window,
        )

    def estimate(
        self, state: AdaptiveFeedforwardState, y: Float[Array, "2"]
    ) -> tuple[Float[Array, "2 7"], Float[Array, "2 3"], Float[Array, "2 3 3"]]:
        """One tick of the estimator on the measurement `y` (m): the next filter states, the
        estimate `theta` (2 planes, `(s, mu, d)`) and its covariance."""
        m = self.model
        # the first tick starts the filters at rest at the measurement, held by the model
        w0 = m.a0 * (y - m.gravity_offset) / m.b
        zero = jnp.zeros_like(y)
        start = jnp.stack([w0, w0, zero, zero, y, zero, zero], axis=1)
        started = state.ticks > 0
        x = jnp.where(started, state.x, start)
        u_seen = jnp.where(started, state.history[0], w0)
        x = x @ self.phi.T + jnp.stack([u_seen, y], axis=1) @ self.gam.T
        z = m.b * x[:, 1] - m.a1 * x[:, 5]
        reg = jnp.stack([m.a0 * x[:, 4], x[:, 6], jnp.ones_like(y)], axis=1)  # (2, 3)
        cov = state.cov + jnp.diag(self.q)[None]
        pr = jnp.einsum("pij,pj->pi", cov, reg)
        gain = pr / (jnp.sum(reg * pr, axis=1) + self.r)[:, None]
        theta = state.theta + gain * (z - jnp.sum(reg * state.theta, axis=1))[:, None]
        cov = cov - gain[:, :, None] * pr[:, None, :]
        theta = theta.at[:, :2].set(jnp.clip(theta[:, :2], self.low[None], self.high[None]))
        warm = state.ticks >= self.warmup
        return x, jnp.where(warm, theta, state.theta), jnp.where(warm, cov, state.cov)

    def step(
        self, state: AdaptiveFeedforwardState, obs: Observation
    ) -> tuple[Float[Array, "2"], AdaptiveFeedforwardState]:
        traj = state.trajectory
        spring, since = state.target_spring, state.since
        if self.adapt:
            # the plant's own output: an orientation correction's offset is not the plant's
            x, theta, cov = self.estimate(state, obs.plant_output)
        else:
            x, theta, cov = state.x, state.theta, state.cov
        if self.statics is not None and obs.raw_measurement is None:
            # the deflection that holds the target angle on the estimated springs (both planes
            # see the same springs: their estimates pooled by their variances)
            w = 1.0 / cov[:, 0, 0]
            spring = jnp.sum(w * theta[:, 0] / self.statics.reading(obs.reference_angle))
            spring = spring / jnp.sum(w)
            # taken while the commanded motion identifies it (up to `window` ticks after the
            # target last changed), then held: a push or a load at rest is feedback's
            moved = jnp.any(obs.reference_angle != state.last_angle)
            since = jnp.where(moved, 0, jnp.minimum(state.since + 1, self.window))
            spring = jnp.where(since < self.window, spring, state.target_spring)
            shift = self.statics.offset(obs.reference_angle, spring)
            obs = eqx.tree_at(lambda o: o.reference, obs, obs.reference + shift)
        # the trajectory half a tick on, inverted through the estimated model
        xd = self.trajectory.trajectory_state(traj, obs.measurement)
        midtick = self.trajectory.midtick(xd, obs.reference)
        u_ff = self.model.inverse(*midtick, spring=theta[:, 0], inertia=theta[:, 1])
        u_inner, traj = self.trajectory.step(traj, obs)
        u = jnp.clip(u_inner + u_ff, -self.current_limit, self.current_limit)
        history = jnp.concatenate([state.history[1:], u[None]], axis=0)
        return u, AdaptiveFeedforwardState(
            x=x,
            theta=theta,
            cov=cov,
            history=history,
            ticks=jnp.minimum(state.ticks + 1, self.warmup),
            trajectory=traj,
            target_spring=spring,
            last_angle=obs.reference_angle,
            since=since,
        )
