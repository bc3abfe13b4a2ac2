"""Controllers: stability in all four directions, steady-state error, disturbance rejection,
the paper's PID gains, the neuro-controller's weight file."""

import json
import os
from typing import final

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import CONTROLLERS, LOOP_DURATION, LOOP_WIDTH

import softwrist as sw
from softwrist import DIRECTIONS, episode_metrics, make_controller
from softwrist import OPPOSITE_DIRECTIONS as OPPOSITE
from softwrist._simulate import (
    make_scenario,
    pulse_wrench,
    simulate_many,
    stack_scenarios,
    step_reference,
)
from softwrist.controllers import (
    MRAC,
    PID,
    AbstractController,
    NeuroController,
    load_neuro_controller,
    save_neuro_controller,
)
from softwrist.controllers.base import plane_commands_from_motor

# the shared closed-loop shape (tests/helpers.py): the pre-roll tests of tests/test_simulate.py
# run their episodes in batches of this width and length too, on the loops compiled here
DURATION = LOOP_DURATION
DT = 1e-3
DIRS = ("radial", "ulnar", "extension", "flexion")


def _batch():
    n = int(DURATION / DT)
    scen = [make_scenario(step_reference(d, 30.0, duration=DURATION, dt=DT)) for d in DIRS]
    push = pulse_wrench(n, DT, force=2.0, direction=OPPOSITE["ulnar"])
    scen.append(make_scenario(step_reference("ulnar", 30.0, duration=DURATION, dt=DT), wrench=push))
    assert len(scen) == LOOP_WIDTH
    return stack_scenarios(scen)


def _member(res, i):
    return res.member(i)


@pytest.fixture(scope="module")
def runs():
    # the mirror and idle-plane checks below presuppose a plant symmetric in both planes: the
    # credible wrist without gravity (with it, extension and flexion differ; the gravity cases
    # are in tests/test_robust.py and tests/test_simulate.py)
    params = sw.WristParams.preset("credible", forearm="none")
    batch = _batch()
    return {
        name: simulate_many(params, make_controller(name, params), batch) for name in CONTROLLERS
    }


# not met on the credible wrist (the default since 2026-12-15; these passed on the seed wrist):
# the networks trained under gravity break the radial/ulnar mirror and move the idle plane. The
# SMC left 2.9e-3 rad (measured on the credible wrist without gravity, the fixture above) until
# its 1 kHz design took a lightly damped surface (zeta 0.05) and its adaptation (2026-12-25);
# since then it meets this, and the push below, which it did not settle before.
# The MRAC met it once its law gained the adaptive bias (the load term of its model): before,
# it settled in 3.75 s.
# nn_ff and nn_adaptive (nn_e2e on a trajectory with a feed-forward) meet it: 0.44-0.45 s,
# <= 1e-9 rad (measured 2026-12-24).
_NOT_MET = {"nn", "nn_lm", "nn_e2e"}


def _cases(names, failing):
    return [
        pytest.param(
            n, marks=pytest.mark.xfail(strict=True, reason="not met on the credible wrist")
        )
        if n in failing
        else n
        for n in names
    ]


