"""Stiffness (and damping, hand mass) from trajectory logs: least squares through the simulator.

**Model.** The log's currents drive the plant ([`softwrist.WristPlant`][], exact modal
discretisation at the log's tick, `rollout(method="parallel")`) from rest; the predicted marker
signal is the tip deflection of disc 5 at every sample (`observe`, the plant's exact kinematics).
The unknowns are factors on the nominal [`softwrist.WristParams`][], estimated as their logarithms
(positive by construction, and relative errors are what matter):

- `stiffness_scale` (global fit): one factor on all five springs; or `spring_1` ... `spring_5`
  (`per_spring=True`): one factor per spring;
- `damping_scale`: one factor on both Rayleigh coefficients (`damping_alpha`, `damping_beta`),
  i.e. on every mode's damping;
- `hand_mass_scale` (optional): a factor on `hand_mass`.

**Fit.** `optimistix.LevenbergMarquardt` on the residual `(predicted - measured) / 1 mm` over
every finite sample of every log (both planes), gradients (Jacobian columns) by forward mode
through the plant's eigen-decomposition and matrix exponentials, materialised (`p` columns)
at each step.

**Uncertainty.** Gauss-Newton covariance `C = s^2 (J^T J)^{-1}` at the estimate, `J` the Jacobian
in log-parameters, `s^2 = RSS / (N - p)` the residual variance (the noise level is estimated, not
assumed); 95 % intervals `exp(theta +- 1.96 sqrt(C_ii))`. [`profile_interval`][] checks one
parameter's interval against its profile likelihood (re-fitting the others on a grid and
cutting `RSS(theta_i) - RSS_min = 3.84 s^2`, the chi-square(1) 95 % point).

**Identifiability.** The singular values of the sensitivity matrix `J / s` (per unit log-
parameter, in noise standard deviations) and their right singular vectors: a parameter is
`identifiable` when its 95 % interval is within `tolerance` (default 5 %) of the estimate in log
terms; for each weak direction the report names the parameters that trade against each other
and the excitation that would separate them (see [`identifiability`][]).
"""

from __future__ import annotations

import dataclasses
import math
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from .._params import WristParams
from .._plant import WristPlant, build_plant
from .._simulate import COMPILER_OPTIONS
from ._logs import LogData

Z95 = 1.959963984540054  # two-sided 95 % point of the standard normal
CHI2_95 = 3.841458820694124  # 95 % point of chi-square with 1 degree of freedom
_RESIDUAL_UNIT = 1e-3  # m: residuals in mm keep the normal equations well scaled
#: Levenberg-Marquardt's default tolerance (relative and absolute) on the log-parameters: a
#: factor to 1e-6, far inside the intervals a log gives (the 5 s benchmark log's 95 %: +-6.3e-4
#: on the stiffness factor, +-2 % on the damping) and far above what the loss's rounding
#: resolves. At 1e-8 the fit of that log stopped on rounding noise: the damping's log-factor
#: wandered by 2e-8 from step to step at a loss constant to 1e-12, and the fit took 8 to 34
#: steps depending on the last bits of the log (34 steps, 0.44 s, against 10 steps, 0.10 s, at
#: 1e-6, the estimate unchanged to 1e-8; measured 2026-12-24)
FIT_RTOL = 1e-6


def parameter_names(per_spring: bool, hand_mass: bool) -> tuple[str, ...]:
    springs = tuple(f"spring_{i}" for i in range(1, 6)) if per_spring else ("stiffness_scale",)
    return springs + ("damping_scale",) + (("hand_mass_scale",) if hand_mass else ())


def apply_factors(base: WristParams, names: tuple[str, ...], factors) -> WristParams:
    """`base` with the named factors applied (see the module docstring)."""
    f = dict(zip(names, factors))
    if "stiffness_scale" in f:
        k = base.spring_stiffness * f["stiffness_scale"]
    else:
        k = base.spring_stiffness * jnp.stack([f[f"spring_{i}"] for i in range(1, 6)])
    d = f["damping_scale"]
    return base.replace(
        spring_stiffness=k,
        damping_alpha=base.damping_alpha * d,
        damping_beta=base.damping_beta * d,
        hand_mass=base.hand_mass * f.get("hand_mass_scale", 1.0),
    )


