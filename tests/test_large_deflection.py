"""Tests of the geometrically exact large-deflection beam, `softwrist._large_deflection`.

References: the exact circular arc of a pure end moment; linear Timoshenko theory for small
loads; and an independent shooting solution of the planar Reissner/elastica boundary-value
problem (scipy `solve_ivp` + `brentq`), itself checked against Bisshopp & Drucker (1945).
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from softwrist._beam import UniformBeam
from softwrist._large_deflection import _sinc, static_shape


def _silicone_rod(**overrides) -> UniformBeam:
    """A 10 cm silicone-like rod of 5 mm radius (nu = 0.45, circular-section kappa)."""
    radius = 5e-3
    e = 1.5e6
    nu = 0.45
    fields = {
        "length": 0.1,
        "youngs_modulus": e,
        "shear_modulus": e / (2 * (1 + nu)),
        "area": np.pi * radius**2,
        "second_moment": np.pi * radius**4 / 4,
        # Cowper (1966) shear coefficient of a solid circular section.
        "shear_coefficient": 6 * (1 + nu) / (7 + 6 * nu),
        "density": 1100.0,
    }
    fields.update(overrides)
    return UniformBeam(**fields)


def _unit_beam(ea: float, ga: float) -> UniformBeam:
    """L = 1 m, EI = 1 N m^2, so loads are already the non-dimensional `F L^2/EI`."""
    return UniformBeam(
        length=1.0,
        youngs_modulus=1.0,
        shear_modulus=1.0,
        area=ea,
        second_moment=1.0,
        shear_coefficient=ga / ea,
    )


def reissner_tip(fx: float, fy: float, ea: float, ga: float) -> np.ndarray:
    """Tip `(x, y, theta)` of the planar Reissner cantilever (L = EI = 1) under a dead tip force.

    Independent of the finite elements: the internal force is the tip force `F` everywhere
    (no distributed load), so with material force `R^T F`, strains `(R^T F)_1 / EA` and
    `(R^T F)_2 / kGA`, `r' = R(theta) (e1 + Gamma)` and moment balance
    `(EI theta')' = -(r' x F)_z`. Shoot on `theta'(0)` so that the tip moment `theta'(1)`
    vanishes. For `ea, ga -> inf` this is the classical elastica `theta'' = -fy cos(theta)`.
    """

    def rhs(s, z):
        del s
        _, _, th, k = z
        c, sn = np.cos(th), np.sin(th)
        strain_1 = (c * fx + sn * fy) / ea
        strain_2 = (-sn * fx + c * fy) / ga
        dx = c * (1 + strain_1) - sn * strain_2
        dy = sn * (1 + strain_1) + c * strain_2
        return [dx, dy, k, -(dx * fy - dy * fx)]

    def shoot(k0):
        return solve_ivp(
            rhs, (0.0, 1.0), [0.0, 0.0, 0.0, k0], method="DOP853", rtol=1e-12, atol=1e-13
        )

    # theta'(0) = fy * x_tip - fx * y_tip lies in (0, fy * x_tip]; x_tip <= 1 up to the
    # (tiny) axial and shear stretch, hence the 20 % margin.
    k0 = brentq(lambda k: shoot(k).y[3, -1], 0.0, 1.2 * fy, xtol=1e-15, rtol=1e-14)
    return shoot(k0).y[:3, -1]


def _sinc_derivative_series(u: np.ndarray, order: int) -> np.ndarray:
    """`d^order/du^order sin(u)/u` from its Taylor series (converges fast for |u| < 1)."""
    from math import factorial

    total = np.zeros_like(u)
    for k in range(12):
        p = 2 * k
        if p >= order:
            coeff = (-1) ** k / factorial(p + 1) * factorial(p) / factorial(p - order)
            total = total + coeff * u ** (p - order)
    return total


def test_sinc_smooth_at_zero():
    # Points on both sides of the series/closed-form switch at |u| = 0.05.
    u = jnp.array([0.0, 1e-9, 0.049999, 0.05, 0.3, -0.7])
    un = np.asarray(u)
    np.testing.assert_allclose(_sinc(u), _sinc_derivative_series(un, 0), rtol=1e-15)
    d1 = jax.vmap(jax.grad(_sinc))(u)
    d2 = jax.vmap(jax.grad(jax.grad(_sinc)))(u)
    np.testing.assert_allclose(d1, _sinc_derivative_series(un, 1), rtol=1e-10, atol=1e-16)
    np.testing.assert_allclose(d2, _sinc_derivative_series(un, 2), rtol=1e-10)


@pytest.mark.parametrize("tip_angle_deg", [30.0, 60.0, 90.0, 360.0])
@pytest.mark.parametrize("n_elements", [3, 20])
def test_pure_moment_is_exact_circular_arc(tip_angle_deg, n_elements):
    beam = _silicone_rod()
    ei = beam.youngs_modulus * beam.second_moment
    phi = np.deg2rad(tip_angle_deg)
    moment = phi * ei / beam.length
    xy, angles = static_shape(beam, moment, n_elements=n_elements)
    assert xy.shape == (n_elements + 1, 2) and angles.shape == (n_elements + 1,)
    radius = ei / moment
    # Every node on the circle of radius EI/M about (0, EI/M), at angle s/R.
    np.testing.assert_allclose(np.hypot(xy[:, 0], xy[:, 1] - radius), radius, rtol=1e-6)
    s = np.linspace(0.0, beam.length, n_elements + 1)
    np.testing.assert_allclose(angles, s / radius, rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(angles[-1], phi, rtol=1e-6)
    tip = [beam.length * np.sin(phi) / phi, beam.length * (1 - np.cos(phi)) / phi]
    np.testing.assert_allclose(xy[-1], tip, rtol=1e-6, atol=1e-6 * beam.length)


@pytest.mark.parametrize("n_elements", [32, 64])
def test_small_force_matches_linear_timoshenko(n_elements):
    # Strong shear flexibility (kGA L^2/EI = 30: shear adds 10 % to the deflection), so
    # the shear term is really tested; F L^2/EI = 1e-5 keeps geometric nonlinearity ~1e-10.
    ga = 30.0
    beam = _unit_beam(ea=1e4, ga=ga)
    force = 1e-5
    xy, angles = static_shape(beam, 0.0, force, n_elements=n_elements)
    deflection = force / 3 + force / ga  # F L^3/(3EI) + F L/(kGA)
    # Raw: within the O(1/n^2) discretisation error (2.3e-1/n^2 relative for this beam).
    np.testing.assert_allclose(xy[-1, 1], deflection, rtol=0.3 / n_elements**2)
    # The element (linear rotation, constant shear) is the classical one-point Timoshenko
    # element in the small-deflection limit, whose cantilever tip error is exactly
    # -F L^3 / (12 EI n^2) (tip rotation exact): check the result to that level.
    np.testing.assert_allclose(xy[-1, 1] + force / (12 * n_elements**2), deflection, rtol=1e-8)
    np.testing.assert_allclose(angles[-1], force / 2, rtol=1e-8)
    np.testing.assert_allclose(xy[-1, 0], 1.0, atol=1e-8)


# Bisshopp & Drucker (1945), "Large deflection of cantilever beams", Q. Appl. Math. 3:
# tip (horizontal shortening, vertical deflection) / L for F L^2/EI = 1, 2, 5.
_BISSHOPP_DRUCKER = {1.0: (0.05643, 0.30172), 2.0: (0.16064, 0.49346), 5.0: (0.38763, 0.71379)}


@pytest.mark.parametrize("load", sorted(_BISSHOPP_DRUCKER))
def test_shooting_reference_matches_bisshopp_drucker(load):
    x, y, _ = reissner_tip(0.0, load, ea=1e12, ga=1e12)
    shortening, deflection = _BISSHOPP_DRUCKER[load]
    np.testing.assert_allclose([1 - x, y], [shortening, deflection], atol=1e-5)


@pytest.mark.parametrize("load", [1.0, 2.0, 5.0])
def test_large_force_matches_elastica_with_mesh_convergence(load):
    # EA L^2/EI = kGA L^2/EI = 1e8: axial and shear flexibility ~1e-8, below the tolerances.
    beam = _unit_beam(ea=1e8, ga=1e8)
    reference = reissner_tip(0.0, load, ea=1e8, ga=1e8)
    elastica = reissner_tip(0.0, load, ea=1e12, ga=1e12)
    np.testing.assert_allclose(reference, elastica, atol=1e-7)
    errors = []
    tips = []
    for n in (32, 64):
        xy, angles = static_shape(beam, 0.0, load, n_elements=n)
        tip = np.array([xy[-1, 0], xy[-1, 1], angles[-1]])
        tips.append(tip)
        errors.append(np.max(np.abs(tip - elastica)))
    # Measured: 6.5e-5 / 1.6e-5 (load 1) ... 1.3e-4 / 3.3e-5 (load 5), in units of L and rad.
    assert errors[1] < 5e-5
    # Second-order mesh convergence, and Richardson extrapolation recovers the elastica.
    assert 3.8 < errors[0] / errors[1] < 4.2
    np.testing.assert_allclose((4 * tips[1] - tips[0]) / 3, elastica, atol=1e-7)


def test_large_force_with_shear_and_axial_flexibility():
    # A stubby, soft-in-shear beam at large deflection, force with both components.
    ea, ga = 200.0, 40.0
    beam = _unit_beam(ea=ea, ga=ga)
    force = (-0.5, 3.0)
    reference = reissner_tip(*force, ea=ea, ga=ga)
    tips = []
    for n in (32, 64):
        xy, angles = static_shape(beam, 0.0, jnp.array(force), n_elements=n)
        tips.append(np.array([xy[-1, 0], xy[-1, 1], angles[-1]]))
    assert np.max(np.abs(tips[1] - reference)) < 1e-4
    np.testing.assert_allclose((4 * tips[1] - tips[0]) / 3, reference, atol=1e-7)


def test_scalar_force_is_transverse():
    beam = _unit_beam(ea=1e4, ga=1e3)
    a = static_shape(beam, 0.1, 1.5, n_elements=20)
    b = static_shape(beam, 0.1, jnp.array([0.0, 1.5]), n_elements=20)
    np.testing.assert_allclose(a[0], b[0], rtol=0, atol=1e-14)


def _tip_angle(moment, force, youngs_modulus):
    beam = _silicone_rod(youngs_modulus=youngs_modulus)
    _, angles = static_shape(beam, moment, force, n_elements=20)
    return angles[-1]


def test_grad_matches_central_differences():
    beam = _silicone_rod()
    ei = beam.youngs_modulus * beam.second_moment
    # Large deflection: M L/EI = 0.8 and F L^2/EI = 1.5, tip angle ~ 90 degrees.
    args = (0.8 * ei / beam.length, 1.5 * ei / beam.length**2, beam.youngs_modulus)
    grads = jax.grad(_tip_angle, argnums=(0, 1, 2))(*args)
    for i, g in enumerate(grads):
        h = 1e-5 * args[i]
        plus = list(args)
        minus = list(args)
        plus[i] += h
        minus[i] -= h
        fd = (_tip_angle(*plus) - _tip_angle(*minus)) / (2 * h)
        np.testing.assert_allclose(g, fd, rtol=1e-6)
        assert np.isfinite(g)


def test_grad_pure_moment_is_exact():
    beam = _silicone_rod()
    ei = beam.youngs_modulus * beam.second_moment
    grad = jax.grad(lambda m: static_shape(beam, m, n_elements=20)[1][-1])(0.5 * ei / beam.length)
    np.testing.assert_allclose(grad, beam.length / ei, rtol=1e-10)


def test_vmap_jit_and_no_recompile():
    beam = _silicone_rod()
    ei = beam.youngs_modulus * beam.second_moment
    moments = jnp.linspace(0.1, 1.0, 4) * ei / beam.length
    xy, angles = jax.vmap(lambda m: static_shape(beam, m, n_elements=20, throw=False))(moments)
    assert xy.shape == (4, 21, 2) and angles.shape == (4, 21)
    np.testing.assert_allclose(angles[:, -1], moments * beam.length / ei, rtol=1e-10)
    jitted = eqx.filter_jit(lambda b, m: static_shape(b, m, n_elements=20)[1][-1])
    np.testing.assert_allclose(jitted(beam, moments[0]), angles[0, -1], rtol=1e-12)
    # New load values (Python floats) must reuse the compiled solver.
    from softwrist import _large_deflection

    static_shape(beam, 0.01, 0.002, n_elements=20)
    size = _large_deflection._static_shape._cached._cache_size()
    static_shape(beam, 0.02, 0.003, n_elements=20)
    static_shape(_silicone_rod(youngs_modulus=2e6), 0.03, 0.001, n_elements=20)
    assert _large_deflection._static_shape._cached._cache_size() == size


# un-jitted, every primitive of the Newton solve compiles on its own: 14-18 s of the fast
# suite, so slow; the plant's own un-jitted check (tests/test_plant.py) stays fast
@pytest.mark.slow
def test_disable_jit_smoke():
    beam = _silicone_rod()
    ei = beam.youngs_modulus * beam.second_moment
    with jax.disable_jit():
        _, angles = static_shape(beam, 0.3 * ei / beam.length, n_elements=2, n_load_steps=1)
    np.testing.assert_allclose(angles[-1], 0.3, rtol=1e-10)


@pytest.mark.parametrize("n_elements", [0, -3, 2.0, True, "4"])
def test_rejects_bad_n_elements(n_elements):
    with pytest.raises(ValueError, match="n_elements"):
        static_shape(_silicone_rod(), 0.01, n_elements=n_elements)


@pytest.mark.parametrize(
    "moment, force", [(np.nan, 0.0), (np.inf, 0.0), (0.0, np.nan), (0.0, [0.0, np.inf])]
)
def test_rejects_non_finite_loads(moment, force):
    with pytest.raises(ValueError, match="finite"):
        static_shape(_silicone_rod(), moment, force, n_elements=4)


def test_rejects_traced_non_finite_loads():
    with pytest.raises(Exception, match="finite"):
        jax.jit(lambda m: static_shape(_silicone_rod(), m, n_elements=4)[1])(jnp.nan)


def test_rejects_bad_force_shape():
    with pytest.raises(ValueError, match="tip_force"):
        static_shape(_silicone_rod(), 0.0, jnp.zeros(3), n_elements=4)
