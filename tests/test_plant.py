"""The wrist plant against theory: statics, frequencies, energy, exact discretisation, gradients."""

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg
import scipy.optimize

import softwrist as sw
from softwrist._plant import _bending_matrices

# the analytic references (Timoshenko, energy balance, free decay) are gravity-free: the credible
# wrist with the forearm orientation "none"; gravity has its own tests (tests/test_credible.py)
P = sw.WristParams.preset("credible", forearm="none")
NONUNIFORM = P.replace(spring_stiffness=np.array([1.2, 1.9, 1.5, 0.8, 2.4]))


def _hold(plant, state, currents, n, wrench=None):
    def body(s, _):
        return plant.step(s, currents, wrench=wrench), None

    return jax.lax.scan(body, state, None, length=n)[0]


@eqx.filter_jit
def _static_outputs(params, currents, wrench):
    plant = sw.WristPlant(params)
    return plant.observe(plant.static_state(currents, wrench))


# ------------------------------------------------------------------------------ statics
@pytest.mark.parametrize("params", [P, NONUNIFORM], ids=["uniform", "nonuniform"])
@pytest.mark.parametrize("angle_deg", [10.0, 30.0, 60.0, 90.0])
def test_pure_moment_tip_angle(params, angle_deg):
    # (at exactly 90 deg the idle plane's angle came out as atan2(+-0, -6e-17) = +-pi, on one
    # machine for the nonuniform wrist only, on another for the uniform one:
    # angles_from_rotations now gives an idle plane its own, rounding-level, rotation)
    # the tip rotation of the spring chain under an end moment is M * sum(1/k_i), and with equal
    # springs the discs lie on an exact circular arc
    compliance = float(np.sum(1.0 / np.asarray(params.spring_stiffness)))
    theta = np.deg2rad(angle_deg)
    for plane in (0, 1):
        wrench = jnp.zeros(4).at[2 + plane].set(theta / compliance)
        out = _static_outputs(params, jnp.zeros(4), wrench)
        assert abs(float(out.angles[plane]) - theta) < 1e-9 * theta
        assert abs(float(out.angles[1 - plane])) < 1e-12
        if params is P:
            length = float(P.length)
            np.testing.assert_allclose(
                float(out.tip_position[0]), length * np.sin(theta) / theta, rtol=1e-9
            )
            np.testing.assert_allclose(
                float(out.tip_deflection[plane]), length * (1 - np.cos(theta)) / theta, rtol=1e-9
            )


def _analytic_tip_force(params, force):
    """Linear Timoshenko deflection and rotation of the node-5 dofs of the piecewise cantilever
    under a transverse force at node 5 (integrating M(x)/EI and F/kGA segment by segment)."""
    seg = sw.segment_properties(params)
    lengths = np.asarray(seg["length"])
    ei, kga = np.asarray(seg["EI"]), np.asarray(seg["kGA"])
    total = lengths.sum()
    edges = np.concatenate([[0.0], np.cumsum(lengths)])
    theta = delta = 0.0
    for a, b, e, s in zip(edges[:-1], edges[1:], ei, kga):
        # M(x) = F (L - x); theta = int M/EI; w = int theta dx + int F/kGA dx
        theta += force * ((total - a) ** 2 - (total - b) ** 2) / (2 * e)
        delta += force * ((total - a) ** 3 - (total - b) ** 3) / (3 * e) + force * (b - a) / s
    return delta, theta


@pytest.mark.parametrize("params", [P, NONUNIFORM], ids=["uniform", "nonuniform"])
def test_tip_force_matches_timoshenko_cantilever(params):
    # a force at the hand's centre of mass is a force at disc 5 plus a moment F d
    params = params.replace(hand_com_offset=np.asarray(1e-12))
    plant = sw.WristPlant(params)
    force = 0.8
    qb, _ = plant.nodal(plant.static_state(jnp.zeros(4), jnp.array([force, 0.0, 0.0, 0.0])))
    delta, theta = _analytic_tip_force(params, force)
    np.testing.assert_allclose(float(qb[0, -2]), delta, rtol=1e-9)
    np.testing.assert_allclose(float(qb[0, -1]), theta, rtol=1e-9)
    # shear is a real part of it: Euler-Bernoulli alone would be off by 0.26 % on the credible
    # spring (2.3 % on the seed's), 2.6e6 times the rtol above
    seg = sw.segment_properties(params)
    shear_part = force * float(jnp.sum(seg["length"] / seg["kGA"]))
    assert shear_part / delta > 2e-3