def predict(
    params: WristParams, currents, dt: float, offset: int, actuation: str = "current", start=None
):
    """Predicted tip deflection (T, 2) m of a log's samples from its currents (T, 4) A, or with
    `actuation="tension"` from tendon tensions (T, 4) N held per tick without lag; the plant
    starts straight at rest, or with `start` (4,) N at rest in the static equilibrium of those
    tendon tensions (`LogData.start`: the log's first recorded tensions), which are also the
    motor lag's initial tension."""
    plant = WristPlant(params, dt=dt)
    s0 = plant.init() if start is None else plant.static_state_tension(start)
    if actuation == "tension":  # position-driven steppers (a HIL log): a scan of step_tension
        step = lambda s, t: (lambda s1: (s1, s1))(plant.step_tension(s, t))
        states = jax.lax.scan(step, s0, currents)[1]
    else:
        states = plant.rollout(s0, currents, method="parallel")  # after ticks 1..T
    if offset == 0:
        states = jax.tree.map(lambda a, b: jnp.concatenate([a[None], b[:-1]]), s0, states)
    return jax.vmap(lambda s: plant.observe(s).tip_deflection)(states)


def _residual(theta, data, base, names, timing):
    params = apply_factors(base, names, jnp.exp(theta))
    out = []
    for (currents, measured, mask, start), (dt, offset, actuation) in zip(data, timing):
        r = (predict(params, currents, dt, offset, actuation, start) - measured) / _RESIDUAL_UNIT
        out.append(jnp.where(mask[:, None], r, 0.0).reshape(-1))
    return jnp.concatenate(out)


def _full_theta(free, fixed_index, fixed_value):
    if fixed_index is None:
        return free
    return jnp.concatenate([free[:fixed_index], fixed_value[None], free[fixed_index:]])


def _value_and_jacobian(fn, theta):
    """`fn(theta)` and its Jacobian (N, p), by `p` forward-mode products vectorised together."""
    eye = jnp.eye(theta.shape[0], dtype=theta.dtype)
    jvp = lambda v: jax.jvp(fn, (theta,), (v,))
    return jax.vmap(jvp, out_axes=(None, 1))(eye)


def _forward_jacobian(fn):
    """`fn(theta)` whose linearisation is its materialised forward-mode Jacobian.

    Levenberg-Marquardt asks for `J v` and `J^T r`. Through `jax.linearize` of the plant (its
    eigen-decomposition, matrix exponentials and scans) the second is a transposed program of
    its own: compiling both took 20 s of a 1 s log's fit, 8 s of it the transpose. With
    `p <= 7` parameters, `J` itself (`p` tangents at once) is as cheap to run, and its products
    either way are plain matrix products: 12 s to compile, the same estimate (measured
    2026-12-23). What `fn` closes over takes no tangent (JAX refuses to differentiate a custom
    derivative with respect to a closed-over value, so that cannot go wrong silently)."""

    @jax.custom_jvp
    def f(theta):
        return fn(theta)

    @f.defjvp
    def _(primals, tangents):
        r, jac = _value_and_jacobian(fn, primals[0])
        return r, jac @ tangents[0]

    return lambda theta, _args: f(theta)


@eqx.filter_jit(compiler_options=COMPILER_OPTIONS)
def _solve(
    theta0, data, base, names, timing, fixed_index, fixed_value, rtol, max_steps,
    jacobian="forward",
):  # fmt: skip
    """The fit; `jacobian="linearize"` hands optimistix the plain residual instead (its
    default `jax.linearize` path: the baseline of `softwrist bench`'s `identify_5s`)."""

    def fn(free):  # the logs are closed over: constants of the fit
        return _residual(_full_theta(free, fixed_index, fixed_value), data, base, names, timing)

    solver = optx.LevenbergMarquardt(rtol=rtol, atol=rtol)
    if jacobian == "forward":
        residual = _forward_jacobian(fn)
    elif jacobian == "linearize":
        residual = lambda theta, _args: fn(theta)
    else:
        raise ValueError(f"jacobian must be 'forward' or 'linearize', got {jacobian!r}")
    sol = optx.least_squares(residual, solver, theta0, max_steps=max_steps, throw=False)
    theta = _full_theta(sol.value, fixed_index, fixed_value)
    r, jac = _value_and_jacobian(lambda t: _residual(t, data, base, names, timing), theta)
    return theta, r, jac, sol.stats["num_steps"], sol.result == optx.RESULTS.successful


