"""Physical parameters of the wrist, with the source of every default.

The seed paper gives no dimensions, spring constants or motor data, so every default below is
an engineering estimate for a 3D-printed prosthetic wrist; each says how it was reached.

**Structure.** Five coil springs and five rigid discs alternate along the axis above a fixed
platform (the clamp): spring 1 joins the platform to disc 1, spring ``k`` joins disc ``k-1`` to
disc ``k``, and disc 5 carries the hand. (The paper says disc 1 is "affixed to a stable
platform"; with five springs and five discs we read that as disc 1 sitting on the platform
through spring 1. A very stiff ``spring_stiffness[0]`` recovers a rigidly clamped disc 1.)

**What ``spring_stiffness`` is.** ``spring_stiffness[k]`` is the *bending* stiffness of spring
``k+1`` in N m/rad: the moment needed per radian of relative rotation between the two bodies it
joins. Segment ``k`` (of length ``disc_spacing[k]``, disc centre to disc centre) is modelled as a
uniform Timoshenko beam whose rigidities are those of the equivalent backbone scaled by
``s_k = spring_stiffness[k] * disc_spacing[k] / (E I)``:

    EI_k   = spring_stiffness[k] * disc_spacing[k]           (so that M l / EI = M / k)
    kGA_k  = s_k * shear_coefficient * shear_modulus * area
    EA_k   = s_k * youngs_modulus * area

i.e. a softer spring is softer in bending, shear and compression by the same factor. The
equivalent backbone (E, G, A, I, kappa) is that of the nominal spring, computed by
[`softwrist.helical_spring_beam`][] from its wire and coil geometry with Haringx's
equivalent-column formulas; by construction the default ``spring_stiffness`` equals
``E I / disc_spacing``.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.core
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

# Tendon layout in the disc plane, coordinates (y, z) = (radial, dorsal) in units of the
# tendon offset. Numbering as in the paper: tendon 3 is central (carries no bending moment), and
# the pairs 1+2 radial, 4+5 ulnar, 1+4 extension, 2+5 flexion give pure moments in one plane.
# The columns of the per-motor arrays are tendons (1, 2, 4, 5).
TENDON_NAMES = ("1", "2", "4", "5")
_S = 1.0 / math.sqrt(2.0)
TENDON_DIRECTIONS = np.array([[_S, _S], [_S, -_S], [-_S, _S], [-_S, -_S]])


def helical_spring_beam(
    wire_diameter: float,
    coil_diameter: float,
    active_coils: float,
    free_length: float,
    wire_youngs_modulus: float = 200e9,
    wire_shear_modulus: float = 79.3e9,
    wire_density: float = 7850.0,
    pitch: float | None = None,
) -> dict[str, float]:
    """Equivalent Timoshenko beam of a close-coiled helical spring.

    Haringx's equivalent-column model (J. A. Haringx, "On highly compressible helical springs
    and rubber rods", Philips Res. Rep. 1949; summarised in Timoshenko & Gere, *Theory of Elastic
    Stability*, 2nd ed., section 2.19), for wire diameter `d`, mean coil diameter `D = 2R`,
    `n` active coils, wire moduli `E`, `G`:

    - bending stiffness (moment per relative end rotation):
      `k_b = 2EG/(E + 2G) * I_w / (pi R n)`, with `I_w = pi d^4 / 64`;
    - shear rigidity (force per unit shear angle): `S = E I_w h / (pi R^3 n)`;
    - axial stiffness: `k_a = G d^4 / (8 D^3 n)`;

    with `h` the spring's free length. The spring is smeared over `pitch` (default `h`): the
    returned beam has length `pitch` and the same end-rotation, shear and axial compliances.
    I is that of the coil envelope (outer radius `R + d/2`); E, A, G and the density are then
    chosen so that EI, kappa G A, EA and the spring mass all match (kappa = 1 by this choice;
    A is an equivalent area, not the envelope's).

    **Returns:** a dict with `bending_stiffness` (N m/rad), `youngs_modulus`, `shear_modulus`
    (Pa), `area` (m^2), `second_moment` (m^4), `shear_coefficient`, `density` (kg/m^3),
    `axial_stiffness` (N/m), `mass` (kg).
    """
    d, dm, n, h = wire_diameter, coil_diameter, active_coils, free_length
    p = h if pitch is None else pitch
    e, g = wire_youngs_modulus, wire_shear_modulus
    r = dm / 2
    i_w = math.pi * d**4 / 64
    k_b = 2 * e * g / (e + 2 * g) * i_w / (math.pi * r * n)
    shear = e * i_w * h / (math.pi * r**3 * n)
    k_a = g * d**4 / (8 * dm**3 * n)
    # rotation, shear and axial compliances per segment are preserved when smearing over the
    # pitch; I is that of the coil envelope, and A follows from matching EA as well as EI
    second = math.pi * (r + d / 2) ** 4 / 4
    ei = k_b * p
    kga = shear * p / h
    ea = k_a * p
    e_eq = ei / second
    area = ea / e_eq
    # two inactive end coils, as for closed-and-ground ends
    mass = wire_density * math.pi * d**2 / 4 * math.pi * dm * (n + 2)
    return dict(
        bending_stiffness=k_b,
        youngs_modulus=e_eq,
        shear_modulus=kga / area,
        area=area,
        second_moment=second,
        shear_coefficient=1.0,
        density=mass / (area * p),
        axial_stiffness=k_a,
        mass=mass,
    )


def spring_design_check(
    wire_diameter: float,
    coil_diameter: float,
    active_coils: float,
    free_length: float,
    end_coils: float = 2.0,
) -> dict[str, float]:
    """Geometry of a helical compression spring with closed-and-ground ends, and whether it lies
    in the range where [`helical_spring_beam`][] (Haringx's close-coiled formulas) holds.

    Closed-and-ground ends (one inactive coil at each end, ground flat): solid height
    `H_s = (n + end_coils) d`, free length `h = n p + end_coils d`, so the active pitch is
    `p = (h - end_coils d) / n`. The criteria (a `ValueError` names the one that fails):

    - coil gap: `H_s <= 0.6 h`, so that the spring can close by 40 % of its length in bending
      and under the tendon compression before coils touch (a real gap, not a solid stack);
    - spring index `C = D / d` in 4-12: below 4 the wire cannot be coiled without cracking
      and the curvature correction exceeds ~40 %, above 12 the coil tangles (Wahl,
      *Mechanical Springs*, 2nd ed. 1963, ch. 2; Shigley's *Mechanical Engineering Design*,
      10th ed., section 10-2);
    - helix angle `alpha = atan(p / (pi D)) <= 12 deg`: the close-coiled approximation behind
      Haringx's bending, shear and axial formulas neglects terms of order `sin alpha`
      (Wahl ch. 17 gives the open-coil corrections; at 12 deg they stay within a few %);
    - slenderness `h / D <= 2.6`: below the critical slenderness of a spring with both ends
      free to tilt, it cannot buckle axially at any compression (EN 13906-1:2013, figure 6;
      Haringx's buckling criterion), so the equivalent column is a bending element, not a
      buckling one;
    - at least 2 active coils (`n >= 2`): Haringx smears the coils into a continuous column;
      with fewer than two turns the end rotation depends on where the wire ends (engineering
      judgement: the weakest of these criteria, stated as such).

    **Returns:** dict with `pitch` (m), `solid_height` (m), `solid_ratio` (`H_s / h`),
    `spring_index`, `helix_angle_deg`, `slenderness` (`h / D`), `coil_gap` (m, total free
    travel `n (p - d)`).
    """
    d, dm, n, h = (float(v) for v in (wire_diameter, coil_diameter, active_coils, free_length))
    for name, v in (
        ("wire_diameter", d),
        ("coil_diameter", dm),
        ("active_coils", n),
        ("free_length", h),
    ):
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be finite and > 0, got {v!r}")
    solid = (n + end_coils) * d
    pitch = (h - end_coils * d) / n
    out = dict(
        pitch=pitch,
        solid_height=solid,
        solid_ratio=solid / h,
        spring_index=dm / d,
        helix_angle_deg=math.degrees(math.atan(pitch / (math.pi * dm))),
        slenderness=h / dm,
        coil_gap=n * (pitch - d),
    )
    if out["solid_ratio"] > 0.6:
        raise ValueError(
            f"free_length: solid height {solid * 1e3:.3g} mm is {out['solid_ratio']:.2f} "
            "of the free length, above 0.6 (no real coil gap)"
        )
    if not 4.0 <= out["spring_index"] <= 12.0:
        raise ValueError(
            f"coil_diameter: spring index D/d = {out['spring_index']:.3g} outside 4-12"
        )
    if out["helix_angle_deg"] > 12.0:
        raise ValueError(
            f"free_length: helix angle {out['helix_angle_deg']:.3g} deg above 12 deg "
            "(not close-coiled; Haringx's formulas do not hold)"
        )
    if out["slenderness"] > 2.6:
        raise ValueError(
            f"free_length: slenderness h/D = {out['slenderness']:.3g} above 2.6 (may buckle)"
        )
    if n < 2.0:
        raise ValueError(f"active_coils must be >= 2 for Haringx's smeared column, got {n}")
    return out


_DISC_THICKNESS = 0.004
_DISC_RADIUS = 0.020
_DISC_MASS = 0.006

# The "seed" spring (the first build; kept as the "seed" preset): music wire d = 2 mm,
# D = 14 mm, 2 active coils, 8 mm free length between 4 mm discs (pitch 12 mm), k_b = 1.58 N m/rad.
# Its solid height (2 + 2 end coils) x 2 mm = 8 mm equals its free length: it cannot exist, and
# `spring_design_check` refuses it.
_SEED_FREE_LENGTH = 0.008
_SEED_PITCH = _DISC_THICKNESS + _SEED_FREE_LENGTH
_SEED_SPRING = helical_spring_beam(2e-3, 14e-3, 2.0, _SEED_FREE_LENGTH, pitch=_SEED_PITCH)

# The "credible" spring: music wire d = 2.0 mm, D = 8 mm (index 4), 2 active coils, 14 mm free
# length, closed and ground: pitch 5 mm (2.5 d), solid height 8 mm (0.57 of the free length,
# 6 mm of coil gap), helix angle 11.3 deg, h/D = 1.75; every criterion of
# `spring_design_check` holds. Haringx gives k_b = 2.76 N m/rad and k_a = 155 N/mm, so all four
# tendons at full tension (4 x 62.5 N) close each spring by 1.6 mm of its 6 mm coil gap. How it
# was reached (a scan of wire 1.0-3.5 mm, index 4-8, 2-6 coils, pitch 1.6-3 d):
# with the hand (0.35 kg at 70 mm) on a horizontal forearm the gravity moment averaged over the
# wrist is ~0.4 N m and a 2 N push on the hand adds ~0.23 N m; a +-45 deg bend against both must
# stay inside the 1.33 N m that a pair of tendons gives at the 1.5 A limit, so the wrist's tip
# stiffness k_b / 5 may be at most ~0.6 N m/rad. Within the criteria above a 14 mm spring of
# 2 mm wire is the stiffest that fits (a 2.2 mm wire needs 15.4 mm and gives 3.3 N m/rad but
# 87 % of the current limit); shorter springs with a real gap are far weaker (an 8 mm spring with
# a 40 % gap and index 4 is at most ~0.6 N m/rad: the seed's 1.58 N m/rad in 8 mm was only
# reachable with a solid coil). The price: a 90 mm wrist that sags 41.7 deg under the hand when
# the tendons are slack (`softwrist.gravity_sag`), and holds +-45 deg against gravity and a 2 N
# push with at most 1.21 A of the 1.5 A (`softwrist.holding_currents`).
_CREDIBLE_WIRE, _CREDIBLE_COIL, _CREDIBLE_COILS, _CREDIBLE_FREE_LENGTH = 2.0e-3, 8.0e-3, 2.0, 0.014
CREDIBLE_SPRING_DESIGN = spring_design_check(
    _CREDIBLE_WIRE, _CREDIBLE_COIL, _CREDIBLE_COILS, _CREDIBLE_FREE_LENGTH
)
_CREDIBLE_PITCH = _DISC_THICKNESS + _CREDIBLE_FREE_LENGTH
_CREDIBLE_SPRING = helical_spring_beam(
    _CREDIBLE_WIRE, _CREDIBLE_COIL, _CREDIBLE_COILS, _CREDIBLE_FREE_LENGTH, pitch=_CREDIBLE_PITCH
)

#: Gravity (m/s^2) in the wrist frame (x along the forearm axis towards the hand, y radial,
#: z dorsal) for named forearm orientations; g = 9.81 m/s^2 (standard gravity, rounded).
FOREARM_ORIENTATIONS = {
    "none": (0.0, 0.0, 0.0),
    "horizontal_palm_down": (0.0, 0.0, -9.81),  # pronated: the dorsum faces up
    "horizontal_palm_up": (0.0, 0.0, 9.81),  # supinated
    "horizontal_thumb_up": (0.0, -9.81, 0.0),  # neutral, as for a handshake: radial side up
    "vertical_hand_down": (9.81, 0.0, 0.0),  # arm hanging: gravity along the axis, to the hand
    "vertical_hand_up": (-9.81, 0.0, 0.0),
}


def gravity_vector(forearm: str) -> np.ndarray:
    """Gravity (3,) m/s^2 in the wrist frame for a named forearm orientation (keys of
    `FOREARM_ORIENTATIONS`)."""
    if forearm not in FOREARM_ORIENTATIONS:
        raise ValueError(f"forearm must be one of {sorted(FOREARM_ORIENTATIONS)}, got {forearm!r}")
    return np.asarray(FOREARM_ORIENTATIONS[forearm], dtype=float)


def _spring_fields(spring: dict, pitch: float) -> dict:
    return dict(
        disc_spacing=[pitch] * 5,
        spring_stiffness=[spring["bending_stiffness"]] * 5,
        youngs_modulus=spring["youngs_modulus"],
        shear_modulus=spring["shear_modulus"],
        area=spring["area"],
        second_moment=spring["second_moment"],
        shear_coefficient=spring["shear_coefficient"],
        density=spring["density"],
    )


def _rayleigh_for(zeta: float, omega_1: float, beta: float) -> float:
    """`alpha` (1/s) giving damping ratio `zeta` at `omega_1` (rad/s) for a given `beta` (s):
    `zeta_1 = (alpha / omega_1 + beta omega_1) / 2`."""
    return 2.0 * zeta * omega_1 - beta * omega_1**2


#: Named parameter sets (field -> value; fields not named take the class default). See
#: [`WristParams.preset`][].
#:
#: - `"seed"`: the first build's plant (issue 2): the impossible solid 8 mm spring
#:   (1.58 N m/rad), 60 mm wrist, no gravity. The shipped networks, the default PID design and
#:   the tests that encode its numbers were made on it.
#: - `"credible"`: a wrist that could be built (issue 9): the 14 mm spring of
#:   `CREDIBLE_SPRING_DESIGN` (k_b = 2.76 N m/rad), 90 mm wrist (5 x (4 mm disc + 14 mm
#:   spring)), gravity of a horizontal forearm with the palm down, Rayleigh damping re-derived
#:   for 5 % of critical in its first bending mode (1.546 Hz: alpha = 0.9526 1/s with the same
#:   beta = 2e-4 s; the 1.546 Hz is `WristPlant(...).natural_frequencies()` of this preset,
#:   checked in tests/test_plant.py).
PRESETS: dict[str, dict] = {
    "seed": dict(
        **_spring_fields(_SEED_SPRING, _SEED_PITCH),
        damping_alpha=0.8,
        gravity=list(FOREARM_ORIENTATIONS["none"]),
    ),
    "credible": dict(
        **_spring_fields(_CREDIBLE_SPRING, _CREDIBLE_PITCH),
        damping_alpha=_rayleigh_for(0.05, 2 * math.pi * 1.5461, 2e-4),
        gravity=list(FOREARM_ORIENTATIONS["horizontal_palm_down"]),
    ),
}
#: The preset whose values are the class defaults (`WristParams()`).
DEFAULT_PRESET = "credible"
_D = PRESETS[DEFAULT_PRESET]


def _default(value):
    return eqx.field(default_factory=lambda: np.asarray(value, dtype=float))


class WristParams(eqx.Module):
    """Physical parameters of the tendon-driven soft wrist (SI units throughout).

    Every field is a (differentiable) array leaf; build variants with `eqx.tree_at` or
    [`softwrist.WristParams.replace`][], named sets with [`WristParams.preset`][] (`"seed"`, the
    first build; `"credible"`, a wrist that could be built; see `PRESETS`). `WristParams()` is
    the `DEFAULT_PRESET`. Invalid values (NaN, inf, negative, wrong shape) raise `ValueError`
    naming the field. Defaults and their sources:

    Geometry
    - `disc_radius` 0.020 m: 40 mm discs, narrower than an adult wrist (~55 mm) so that a
      cosmetic glove fits (estimate).
    - `disc_thickness` 0.004 m: stiff enough in PLA to carry the tendon eyelets (estimate).
    - `disc_spacing` (5,) m: disc centre to disc centre, a 4 mm disc plus the spring's free
      length: seed 0.012 m (60 mm wrist), credible 0.018 m (90 mm wrist: the shortest in which
      a spring with a real coil gap carries the hand, see `CREDIBLE_SPRING_DESIGN`; longer
      than the 50-70 mm a prosthetic wrist unit usually takes, a stated compromise).
    - `tendon_offset` 0.015 m: peripheral tendon holes on a 15 mm radius, 5 mm in from the rim.
    - `marker_offset` 0.030 m: the ArUco marker's centre (what the camera measures) lies this
      far distal of disc 5 along the hand, as in the rig (`softwrist_rig.scene.MARKER_OFFSET_M`, 30 mm
      distal and 18 mm dorsal; the dorsal part does not move the marker sideways to first order).

    Springs and equivalent backbone
    - `spring_stiffness` (5,) N m/rad: bending stiffness of each spring (see the module
      docstring for how each segment's EI, kGA, EA follow from it), from
      [`softwrist.helical_spring_beam`][]: seed 1.58 N m/rad (2 mm wire, 14 mm coil, 2 active
      coils, solid), credible 2.76 N m/rad (2 mm wire, 8 mm coil, 2 active coils, 14 mm free).
    - `youngs_modulus`, `shear_modulus`, `area`, `second_moment`, `shear_coefficient`,
      `density`: the equivalent backbone of that nominal spring (Haringx; same function).
      They set the shear- and axial-to-bending stiffness ratios and the spring mass.

    Masses
    - `disc_mass` 0.006 kg: PLA (1240 kg/m^3) disc of 40 mm x 4 mm with holes.
    - `disc_inertia` kg m^2: about a diameter, m (3 r^2 + t^2) / 12 of that disc.
    - `hand_mass` 0.35 kg: 3D-printed prosthetic hands with actuators weigh 0.3-0.5 kg.
    - `hand_com_offset` 0.07 m: hand centre of mass beyond disc 5 (mid-palm of a ~0.18 m hand).
    - `hand_inertia` 1.0e-3 kg m^2: about its centre of mass, 0.35 (0.18^2 + 0.08^2) / 12.

    Damping (Rayleigh, `C = alpha M + beta K`)
    - `damping_alpha` 1/s, `damping_beta` 2e-4 s: about 5 % of critical in the first bending
      mode and heavier damping of the stiff higher modes; soft printed wrists with
      spring-on-disc friction are lightly damped (estimate). seed alpha 0.8 1/s (mode 1 at
      1.32 Hz), credible 0.9526 1/s (mode 1 at 1.546 Hz), each from `zeta_1 = 0.05`.

    Motors and tendons (per motor, four motors for tendons 1, 2, 4, 5)
    - `torque_constant` 0.25 N m/A: NEMA-17 class stepper, ~0.4 N m holding torque at 1.5-1.7 A.
    - `pulley_radius` 0.006 m: 12 mm spool.
    - `current_limit` 1.5 A: the rating of such a motor; max tension 62.5 N.
    - `motor_time_constant` 0.01 s: current/torque rise of a chopper driver plus tendon take-up
      (first-order lag; estimate). Current-driven mode only.
    - `pretension_current` 0.0 A: bias current added to every motor (stiffens nothing in this
      linear model, but keeps tendons taut; default off as in the paper).
    - `tendon_stiffness` 5000 N/m: series stiffness of the tendon path (tendon stretch, spool
      slack, the wrist seen through the tendon) in the position-driven mode of the rig's
      steppers, `T = clip(k_s (x - x_0), 0, T_max)`; the rig's `TendonStepperMap` estimate
      (5 N/mm, to be calibrated on the rig, rig/WEIGHTS.md).
    - `tendon_slack_length` 0.0005 m: wound-in tendon length `x_0` at which a tendon is just taut
      (the rig's `pretension_offset_mm`, 0.5 mm, an estimate).

    Environment
    - `gravity` (3,) m/s^2 in the wrist frame (x along the axis, y radial, z dorsal); seed zero
      (the paper's simulation reports no gravity load), credible
      `gravity_vector("horizontal_palm_down")` = (0, 0, -9.81). `FOREARM_ORIENTATIONS` names the
      others; `WristParams.preset(name, forearm=...)` picks one.
    """

    disc_radius: Float[ArrayLike, ""] = _default(_DISC_RADIUS)
    disc_thickness: Float[ArrayLike, ""] = _default(_DISC_THICKNESS)
    disc_spacing: Float[ArrayLike, "5"] = _default(_D["disc_spacing"])
    tendon_offset: Float[ArrayLike, ""] = _default(0.015)
    spring_stiffness: Float[ArrayLike, "5"] = _default(_D["spring_stiffness"])
    youngs_modulus: Float[ArrayLike, ""] = _default(_D["youngs_modulus"])
    shear_modulus: Float[ArrayLike, ""] = _default(_D["shear_modulus"])
    area: Float[ArrayLike, ""] = _default(_D["area"])
    second_moment: Float[ArrayLike, ""] = _default(_D["second_moment"])
    shear_coefficient: Float[ArrayLike, ""] = _default(_D["shear_coefficient"])
    density: Float[ArrayLike, ""] = _default(_D["density"])
    disc_mass: Float[ArrayLike, ""] = _default(_DISC_MASS)
    disc_inertia: Float[ArrayLike, ""] = _default(
        _DISC_MASS * (3 * _DISC_RADIUS**2 + _DISC_THICKNESS**2) / 12
    )
    hand_mass: Float[ArrayLike, ""] = _default(0.35)
    hand_com_offset: Float[ArrayLike, ""] = _default(0.07)
    hand_inertia: Float[ArrayLike, ""] = _default(1.0e-3)
    damping_alpha: Float[ArrayLike, ""] = _default(_D["damping_alpha"])
    damping_beta: Float[ArrayLike, ""] = _default(2e-4)
    torque_constant: Float[ArrayLike, ""] = _default(0.25)
    pulley_radius: Float[ArrayLike, ""] = _default(0.006)
    current_limit: Float[ArrayLike, ""] = _default(1.5)
    motor_time_constant: Float[ArrayLike, ""] = _default(0.01)
    pretension_current: Float[ArrayLike, ""] = _default(0.0)
    gravity: Float[ArrayLike, "3"] = _default(_D["gravity"])
    marker_offset: Float[ArrayLike, ""] = _default(0.030)
    tendon_stiffness: Float[ArrayLike, ""] = _default(5000.0)
    tendon_slack_length: Float[ArrayLike, ""] = _default(0.0005)

    @classmethod
    def preset(cls, name: str, *, forearm: str | None = None, **changes) -> WristParams:
        """A named parameter set of `PRESETS` (`"seed"` or `"credible"`), optionally with the
        forearm orientation (a key of `FOREARM_ORIENTATIONS`, sets `gravity`) and further
        field changes."""
        if name not in PRESETS:
            raise ValueError(f"preset must be one of {sorted(PRESETS)}, got {name!r}")
        values = dict(PRESETS[name])
        if forearm is not None:
            values["gravity"] = gravity_vector(forearm)
        values.update(changes)
        return cls().replace(**values)

    def __check_init__(self):
        shapes = {"disc_spacing": (5,), "spring_stiffness": (5,), "gravity": (3,)}
        nonneg = {"damping_alpha", "damping_beta", "pretension_current", "tendon_slack_length"}
        for name in self.__dataclass_fields__:
            value = getattr(self, name)
            if isinstance(value, jax.core.Tracer):
                continue
            arr = np.asarray(value)
            want = shapes.get(name, ())
            if arr.shape != want:
                raise ValueError(f"WristParams.{name} must have shape {want}, got {arr.shape}")
            if not np.issubdtype(arr.dtype, np.number):
                raise ValueError(f"WristParams.{name} must be numeric, got dtype {arr.dtype}")
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"WristParams.{name} must be finite, got {arr}")
            if name == "gravity":
                continue
            if name in nonneg:
                if np.any(arr < 0):
                    raise ValueError(f"WristParams.{name} must be >= 0, got {arr}")
            elif np.any(arr <= 0):
                raise ValueError(f"WristParams.{name} must be > 0, got {arr}")
        if not isinstance(self.pretension_current, jax.core.Tracer) and not isinstance(
            self.current_limit, jax.core.Tracer
        ):
            if np.asarray(self.pretension_current) >= np.asarray(self.current_limit):
                raise ValueError("WristParams.pretension_current must be below current_limit")

    def replace(self, **changes) -> WristParams:
        """A copy with some fields changed (validated like the constructor)."""
        fields = {name: getattr(self, name) for name in self.__dataclass_fields__}
        unknown = set(changes) - set(fields)
        if unknown:
            raise ValueError(f"WristParams has no field(s) {sorted(unknown)}")
        # plain numbers, lists and tuples (as in `PRESETS`) become float arrays, like the
        # defaults; arrays and tracers pass through
        plain = (int, float, list, tuple)
        fields.update(
            {
                k: np.asarray(v, dtype=float)
                if isinstance(v, plain) and not isinstance(v, bool)
                else v
                for k, v in changes.items()
            }
        )
        return WristParams(**fields)

    @property
    def length(self) -> Float[Array, ""]:
        """Wrist length from the platform to disc 5 (m)."""
        return jnp.sum(jnp.asarray(self.disc_spacing))

    @property
    def max_tension(self) -> Float[Array, ""]:
        """Tendon tension at the current limit (N)."""
        return self.torque_constant * self.current_limit / self.pulley_radius  # pyright: ignore[reportReturnType]


def segment_properties(params: WristParams) -> dict[str, Float[Array, "5"]]:
    """Per-segment beam properties (each of shape (5,)): `length` (m), `EI` (N m^2),
    `kGA` (N), `EA` (N), `rhoA` (kg/m), `rhoI` (kg m). See the module docstring."""
    k = jnp.asarray(params.spring_stiffness)
    length = jnp.asarray(params.disc_spacing)
    ei = k * length
    scale = ei / (params.youngs_modulus * params.second_moment)
    ones = jnp.ones_like(k)
    return dict(
        length=length,
        EI=ei,
        kGA=scale * params.shear_coefficient * params.shear_modulus * params.area,
        EA=scale * params.youngs_modulus * params.area,
        rhoA=ones * params.density * params.area,
        rhoI=ones * params.density * params.second_moment,
    )