def test_dynamic_run_converges_to_statics():
    params = P.replace(damping_alpha=np.asarray(16.0))
    plant = sw.WristPlant(params)
    currents = sw.currents_for(params, jnp.array([np.deg2rad(-30.0), 0.0]))
    final = _hold(plant, plant.init(), currents, 8000)
    static = plant.static_state(currents)
    np.testing.assert_allclose(
        np.asarray(plant.observe(final).angles), np.asarray(plant.observe(static).angles), atol=1e-8
    )
    np.testing.assert_allclose(float(plant.observe(final).angles[0]), np.deg2rad(-30.0), rtol=1e-8)


def test_currents_for_with_gravity():
    params = P.replace(gravity=np.array([0.0, -9.81, 0.0]))
    plant = sw.WristPlant(params)
    target = jnp.array([np.deg2rad(20.0), np.deg2rad(-15.0)])
    currents = sw.currents_for(params, target)
    assert np.all(np.asarray(currents) >= 0)
    out = plant.observe(plant.static_state(currents))
    # combined bends: plane rotations superpose, the atan2 angles agree to second order
    np.testing.assert_allclose(np.asarray(out.angles), np.asarray(target), atol=2e-3)
    single = plant.observe(plant.static_state(sw.currents_for(params, jnp.array([0.3, 0.0]))))
    np.testing.assert_allclose(float(single.angles[0]), 0.3, rtol=1e-9)


# ------------------------------------------------------------------------ frequencies
def _transfer_matrix_frequencies(params, n_modes):
    """Independent reference: field transfer matrices of each Timoshenko segment (exact
    solution of the segment's ODE by the matrix exponential) and point-mass jumps at the discs
    and hand; clamped at the platform, free beyond the hand. State z = (w, theta, M, V)."""
    seg = {k: np.asarray(v) for k, v in sw.segment_properties(params).items()}
    md, jd = float(params.disc_mass), float(params.disc_inertia)
    mh, d, jh = float(params.hand_mass), float(params.hand_com_offset), float(params.hand_inertia)

    def det(omega):
        w2 = omega**2
        t = np.eye(4)
        for k in range(5):
            a = np.array(
                [
                    [0, 1, 0, 1 / seg["kGA"][k]],
                    [0, 0, 1 / seg["EI"][k], 0],
                    [0, -seg["rhoI"][k] * w2, 0, -1],
                    [-seg["rhoA"][k] * w2, 0, 0, 0],
                ]
            )
            t = scipy.linalg.expm(a * seg["length"][k]) @ t
            mass = np.array([[md, 0.0], [0.0, jd]])
            if k == 4:
                mass = mass + np.array([[mh, mh * d], [mh * d, mh * d * d + jh]])
            jump = np.eye(4)
            # inertia forces of the point masses: [dV, dM] = -omega^2 M_pt [w, theta]
            jump[3, 0:2] = -w2 * mass[0]
            jump[2, 0:2] = -w2 * mass[1]
            t = jump @ t
        # clamped start: w = theta = 0, so the free end sees columns 2, 3 (M0, V0)
        return np.linalg.det(t[2:4, 2:4])

    grid = np.geomspace(1.0, 2 * np.pi * 60.0, 800)  # brackets the two lowest modes
    vals = np.array([det(w) for w in grid])
    roots = []
    for a, b, fa, fb in zip(grid[:-1], grid[1:], vals[:-1], vals[1:]):
        if np.sign(fa) != np.sign(fb):
            roots.append(scipy.optimize.brentq(det, a, b, xtol=1e-12, rtol=1e-14))
        if len(roots) == n_modes:
            break
    return np.array(roots) / (2 * np.pi)