@pytest.mark.parametrize("name", _cases(CONTROLLERS, _NOT_MET))
def test_stabilises_all_directions(runs, name):
    res = runs[name]
    for i, d in enumerate(DIRS):
        m = episode_metrics(_member(res, i), DIRECTIONS[d][0])
        # every baseline: settles within 3 s, steady-state error <= 1e-3 rad (issue 3, section 5)
        assert m["settling_time_s"] is not None and m["settling_time_s"] < 3.0, (name, d, m)
        assert m["steady_state_error_rad"] <= 1e-3, (name, d, m)
        # the other plane stays put (the fitted network's small output at zero error moves it
        # by ~3e-5 rad before its integral takes it back)
        other = 1 - DIRECTIONS[d][0]
        idle = np.asarray(res.angles)[i, :, other]
        if name in ("nn_e2e", "nn_ff", "nn_adaptive"):
            # the end-to-end networks drive the step pair to the current limit; the four motors
            # are shared by both planes and clip at [0, limit], so the idle plane's command is
            # clipped too: measured 1.49 deg (nn_e2e) at ~0.2 s, gone by the end (on this plant
            # without gravity, 2026-12-24: 0.107 deg for nn_e2e, nn_ff and nn_adaptive alike)
            assert np.max(np.abs(idle)) < np.radians(2.0) and abs(idle[-1]) < 1e-6
        else:
            assert np.max(np.abs(idle)) < 1e-4
        assert np.all(np.abs(np.asarray(res.plane_current)[i]) <= 1.5 + 1e-12)
    # symmetric plant and (odd) controllers: radial mirrors ulnar; the fitted network is not
    # exactly odd (nonzero output at zero error), so only approximately for nn
    if name in ("nn_e2e", "nn_ff", "nn_adaptive"):
        # trained end to end, these networks are far from odd: the radial and ulnar transients
        # differ by up to 0.050 rad (measured, nn_e2e; 0.111 rad on this plant 2026-12-24,
        # 0.0044 / 0.0047 rad behind the feed-forward); once settled they mirror again
        a, b = np.asarray(res.angles)[0, :, 0], -np.asarray(res.angles)[1, :, 0]
        settled = np.asarray(res.time)[0] > 3.0
        np.testing.assert_allclose(a[settled], b[settled], atol=1e-5)
        assert np.max(np.abs(a - b)) < 0.1
        return
    if name.startswith("nn"):
        np.testing.assert_allclose(
            np.asarray(res.angles)[0, :, 0], -np.asarray(res.angles)[1, :, 0], atol=1e-4
        )
        return
    np.testing.assert_allclose(
        np.asarray(res.angles)[0, :, 0], -np.asarray(res.angles)[1, :, 0], atol=1e-9
    )


@pytest.mark.parametrize("name", CONTROLLERS)
def test_disturbance_rejection(runs, name):
    r = _member(runs[name], 4)
    y, ref, t = r.tip_deflection[:, 0], r.reference_deflection[:, 0], r.time
    pulse = (t >= 2.0) & (t < 2.3)
    band = 0.02 * abs(ref[-1])
    # the push moves the wrist out of the band ...
    assert np.max(np.abs(y[pulse] - ref[pulse])) > band
    # ... and it comes back into the band and stays there for the last second
    assert np.all(np.abs(y[t >= DURATION - 1.0] - ref[t >= DURATION - 1.0]) <= band), name


def test_paper_gains_do_not_stabilise():
    """The published Kp = 100, Ki = 10, Kd = 100 (A/m, A/(m s), A s/m) end in a saturated
    oscillation on our plant (see the PID docstring: non-collocated second mode)."""
    params = sw.WristParams()
    res = simulate_many(params, PID.paper(params), _batch())
    u = np.asarray(res.plane_current)[1, -1000:, 0]
    assert np.max(np.abs(u)) == pytest.approx(1.5)  # saturates late in the episode
    assert episode_metrics(_member(res, 1), 0)["settling_time_s"] is None


def test_plane_commands_inverse():
    u = jnp.array([0.3, -0.2])
    np.testing.assert_allclose(plane_commands_from_motor(sw.plane_to_motor(u)), u, atol=1e-15)


def test_mrac_lyapunov_solution():
    c = MRAC(sw.WristParams())
    w2 = -c.a_m[1, 0]
    # recover P from pb and the (1,1) equation, then check A^T P + P A = -Q
    p12, p22 = c.pb
    p11 = -(c.a_m[1, 1] * p12 + c.a_m[1, 0] * p22)
    p = jnp.array([[p11, p12], [p12, p22]])
    lhs = c.a_m.T @ p + p @ c.a_m
    np.testing.assert_allclose(lhs, -jnp.diag(jnp.array([w2, 1.0])), atol=1e-12)
    assert jnp.all(jnp.linalg.eigvalsh(p) > 0)


def test_mrac_without_feedback_adaptation_adapts_only_the_reference_gain_and_the_load():
    """`MRAC(adapt_feedback=False)` (the rig's design): k_y, k_v stay at their nominal matching
    values while k_r and k_b follow the law; with the default every gain moves."""
    from softwrist.controllers import Observation

    def obs(k):  # a moving measurement, so that every regressor is nonzero
        return Observation(
            reference=jnp.array([0.01, -0.005]), reference_rate=jnp.zeros(2),
            reference_accel=jnp.zeros(2), reference_angle=jnp.zeros(2),
            measurement=jnp.array([0.004, 0.002]) * (1 + 0.1 * k),
        )  # fmt: skip

    moved = {}
    for adapt in (True, False):
        c = MRAC(sw.WristParams(), dt=0.01, adapt_feedback=adapt)
        state = c.init()
        for k in range(20):
            _, state = c.step(state, obs(k))
        theta, theta0 = np.asarray(state.law.theta), np.asarray(c.theta0)
        moved[adapt] = np.abs(theta - theta0) > 1e-9
    assert moved[True].all()
    assert not moved[False][:, :2].any() and moved[False][:, 2:].all()
    with pytest.raises(ValueError, match="adapt_feedback must be True or False"):
        MRAC(sw.WristParams(), adapt_feedback=1)  # type: ignore[arg-type]


