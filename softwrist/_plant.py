"""The wrist plant: a five-segment Timoshenko cantilever in two bending planes plus compression.

**Model.** Each spring segment is one Timoshenko element (see `_beam.py`, properties from
`segment_properties`), the discs are lumped masses and rotary inertias at the nodes, the hand is
a rigid body on disc 5 with its centre of mass `hand_com_offset` beyond it. Bending in plane 0
(radial +, displacement along y) and plane 1 (extension +, along z) is uncoupled for the
axisymmetric springs and uses the same 10-dof matrices; compression uses 5 axial bar dofs.
Damping is Rayleigh (`alpha M + beta K`). Small-strain dynamics (the paper's linear Timoshenko
model); the disc poses are reconstructed from the nodal rotations and strains with exact
constant-curvature ("helicoidal") kinematics, so a pure tendon moment gives an exact circular
arc with tip angle `M sum(1/k)` at any amplitude.

**Time integration.** The structure is linear and classically damped, so we diagonalise it once
per parameter set (M-orthonormal modes) and integrate each mode *exactly* over a control tick:
the tendon moment inside a tick is the motor lag's exponential `m_cmd + (m_0 - m_cmd) e^{-t/tau}`
and external loads are held (zero-order hold), so the update of every mode is a fixed 2x2 map
plus two input columns, from the matrix exponential of a 4x4 augmented system. Why this choice:

- exact for any tick length, so unconditionally stable at 1 kHz although the stiffest mode is
  near 1 kHz, and identical under `vmap` for every member (no adaptive step, no `while_loop`);
- a step is a few elementwise operations on `(2, 10)` and `(5,)` arrays, which keeps 5000-tick
  episodes and 1024-member sweeps cheap;
- differentiable in the parameters through `eigh` and `expm` (distinct modes), so gradients with
  respect to `spring_stiffness` are exact, not through a solver's adjoint.

The nonlinearities (tendons only pull, current saturation, output kinematics) act at the tick
boundaries, where the controller acts too.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.core
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from ._beam import assemble_chain, generalized_eigh
from ._params import TENDON_DIRECTIONS, WristParams, segment_properties
from ._tendon import tension_from_current, tension_from_position

N_SEG = 5
N_BEND = 2 * N_SEG  # (w, theta) per node, nodes 1..5
N_AX = N_SEG


def _bending_matrices(params: WristParams):
    """Mass and stiffness (10x10) of one bending plane, with discs and hand."""
    seg = segment_properties(params)
    k, m = assemble_chain(seg["length"], seg["EI"], seg["kGA"], seg["rhoA"], seg["rhoI"])
    w_idx = 2 * jnp.arange(N_SEG)
    m = m.at[w_idx, w_idx].add(params.disc_mass)
    m = m.at[w_idx + 1, w_idx + 1].add(params.disc_inertia)
    d = params.hand_com_offset
    mh = params.hand_mass
    # hand centre of mass moves by w5 + d theta5 (small rotations)
    hand = jnp.stack(
        [jnp.stack([mh, mh * d]), jnp.stack([mh * d, mh * d**2 + params.hand_inertia])]
    )
    m = m.at[-2:, -2:].add(hand)
    return k, m


def _axial_matrices(params: WristParams):
    """Mass and stiffness (5x5) of the axial (compression) bars, with discs and hand."""
    seg = segment_properties(params)
    ke = seg["EA"] / seg["length"]
    me = seg["rhoA"] * seg["length"]
    size = N_SEG + 1
    k = jnp.zeros((size, size))
    m = jnp.zeros((size, size))
    i = jnp.arange(N_SEG)
    k = k.at[i, i].add(ke).at[i + 1, i + 1].add(ke).at[i, i + 1].add(-ke).at[i + 1, i].add(-ke)
    m = (
        m.at[i, i]
        .add(me / 3)
        .at[i + 1, i + 1]
        .add(me / 3)
        .at[i, i + 1]
        .add(me / 6)
        .at[i + 1, i]
        .add(me / 6)
    )
    k, m = k[1:, 1:], m[1:, 1:]
    m = m + jnp.diag(jnp.full(N_SEG, params.disc_mass).at[-1].add(params.hand_mass))
    return k, m


def _gravity_loads(params: WristParams):
    """Generalised gravity forces: bending (2 planes, 10) and axial (5,)."""
    g = jnp.asarray(params.gravity)
    seg = segment_properties(params)
    spring_mass = seg["rhoA"] * seg["length"]
    # half of each spring's mass to each of its end nodes (node 0 is the clamp)
    node_mass = (
        params.disc_mass
        + 0.5 * spring_mass
        + 0.5 * jnp.concatenate([spring_mass[1:], jnp.zeros(1)])
    )
    node_mass = node_mass.at[-1].add(params.hand_mass)  # pyright: ignore[reportAttributeAccessIssue]
    f_b = jnp.zeros((2, N_BEND))
    f_b = f_b.at[:, 0::2].set(g[1:, None] * node_mass[None, :])
    f_b = f_b.at[:, -1].add(g[1:] * params.hand_mass * params.hand_com_offset)
    f_a = g[0] * node_mass
    return f_b, f_a


class _Modes(eqx.Module):
    """Modal data of one linear channel: frequencies (rad/s), M-orthonormal shapes (columns),
    modal damping coefficients c_n = alpha + beta omega_n^2 (1/s)."""

    omega: Float[Array, " n"]
    shapes: Float[Array, "dof n"]
    damping: Float[Array, " n"]


def _modes(k, m, alpha, beta) -> _Modes:
    lam, phi = generalized_eigh(k, m)
    omega = jnp.sqrt(jnp.maximum(lam, 0.0))
    return _Modes(omega=omega, shapes=phi, damping=alpha + beta * lam)


class _Discrete(eqx.Module):
    """Exact one-tick update of every mode n:
    (q, v)' = E_n (q, v) + g_const,n u_const,n + g_exp,n u_exp,n."""

    e: Float[Array, "n 2 2"]
    g_const: Float[Array, "n 2"]
    g_exp: Float[Array, "n 2"]