def test_bending_frequencies_against_transfer_matrix():
    # the plant uses one element per spring; its lowest modes (where the discs and hand hold the
    # inertia) agree with the exact segment solution: measured 2e-10 (mode 1), 2e-6 (mode 2)
    plant = sw.WristPlant(NONUNIFORM)
    ours = np.asarray(plant.natural_frequencies()[0])[:2]
    ref = _transfer_matrix_frequencies(NONUNIFORM, 2)
    np.testing.assert_allclose(ours, ref, rtol=2e-5)


# ------------------------------------------------------------------------ energy
def _deflected_state(plant):
    static = plant.static_state(jnp.array([0.0, 0.0, 0.4, 0.4]))
    return eqx.tree_at(lambda s: s.tension, static, jnp.zeros(4))


def test_undamped_free_motion_conserves_energy():
    params = P.replace(damping_alpha=np.asarray(0.0), damping_beta=np.asarray(0.0))
    plant = sw.WristPlant(params)
    state = _deflected_state(plant)
    e0 = plant.energy(state)

    def body(s, _):
        s = plant.step(s, jnp.zeros(4))
        return s, plant.energy(s)

    _, energies = jax.lax.scan(body, state, None, length=10_000)
    drift = float(jnp.max(jnp.abs(energies - e0)) / e0)
    # exact modal propagation: the only error is rounding, ~1e-13 after 10^4 ticks
    assert drift < 1e-10


def test_damped_free_motion_decays():
    plant = sw.WristPlant(P)
    state = _deflected_state(plant)
    e0 = plant.energy(state)

    def body(s, _):
        s = plant.step(s, jnp.zeros(4))
        return s, plant.energy(s)

    _, energies = jax.lax.scan(body, state, None, length=10_000)
    energies = np.asarray(energies)
    assert np.all(np.diff(energies) <= 1e-12 * float(e0))
    assert energies[-1] < 1e-3 * float(e0)


def test_energy_balance_under_load():
    # work done by a held hand force = change of mechanical energy + damping dissipation
    plant = sw.WristPlant(P)
    force = jnp.array([0.5, -0.3, 0.0, 0.0])
    dt_fine = 1e-4
    kb, mb = _bending_matrices(P)
    c = P.damping_alpha * mb + P.damping_beta * kb
    d = float(P.hand_com_offset)

    def body(s, _):
        s_new = plant.step(s, jnp.zeros(4), dt=dt_fine, wrench=force)
        vb, _ = plant._nodal(s_new.v)
        power_damp = jnp.sum((vb @ c) * vb)
        hand_vel = vb[:, -2] + d * vb[:, -1]
        return s_new, (power_damp, jnp.sum(force[:2] * hand_vel))

    state = plant.init()
    final, (p_damp, p_in) = jax.lax.scan(body, state, None, length=20_000)
    # trapezoid from zero velocity at t = 0
    w_in = dt_fine * (jnp.sum(p_in) - 0.5 * p_in[-1])
    w_damp = dt_fine * (jnp.sum(p_damp) - 0.5 * p_damp[-1])
    gained = plant.energy(final) - plant.energy(state)
    np.testing.assert_allclose(float(gained + w_damp), float(w_in), rtol=2e-4)


# ---------------------------------------------------------------- exact discretisation
def test_step_matches_adaptive_ode_solution():
    plant = sw.WristPlant(P, dt=2e-3)
    rng = np.random.default_rng(0)
    currents = jnp.asarray(rng.uniform(0.0, 0.8, size=(20, 4)))
    wrench = jnp.array([0.1, 0.0, 0.0, -0.02])
    term = diffrax.ODETerm(plant.vector_field)

    @jax.jit
    def reference_tick(ref, t0, current):
        # an implicit adaptive solver at tight tolerances across one tick, currents held
        sol = diffrax.diffeqsolve(
            term,
            diffrax.Kvaerno5(),
            t0,
            t0 + plant.dt,
            plant.dt / 10,
            ref,
            args=(current, wrench),
            stepsize_controller=diffrax.PIDController(rtol=1e-11, atol=1e-13),
            max_steps=100_000,
        )
        return jax.tree_util.tree_map(lambda x: x[-1], sol.ys)

    step = jax.jit(lambda s, c: plant.step(s, c, wrench=wrench))
    state = ref = plant.init()
    for k in range(20):
        state = step(state, currents[k])
        ref = reference_tick(ref, k * plant.dt, currents[k])
    for got, want in zip([state.q, state.v, state.tension], [ref.q, ref.v, ref.tension]):
        scale = float(jnp.max(jnp.abs(want)))
        np.testing.assert_allclose(np.asarray(got), np.asarray(want), atol=1e-7 * scale)


