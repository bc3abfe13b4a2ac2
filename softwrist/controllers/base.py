"""The controller interface and the pieces the concrete controllers share.

A controller is a *discrete-time* law run once per control tick of period `dt` (s). It acts on
both bending planes at once but plane by plane: every field of its observation and state has a
leading axis of size 2 (plane 0 = radial + / ulnar -, plane 1 = extension + / flexion -) and the
two planes never mix, except where a law is written for the pair (the model-based feed-forward
from [`softwrist.currents_for`][], which is the paper's inverse statics). The output is a signed
current per plane (A): positive pulls the pair 1+2 (plane 0) or 1+4 (plane 1), negative the
antagonistic pair; [`softwrist.plane_to_motor`][] turns it into the four motor currents.

**Controlled variable.** As in the paper (its eq. (1), `e = y_d - y_o`), the controllers regulate
the tip deflection of disc 5 (m) in each plane; the reference deflection of a target bending
angle is the tip deflection of the nominal plant's static equilibrium at that angle (see
[`softwrist.reference_deflection`][]).

**Shared signal processing** (used by PID, the neuro-controller, SMC and the model-based law, so
that a neural network fitted to PID data sees exactly the features the PID used):

- integral with clamping anti-windup, `I_k = clip(I_{k-1} + e_k dt, -I_max, I_max)`;
- first-order filtered backward difference,
  `D_k = a D_{k-1} + (1 - a) (e_k - e_{k-1}) / dt`, `a = exp(-dt / tau_d)`: the exact
  discretisation (zero-order hold of the difference quotient) of `D = s / (tau_d s + 1) e`,
  the derivative filter of Åström & Hägglund, *Advanced PID Control* (ISA 2006), section 3.3.
"""

from __future__ import annotations

import abc
import math
from typing import Any

import equinox as eqx
import jax.numpy as jnp
import jax.scipy.linalg
from jaxtyping import Array, ArrayLike, Float

from .._params import WristParams
from .._tendon import plane_moment_per_amp


class Observation(eqx.Module):
    """What a controller sees at one tick (every field shape (2,), one entry per plane).

    - `reference`: desired tip deflection `y_d` (m) — raw, or the reference-model prefilter's
      output when the scenario enables it.
    - `reference_rate`, `reference_accel`: its first and second time derivatives (m/s, m/s^2):
      exact from the prefilter when enabled, otherwise backward differences of the sampled
      reference (zero on a held step except at the jump tick).
    - `reference_angle`: the target bending angle (rad) behind `reference` (for feed-forward
      from inverse statics).
    - `measurement`: measured tip deflection `y_o` (m), possibly delayed and noisy; with the
      simulator's orientation correction on (`Scenario.orientation_tau`), corrected by it.
    - `raw_measurement`: the measured tip deflection before that correction (m), for a
      controller that identifies the plant from it (`AdaptiveFeedforward`); `None` (the
      default, and what the simulator passes with the correction off): not corrected, the
      same as `measurement`.
    - `orientation`: the bending angles of disc 5 seen by the camera (rad; the marker's
      orientation, through the same delay as `measurement`, with its own noise), for a
      controller that regulates a point on the hand instead of disc 5 ([`LQG`][softwrist.controllers.LQG]
      with `output="point"`); `None` where the loop has no orientation channel.
    """

    reference: Float[Array, "2"]
    reference_rate: Float[Array, "2"]
    reference_accel: Float[Array, "2"]
    reference_angle: Float[Array, "2"]
    measurement: Float[Array, "2"]
    raw_measurement: Float[Array, "2"] | None = None
    orientation: Float[Array, "2"] | None = None

    @property
    def plant_output(self) -> Float[Array, "2"]:
        """The deflection the plant gave: `raw_measurement`, else `measurement` (m)."""
        return self.measurement if self.raw_measurement is None else self.raw_measurement

    @property
    def error(self) -> Float[Array, "2"]:
        """Deflection error `e = y_d - y_o` (m), the paper's eq. (1)."""
        return self.reference - self.measurement