#: Taylor degree and the scaled norm bound of [`_expm`][]: the truncation error of the scaled
#: exponential is at most `0.5**15 / 15! = 2.3e-17`, below float64's rounding
_EXPM_DEGREE = 14
_EXPM_THETA = 0.5
#: the most squarings [`_expm`][] does: a 1-norm up to `0.5 * 2**64`, as `max_squarings=64` of
#: `jax.scipy.linalg.expm` (stiff modes, `c_n dt` and `omega_n^2 dt` of 1e5-1e6 at a 10 ms tick,
#: need ~21; jax's default of 16 gives NaN beyond it)
_EXPM_MAX_SQUARINGS = 64


def _matmul_small(x, y):
    # a broadcast-multiply-reduce, not a dot: a batch of tiny dots is a loop of GEMMs on CPU,
    # this fuses and vectorises over the batch
    return jnp.sum(x[..., :, :, None] * y[..., None, :, :], axis=-2)


def _expm(a: Float[Array, "n k k"]) -> Float[Array, "n k k"]:
    """`expm` of each of a batch of small matrices: scaling and squaring with a Taylor series
    (Moler & Van Loan, "Nineteen dubious ways...", SIAM Review 45, 2003, method 3). Each matrix
    is scaled by `2**-s`, with `s` the least that brings its 1-norm under `_EXPM_THETA`, the
    degree-`_EXPM_DEGREE` series is summed by Horner's rule and squared `s` times. Every
    product is elementwise over the batch, and the squarings run a fixed
    `_EXPM_MAX_SQUARINGS` times (masked per matrix), so the whole is a few fused loops that
    reverse-mode differentiates. It replaces `jax.scipy.linalg.expm`, whose Pade solve and
    squarings are batched tiny dots: 0.9 of the 1.4 ms that building a plant took on this
    project's CPU (tests/test_plant.py checks it against SciPy's `expm`)."""
    k = a.shape[-1]
    norm = jax.lax.stop_gradient(jnp.max(jnp.sum(jnp.abs(a), axis=-2), axis=-1))
    tiny = jnp.finfo(a.dtype).tiny
    s = jnp.clip(jnp.ceil(jnp.log2(jnp.maximum(norm, tiny) / _EXPM_THETA)), 0, _EXPM_MAX_SQUARINGS)
    x = a * jnp.exp2(-s)[:, None, None]
    eye = jnp.broadcast_to(jnp.eye(k, dtype=a.dtype), a.shape)
    r = eye + x / _EXPM_DEGREE
    for j in range(_EXPM_DEGREE - 1, 0, -1):
        r = eye + _matmul_small(x, r) / j

    def square(i, r):
        return jnp.where((i < s)[:, None, None], _matmul_small(r, r), r)

    return jax.lax.fori_loop(0, _EXPM_MAX_SQUARINGS, square, r)


def _discretise(omega, damping, tau, dt) -> _Discrete:
    z = jnp.zeros_like(omega)
    one, minus = jnp.ones_like(omega), jnp.full_like(omega, -1.0 / tau)
    # states (q, v, held input, decaying input e^{-t/tau}), one (4, 4) matrix per mode
    a = jnp.stack(
        [
            jnp.stack([z, one, z, z], -1),
            jnp.stack([-(omega**2), -damping, one, one], -1),
            jnp.stack([z, z, z, z], -1),
            jnp.stack([z, z, z, minus], -1),
        ],
        -2,
    )
    f = _expm(a * dt)
    return _Discrete(e=f[:, :2, :2], g_const=f[:, :2, 2], g_exp=f[:, :2, 3])


# Layout of the stacked modal vector: plane-0 bending modes, plane-1 bending modes, axial modes.
N_MODES = 2 * N_BEND + N_AX
_P0 = slice(0, N_BEND)
_P1 = slice(N_BEND, 2 * N_BEND)
_AX = slice(2 * N_BEND, N_MODES)