def test_neuro_file_roundtrip(tmp_path):
    c = NeuroController(jax.random.PRNGKey(3), features="error")
    path = tmp_path / "w.eqx"
    save_neuro_controller(path, c, note="test")
    d = load_neuro_controller(path)
    assert d.features == "error" and d.layer_sizes == [1, 5, 7, 10, 1]
    for a, b in zip(jax.tree.leaves(c), jax.tree.leaves(d)):
        np.testing.assert_array_equal(a, b)
    assert not any(n.startswith(".neuro-") for n in os.listdir(tmp_path))  # no temp file left


def test_neuro_file_errors(tmp_path):
    c = NeuroController(jax.random.PRNGKey(0))
    good = tmp_path / "good.eqx"
    save_neuro_controller(good, c)
    head, rest = good.read_bytes().split(b"\n", 1)
    cfg = json.loads(head)
    for key, value, msg in [
        ("version", 99, "version"),
        ("layers", [3, 5, 7, 11, 1], "layer sizes"),
        ("format", "x", "not a softwrist"),
    ]:
        bad = dict(cfg, **{key: value})
        p = tmp_path / f"bad_{key}.eqx"
        p.write_bytes(json.dumps(bad).encode() + b"\n" + rest)
        with pytest.raises(ValueError, match=msg):
            load_neuro_controller(p)
    p = tmp_path / "trunc.eqx"
    p.write_bytes(head + b"\n" + rest[: len(rest) // 2])
    with pytest.raises(ValueError, match="do not match"):
        load_neuro_controller(p)
    p = tmp_path / "garbage.eqx"
    p.write_bytes(b"\x80\x81garbage")
    with pytest.raises(ValueError, match="not a softwrist"):
        load_neuro_controller(p)
    with pytest.raises(ValueError, match="features"):
        NeuroController(jax.random.PRNGKey(0), features="pd")


def test_point_network_is_the_network_fed_the_point(tmp_path):
    """A network of a point on the hand (`offset` > 0) is the same network fed
    `point_observation`, tick by tick; it is saved as version 2 with its offset and loads
    back the same, and the files that would run it on the wrong output are refused."""
    from softwrist.controllers import Observation, point_observation

    a = 0.09
    disc5 = NeuroController(jax.random.PRNGKey(4), dt=0.01)
    point = NeuroController(jax.random.PRNGKey(4), dt=0.01, offset=a)
    assert point.offset == a and disc5.offset == 0.0
    rng = np.random.default_rng(0)
    s1, s2 = point.init(), disc5.init()
    z = jnp.zeros(2)
    for _ in range(12):
        obs = Observation(reference=jnp.array([-0.02, 0.0]), reference_rate=z, reference_accel=z,
                          reference_angle=jnp.array([-0.5, 0.0]),
                          measurement=jnp.asarray(1e-3 * rng.normal(size=2)),
                          orientation=jnp.asarray(1e-2 * rng.normal(size=2)))  # fmt: skip
        u1, s1 = point.step(s1, obs)
        u2, s2 = disc5.step(s2, point_observation(obs, a))
        np.testing.assert_array_equal(np.asarray(u1), np.asarray(u2))
    # the point moved the error: the disc-5 network on the raw observation commands otherwise
    u4, _ = disc5.step(disc5.init(), obs)
    u5, _ = point.step(point.init(), obs)
    assert float(jnp.max(jnp.abs(u4 - u5))) > 1e-6
    path = tmp_path / "point.eqx"
    save_neuro_controller(path, point, note="t")
    head, rest = path.read_bytes().split(b"\n", 1)
    cfg = json.loads(head)
    assert cfg["version"] == 2 and cfg["offset"] == a
    back = load_neuro_controller(path)
    assert back.offset == a
    for x, y in zip(jax.tree.leaves(point), jax.tree.leaves(back)):
        np.testing.assert_array_equal(x, y)
    save_neuro_controller(tmp_path / "disc5.eqx", disc5)
    old = json.loads((tmp_path / "disc5.eqx").read_bytes().split(b"\n", 1)[0])
    assert old["version"] == 1 and "offset" not in old
    for change, msg in [
        ({"version": 1}, "version-1 file has no 'offset'"),
        ({"offset": 0.0}, "must be a number of metres"),
        ({"offset": -0.1}, "must be a number of metres"),
        ({"offset": "0.09"}, "must be a number of metres"),
    ]:
        bad = tmp_path / "bad.eqx"
        bad.write_bytes(json.dumps(dict(cfg, **change)).encode() + b"\n" + rest)
        with pytest.raises(ValueError, match=msg):
            load_neuro_controller(bad)
    bad.write_bytes(json.dumps({k: v for k, v in cfg.items() if k != "offset"}).encode()
                    + b"\n" + rest)  # fmt: skip
    with pytest.raises(ValueError, match="must be a number of metres"):
        load_neuro_controller(bad)
    with pytest.raises(ValueError, match="offset must be"):
        NeuroController(jax.random.PRNGKey(0), offset=0.6)
    with pytest.raises(ValueError, match="orientation"):
        point.step(point.init(), eqx.tree_at(lambda o: o.orientation, obs, None,
                                             is_leaf=lambda x: x is None))  # fmt: skip


def test_network_products_agree():
    """`TanhMLP.products`: the broadcast-sum and the matrix-product layers are one network, for
    one input and under `vmap`; `with_products` switches every network of a controller and
    keeps its weights; an unknown form is refused."""
    from softwrist.controllers import TanhMLP, with_products

    c = load_neuro_controller()
    d = with_products(c, "dot")
    assert c.mlp.products == "sum" and d.mlp.products == "dot"
    assert all(a is b for a, b in zip(jax.tree.leaves(c), jax.tree.leaves(d)))
    x = jnp.asarray(np.random.default_rng(0).normal(size=(64, 3)))
    for f in (lambda n: n(x[0]), lambda n: jax.vmap(n)(x)):
        a, b = f(c.mlp), f(d.mlp)
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-15)
        assert np.max(np.abs(a)) > 1e-3  # a live output, not zero
    with pytest.raises(ValueError, match="products"):
        with_products(c, "einsum")
    with pytest.raises(ValueError, match="products"):
        TanhMLP(layers=c.mlp.layers, activations=c.mlp.activations, products="x")


def test_shipped_weights_load():
    c = load_neuro_controller()
    assert c.features == "pid" and c.layer_sizes == [3, 5, 7, 10, 1] and c.dt == 1e-3


@pytest.mark.parametrize("kw", [{"dt": 0.0}, {"tau_d": -1.0}, {"kp": float("nan")}])
def test_pid_bad_arguments(kw):
    with pytest.raises(ValueError):
        PID(**kw)


@final
class _Echo(AbstractController):
    # returns the reference it is given, and keeps the whole observation as its state
    dt: float = eqx.field(static=True)

    def init(self):
        z = jnp.zeros(2)
        return sw.controllers.Observation(z, z, z, z, z)

    def step(self, state, obs):
        return obs.reference, obs


def test_smoothed_reference_is_the_critically_damped_step_from_the_first_measurement():
    """`SmoothedReference` hands its controller the exact solution of `y'' = w^2 (r - y) - 2 w
    y'` from rest at the first measurement, `y = r + (m0 - r)(1 + w t) e^(-w t)`, its
    derivative `-(m0 - r) w^2 t e^(-w t)` and the model's `y''`; later measurements do not
    move it and are passed on as they are."""
    from softwrist.controllers import SmoothedReference

    dt, w = 0.01, 3.0
    ctrl = SmoothedReference(_Echo(dt=dt), omega=w)
    r = jnp.array([0.02, -0.01])
    m0 = jnp.array([-0.003, 0.001])
    state = ctrl.init()
    step = eqx.filter_jit(ctrl.step)
    rng = np.random.default_rng(0)
    for k in range(300):
        t = k * dt
        meas = m0 if k == 0 else jnp.asarray(rng.normal(0.0, 0.01, 2))
        obs = sw.controllers.Observation(r, jnp.zeros(2), jnp.zeros(2), 5 * r, meas)
        u, state = step(state, obs)
        seen = state.inner
        y = r + (m0 - r) * (1 + w * t) * np.exp(-w * t)
        rate = -(m0 - r) * w**2 * t * np.exp(-w * t)
        np.testing.assert_allclose(seen.reference, y, rtol=0, atol=1e-14)
        np.testing.assert_allclose(u, y, rtol=0, atol=1e-14)
        np.testing.assert_allclose(seen.reference_rate, rate, rtol=0, atol=1e-13)
        np.testing.assert_allclose(
            seen.reference_accel, w**2 * (r - y) - 2 * w * rate, rtol=0, atol=1e-12
        )
        np.testing.assert_array_equal(seen.measurement, meas)
        np.testing.assert_array_equal(seen.reference_angle, 5 * r)


def test_smoothed_reference_bad_input():
    from softwrist.controllers import SmoothedReference

    with pytest.raises(ValueError, match="inner must be a controller"):
        SmoothedReference(PID(dt=1e-3).__dict__)  # type: ignore[arg-type]
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(ValueError, match="omega"):
            SmoothedReference(PID(dt=1e-3), omega=bad)
    with pytest.raises(ValueError, match="zeta"):
        SmoothedReference(PID(dt=1e-3), zeta=0.0)


@final
class _Zero(AbstractController):
    dt: float = eqx.field(static=True)

    def init(self):
        return jnp.zeros(())

    def step(self, state, obs):
        return jnp.zeros(2), state


def _model_response(model, u_of_tick, y0, n, dt):
    # the nominal model y'' + a1 y' + a0 (y - y_g) = b u with u held over each tick, stepped
    # exactly (scipy's matrix exponential, independent of the controller's own)
    import scipy.linalg

    a0, a1, b = float(model.a0), float(model.a1), float(model.b)
    yg = np.asarray(model.gravity_offset, dtype=float)
    big = np.zeros((3, 3))
    big[:2, :2] = [[0.0, 1.0], [-a0, -a1]]
    big[1, 2] = 1.0
    f = scipy.linalg.expm(big * dt)
    x = np.stack([np.asarray(y0, dtype=float), np.zeros(2)])
    ys = []
    for k in range(n):
        ys.append(x[0].copy())
        x = f[:2, :2] @ x + np.outer(f[:2, 2], b * u_of_tick(k, x[0]) + a0 * yg)
    return np.array(ys)


def test_smoothed_reference_feedforward_inverts_the_nominal_model():
    """With a controller that adds nothing, `SmoothedReference(feedforward=params)`'s current
    alone drives the nominal first-mode model (stepped exactly with the current held over each
    tick) along the trajectory to 3e-5 of the step, where without it the model does not
    move."""
    from softwrist.controllers import SmoothedReference, nominal_model

    p, dt = sw.WristParams(), 1e-3
    model = nominal_model(p)
    ctrl = SmoothedReference(_Zero(dt=dt), omega=12.0, feedforward=p)
    step = eqx.filter_jit(ctrl.step)
    r = np.array([0.03, -0.02])  # well inside the current limit
    y0 = np.asarray(model.gravity_offset)  # at rest with no current
    state = ctrl.init()
    desired = []

    def u_of_tick(k, y):
        nonlocal state
        desired.append(np.asarray(state.x[0]) if k else y.copy())
        obs = sw.controllers.Observation(
            jnp.asarray(r), jnp.zeros(2), jnp.zeros(2), jnp.zeros(2), jnp.asarray(y)
        )
        u, state = step(state, obs)
        assert np.all(np.abs(np.asarray(u)) < p.current_limit)  # not limited
        return np.asarray(u)

    y = _model_response(model, u_of_tick, y0, 1000, dt)
    err = np.abs(y - np.array(desired))
    # measured 4.5e-7 m on this 3 cm step (1.5e-5 of it); evaluated at the tick's start
    # instead of its middle, the held current lags by half a tick and the lightly damped mode
    # (zeta 0.05) builds that up to 1.8e-4 m
    assert err.max() <= 3e-5 * np.abs(r - y0).max(), err.max()
    assert np.abs(y[-1] - r).max() < 1e-3 * np.abs(r - y0).max()
    # without it, the model does not move
    bare = _model_response(model, lambda k, y: np.zeros(2), y0, 1000, dt)
    assert np.abs(bare[-1] - r).max() > 0.9 * np.abs(r - y0).min()