class AbstractController(eqx.Module):
    """A discrete-time controller: `init() -> state`, `step(state, obs) -> (u, state)`.

    Concrete controllers are final `eqx.Module`s whose gains are array leaves (so a new gain
    does not recompile) and whose `dt` (the control period, s) is static configuration. `u` is
    the signed current per plane (A), shape (2,), already limited to `[-current_limit,
    current_limit]`.
    """

    dt: eqx.AbstractVar[float]

    @abc.abstractmethod
    def init(self) -> eqx.Module:
        """The controller state at rest (zero error history)."""

    @abc.abstractmethod
    def step(self, state: eqx.Module, obs: Observation) -> tuple[Float[Array, "2"], eqx.Module]:
        """One tick: the signed plane currents (A, shape (2,)) and the next state."""


class ErrorFilterState(eqx.Module):
    """Integral `(2,)` (m s), filtered derivative `(2,)` (m/s) and previous value `(2,)` (m) of
    a signal, plus a flag `(2,)` that is 0 until the first sample (no derivative kick from the
    zero initial 'previous' value)."""

    integral: Float[Array, "2"]
    derivative: Float[Array, "2"]
    previous: Float[Array, "2"]
    started: Float[Array, "2"]


def error_filter_init() -> ErrorFilterState:
    z = jnp.zeros(2)
    return ErrorFilterState(integral=z, derivative=z, previous=z, started=z)


def error_filter_update(
    state: ErrorFilterState, x: Float[Array, "2"], dt: float, tau_d: ArrayLike, i_max: ArrayLike
) -> ErrorFilterState:
    """Advance the clamped integral and the filtered derivative (module docstring) by one tick."""
    a = jnp.exp(-dt / jnp.asarray(tau_d))
    diff = jnp.where(state.started > 0, (x - state.previous) / dt, 0.0)
    d = a * state.derivative + (1.0 - a) * diff
    i = jnp.clip(state.integral + x * dt, -jnp.asarray(i_max), i_max)
    return ErrorFilterState(integral=i, derivative=d, previous=x, started=jnp.ones(2))


def reference_model_zoh(
    omega: float, zeta: float, dt: float
) -> tuple[Float[Array, "2 2"], Float[Array, "2"]]:
    """The exact zero-order-hold step of the second-order reference model
    `y'' = omega^2 (r - y) - 2 zeta omega y'` over `dt` (s), the target `r` held: `x+ = phi x +
    gam r` with `x = (y, y')`. **Returns** `(phi, gam)`. (The simulator's own prefilter, whose
    `omega` and `zeta` are traced scenario fields, steps with the plant's batched `_expm`.)"""
    w, z = float(omega), float(zeta)
    a = jnp.array([[0.0, 1.0, 0.0], [-(w**2), -2 * z * w, w**2], [0.0, 0.0, 0.0]])
    f = jax.scipy.linalg.expm(a * dt)
    return f[:2, :2], f[:2, 2]


def check_positive(name: str, value, *, allow_zero: bool = False, allow_inf: bool = False) -> None:
    """Trace-time check of a plain Python / concrete value; `ValueError` naming it."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        # traced or array-valued: checked elsewhere (or not at all, under jit)
        if hasattr(value, "shape") and getattr(value, "shape", None) not in ((), None):
            raise ValueError(f"{name} must be a scalar, got shape {value.shape}") from None
        return
    if (
        math.isnan(v)
        or (math.isinf(v) and not (allow_inf and v > 0))
        or (v < 0 if allow_zero else v <= 0)
    ):
        bound = ">= 0" if allow_zero else "> 0"
        what = "" if allow_inf else "finite and "
        raise ValueError(f"{name} must be {what}{bound}, got {value!r}")


def check_dt(dt) -> float:
    if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not math.isfinite(dt) or dt <= 0:
        raise ValueError(f"dt must be a positive finite float (s), got {dt!r}")
    return float(dt)


class FilteredState(eqx.Module):
    """State of an [`AbstractFilteredController`][]: the filter of the error `e = y_d - y_o`
    (`error`), the filter of the measurement `y_o` (`output`, for laws that use its rate) and
    whatever the law itself carries (`law`, a PyTree; `None` for a static law)."""

    error: ErrorFilterState
    output: ErrorFilterState
    law: Any


class AbstractFilteredController(AbstractController):
    """The shared skeleton of the filtered-feedback laws (PID, the neuro-controllers, SMC, MRAC,
    model-based): every tick it advances the error filter (clamped integral `I_max`, filtered
    derivative `tau_d`) and the measurement's rate filter (same `tau_d`, no clamp), calls the
    law, and limits the command to `+-current_limit`. A final subclass defines its fields (with
    the four below), `__init__`, `law_init()` and `law(error, output, obs, law_state)`.

    Checked at construction: `dt` a positive finite float, `tau_d` and `current_limit` finite
    and > 0, `i_max` > 0 (may be `inf`: no clamp).
    """

    tau_d: eqx.AbstractVar[Float[Array, ""]]
    i_max: eqx.AbstractVar[Float[Array, ""]]
    current_limit: eqx.AbstractVar[Float[Array, ""]]
    dt: eqx.AbstractVar[float]

    def __check_init__(self):
        check_dt(self.dt)
        check_positive("tau_d", self.tau_d)
        check_positive("current_limit", self.current_limit)
        check_positive("i_max", self.i_max, allow_inf=True)

    def law_init(self) -> Any:
        """The law's own state at rest (default: none)."""
        return None

    @abc.abstractmethod
    def law(
        self, error: ErrorFilterState, output: ErrorFilterState, obs: Observation, law_state: Any
    ) -> tuple[Float[Array, "2"], Any]:
        """The command (A, (2,), before the limit) and the law's next state, from the updated
        filters of the error (`error.previous` is `e_k`) and of the measurement."""

    def init(self) -> FilteredState:
        return FilteredState(
            error=error_filter_init(), output=error_filter_init(), law=self.law_init()
        )

    def step(
        self, state: FilteredState, obs: Observation
    ) -> tuple[Float[Array, "2"], FilteredState]:
        ef = error_filter_update(state.error, obs.error, self.dt, self.tau_d, self.i_max)
        yf = error_filter_update(state.output, obs.measurement, self.dt, self.tau_d, jnp.inf)
        u, law_state = self.law(ef, yf, obs, state.law)
        u = jnp.clip(u, -self.current_limit, self.current_limit)
        return u, FilteredState(error=ef, output=yf, law=law_state)