def test_step_with_other_dt_equals_two_half_steps():
    plant = sw.WristPlant(P, dt=1e-3)
    state = plant.init()
    currents = jnp.array([0.0, 0.5, 0.0, 0.5])
    one = plant.step(state, currents, dt=2e-3)
    two = plant.step(plant.step(state, currents), currents)
    np.testing.assert_allclose(np.asarray(one.q), np.asarray(two.q), rtol=1e-10, atol=1e-16)


def _mode_matrices(params, dt):
    plant = sw.WristPlant(params, dt=dt)
    tau = float(params.motor_time_constant)
    return np.stack(
        [
            np.array([[0, 1, 0, 0], [-(w**2), -c, 1, 1], [0, 0, 0, 0], [0, 0, 0, -1 / tau]]) * dt
            for w, c in zip(np.asarray(plant.omega), np.asarray(plant.damping))
        ]
    )


@pytest.mark.parametrize(("scale", "dt"), [(0.05, 1e-4), (1.0, 1e-3), (1.0, 1e-2), (20.0, 1e-2)])
def test_mode_exponential_against_scipy(scale, dt):
    # every mode's (4, 4) augmented matrix, soft to stiff (c_n dt up to ~2e3, omega_n^2 dt up
    # to ~2e7 at scale 20 and 10 ms): _expm against scipy's expm, each row to its own norm
    # (entries e^{-c dt} of 1e-40 carry no relative accuracy in either). Measured 2026-12-24:
    # 3e-14 (scale 0.05, 0.1 ms) to 2.3e-9 (scale 20, 10 ms); jax.scipy.linalg.expm, which
    # _expm replaced, is 1e-7-2.6e-7 off at 10 ms
    from softwrist._plant import _expm

    a = _mode_matrices(P.replace(spring_stiffness=P.spring_stiffness * scale), dt)
    want = np.stack([scipy.linalg.expm(m) for m in a])
    got = np.asarray(_expm(jnp.asarray(a)))
    err = np.max(np.abs(got - want) / np.linalg.norm(want, axis=-1, keepdims=True))
    assert err < 1e-8


def test_mode_exponential_derivative_against_finite_differences():
    # the derivative (reverse mode, through the masked squarings) of a smooth functional of the
    # discretisation, against central differences of scipy's expm
    from softwrist._plant import _expm

    a0 = _mode_matrices(P, 1e-3)
    direction = np.random.default_rng(0).normal(size=a0.shape) * np.abs(a0)

    def value(a):
        fs = [scipy.linalg.expm(m) for m in a]
        return sum(float(np.sum(f[:2, :2]) + 1e6 * np.sum(f[:2, 2:])) for f in fs)

    def functional(a):
        f = _expm(a)
        return jnp.sum(f[:, :2, :2]) + 1e6 * jnp.sum(f[:, :2, 2:])

    grad = jax.grad(functional)(jnp.asarray(a0))
    h = 1e-6
    fd = (value(a0 + h * direction) - value(a0 - h * direction)) / (2 * h)
    np.testing.assert_allclose(float(jnp.sum(grad * direction)), fd, rtol=1e-7)


# ----------------------------------------------------------------------- gradients
@jax.jit
def _tip_angle(stiffness):
    params = eqx.tree_at(lambda p: p.spring_stiffness, P, stiffness)
    plant = sw.WristPlant(params)
    currents = jnp.array([0.0, 0.0, 0.3, 0.3])
    final = _hold(plant, plant.init(), currents, 300)
    return plant.observe(final).angles[0]