@dataclasses.dataclass(frozen=True)
class Identification:
    """The result of [`identify`][]: parameter names, log-estimates `theta` (p,), their
    Gauss-Newton covariance (p, p), the scaled sensitivity matrix's singular values and right
    singular vectors (rows), residual statistics and the identified `params`."""

    names: tuple[str, ...]
    theta: np.ndarray
    covariance: np.ndarray
    singular_values: np.ndarray
    directions: np.ndarray
    residual_rms_m: float
    noise_std_m: float
    samples: int
    iterations: int
    converged: bool
    seconds: float
    params: WristParams
    base: WristParams
    tolerance: float

    @property
    def factors(self) -> dict[str, float]:
        return {n: float(math.exp(t)) for n, t in zip(self.names, self.theta)}

    @property
    def std(self) -> np.ndarray:
        return np.sqrt(np.maximum(np.diag(self.covariance), 0.0))

    @property
    def ci95(self) -> dict[str, tuple[float, float]]:
        """95 % intervals of the factors (Gauss-Newton, in log-parameters)."""
        with np.errstate(over="ignore"):  # an unidentifiable parameter's bound is 0 or inf
            return {n: (float(np.exp(t - Z95 * s)), float(np.exp(t + Z95 * s)))
                    for n, t, s in zip(self.names, self.theta, self.std)}  # fmt: skip

    @property
    def identifiable(self) -> dict[str, bool]:
        return {
            n: bool(np.isfinite(s) and Z95 * s <= self.tolerance)
            for n, s in zip(self.names, self.std)
        }


def _arrays(logs: list[LogData]):
    data = tuple(
        (jnp.asarray(d.currents), jnp.asarray(d.measured), jnp.asarray(d.mask),
         None if d.start is None else jnp.asarray(d.start))
        for d in logs
    )  # fmt: skip
    timing = tuple((float(d.dt), int(d.offset), d.actuation) for d in logs)
    return data, timing


def identify(
    logs: list[LogData],
    *,
    per_spring: bool = False,
    hand_mass: bool = False,
    base: WristParams | None = None,
    tolerance: float = 0.05,
    rtol: float = FIT_RTOL,
    max_steps: int = 100,
) -> Identification:
    """Fit the parameters of the module docstring to `logs` (see [`read_logs`][]).

    **Arguments:** `per_spring` (five spring factors instead of one scale), `hand_mass` (also fit
    the hand mass), `base` (the nominal parameters the factors apply to; default
    `WristParams()`), `tolerance` (relative 95 % half-width below which a parameter counts as
    identifiable), `rtol` (Levenberg-Marquardt tolerance on the log-parameters; `FIT_RTOL`),
    `max_steps`.
    **Returns** an [`Identification`][]; `seconds` is the wall time of the fit and its
    covariance (warm when the same log shapes were fitted before in this process)."""  # fmt: skip
    if not 0 < tolerance < 1:
        raise ValueError(f"--tolerance: must lie in (0, 1), got {tolerance!r}")
    base = WristParams() if base is None else base
    names = parameter_names(per_spring, hand_mass)
    data, timing = _arrays(logs)
    t0 = time.perf_counter()
    theta, r, jac, steps, ok = _solve(jnp.zeros(len(names)), data, base, names, timing, None, jnp.zeros(()),
                                      rtol, max_steps)  # fmt: skip
    theta, r, jac = np.asarray(theta), np.asarray(r), np.asarray(jac)
    seconds = time.perf_counter() - t0
    n = int(sum(int(np.sum(d.mask)) * 2 for d in logs))
    p = len(names)
    rss = float(r @ r)
    s2 = rss / max(n - p, 1)
    s = math.sqrt(s2)
    _u, sv, vt = np.linalg.svd(jac / s, full_matrices=False)  # J / s: sensitivity in noise units
    with np.errstate(divide="ignore"):
        inv = np.where(sv > sv[0] * 1e-12, 1.0 / sv**2, np.inf)
    cov = (vt.T * inv) @ vt if np.all(np.isfinite(inv)) else np.full((p, p), np.inf)
    return Identification(
        names=names, theta=theta, covariance=cov, singular_values=sv, directions=vt,
        residual_rms_m=math.sqrt(rss / n) * _RESIDUAL_UNIT, noise_std_m=s * _RESIDUAL_UNIT, samples=n,
        iterations=int(steps), converged=bool(ok), seconds=seconds,
        params=apply_factors(base, names, [float(math.exp(t)) for t in theta]), base=base, tolerance=tolerance,
    )  # fmt: skip