def resolve_params(params: WristParams | None) -> WristParams:
    """`params`, or the nominal `WristParams()` (every controller's default design point)."""
    if params is None:
        return WristParams()
    if not isinstance(params, WristParams):
        raise ValueError(f"params must be a WristParams, got {type(params).__name__}")
    return params


def design_point(params: WristParams | None, dt, **positive: float) -> tuple[WristParams, float]:
    """The shared first lines of every controller's `__init__`: the design parameters (default
    nominal), the checked control period `dt` (s) and a positivity check of each named design
    constant. **Returns** `(params, dt)`."""
    for name, v in positive.items():
        check_positive(name, v)
    return resolve_params(params), check_dt(dt)


def as_scalar(
    name: str, value: ArrayLike, *, positive: bool = False, nonneg: bool = False
) -> Float[Array, ""]:
    """`value` as a float array after a trace-time check (finite; `> 0` / `>= 0` if asked)."""
    if positive or nonneg:
        check_positive(name, value, allow_zero=nonneg)
    else:
        try:
            v = float(value)  # type: ignore[arg-type]
        except TypeError:
            v = 0.0  # traced: checked elsewhere
        if not math.isfinite(v):
            raise ValueError(f"{name} must be finite, got {value!r}")
    return jnp.asarray(value, dtype=float)


class SecondOrderModel(eqx.Module):
    """Nominal model of each plane, deflection per signed plane current, from the plant:

        y'' + a1 y' + a0 (y - y_g) = b u,

    the first bending mode (`a0 = omega_1^2`, `a1 = alpha + beta omega_1^2`, the plant's modal
    damping) with the plant's *static* gain `g` (m/A), `b = g a0`. `g` is the secant gain of
    the static map at the operating angle (tip deflection of the static state under
    `currents_for(params, angle)` divided by the plane current). `y_g` (`gravity_offset`, (2,)
    m, one per plane) places the weight of the hand in the model: the static map is `y = y_g +
    g u`, made exact at the straight wrist held against gravity (`y_g = y_s - g u_s`, with `u_s`
    the plane commands of the plant's exact inverse statics `currents_for(params, 0)` and `y_s`
    the tip deflection they hold, which is not zero under gravity: the springs shear under the
    hand's weight). Zero without gravity. Holding `y_d` then takes `u = (y_d - y_g) / g`; the
    gravity moment changes little over the bends of the paper's motions and feedback removes
    the rest. The higher modes (>= 16 Hz) and the 10 ms motor lag are left out; the designs
    below keep their bandwidths well under both.
    """

    a0: Float[Array, ""]
    a1: Float[Array, ""]
    b: Float[Array, ""]
    gain: Float[Array, ""]
    gravity_offset: Float[Array, "2"]

    def inverse(self, y, rate, accel, spring=1.0, inertia=1.0) -> Float[Array, "2"]:
        """The plane currents (A) that drive the model along `(y, y', y'')` (m, m/s, m/s^2),
        with its spring scaled by `spring` and its inertia by `inertia`:
        `(inertia y'' + a1 y' + a0 (spring y - y_g)) / b`."""
        return (
            inertia * accel + self.a1 * rate + self.a0 * (spring * y - self.gravity_offset)
        ) / self.b


