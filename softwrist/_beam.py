"""Linear Timoshenko beam finite elements (bending + shear), and the uniform-beam checks.

The element is the two-node "interdependent interpolation" Timoshenko element: the transverse
displacement is cubic and the rotation quadratic, with coefficients tied together so that the
element satisfies the homogeneous Timoshenko equations exactly. It is therefore free of shear
locking (the stiffness tends to the Euler-Bernoulli one as the shear parameter -> 0) and gives
nodally exact static solutions for nodal loads, for any number of elements.

Degrees of freedom per node: transverse displacement ``w`` (m) and cross-section rotation
``theta`` (rad), with the kinematic convention ``w' = theta + gamma`` (``gamma`` the shear strain).

Shape functions, with ``xi = x / l`` and the shear parameter ``phi = 12 EI / (kGA l^2)``:

    N_w  = [ (2 xi^3 - 3 xi^2 - phi xi + 1 + phi),
             l (xi^3 - (2 + phi/2) xi^2 + (1 + phi/2) xi),
             -(2 xi^3 - 3 xi^2 - phi xi),
             l (xi^3 - (1 - phi/2) xi^2 - (phi/2) xi) ] / (1 + phi)
    N_th = [ 6 (xi^2 - xi) / l,
             3 xi^2 - (4 + phi) xi + 1 + phi,
             -6 (xi^2 - xi) / l,
             3 xi^2 - (2 - phi) xi ] / (1 + phi)

The stiffness and consistent mass (translational ``rhoA`` and rotary ``rhoI``) matrices follow
from the strain and kinetic energies integrated with 4-point Gauss-Legendre quadrature, which is
exact for these polynomial integrands (degree <= 6).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.core
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

_GAUSS_X, _GAUSS_W = np.polynomial.legendre.leggauss(4)
# map from [-1, 1] to [0, 1]
_GAUSS_X = 0.5 * (_GAUSS_X + 1.0)
_GAUSS_W = 0.5 * _GAUSS_W


def _shape_functions(xi, length, phi):
    """Shape functions and their x-derivatives at one point ``xi`` in [0, 1]."""
    c = 1.0 / (1.0 + phi)
    l = length
    nw = c * jnp.stack(
        [
            2 * xi**3 - 3 * xi**2 - phi * xi + 1 + phi,
            l * (xi**3 - (2 + phi / 2) * xi**2 + (1 + phi / 2) * xi),
            -(2 * xi**3 - 3 * xi**2 - phi * xi),
            l * (xi**3 - (1 - phi / 2) * xi**2 - (phi / 2) * xi),
        ]
    )
    dnw = (c / l) * jnp.stack(
        [
            6 * xi**2 - 6 * xi - phi,
            l * (3 * xi**2 - (4 + phi) * xi + (1 + phi / 2)),
            -(6 * xi**2 - 6 * xi - phi),
            l * (3 * xi**2 - (2 - phi) * xi - phi / 2),
        ]
    )
    nt = c * jnp.stack(
        [
            6 * (xi**2 - xi) / l,
            3 * xi**2 - (4 + phi) * xi + 1 + phi,
            -6 * (xi**2 - xi) / l,
            3 * xi**2 - (2 - phi) * xi,
        ]
    )
    dnt = (c / l) * jnp.stack(
        [
            6 * (2 * xi - 1) / l,
            6 * xi - (4 + phi),
            -6 * (2 * xi - 1) / l,
            6 * xi - (2 - phi),
        ]
    )
    return nw, dnw, nt, dnt


def timoshenko_element(
    length: Float[ArrayLike, ""],
    bending_stiffness: Float[ArrayLike, ""],
    shear_stiffness: Float[ArrayLike, ""],
    mass_per_length: Float[ArrayLike, ""],
    rotary_inertia_per_length: Float[ArrayLike, ""],
) -> tuple[Float[Array, "4 4"], Float[Array, "4 4"]]:
    """Stiffness and consistent mass matrices of one Timoshenko element.

    **Arguments:**

    - `length`: element length `l` (m).
    - `bending_stiffness`: `EI` (N m^2).
    - `shear_stiffness`: `kappa G A` (N).
    - `mass_per_length`: `rho A` (kg/m).
    - `rotary_inertia_per_length`: `rho I` (kg m).

    **Returns:**

    `(K, M)`, each of shape `(4, 4)`, for the dofs `(w1, theta1, w2, theta2)`.
    """
    l = jnp.asarray(length)
    ei = jnp.asarray(bending_stiffness)
    kga = jnp.asarray(shear_stiffness)
    phi = 12.0 * ei / (kga * l**2)

    def integrand(xi):
        nw, dnw, nt, dnt = _shape_functions(xi, l, phi)
        gamma = dnw - nt
        k = ei * jnp.outer(dnt, dnt) + kga * jnp.outer(gamma, gamma)
        m = mass_per_length * jnp.outer(nw, nw) + rotary_inertia_per_length * jnp.outer(nt, nt)
        return k, m

    ks, ms = jax.vmap(integrand)(jnp.asarray(_GAUSS_X))
    w = jnp.asarray(_GAUSS_W)[:, None, None] * l
    return jnp.sum(w * ks, axis=0), jnp.sum(w * ms, axis=0)


def assemble_chain(
    lengths: Float[Array, " n"],
    bending_stiffness: Float[Array, " n"],
    shear_stiffness: Float[Array, " n"],
    mass_per_length: Float[Array, " n"],
    rotary_inertia_per_length: Float[Array, " n"],
) -> tuple[Float[Array, "2n 2n"], Float[Array, "2n 2n"]]:
    """Global stiffness and mass of a clamped-free chain of `n` Timoshenko elements.

    Node 0 is clamped and removed, so the returned matrices act on the dofs
    `(w1, theta1, ..., wn, thetan)` (shape `(2n, 2n)`). Per-element properties as in
    [`softwrist._beam.timoshenko_element`][].
    """
    n = lengths.shape[0]
    ke, me = jax.vmap(timoshenko_element)(
        lengths, bending_stiffness, shear_stiffness, mass_per_length, rotary_inertia_per_length
    )
    size = 2 * (n + 1)
    idx = 2 * jnp.arange(n)[:, None] + jnp.arange(4)[None, :]
    rows = jnp.broadcast_to(idx[:, :, None], (n, 4, 4))
    cols = jnp.broadcast_to(idx[:, None, :], (n, 4, 4))
    k = jnp.zeros((size, size), ke.dtype).at[rows, cols].add(ke)
    m = jnp.zeros((size, size), me.dtype).at[rows, cols].add(me)
    return k[2:, 2:], m[2:, 2:]


def generalized_eigh(
    k: Float[Array, "n n"], m: Float[Array, "n n"]
) -> tuple[Float[Array, " n"], Float[Array, "n n"]]:
    """Solve `K v = lambda M v` for symmetric `K` and s.p.d. `M`.

    **Returns:** eigenvalues (ascending) and M-orthonormal eigenvectors as columns.
    """
    chol = jnp.linalg.cholesky(m)
    linv_k = jax.scipy.linalg.solve_triangular(chol, k, lower=True)
    a = jax.scipy.linalg.solve_triangular(chol, linv_k.T, lower=True)
    a = 0.5 * (a + a.T)
    lam, v = jnp.linalg.eigh(a)
    phi = jax.scipy.linalg.solve_triangular(chol.T, v, lower=False)
    return lam, phi


class UniformBeam(eqx.Module):
    """A uniform, straight, elastic Timoshenko beam, clamped at `x = 0` and free at `x = L`.

    **Fields** (SI units): `length` (m), `youngs_modulus` E (Pa), `shear_modulus` G (Pa),
    `area` A (m^2), `second_moment` I (m^4), `shear_coefficient` kappa (-), `density` rho
    (kg/m^3).
    """

    length: Float[ArrayLike, ""]
    youngs_modulus: Float[ArrayLike, ""]
    shear_modulus: Float[ArrayLike, ""]
    area: Float[ArrayLike, ""]
    second_moment: Float[ArrayLike, ""]
    shear_coefficient: Float[ArrayLike, ""]
    density: Float[ArrayLike, ""] = 1.0

    def __check_init__(self):
        for name in (
            "length",
            "youngs_modulus",
            "shear_modulus",
            "area",
            "second_moment",
            "shear_coefficient",
            "density",
        ):
            value = getattr(self, name)
            if isinstance(value, jax.core.Tracer):
                continue
            arr = np.asarray(value)
            if arr.shape != ():
                raise ValueError(f"UniformBeam.{name} must be a scalar, got shape {arr.shape}")
            if not np.isfinite(arr) or arr <= 0:
                raise ValueError(f"UniformBeam.{name} must be finite and > 0, got {arr}")

    def _chain(self, n_elements: int):
        n = n_elements
        ones = jnp.ones(n)
        ei = self.youngs_modulus * self.second_moment
        kga = self.shear_coefficient * self.shear_modulus * self.area
        return assemble_chain(
            ones * self.length / n,
            ones * ei,
            ones * kga,
            ones * self.density * self.area,
            ones * self.density * self.second_moment,
        )


def _check_n(n_elements) -> int:
    if isinstance(n_elements, bool) or not isinstance(n_elements, (int, np.integer)):
        raise ValueError(f"n_elements must be a positive int, got {n_elements!r}")
    if n_elements < 1:
        raise ValueError(f"n_elements must be a positive int, got {n_elements}")
    return int(n_elements)


@eqx.filter_jit
def _static_tip(beam, tip_force, tip_moment, n_elements):
    k, _ = beam._chain(n_elements)
    f = jnp.zeros(k.shape[0]).at[-2].set(tip_force).at[-1].set(tip_moment)
    u = jnp.linalg.solve(k, f)
    return u[-2], u[-1]


def static_tip(
    beam: UniformBeam,
    tip_force: Float[ArrayLike, ""],
    tip_moment: Float[ArrayLike, ""],
    n_elements: int = 8,
) -> tuple[Float[Array, ""], Float[Array, ""]]:
    """Small-deflection tip response of the clamped-free beam to a tip force and moment.

    Uses the package's Timoshenko elements (exact at the nodes for tip loads), so the result
    matches `delta = F L^3/(3EI) + F L/(kappa G A) + M L^2/(2EI)`,
    `theta = F L^2/(2EI) + M L/(EI)` to rounding for any `n_elements`.

    **Arguments:**

    - `beam`: the [`softwrist.beam.UniformBeam`][].
    - `tip_force`: transverse tip force F (N).
    - `tip_moment`: tip moment M (N m), positive in the sense of positive rotation.
    - `n_elements`: number of elements.

    **Returns:** `(deflection_m, rotation_rad)` at the tip.
    """
    n = _check_n(n_elements)
    for name, value in (("tip_force", tip_force), ("tip_moment", tip_moment)):
        if not isinstance(value, jax.core.Tracer) and not np.all(np.isfinite(value)):
            raise ValueError(f"{name} must be finite, got {value}")
    return _static_tip(beam, jnp.asarray(tip_force, float), jnp.asarray(tip_moment, float), n)


@eqx.filter_jit
def _natural_frequencies(beam, n_modes, n_elements):
    k, m = beam._chain(n_elements)
    lam, _ = generalized_eigh(k, m)
    return jnp.sqrt(jnp.maximum(lam[:n_modes], 0.0)) / (2 * jnp.pi)


def natural_frequencies(
    beam: UniformBeam, n_modes: int, n_elements: int = 60
) -> Float[Array, " n_modes"]:
    """Bending natural frequencies (Hz) of the clamped-free Timoshenko beam.

    Includes shear deformation and rotary inertia (consistent mass of the Timoshenko element,
    translational `rho A` plus rotary `rho I`).

    **Arguments:**

    - `beam`: the [`softwrist.beam.UniformBeam`][] (its `density` is used).
    - `n_modes`: how many of the lowest modes to return.
    - `n_elements`: number of elements; the error of mode `k` falls as `(k / n)^4`.

    **Returns:** an array of shape `(n_modes,)`, ascending, in Hz.
    """
    n = _check_n(n_elements)
    n_modes = _check_n(n_modes)
    if n_modes > 2 * n:
        raise ValueError(f"n_modes={n_modes} exceeds the {2 * n} dofs of {n} elements")
    return _natural_frequencies(beam, n_modes, n)