def profile_interval(
    logs: list[LogData],
    ident: Identification,
    index: int = 0,
    *,
    points: int = 9,
    span: float = 3.0,
) -> dict:
    """Profile-likelihood 95 % interval of parameter `index`: on `points` values of its log over
    `theta_i +- span sd_i` re-fit the other parameters, and cut `RSS - RSS_min = 3.84 s^2` by
    linear interpolation. **Returns** `{"parameter", "grid", "delta_chi2", "ci95" (factor),
    "gauss_newton_ci95", "agreement"}`: `agreement` is the largest difference between the two
    intervals' log-endpoints relative to the Gauss-Newton half-width (0 = identical)."""  # fmt: skip
    data, timing = _arrays(logs)
    sd = float(ident.std[index])
    if not np.isfinite(sd):
        raise ValueError(f"{ident.names[index]}: not identifiable; no profile")
    grid = ident.theta[index] + np.linspace(-span, span, points) * sd
    free0 = jnp.asarray(np.delete(ident.theta, index))
    s2 = (ident.noise_std_m / _RESIDUAL_UNIT) ** 2
    rss = []
    for v in grid:
        _, r, _, _, _ = _solve(
            free0, data, ident.base, ident.names, timing, index, jnp.asarray(v), FIT_RTOL, 100
        )
        r = np.asarray(r)
        rss.append(float(r @ r))
    rss = np.asarray(rss)
    delta = (rss - rss.min()) / s2
    # the minimum of the profile is at the estimate; interpolate the crossings on each side
    mid = int(np.argmin(delta))
    lo = (
        np.interp(CHI2_95, delta[: mid + 1][::-1], grid[: mid + 1][::-1])
        if delta[0] >= CHI2_95
        else -np.inf
    )
    hi = np.interp(CHI2_95, delta[mid:], grid[mid:]) if delta[-1] >= CHI2_95 else np.inf
    gn = ident.ci95[ident.names[index]]
    half = Z95 * sd
    agreement = max(abs(lo - math.log(gn[0])), abs(hi - math.log(gn[1]))) / half
    return {
        "parameter": ident.names[index],
        "grid": [float(math.exp(g)) for g in grid],
        "delta_chi2": delta.tolist(),
        "ci95": [float(np.exp(lo)), float(np.exp(hi))],
        "gauss_newton_ci95": list(gn),
        "agreement": float(agreement),
    }


def _excited_planes(logs: list[LogData]) -> list[bool]:
    from .._tendon import _PLANE_NEGATIVE, _PLANE_POSITIVE

    cur = np.concatenate([d.currents for d in logs])
    return [bool(np.ptp(cur @ (_PLANE_POSITIVE[p] - _PLANE_NEGATIVE[p])) > 1e-6) for p in (0, 1)]


def identifiability(logs: list[LogData], ident: Identification) -> dict:
    """The identifiability report: singular values, the parameter combinations the data cannot
    resolve, per-parameter flags, and what excitation would separate them."""
    p = len(ident.names)
    sv = ident.singular_values
    flags = ident.identifiable
    weak, resolved = [], []
    for j in range(p):
        # direction j of the log-parameters is known to +-1.96 / sv_j (95 %)
        v = ident.directions[j]
        entry = {"singular_value": float(sv[j]), "half_width_95": float(Z95 / sv[j]) if sv[j] > 0 else math.inf,
                 "combination": {n: round(float(c), 3) for n, c in zip(ident.names, v) if abs(c) >= 0.2}}  # fmt: skip
        (weak if sv[j] == 0 or Z95 / sv[j] > ident.tolerance else resolved).append(entry)
    warnings, advice = [], []
    bad = [n for n, ok in flags.items() if not ok]
    if bad:
        warnings.append(f"not identifiable to +-{ident.tolerance:.0%} (95 %): {', '.join(bad)}")
    springs = [n for n in bad if n.startswith("spring_")]
    planes = _excited_planes(logs)
    if springs:
        f = [round(float(x), 2) for x in build_plant(ident.params).natural_frequencies()[0][:3]]
        advice.append(
            "one tip marker sees the springs in series: statically only two weighted sums of their "
            "compliances (tip angle and deflection); separating the springs needs the shapes of the "
            f"higher bending modes ({f[1]} and {f[2]} Hz besides the first at {f[0]} Hz): excite "
            "both planes with chirps through those frequencies (softwrist excite), or track a "
            "second marker on disc 2 or 3"
        )
    if "damping_scale" in bad:
        advice.append(
            "damping: let the wrist ring freely after steps (free decay of the first mode)"
        )
    if "hand_mass_scale" in bad:
        advice.append(
            "hand mass: excite above the first bending mode, where inertia and stiffness separate"
        )
    if bad and not all(planes):
        which = "plane 1 (extension/flexion)" if planes[0] else "plane 0 (radial/ulnar)"
        advice.append(f"only one plane is excited; add {which} motions")
    if ident.iterations and not ident.converged:
        warnings.append("Levenberg-Marquardt did not converge within max_steps")
    return {
        "singular_values": sv.tolist(),
        "condition_number": float(sv[0] / sv[-1]) if sv[-1] > 0 else math.inf,
        "weak_directions": weak,
        "resolved_directions": resolved,
        "identifiable": flags,
        "warnings": warnings,
        "advice": advice,
        "excited_planes": planes,
    }