def nominal_model(params: WristParams, angle: float = math.radians(30.0)) -> SecondOrderModel:
    """[`SecondOrderModel`][] of the plant with `params` around a bend of `angle` (rad) in plane
    0 (the planes are identical for the axisymmetric springs).

    One compiled program (`_nominal_model_jit`, the angle an argument of it): op by op it was
    ~130 small compilations, 5.9 s the first time in a process, which every command that builds
    an SMC, MRAC or model-based controller paid; as one program 1.9 s, and 1 ms for other
    parameters after that (measured 2026-12-23)."""
    return _nominal_model_jit(params, jnp.asarray(angle, dtype=float))


def _nominal_model(params: WristParams, angle) -> SecondOrderModel:
    from .._plant import build_plant, currents_for  # plant sits one floor below

    plant = build_plant(params)
    angles = jnp.stack([jnp.asarray(angle, dtype=float), jnp.zeros(())])
    state = plant.static_state(currents_for(params, angles))
    defl = plant.observe(state).tip_deflection[0]
    compliance_free = plant.static_state(jnp.zeros(4))  # gravity alone
    defl0 = plant.observe(compliance_free).tip_deflection[0]
    # plane current of that pose: the moment over the moment per ampere
    c = currents_for(params, angles)
    u = 0.5 * (c[0] + c[1] - c[2] - c[3])
    gain = (defl - defl0) / u
    omega1 = plant.bend.omega[0]
    a1 = plant.bend.damping[0]
    a0 = omega1**2
    held = currents_for(params, jnp.zeros(2))
    y_s = plant.observe(plant.static_state(held)).tip_deflection
    y_g = y_s - gain * plane_commands_from_motor(held)
    return SecondOrderModel(a0=a0, a1=a1, b=gain * a0, gain=gain, gravity_offset=y_g)


_nominal_model_jit = eqx.filter_jit(_nominal_model)


def pid_pole_placement(
    model: SecondOrderModel, omega: ArrayLike, zeta: ArrayLike, pole: ArrayLike
) -> tuple[Float[Array, ""], Float[Array, ""], Float[Array, ""]]:
    """PID gains `(kp, ki, kd)` (A/m, A/(m s), A s/m) that place the closed-loop poles of the
    [`SecondOrderModel`][] under `u = kp e + ki int(e) + kd de/dt` at
    `(s + pole)(s^2 + 2 zeta omega s + omega^2)`: matching
    `s^3 + (a1 + b kd) s^2 + (a0 + b kp) s + b ki` term by term (Åström & Murray, *Feedback
    Systems*, 2nd ed., section 11.3, PID pole placement for a second-order process)."""
    omega, zeta, pole = (jnp.asarray(v, dtype=float) for v in (omega, zeta, pole))
    kd = (pole + 2 * zeta * omega - model.a1) / model.b
    kp = (omega**2 + 2 * zeta * omega * pole - model.a0) / model.b
    ki = pole * omega**2 / model.b
    return kp, ki, kd


def plane_commands_from_motor(currents: Float[ArrayLike, "4"]) -> Float[Array, "2"]:
    """Signed plane commands (A) whose [`softwrist.plane_to_motor`][] image is `currents`
    (motors 1, 2, 4, 5), for currents of that form: `u_0 = (i1 + i2 - i4 - i5)/2`,
    `u_1 = (i1 + i4 - i2 - i5)/2`."""
    c = jnp.asarray(currents)
    return 0.5 * jnp.stack([c[0] + c[1] - c[2] - c[3], c[0] + c[2] - c[1] - c[3]])


__all__ = [
    "AbstractController",
    "AbstractFilteredController",
    "ErrorFilterState",
    "FilteredState",
    "Observation",
    "SecondOrderModel",
    "design_point",
    "nominal_model",
    "pid_pole_placement",
    "plane_commands_from_motor",
    "plane_moment_per_amp",
]