def _blocked_affine_recurrence(e, bq, bv, block=None):
    """Solve x_{k+1} = E x_k + b_k (x_0 = 0) for T ticks and m independent 2x2 modes.

    Blocked two-level scan: ticks are split into ~sqrt(T) blocks of ~sqrt(T); each block is
    solved from zero in a short scan vectorised over all blocks, the block boundary states are
    chained in a second short scan, and the boundary contribution E^(j+1) S_i is added back
    elementwise. Sequential depth ~2 sqrt(T) instead of T; the 2x2 products are written out so
    that everything stays elementwise (batched 2x2 dots are slow on CPU).

    **Arguments:** `e` (m, 2, 2); `bq`, `bv` (T, m). **Returns:** `(q, v)`, each (T, m): the
    state after each tick.
    """
    n, m = bq.shape
    if block is None:
        block = max(1, math.ceil(math.sqrt(n)))
    nblocks = -(-n // block)
    pad = nblocks * block - n
    bq = jnp.concatenate([bq, jnp.zeros((pad, m))]).reshape(nblocks, block, m)
    bv = jnp.concatenate([bv, jnp.zeros((pad, m))]).reshape(nblocks, block, m)
    a, b, c, d = e[:, 0, 0], e[:, 0, 1], e[:, 1, 0], e[:, 1, 1]

    def mat(x, y):  # E (x, y) for (nblocks, m) arrays
        return a[None] * x + b[None] * y, c[None] * x + d[None] * y

    def local(carry, inputs):  # within blocks, all blocks at once
        x, y = mat(*carry)
        x, y = x + inputs[0], y + inputs[1]
        return (x, y), (x, y)

    zero = jnp.zeros((nblocks, m))
    _, (lq, lv) = jax.lax.scan(local, (zero, zero), (bq.swapaxes(0, 1), bv.swapaxes(0, 1)))
    # powers E^(j+1), j = 0..block-1, as 4 arrays (block, m)

    def power(carry, _):
        p11, p12, p21, p22 = carry
        nxt = (a * p11 + b * p21, a * p12 + b * p22, c * p11 + d * p21, c * p12 + d * p22)
        return nxt, carry

    _, (p11, p12, p21, p22) = jax.lax.scan(power, (a, b, c, d), None, length=block)

    def chain(s, last):  # S_{i+1} = E^block S_i + L_{i, last}
        sq, sv = s
        nq = p11[-1] * sq + p12[-1] * sv + last[0]
        nv = p21[-1] * sq + p22[-1] * sv + last[1]
        return (nq, nv), s

    z = jnp.zeros(m)
    _, (sq, sv) = jax.lax.scan(chain, (z, z), (lq[-1], lv[-1]))  # starts of blocks (nblocks, m)
    q = lq + p11[:, None] * sq[None] + p12[:, None] * sv[None]
    v = lv + p21[:, None] * sq[None] + p22[:, None] * sv[None]
    q = q.swapaxes(0, 1).reshape(nblocks * block, m)[:n]
    v = v.swapaxes(0, 1).reshape(nblocks * block, m)[:n]
    return q, v


class WristState(eqx.Module):
    """State of the plant.

    - `q`, `v`: modal coordinates and velocities, shape (25,): the 10 bending modes of plane 0,
      the 10 of plane 1, then the 5 axial modes (M-orthonormal, so energy = |v|^2/2 +
      sum(omega^2 q^2)/2). Use [`WristPlant.nodal`][] for physical displacements.
    - `tension`: tendon tensions (N) of tendons 1, 2, 4, 5, shape (4,).
    - `time`: simulated time (s).
    """

    q: Float[Array, "25"]
    v: Float[Array, "25"]
    tension: Float[Array, "4"]
    time: Float[Array, ""]


class WristOutputs(eqx.Module):
    """What the plant shows.

    - `angles` (2,) rad: bending angle of disc 5 in plane 0 (radial +/ulnar -) and plane 1
      (extension +/flexion -), from the direction `d` of disc 5's axis:
      `angle_0 = atan2(d_y, d_x)`, `angle_1 = atan2(d_z, d_x)` (the tracker's definition).
    - `tip_deflection` (2,) m: displacement of disc 5's centre along y and z.
    - `tip_position` (3,) m: position of disc 5's centre (platform centre at the origin).
    - `tension` (4,) N: tendon tensions.
    - `marker_deflection` (2,) m: sideways (y, z) displacement of the point `marker_offset`
      beyond disc 5's centre along its axis, the ArUco marker the camera measures.
    """

    angles: Float[Array, "2"]
    tip_deflection: Float[Array, "2"]
    tip_position: Float[Array, "3"]
    tension: Float[Array, "4"]
    marker_deflection: Float[Array, "2"]


def _rot_apply_e1(psi):
    """R(psi) e1 for rotation vectors psi (..., 3), smooth at psi = 0."""
    sq = jnp.sum(psi**2, axis=-1)
    safe = jnp.where(sq < 1e-12, 1.0, sq)
    ang = jnp.sqrt(safe)
    sinc = jnp.where(sq < 1e-12, 1.0 - sq / 6.0, jnp.sin(ang) / ang)
    c2 = jnp.where(sq < 1e-12, 0.5 - sq / 24.0, (1.0 - jnp.cos(ang)) / safe)
    e1 = jnp.zeros_like(psi).at[..., 0].set(1.0)
    cross1 = jnp.cross(psi, e1)
    cross2 = jnp.cross(psi, cross1)
    return e1 + sinc[..., None] * cross1 + c2[..., None] * cross2


def _rot_matrix(psi):
    """Rotation matrices (..., 3, 3) of rotation vectors (..., 3), smooth at 0."""
    sq = jnp.sum(psi**2, axis=-1)
    safe = jnp.where(sq < 1e-12, 1.0, sq)
    ang = jnp.sqrt(safe)
    sinc = jnp.where(sq < 1e-12, 1.0 - sq / 6.0, jnp.sin(ang) / ang)
    c2 = jnp.where(sq < 1e-12, 0.5 - sq / 24.0, (1.0 - jnp.cos(ang)) / safe)
    x, y, z = psi[..., 0], psi[..., 1], psi[..., 2]
    zero = jnp.zeros_like(x)
    skew = jnp.stack(
        [jnp.stack([zero, -z, y], -1), jnp.stack([z, zero, -x], -1), jnp.stack([-y, x, zero], -1)],
        -2,
    )
    eye = jnp.broadcast_to(jnp.eye(3), skew.shape)
    return eye + sinc[..., None, None] * skew + c2[..., None, None] * (skew @ skew)


def _sinc(x):
    safe = jnp.where(jnp.abs(x) < 1e-6, 1.0, x)
    return jnp.where(jnp.abs(x) < 1e-6, 1.0 - x**2 / 6.0, jnp.sin(safe) / safe)


def _rotation_vectors(theta):
    """Rotation vectors (n, 3) from plane rotations theta (2, n): about +z by theta_0 and about
    -y by theta_1 (small-rotation superposition)."""
    return jnp.stack([jnp.zeros_like(theta[0]), -theta[1], theta[0]], axis=-1)


def angles_from_rotations(theta: Float[ArrayLike, "2"]) -> Float[Array, "2"]:
    """Bending angles (atan2 decomposition of the axis direction) from plane rotations (rad)."""
    # for psi = (0, -theta_1, theta_0): R(psi) e1 = (cos phi, sinc(phi) theta_0, sinc(phi) theta_1)
    # with phi = |theta| (Rodrigues, psi is perpendicular to e1)
    theta = jnp.asarray(theta)
    sq = theta[0] ** 2 + theta[1] ** 2
    small = sq < 1e-12
    phi = jnp.sqrt(jnp.where(small, 1.0, sq))
    sinc = jnp.where(small, 1.0 - sq / 6.0, jnp.sin(phi) / phi)
    cos = jnp.where(small, 1.0 - sq / 2.0, jnp.cos(phi))
    return projection_angles(jnp.stack([cos, sinc * theta[0], sinc * theta[1]]))


def projection_angles(d: Float[ArrayLike, "3"]) -> Float[Array, "2"]:
    """The bending angles of an axis direction `d` (3,): `atan2(d_y, d_x)`, `atan2(d_z, d_x)`
    (the tracker's definition). Where the axis has turned 90 deg or more (`d_x <= 0`), a plane
    whose component is at the rounding level of the whole bend has no bend of its own and gets
    that component itself (~0) instead: at a 90 deg bend of the other plane `d_x` is +-6e-17,
    and `atan2(+-0, -6e-17)` gave the idle plane +-pi, the sign depending on the machine's
    rounding. For `d_x > 0` (every bend below 90 deg) the angles and their gradients are the
    atan2's."""
    d = jnp.asarray(d)
    angles = jnp.stack([jnp.arctan2(d[1], d[0]), jnp.arctan2(d[2], d[0])])
    side = d[1:]
    idle = (jnp.abs(side) <= 1e-12 * jnp.max(jnp.abs(side))) & (d[0] <= 0)
    return jnp.where(idle, side, angles)


def rotations_from_angles(angles: Float[ArrayLike, "2"]) -> Float[Array, "2"]:
    """Inverse of [`angles_from_rotations`][] (for |angles| < 90 deg)."""
    a = jnp.asarray(angles)
    d = jnp.stack([jnp.ones(()), jnp.tan(a[0]), jnp.tan(a[1])])
    d = d / jnp.linalg.norm(d)
    rho_sq = d[1] ** 2 + d[2] ** 2
    safe = jnp.where(rho_sq < 1e-24, 1.0, rho_sq)
    rho = jnp.sqrt(safe)
    phi = jnp.arctan2(rho, d[0])
    scale = jnp.where(rho_sq < 1e-24, 1.0, phi / rho)
    return jnp.stack([d[1], d[2]]) * scale


class WristPlant(eqx.Module):
    """The simulated wrist: structure, tendons, motors, for a fixed control tick `dt`.

    Build it inside your jitted function from the parameters (construction diagonalises the
    structure and discretises it; gradients flow through it):

        plant = WristPlant(params, dt=1e-3)
        state = plant.init()
        state = plant.step(state, currents)        # currents: (4,) A, motors 1, 2, 4, 5
        out = plant.observe(state)                 # angles, tip deflection, disc poses...
        angles = plant.angles(state)               # just the bending angles, cheaper

    `step(state, currents, dt)` with a `dt` other than the plant's recomputes the discretisation
    for that call (exact, but slower). `vector_field` gives the continuous dynamics.
    """

    params: WristParams
    dt: float = eqx.field(static=True)
    bend: _Modes
    axial: _Modes
    omega: Float[Array, "25"]
    damping: Float[Array, "25"]
    disc: _Discrete
    tension_gain: Float[Array, "25 4"]  # modal force per newton of each tendon
    wrench_gain: Float[Array, "25 4"]  # modal force per unit hand wrench component
    gravity: Float[Array, "25"]  # modal gravity force
    lag: Float[Array, ""]

    def __init__(self, params: WristParams, dt: float = 1e-3):
        if not isinstance(params, WristParams):
            raise ValueError(f"params must be a WristParams, got {type(params).__name__}")
        if (
            isinstance(dt, bool)
            or not isinstance(dt, (int, float))
            or not math.isfinite(dt)
            or dt <= 0
        ):
            raise ValueError(f"dt must be a positive finite float (s), got {dt!r}")
        self.params = params
        self.dt = float(dt)
        kb, mb = _bending_matrices(params)
        ka, ma = _axial_matrices(params)
        self.bend = bend = _modes(kb, mb, params.damping_alpha, params.damping_beta)
        self.axial = axial = _modes(ka, ma, params.damping_alpha, params.damping_beta)
        self.omega = jnp.concatenate([bend.omega, bend.omega, axial.omega])
        self.damping = jnp.concatenate([bend.damping, bend.damping, axial.damping])
        self.disc = _discretise(self.omega, self.damping, params.motor_time_constant, self.dt)
        # tendon j: plane moments r * TENDON_DIRECTIONS[j] on theta5, compression on u5
        tip_rot, tip_w = bend.shapes[-1], bend.shapes[-2]
        dirs = params.tendon_offset * jnp.asarray(TENDON_DIRECTIONS)  # (4, 2)
        self.tension_gain = jnp.concatenate(
            [
                tip_rot[:, None] * dirs[None, :, 0],
                tip_rot[:, None] * dirs[None, :, 1],
                -jnp.broadcast_to(axial.shapes[-1][:, None], (N_AX, 4)),
            ]
        )
        lever = tip_w + params.hand_com_offset * tip_rot  # a force at the hand's centre of mass
        zb = jnp.zeros(N_BEND)
        wrench = jnp.stack(
            [
                jnp.concatenate([lever, zb, jnp.zeros(N_AX)]),
                jnp.concatenate([zb, lever, jnp.zeros(N_AX)]),
                jnp.concatenate([tip_rot, zb, jnp.zeros(N_AX)]),
                jnp.concatenate([zb, tip_rot, jnp.zeros(N_AX)]),
            ],
            axis=1,
        )
        self.wrench_gain = wrench
        fb, fa = _gravity_loads(params)
        self.gravity = jnp.concatenate(
            [fb[0] @ bend.shapes, fb[1] @ bend.shapes, fa @ axial.shapes]
        )
        self.lag = jnp.exp(-self.dt / params.motor_time_constant)

    # ---------------------------------------------------------------- dynamics
    def init(self) -> WristState:
        """The wrist at rest and straight, tendons slack (or at pretension)."""
        return WristState(
            q=jnp.zeros(N_MODES),
            v=jnp.zeros(N_MODES),
            tension=tension_from_current(self.params, jnp.zeros(4)),
            time=jnp.zeros(()),
        )

    def _held_force(self, tension, wrench):
        f = self.tension_gain @ tension + self.gravity
        if wrench is not None:
            f = f + self.wrench_gain @ jnp.asarray(wrench)
        return f

    def step(
        self,
        state: WristState,
        currents: Float[ArrayLike, "4"],
        dt: float | None = None,
        wrench: Float[ArrayLike, "4"] | None = None,
    ) -> WristState:
        """Advance one tick with the motor currents held.

        **Arguments:**

        - `state`: the [`softwrist.WristState`][].
        - `currents`: motor current commands (A) for tendons 1, 2, 4, 5, shape (4,); clipped
          to `[0, current_limit]` after adding the pretension (tendons only pull).
        - `dt`: tick length (s); `None` uses the plant's `dt`.
        - `wrench`: optional external load on the hand's centre of mass, held over the tick:
          `(F_y, F_z, M_0, M_1)` in N and N m (forces along y and z; moments in the sense of
          positive plane-0 and plane-1 rotation).

        **Returns:** the new state.
        """
        disc, lag, h = self._tick(dt)
        t_cmd = tension_from_current(self.params, currents)
        return self._advance(state, t_cmd, state.tension, disc, lag, h, wrench)

    def _tick(self, dt):
        if dt is None or (isinstance(dt, (int, float)) and float(dt) == self.dt):
            return self.disc, self.lag, self.dt
        tau = self.params.motor_time_constant
        disc = _discretise(self.omega, self.damping, tau, dt)
        return disc, jnp.exp(-dt / tau), dt

    def _advance(self, state, t_cmd, t_start, disc, lag, h, wrench):
        # inside the tick the tension is t_cmd + (t_start - t_cmd) e^{-t/tau}: a held part and
        # a decaying part, each with its own exact input column
        u_const = self._held_force(t_cmd, wrench)
        u_exp = self.tension_gain @ (t_start - t_cmd)
        e, gc, ge = disc.e, disc.g_const, disc.g_exp
        q, v = state.q, state.v
        q_new = e[:, 0, 0] * q + e[:, 0, 1] * v + gc[:, 0] * u_const + ge[:, 0] * u_exp
        v_new = e[:, 1, 0] * q + e[:, 1, 1] * v + gc[:, 1] * u_const + ge[:, 1] * u_exp
        tension = t_cmd + (t_start - t_cmd) * lag
        return WristState(q=q_new, v=v_new, tension=tension, time=state.time + h)

    def step_tension(
        self,
        state: WristState,
        tensions: Float[ArrayLike, "4"],
        dt: float | None = None,
        wrench: Float[ArrayLike, "4"] | None = None,
    ) -> WristState:
        """Advance one tick with the tendon tensions (N, tendons 1, 2, 4, 5) held exactly (zero-
        order hold, no motor lag): the input of a tension-controlled or position-driven
        actuator. Tensions are clipped to `[0, max_tension]` (tendons only pull; a stepper
        stalls beyond its holding torque). `dt`, `wrench` as in [`step`][]."""
        disc, lag, h = self._tick(dt)
        t = jnp.clip(jnp.asarray(tensions), 0.0, self.params.max_tension)
        return self._advance(state, t, t, disc, lag, h, wrench)

    def step_position(
        self,
        state: WristState,
        wound_in: Float[ArrayLike, "4"],
        dt: float | None = None,
        wrench: Float[ArrayLike, "4"] | None = None,
    ) -> WristState:
        """Advance one tick in the **position-driven mode** of the rig's steppers: `wound_in`
        (m, tendons 1, 2, 4, 5) is the tendon length each spool has wound in from its homed
        (just slack) position, held over the tick; the tension is
        [`softwrist.tension_from_position`][] `= clip(tendon_stiffness (x - tendon_slack_length),
        0, max_tension)` and is applied without lag ([`step_tension`][]).

        What this mode leaves out (as the HIL bridge `softwrist.hil` does): the change of each tendon's
        path length with the bend (a tendon at offset `r` shortens by about `r theta`), which
        would add a stiffness `tendon_stiffness r^2` per taut tendon about disc 5; the lumped
        `tendon_stiffness` is meant to be calibrated at the working pose."""
        return self.step_tension(state, tension_from_position(self.params, wound_in), dt, wrench)

    def rollout(
        self,
        state: WristState,
        currents: Float[ArrayLike, "T 4"],
        wrench: Float[ArrayLike, "T 4"] | None = None,
        method: str = "parallel",
    ) -> WristState:
        """Open-loop simulation: the states after each of `T` ticks (leaves with a leading `T`).

        `method="sequential"` is a `lax.scan` of [`step`][]. `method="parallel"` gives the same
        states (to rounding; tests/test_plant.py) by exploiting linearity: the tendon lag and
        every mode are affine recurrences with known inputs once the currents are known, so the
        tendon lag is solved with a parallel prefix (`lax.associative_scan`), the tendon and load
        forces of every tick are computed before the modes' recurrence (two products over the
        whole episode), and the recurrence is a blocked two-level scan of depth ~2 sqrt(T): the
        form to differentiate (identification goes through it). With the small-loop option that
        `import softwrist` sets (`softwrist/_xla_flags.py`) the scan of `step` is the faster
        forward run: 0.84-1.0 ms for 5000 ticks against 1.2-2.0 ms for `"parallel"` (2-core CPU,
        2026-12-24); without the option the scan takes 4-9 ms. Only for open loop: a controller in the loop needs `step`.
        """
        currents = jnp.asarray(currents)
        if currents.ndim != 2 or currents.shape[1] != 4:
            raise ValueError(f"currents must have shape (T, 4), got {currents.shape}")
        if method not in ("parallel", "sequential"):
            raise ValueError(f"method must be 'parallel' or 'sequential', got {method!r}")
        if method == "sequential":
            xs = (currents, None if wrench is None else jnp.asarray(wrench))

            def tick(s, x):
                s = self.step(s, x[0], wrench=x[1])
                return s, s

            return jax.lax.scan(tick, state, xs)[1]
        n = currents.shape[0]
        t_cmd = jax.vmap(lambda c: tension_from_current(self.params, c))(currents)  # (T, 4)
        # tension recurrence T_{k+1} = lag T_k + (1 - lag) t_cmd_k
        lag = jnp.broadcast_to(self.lag, (n, 1))

        def compose_scalar(x, y):
            (a1, b1), (a2, b2) = x, y
            return a2 * a1, a2 * b1 + b2

        decay = jnp.broadcast_to(lag, (n, 4))
        drive = (1.0 - lag) * t_cmd
        drive = drive.at[0].add(lag[0] * state.tension)
        _, tension = jax.lax.associative_scan(compose_scalar, (decay, drive))  # T_{k+1}
        tension_before = jnp.concatenate([state.tension[None, :], tension[:-1]], axis=0)
        u_const = t_cmd @ self.tension_gain.T + self.gravity[None, :]
        if wrench is not None:
            u_const = u_const + jnp.asarray(wrench) @ self.wrench_gain.T
        u_exp = (tension_before - t_cmd) @ self.tension_gain.T
        e, gc, ge = self.disc.e, self.disc.g_const, self.disc.g_exp
        # forcing of each tick, (T, 25) per component; the initial state enters the first one
        bq = gc[None, :, 0] * u_const + ge[None, :, 0] * u_exp
        bv = gc[None, :, 1] * u_const + ge[None, :, 1] * u_exp
        bq = bq.at[0].add(e[:, 0, 0] * state.q + e[:, 0, 1] * state.v)
        bv = bv.at[0].add(e[:, 1, 0] * state.q + e[:, 1, 1] * state.v)
        q, v = _blocked_affine_recurrence(e, bq, bv)
        times = state.time + self.dt * jnp.arange(1, n + 1, dtype=state.time.dtype)
        return WristState(q=q, v=v, tension=tension, time=times)

    def vector_field(self, t, state: WristState, args) -> WristState:
        """Continuous-time dynamics `d state / dt` (diffrax signature); `args = (currents,
        wrench)` with `wrench` possibly `None`."""
        currents, wrench = args
        t_cmd = tension_from_current(self.params, currents)
        force = self._held_force(state.tension, wrench)
        return WristState(
            q=state.v,
            v=force - self.omega**2 * state.q - self.damping * state.v,
            tension=(t_cmd - state.tension) / self.params.motor_time_constant,
            time=jnp.ones(()),
        )

    def static_state(
        self, currents: Float[ArrayLike, "4"], wrench: Float[ArrayLike, "4"] | None = None
    ) -> WristState:
        """The equilibrium state under constant currents (A) and hand wrench, with gravity."""
        return self.static_state_tension(tension_from_current(self.params, currents), wrench)

    def static_state_tension(
        self, tensions: Float[ArrayLike, "4"], wrench: Float[ArrayLike, "4"] | None = None
    ) -> WristState:
        """The equilibrium state under constant tendon tensions (4,) N (the position-driven
        actuation of [`step_tension`][]) and hand wrench, with gravity."""
        t = jnp.asarray(tensions, dtype=float)
        q = self._held_force(t, wrench) / self.omega**2
        return WristState(q=q, v=jnp.zeros_like(q), tension=t, time=jnp.zeros(()))

    # ----------------------------------------------------------------- outputs
    def nodal(self, state: WristState):
        """Physical nodal displacements: bending `(2, 10)` = (w1, theta1, ..., w5, theta5) per
        plane (m, rad), axial `(5,)` (m, + = extension)."""
        return self._nodal(state.q)

    def _nodal(self, q):
        phi = self.bend.shapes
        qb = jnp.stack([phi @ q[_P0], phi @ q[_P1]])
        return qb, self.axial.shapes @ q[_AX]

    def tip_rotations(self, state: WristState) -> Float[Array, "2"]:
        """Small-rotation angles theta_5 (rad) of disc 5 per plane: a linear map of the state.
        [`angles_from_rotations`][] turns them into the bending angles."""
        tip_rot = self.bend.shapes[-1]
        return jnp.stack([jnp.sum(tip_rot * state.q[_P0]), jnp.sum(tip_rot * state.q[_P1])])

    def angles(self, state: WristState) -> Float[Array, "2"]:
        """Bending angles (rad) of disc 5, as in [`WristOutputs`][] (cheap: no disc poses)."""
        return angles_from_rotations(self.tip_rotations(state))

    def disc_poses(self, state: WristState) -> tuple[Float[Array, "6 3"], Float[Array, "6 3 3"]]:
        """Positions (m) and orientations of the platform (row 0) and discs 1-5.

        Per segment, constant-curvature ("helicoidal") kinematics: the chord of segment `i`
        points along the chord rotation `phi_i = (w_i - w_{i-1}) / l_i` of the finite-element
        solution (which includes the shear strain) and has length
        `l_i (1 + axial strain) sinc(|delta theta_i| / 2)`. This is an exact circular arc for a
        pure moment at any amplitude and equals the linear Timoshenko displacements to first
        order for any load.
        """
        qb, qa = self.nodal(state)
        theta = jnp.concatenate([jnp.zeros((2, 1)), qb[:, 1::2]], axis=1)  # (2, 6)
        w = jnp.concatenate([jnp.zeros((2, 1)), qb[:, 0::2]], axis=1)
        u = jnp.concatenate([jnp.zeros(1), qa])
        length = jnp.asarray(self.params.disc_spacing)
        stretch = 1.0 + (u[1:] - u[:-1]) / length
        chord_rot = (w[:, 1:] - w[:, :-1]) / length[None, :]  # (2, 5)
        psi = _rotation_vectors(theta)  # (6, 3)
        dpsi = psi[1:] - psi[:-1]
        # smooth |dpsi| (the tiny offset keeps the gradient finite at zero; sinc'(0) = 0)
        bend = jnp.sqrt(jnp.sum(dpsi**2, axis=-1) + 1e-30)
        chord = (length * stretch * _sinc(0.5 * bend))[:, None]
        chords = chord * _rot_apply_e1(_rotation_vectors(chord_rot))
        pos = jnp.concatenate([jnp.zeros((1, 3)), jnp.cumsum(chords, axis=0)], axis=0)
        return pos, _rot_matrix(psi)

    def observe(self, state: WristState) -> WristOutputs:
        """Bending angles, tip deflection and position, tensions (see [`WristOutputs`][])."""
        pos, rot = self.disc_poses(state)
        d = rot[-1][:, 0]
        angles = projection_angles(d)
        marker = pos[-1, 1:] + self.params.marker_offset * d[1:]
        return WristOutputs(
            angles=angles,
            tip_deflection=pos[-1, 1:],
            tip_position=pos[-1],
            tension=state.tension,
            marker_deflection=marker,
        )

    def marker_deflection_linear(
        self, state: WristState, offset: Float[ArrayLike, ""] | None = None
    ) -> Float[Array, "2"]:
        """Small-displacement sideways position (m, planes 0 and 1) of the point `offset` (m,
        default `params.marker_offset`) beyond disc 5 on its axis, `w_5 + offset theta_5`: the
        linear output map of the measured marker (what `softwrist._lti` uses)."""
        a = self.params.marker_offset if offset is None else offset
        qb, _ = self.nodal(state)
        return qb[:, -2] + a * qb[:, -1]

    def energy(self, state: WristState) -> Float[Array, ""]:
        """Mechanical energy (J): kinetic + elastic, in physical coordinates."""
        kb, mb = _bending_matrices(self.params)
        ka, ma = _axial_matrices(self.params)
        qb, qa = self.nodal(state)
        vb, va = self._nodal(state.v)
        e = 0.5 * jnp.sum((vb @ mb) * vb) + 0.5 * jnp.sum((qb @ kb) * qb)
        return e + 0.5 * va @ ma @ va + 0.5 * qa @ ka @ qa

    def natural_frequencies(self) -> tuple[Float[Array, "10"], Float[Array, "5"]]:
        """Undamped natural frequencies (Hz) of the bending and axial modes."""
        return self.bend.omega / (2 * jnp.pi), self.axial.omega / (2 * jnp.pi)


def _hand_wrench_forces(params: WristParams, wrench) -> Float[Array, "2 10"]:
    """Generalised bending forces (2 planes, 10) of a hand wrench `(F_y, F_z, M_0, M_1)` at the
    hand's centre of mass (as [`WristPlant.step`][]'s `wrench`)."""
    w = jnp.asarray(wrench)
    f = jnp.zeros((2, N_BEND))
    f = f.at[:, -2].set(w[:2]).at[:, -1].set(w[:2] * params.hand_com_offset + w[2:])
    return f


@eqx.filter_jit
def _plant_program(params: WristParams, dt: float) -> WristPlant:
    return WristPlant(params, dt=dt)


def build_plant(params: WristParams, dt: float = 1e-3) -> WristPlant:
    """`WristPlant(params, dt=dt)`, built in one compiled program when called outside a trace.

    Constructed eagerly, a plant costs ~0.25 s of op-by-op dispatch (the FEM assembly, the two
    eigen-decompositions, the discretisation); the program compiles once a session (~1.5 s) and
    then builds one in ~1 ms. Design-time code that builds plants over and over (the output
    zeros' bisection, the loop designs, the figures) calls this. Inside a trace (jit, grad,
    vmap) it is the plain constructor, so gradients and batching are unchanged."""
    if any(isinstance(x, jax.core.Tracer) for x in jax.tree.leaves(params)):
        return WristPlant(params, dt=dt)
    return _plant_program(params, float(dt))


def static_compliance(params: WristParams, wrench: Float[ArrayLike, "4"] | None = None):
    """Static linear response of disc 5's rotation (rad) per plane moment (N m), and the
    rotation (2,) that gravity alone (plus the optional constant hand `wrench`, as in
    [`WristPlant.step`][]) causes."""
    kb, _ = _bending_matrices(params)
    fb, _ = _gravity_loads(params)
    if wrench is not None:
        fb = fb + _hand_wrench_forces(params, wrench)
    kinv_tip = jnp.linalg.solve(kb, jnp.zeros(N_BEND).at[-1].set(1.0))
    theta_g = jnp.linalg.solve(kb, fb.T)[-1]
    return kinv_tip[-1], theta_g


@eqx.filter_jit
def currents_for(
    params: WristParams, angles: Float[ArrayLike, "2"], wrench: Float[ArrayLike, "4"] | None = None
) -> Float[Array, "4"]:
    """Static motor currents (A, motors 1, 2, 4, 5) that hold disc 5 at the bending `angles`
    (rad, planes 0 and 1) — inverse statics, used by the model-based controller.

    The antagonist of each active pair is left slack (minimum-effort solution) and gravity (and
    the optional constant hand `wrench` `(F_y, F_z, M_0, M_1)`, N and N m) is compensated.
    Currents above `current_limit` mean the pose is out of reach; they are returned unclipped
    so the caller can see it. (With both planes loaded the busiest motor carries
    `(|m_0| + |m_1|) / plane_moment_per_amp`, which is also the least any tendon assignment
    can give it, since `i_1 - i_5` is fixed by the two moments.)
    """
    from ._tendon import motor_from_plane_moment

    compliance, theta_g = static_compliance(params, wrench)
    theta = rotations_from_angles(angles)
    moments = (theta - theta_g) / compliance
    return motor_from_plane_moment(params, moments)


def gravity_sag(params: WristParams) -> Float[Array, "2"]:
    """Bending angles (rad, planes 0 and 1) of the uncontrolled wrist (tendons slack) under
    gravity and the hand: the static sag."""
    plant = build_plant(params)
    return plant.observe(plant.static_state(jnp.zeros(4))).angles


#: The motions of the paper (section 5, its fig. of motions): +-45 deg in each plane.
HOLDING_ANGLE = math.radians(45.0)
#: The push of the paper's disturbance test, a human hand on the prosthesis: 2 N (the default of
#: `softwrist.pulse_wrench`).
HOLDING_PUSH = 2.0


def holding_currents(
    params: WristParams, angle: float = HOLDING_ANGLE, push: float = HOLDING_PUSH
) -> dict[str, Float[Array, ""]]:
    """Largest motor current (A) that holds each of the four motions at `angle` (rad) against
    gravity and the worst constant `push` (N) on the hand's centre of mass in the plane of
    the wrist's cross-section (the worst of +-y, +-z), from the linear statics of
    [`currents_for`][]. Keys `radial`, `ulnar`, `extension`, `flexion`; compare with
    `params.current_limit`."""
    pushes = push * jnp.array([[1.0, 0, 0, 0], [-1.0, 0, 0, 0], [0, 1.0, 0, 0], [0, -1.0, 0, 0]])
    targets = {
        "radial": (angle, 0.0),
        "ulnar": (-angle, 0.0),
        "extension": (0.0, angle),
        "flexion": (0.0, -angle),
    }
    out = {}
    for name, target in targets.items():
        tgt = jnp.asarray(target)
        per_push = jax.vmap(lambda w, t=tgt: jnp.max(currents_for(params, t, w)))(pushes)
        out[name] = jnp.max(per_push)
    return out