def test_gradient_wrt_spring_stiffness_matches_finite_differences():
    k0 = jnp.asarray(NONUNIFORM.spring_stiffness)
    grad = np.asarray(jax.jit(jax.grad(_tip_angle))(k0))
    fd = np.zeros(5)
    for i in range(5):
        # the eigen-solver's rounding noise (~1e-11 rad) limits how small the step can be
        h = 1e-4 * float(k0[i])
        fd[i] = (float(_tip_angle(k0.at[i].add(h))) - float(_tip_angle(k0.at[i].add(-h)))) / (2 * h)
    np.testing.assert_allclose(grad, fd, rtol=1e-5)
    assert np.all(np.abs(grad) > 0)


# ------------------------------------------------------------------- transformations
def test_jit_vmap_and_disable_jit():
    currents = jnp.array([0.2, 0.2, 0.0, 0.0])

    def run(stiffness):
        params = eqx.tree_at(lambda p: p.spring_stiffness, P, stiffness)
        plant = sw.WristPlant(params)
        return plant.observe(_hold(plant, plant.init(), currents, 50)).angles

    ks = jnp.asarray(P.spring_stiffness)[None, :] * jnp.array([[0.7], [1.0], [1.3]])
    batched = jax.jit(jax.vmap(run))(ks)
    assert batched.shape == (3, 2)
    single = jax.jit(run)(ks[1])
    np.testing.assert_allclose(np.asarray(batched[1]), np.asarray(single), rtol=1e-12)
    # softer springs bend further under the same currents
    assert float(batched[0, 0]) > float(batched[1, 0]) > float(batched[2, 0]) > 0
    plant = sw.WristPlant(P)
    state = plant.step(plant.init(), currents)
    with jax.disable_jit():
        eager = plant.observe(plant.step(state, currents)).angles
    jitted = jax.jit(lambda s: plant.observe(plant.step(s, currents)).angles)
    np.testing.assert_allclose(np.asarray(eager), np.asarray(jitted(state)), rtol=1e-10)


# ---------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    "field,value",
    [
        ("spring_stiffness", np.array([1.0, 1.0, np.nan, 1.0, 1.0])),
        ("spring_stiffness", np.array([1.0, 1.0, -1.0, 1.0, 1.0])),
        ("spring_stiffness", np.ones(4)),
        ("hand_mass", np.asarray(np.inf)),
        ("disc_radius", np.asarray(-0.01)),
        ("damping_beta", np.asarray(-1.0)),
        ("gravity", np.zeros(2)),
    ],
)
def test_bad_parameters_raise(field, value):
    with pytest.raises(ValueError, match=field):
        P.replace(**{field: value})


def test_bad_plant_arguments_raise():
    with pytest.raises(ValueError, match="dt"):
        sw.WristPlant(P, dt=-1e-3)
    with pytest.raises(ValueError, match="params"):
        sw.WristPlant({"spring_stiffness": 1.0})
    with pytest.raises(ValueError, match="no field"):
        P.replace(spring_stifness=np.ones(5))


def test_tension_never_negative():
    rng = np.random.default_rng(1)
    currents = np.concatenate(
        [rng.normal(0, 5, size=(2000, 4)), np.array([[-1e9, 1e9, -np.inf, np.inf]])]
    )
    tensions = np.asarray(jax.vmap(lambda i: sw.tension_from_current(P, i))(jnp.asarray(currents)))
    assert np.all(tensions >= 0)
    assert np.all(tensions <= float(P.max_tension) * (1 + 1e-12))
    # and inside the plant, through the lag, for random command sequences
    plant = sw.WristPlant(P)

    def body(s, i):
        s = plant.step(s, i)
        return s, s.tension

    _, history = jax.lax.scan(body, plant.init(), jnp.asarray(currents[:-1]))
    assert np.all(np.asarray(history) >= 0)


