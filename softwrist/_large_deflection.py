"""Geometrically exact planar large deflection of the clamped-free beam.

Model: the planar Reissner (Simo-Reissner) beam. A material cross-section at arc length `s`
has centroid `r(s)` and rotation `theta(s)`; the material strains are

    (1 + eps, gamma) = R(theta)^T r'(s),        kappa = theta'(s),

with strain energy `1/2 int (EA eps^2 + kGA gamma^2 + EI kappa^2) ds`. The beam is clamped at
`s = 0` along `+x` and loaded at the tip by a moment and a dead (fixed-direction) force.

Discretisation: two-node elements with nodal unknowns `(x, y, theta)`. Within an element the
rotation is linear and the strains constant. Integrating `r' = R(theta(s)) (e1 + Gamma)` exactly
over an element of length `l` with `theta(s) = theta_a + dtheta s / l` gives

    int_0^l R(theta_a + dtheta s/l) ds = l sinc(dtheta/2) R(theta_mid),

(`sinc(u) = sin(u)/u`, `theta_mid` the mean of the two nodal rotations), hence

    e1 + Gamma = R(theta_mid)^T (r_b - r_a) / (l sinc(dtheta/2)),     kappa = dtheta / l.

Because the strains come from this exact relation, every constant-strain state (in particular
the circular arc of a pure end moment) is represented exactly for any number of elements, and
since nothing is sampled at points where a linear rotation cannot follow the displacement, the
element does not lock in shear. For other loads it converges at second order in the element
length.

Equilibrium is the stationary point of the total potential energy, found by Newton's method
(`optimistix.root_find` with `optimistix.Newton` on the energy gradient), stepped over load
fractions with `lax.scan` so that each Newton solve starts near its answer.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import equinox as eqx
import jax
import jax.core
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jax import lax
from jaxtyping import Array, ArrayLike, Float

if TYPE_CHECKING:
    from ._beam import UniformBeam

# Below this |u| the Taylor series is used for sinc: with terms up to u^8 its truncation
# error at |u| = 0.05 is ~1e-21, while sin(u)/u and its autodiff derivatives (which divide by
# u, u^2, u^3) are still far from catastrophic cancellation there.
_SINC_SERIES_BELOW = 0.05


def _sinc(u: Float[Array, "*batch"]) -> Float[Array, "*batch"]:
    """`sin(u)/u`, smooth at 0 in value and in all derivatives autodiff will take."""
    small = jnp.abs(u) < _SINC_SERIES_BELOW
    # Double-where: the unused branch must not see u = 0, or its derivative is NaN and
    # poisons the gradient even though `where` discards its value.
    u_safe = jnp.where(small, jnp.ones_like(u), u)
    u2 = u * u
    series = 1.0 - u2 / 6.0 * (1.0 - u2 / 20.0 * (1.0 - u2 / 42.0 * (1.0 - u2 / 72.0)))
    return jnp.where(small, series, jnp.sin(u_safe) / u_safe)


def _energy(q: Float[Array, "n 3"], args) -> Float[Array, ""]:
    """Non-dimensional total potential energy `Pi L / EI`.

    Lengths are in units of `L`, so `h = 1/n`; `ea = EA L^2/EI`, `ga = kGA L^2/EI`,
    `m = M L/EI`, `f = F L^2/EI`.
    """
    ea, ga, m, f = args
    n = q.shape[0]
    h = 1.0 / n
    nodes = jnp.concatenate([jnp.zeros((1, 3), q.dtype), q], axis=0)
    pos = nodes[:, :2]
    theta = nodes[:, 2]
    dpos = pos[1:] - pos[:-1]
    dtheta = theta[1:] - theta[:-1]
    theta_mid = 0.5 * (theta[1:] + theta[:-1])
    c = jnp.cos(theta_mid)
    s = jnp.sin(theta_mid)
    chord = h * _sinc(0.5 * dtheta)
    # R(theta_mid)^T dpos / (l sinc), minus e1.
    axial = (c * dpos[:, 0] + s * dpos[:, 1]) / chord - 1.0
    shear = (-s * dpos[:, 0] + c * dpos[:, 1]) / chord
    curvature = dtheta / h
    strain_energy = 0.5 * h * jnp.sum(ea * axial**2 + ga * shear**2 + curvature**2)
    # Dead loads: the work of a fixed force is F . r_tip, of a moment M theta_tip.
    work = m * theta[-1] + f[0] * pos[-1, 0] + f[1] * pos[-1, 1]
    return strain_energy - work


def _jacobi_scale(n: int, ea: Float[Array, ""], ga: Float[Array, ""]) -> Float[Array, "n 3"]:
    """Diagonal of the energy Hessian in the straight, unloaded state.

    Dividing the gradient by it turns the residual into (roughly) the Newton correction, in
    units of `L` and rad. Otherwise a stiff axial/shear penalty (`ea ~ 1e8`) makes the raw force
    residual of a converged solution ~`ea * eps_machine`, above any sensible absolute tolerance.
    Position rows use `max(ea, ga)` so the scale does not depend on the beam's orientation.
    """
    h = 1.0 / n
    stiff = jnp.maximum(ea, ga)
    row_pos = 2.0 * stiff / h
    row_rot = 2.0 / h + 0.5 * ga * h
    rows = jnp.stack([row_pos, row_pos, row_rot])
    # The tip node belongs to one element only.
    weights = jnp.concatenate([jnp.ones(n - 1), jnp.full((1,), 0.5)])
    return weights[:, None] * rows[None, :]


def _residual(q: Float[Array, "n 3"], args) -> Float[Array, "n 3"]:
    ea, ga, _, _ = args
    return jax.grad(_energy)(q, args) / _jacobi_scale(q.shape[0], ea, ga)


@eqx.filter_jit
def _static_shape(
    length: Float[Array, ""],
    axial_stiffness: Float[Array, ""],
    shear_stiffness: Float[Array, ""],
    bending_stiffness: Float[Array, ""],
    tip_moment: Float[Array, ""],
    tip_force: Float[Array, " 2"],
    n_elements: int,
    n_load_steps: int,
    rtol: float,
    atol: float,
    max_steps: int,
    throw: bool,
) -> tuple[Float[Array, "n_nodes 2"], Float[Array, " n_nodes"]]:
    dtype = length.dtype
    loads_finite = jnp.isfinite(tip_moment) & jnp.all(jnp.isfinite(tip_force))
    tip_moment = eqx.error_if(tip_moment, ~loads_finite, "static_shape: loads must be finite")
    stiffness = jnp.stack([length, axial_stiffness, shear_stiffness, bending_stiffness])
    stiffness = eqx.error_if(
        stiffness,
        ~jnp.all(jnp.isfinite(stiffness) & (stiffness > 0)),
        "static_shape: length and stiffnesses must be finite and > 0",
    )
    length, axial_stiffness, shear_stiffness, bending_stiffness = stiffness

    ea = axial_stiffness * length**2 / bending_stiffness
    ga = shear_stiffness * length**2 / bending_stiffness
    m = tip_moment * length / bending_stiffness
    f = tip_force * (length**2 / bending_stiffness)

    n = n_elements
    s = jnp.linspace(0.0, 1.0, n + 1, dtype=dtype)[1:]
    q_straight = jnp.stack([s, jnp.zeros_like(s), jnp.zeros_like(s)], axis=1)
    solver = optx.Newton(rtol=rtol, atol=atol)

    def load_step(q, fraction):
        # The root does not depend on where Newton starts; cutting the gradient here keeps
        # reverse mode from differentiating through all earlier load steps (the implicit
        # adjoint of the last root-find already gives the exact derivative).
        q = lax.stop_gradient(q)
        sol = optx.root_find(
            _residual,
            solver,
            q,
            args=(ea, ga, fraction * m, fraction * f),
            max_steps=max_steps,
            throw=throw,
        )
        return sol.value, None

    fractions = jnp.arange(1, n_load_steps + 1, dtype=dtype) / n_load_steps
    q, _ = lax.scan(load_step, q_straight, fractions)
    nodes = jnp.concatenate([jnp.zeros((1, 3), dtype), q], axis=0)
    return nodes[:, :2] * length, nodes[:, 2]


def _check_positive_int(name: str, value) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name} must be a positive int, got {value!r}")
    return int(value)


def static_shape(
    beam: UniformBeam,
    tip_moment: Float[ArrayLike, ""],
    tip_force: Float[ArrayLike, ""] | Float[ArrayLike, " 2"] = 0.0,
    n_elements: int = 40,
    *,
    n_load_steps: int = 8,
    rtol: float = 1e-10,
    atol: float = 1e-10,
    max_steps: int = 64,
    throw: bool = True,
) -> tuple[Float[Array, "n_elements+1 2"], Float[Array, " n_elements+1"]]:
    """Large-deflection static shape of the clamped-free beam under tip loads.

    Geometrically exact planar (Reissner) beam with axial (`EA`), shear (`kappa G A`) and
    bending (`EI`) flexibility, clamped at the origin along `+x`. The loads are applied at the
    tip; the force is a *dead* load, i.e. it keeps its direction in space while the beam
    deforms (it does not follow the tip). Equilibrium is found by Newton's method on the
    energy gradient, over `n_load_steps` equal load increments.

    A pure tip moment gives the exact circular arc (tip angle `M L / EI`) for any
    `n_elements`; other loads converge at second order in `L / n_elements`.

    The function is differentiable in the loads and the beam's fields (derivatives by the
    implicit function theorem at the converged solution). Loads and beam fields are turned
    into arrays before the single `filter_jit` boundary, so new values do not recompile.

    **Arguments:**

    - `beam`: the [`softwrist._beam.UniformBeam`][] (`length`, `youngs_modulus`,
        `shear_modulus`, `area`, `second_moment`, `shear_coefficient` are used; `density`
        is not).
    - `tip_moment`: tip moment `M` (N m), counter-clockwise (towards `+y`) positive.
    - `tip_force`: tip force (N): either a 2-vector `(Fx, Fy)` in the fixed frame, or a
        scalar meaning the transverse component `Fy` (with `Fx = 0`). Dead load.
    - `n_elements`: number of elements (positive int).
    - `n_load_steps`: number of equal load increments (positive int). Raise it for tip
        rotations well beyond a half turn.
    - `rtol`, `atol`: Newton tolerances on the non-dimensional unknowns (positions in units
        of `L`, angles in rad) and on the Jacobi-scaled energy gradient.
    - `max_steps`: Newton iterations allowed per load step.
    - `throw`: raise if a Newton solve fails to converge. Use `False` under `jax.vmap`.

    **Returns:**

    `(xy, angles)`: node positions `xy`, shape `(n_elements + 1, 2)`, in m, from the clamp
    (node 0 at the origin) to the tip; cross-section rotations `angles`, shape
    `(n_elements + 1,)`, in rad, counter-clockwise from `+x`.
    """
    n_elements = _check_positive_int("n_elements", n_elements)
    n_load_steps = _check_positive_int("n_load_steps", n_load_steps)
    max_steps = _check_positive_int("max_steps", max_steps)

    fields = (
        beam.length,
        beam.youngs_modulus,
        beam.shear_modulus,
        beam.area,
        beam.second_moment,
        beam.shear_coefficient,
    )
    tip_moment = jnp.asarray(tip_moment)
    tip_force = jnp.asarray(tip_force)
    dtype = jnp.result_type(*fields, tip_moment, tip_force, float)
    length, e, g, area, inertia, kappa = (jnp.asarray(x, dtype) for x in fields)

    tip_moment = tip_moment.astype(dtype)
    if tip_moment.shape != ():
        raise ValueError(f"tip_moment must be a scalar, got shape {tip_moment.shape}")
    tip_force = tip_force.astype(dtype)
    if tip_force.shape == ():
        tip_force = jnp.stack([jnp.zeros((), dtype), tip_force])
    elif tip_force.shape != (2,):
        raise ValueError(f"tip_force must be a scalar or a 2-vector, got shape {tip_force.shape}")
    for name, value in (("tip_moment", tip_moment), ("tip_force", tip_force)):
        # Concrete values are checked here with a clear message; traced ones inside the jit.
        if not isinstance(value, jax.core.Tracer) and not np.all(np.isfinite(np.asarray(value))):
            raise ValueError(f"{name} must be finite, got {value}")

    return _static_shape(
        length,
        e * area,
        kappa * g * area,
        e * inertia,
        tip_moment,
        tip_force,
        n_elements,
        n_load_steps,
        float(rtol),
        float(atol),
        max_steps,
        bool(throw),
    )