def test_plane_commands_map_to_paper_pairs():
    # 1+2 radial, 4+5 ulnar, 1+4 extension, 2+5 flexion (columns: tendons 1, 2, 4, 5)
    cases = {
        (1.0, 0.0): [1, 1, 0, 0],
        (-1.0, 0.0): [0, 0, 1, 1],
        (0.0, 1.0): [1, 0, 1, 0],
        (0.0, -1.0): [0, 1, 0, 1],
    }
    for command, motors in cases.items():
        np.testing.assert_array_equal(np.asarray(sw.plane_to_motor(jnp.asarray(command))), motors)
        moment = sw.moments_from_tension(
            P, sw.tension_from_current(P, 0.2 * jnp.asarray(motors, float))
        )
        assert np.sign(float(moment[0])) == np.sign(command[0])
        assert np.sign(float(moment[1])) == np.sign(command[1])
        out = _static_outputs(P, 0.2 * jnp.asarray(motors, float), None)
        np.testing.assert_array_equal(np.sign(np.asarray(out.angles)), np.sign(command))


@pytest.mark.parametrize("method", ["parallel", "sequential"])
def test_rollout_equals_a_scan_of_step(method):
    plant = sw.WristPlant(P.replace(gravity=np.array([0.0, 0.0, -9.81])))
    rng = np.random.default_rng(3)
    currents = jnp.asarray(rng.uniform(-0.2, 0.9, size=(777, 4)))
    wrench = jnp.asarray(rng.normal(0.0, 0.2, size=(777, 4)))
    start = plant.step(plant.init(), currents[0])
    run = jax.jit(lambda s, c, w: plant.rollout(s, c, w, method=method))
    got = run(start, currents, wrench)

    @jax.jit
    def steps(s, c, w):  # the reference: one `step` a tick
        return jax.lax.scan(lambda x, cw: (lambda n: (n, n))(plant.step(x, cw[0], wrench=cw[1])),
                            s, (c, w))[1]  # fmt: skip

    want = steps(start, currents, wrench)
    # measured 2026-12-24, largest difference over the largest value: parallel 5.4e-15 (v).
    # "sequential" is a scan of `step` itself (since the small-loop option made it the faster
    # form), so for it this checks what the method passes on: start, wrench, times
    for a, b in [(got.q, want.q), (got.v, want.v), (got.tension, want.tension),
                 (got.time, want.time)]:  # fmt: skip
        np.testing.assert_allclose(
            np.asarray(a), np.asarray(b), rtol=0, atol=2e-14 * float(jnp.max(jnp.abs(b)))
        )
    with pytest.raises(ValueError, match="currents"):
        plant.rollout(start, jnp.zeros((10, 3)))
    with pytest.raises(ValueError, match="method"):
        plant.rollout(start, jnp.zeros((10, 4)), method="fast")


def test_disc_pose_reconstruction_matches_linear_displacements_for_small_loads():
    # the exact-kinematics disc poses reduce to the finite-element displacements to first order
    params = P.replace(hand_com_offset=np.asarray(1e-12))
    plant = sw.WristPlant(params)
    state = plant.static_state(jnp.zeros(4), jnp.array([0.05, -0.03, 0.0, 0.0]))
    pos, _ = plant.disc_poses(state)
    qb, _ = plant.nodal(state)
    np.testing.assert_allclose(np.asarray(pos[1:, 1]), np.asarray(qb[0, 0::2]), rtol=2e-4)
    np.testing.assert_allclose(np.asarray(pos[1:, 2]), np.asarray(qb[1, 0::2]), rtol=2e-4)
    grad = jax.grad(
        lambda f: plant.disc_poses(plant.static_state(jnp.zeros(4), jnp.array([f, 0.0, 0.0, 0.0])))[
            0
        ][-1, 1]
    )(0.0)
    assert np.isfinite(float(grad)) and float(grad) > 0


def test_cheap_angles_equal_the_full_kinematics():
    plant = sw.WristPlant(P)
    for currents in ([0.0, 0.5, 0.0, 0.5], [0.3, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]):
        state = plant.static_state(jnp.asarray(currents))
        np.testing.assert_allclose(
            np.asarray(plant.angles(state)), np.asarray(plant.observe(state).angles), atol=1e-13
        )
    theta = jnp.array([0.4, -0.7])
    np.testing.assert_allclose(
        np.asarray(sw.rotations_from_angles(sw.angles_from_rotations(theta))),
        np.asarray(theta),
        rtol=1e-12,
    )
