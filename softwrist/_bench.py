"""Benchmarks behind `softwrist bench`: ratios against a baseline measured in the same run.

Each entry reports `cold_s` (first call: tracing + compilation + run), `warm_s` (median of
repeated calls after `block_until_ready`), `baseline_s` (the reference implementation, warm
where it has a warm-up) and `ratio` (baseline / warm, so larger is better, except for
`grad_vs_forward`, where it is gradient time / forward time and smaller is better).
"""

from __future__ import annotations

import time
from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from ._params import TENDON_DIRECTIONS, WristParams
from ._plant import (
    WristPlant,
    _axial_matrices,
    _bending_matrices,
    _gravity_loads,
    angles_from_rotations,
    currents_for,
)
from ._xla_flags import small_loop_flag_active

EPISODE_S = 5.0
DT = 1e-3


def _block(x):
    return jax.tree_util.tree_map(
        lambda a: a.block_until_ready() if hasattr(a, "block_until_ready") else a, x
    )


def _warm_times(fn: Callable, *args, repeats: int) -> list[float]:
    """Seconds of `repeats` calls of `fn(*args)`, each until its result is ready."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        _block(fn(*args))
        times.append(time.perf_counter() - t0)
    return times


def _time(fn: Callable, *args, repeats: int = 5) -> tuple[float, float]:
    t0 = time.perf_counter()
    _block(fn(*args))
    cold = time.perf_counter() - t0
    return cold, float(np.median(_warm_times(fn, *args, repeats=repeats)))


def _input_sequence(n: int, params: WristParams) -> np.ndarray:
    """Open-loop motor currents (A): a 30 deg-class ulnar pull with a flexion wobble, on top of
    the currents that hold the wrist straight against gravity (`currents_for(params, 0)`;
    without them the credible wrist, under gravity, sags past 100 deg in this episode)."""
    t = np.arange(n) * DT
    ulnar = 0.2 * (t > 0.1)
    flex = 0.1 * (1 + np.sin(2 * np.pi * 0.7 * t))
    hold = np.asarray(currents_for(params, np.zeros(2)))
    return np.stack([np.zeros(n), flex, ulnar, ulnar + flex], axis=1) + hold


def episode(params: WristParams, currents: jax.Array, method: str = "parallel") -> jax.Array:
    """Open-loop episode: bending angles (T, 2) for held currents (T, 4) at 1 kHz.

    `method` is [`softwrist.WristPlant.rollout`][]'s: `"parallel"`, the modes' recurrence as a
    blocked two-level scan; `"sequential"`, a `lax.scan` of `step` with the angles mapped after
    the loop (from the evening of 2026-12-24; that morning, a scan of the modes' recurrence
    alone with the forces computed before it). `"step"`: a `lax.scan` of `step` recording the
    (linear) tip rotations. All give the same angles to rounding.
    """
    plant = WristPlant(params, dt=DT)
    if method != "step":
        return jax.vmap(plant.angles)(plant.rollout(plant.init(), currents, method=method))

    def body(state, current):
        state = plant.step(state, current)
        return state, plant.tip_rotations(state)

    theta = jax.lax.scan(body, plant.init(), currents)[1]
    return jax.vmap(angles_from_rotations)(theta)


def _numpy_model(params: WristParams) -> dict:
    """The assembled mass and stiffness matrices as numpy arrays (built before timing)."""
    kb, mb = (np.asarray(a) for a in _bending_matrices(params))
    ka, ma = (np.asarray(a) for a in _axial_matrices(params))
    gb, ga = (np.asarray(a) for a in _gravity_loads(params))  # zero where gravity is off
    return dict(kb=kb, mb=mb, ka=ka, ma=ma, gb=gb, ga=ga)


def _numpy_episode(
    params: WristParams, currents: np.ndarray, model: dict | None = None
) -> np.ndarray:
    """The same equations in numpy, integrated with scipy's solve_ivp (RK45) across the whole
    episode with the inputs held per tick; returns the plane rotations of disc 5 (T, 2)."""
    import scipy.integrate

    model = _numpy_model(params) if model is None else model
    kb, mb, ka, ma = model["kb"], model["mb"], model["ka"], model["ma"]
    gb, ga = model["gb"], model["ga"]
    alpha, beta = float(params.damping_alpha), float(params.damping_beta)
    minv_b, minv_a = np.linalg.inv(mb), np.linalg.inv(ma)
    cb, ca = alpha * mb + beta * kb, alpha * ma + beta * ka
    tau = float(params.motor_time_constant)
    # the tendon law in numpy (as `tension_from_current`), so no JAX work is timed here
    i_cmd = np.clip(currents + float(params.pretension_current), 0.0, float(params.current_limit))
    t_cmd = float(params.torque_constant) * i_cmd / float(params.pulley_radius)
    n = currents.shape[0]
    nb, na = kb.shape[0], ka.shape[0]

    def rhs(t, y):
        k = min(int(t / DT), n - 1)
        qb = y[: 2 * nb].reshape(2, nb)
        vb = y[2 * nb : 4 * nb].reshape(2, nb)
        qa, va = y[4 * nb : 4 * nb + na], y[4 * nb + na : 4 * nb + 2 * na]
        tension = y[4 * nb + 2 * na :]
        m = float(params.tendon_offset) * (TENDON_DIRECTIONS.T @ tension)
        fb = gb.copy()
        fb[:, -1] += m
        fa = ga.copy()
        fa[-1] -= tension.sum()
        ab = (fb - qb @ kb.T - vb @ cb.T) @ minv_b.T
        aa = minv_a @ (fa - ka @ qa - ca @ va)
        dt_ = (t_cmd[k] - tension) / tau
        return np.concatenate([vb.ravel(), ab.ravel(), va, aa, dt_])

    y0 = np.zeros(4 * nb + 2 * na + 4)
    t_eval = (np.arange(n) + 1) * DT
    sol = scipy.integrate.solve_ivp(
        rhs, (0.0, n * DT), y0, method="RK45", t_eval=t_eval, rtol=1e-6, atol=1e-9, max_step=DT
    )
    qb = sol.y[: 2 * nb].reshape(2, nb, -1)
    return qb[:, -1, :].T


def bench_episode(params: WristParams, method: str = "parallel") -> dict:
    n = int(EPISODE_S / DT)
    currents = jnp.asarray(_input_sequence(n, params))
    from ._simulate import COMPILER_OPTIONS  # no YNNPACK fusions (see there)

    fn = eqx.filter_jit(lambda p, c: episode(p, c, method), compiler_options=COMPILER_OPTIONS)
    cold, warm = _time(fn, params, currents, repeats=20)
    model = _numpy_model(params)
    currents_np = np.asarray(currents)
    t0 = time.perf_counter()
    ref = _numpy_episode(params, currents_np, model)
    baseline = time.perf_counter() - t0
    # the baseline integrates the same equations (RK45, rtol 1e-6): the angles agree (compared
    # as angles: the map from the plane rotations is not one to one past ~90 deg)
    ref_angles = np.asarray(jax.vmap(angles_from_rotations)(jnp.asarray(ref)))
    agree = float(np.max(np.abs(np.asarray(fn(params, currents)) - ref_angles)))
    return dict(
        cold_s=cold,
        warm_s=warm,
        baseline_s=baseline,
        ratio=baseline / warm,
        max_abs_diff_vs_baseline_rad=agree,
    )


def bench_sweep(params: WristParams, members: int = 1024) -> dict:
    n = int(EPISODE_S / DT)
    currents = jnp.asarray(_input_sequence(n, params))
    rng = np.random.default_rng(0)
    scales = rng.uniform(0.5, 1.5, size=(members, 5))
    stiff = jnp.asarray(scales * np.asarray(params.spring_stiffness)[None, :])

    def final_angles(k):  # the whole episode's angles (T, 2) for one stiffness vector
        p = eqx.tree_at(lambda q: q.spring_stiffness, params, k)
        # a scan of step: under vmap its per-tick working set stays in cache, where the
        # parallel rollout's (T, 25) input forces per member do not (256 members, chunks of
        # 32, 2026-12-24: 0.36 s against 0.79 s parallel, and 0.62 s for that morning's
        # sequential rollout, which computed the forces first too)
        return episode(p, currents, "step")

    # members in chunks of 32 (lax.map over vmapped chunks): the per-tick working set stays in
    # cache; one vmap over all 1024 is ~3x slower on this CPU
    chunk = 32 if members % 32 == 0 else 1
    from ._simulate import COMPILER_OPTIONS  # no YNNPACK fusions (see there)

    sweep = jax.jit(
        lambda s: jax.lax.map(jax.vmap(final_angles), s.reshape(-1, chunk, 5)).reshape(
            members, n, 2
        ),
        compiler_options=COMPILER_OPTIONS,
    )
    cold, warm = _time(sweep, stiff, repeats=3)
    single = jax.jit(final_angles, compiler_options=COMPILER_OPTIONS)
    _block(single(stiff[0]))
    t0 = time.perf_counter()
    for k in range(members):
        _block(single(stiff[k]))
    baseline = time.perf_counter() - t0
    return dict(cold_s=cold, warm_s=warm, baseline_s=baseline, ratio=baseline / warm)


def bench_grad(params: WristParams) -> dict:
    n = int(EPISODE_S / DT)
    currents = jnp.asarray(_input_sequence(n, params))
    target = jnp.zeros((n, 2)).at[:, 0].set(-0.5)

    def loss(k):  # through the rollout's default (parallel) method, as identify runs it
        p = eqx.tree_at(lambda q: q.spring_stiffness, params, k)
        return jnp.mean((episode(p, currents, "parallel") - target) ** 2)

    k0 = jnp.asarray(params.spring_stiffness)
    fwd = jax.jit(loss)
    grad = jax.jit(jax.grad(loss))
    _, warm_f = _time(fwd, k0, repeats=10)
    cold, warm_g = _time(grad, k0, repeats=10)
    return dict(cold_s=cold, warm_s=warm_g, baseline_s=warm_f, ratio=warm_g / warm_f)


BENCHMARKS = {
    "episode_5s_1khz": bench_episode,
    "episode_5s_1khz_sequential": lambda p: bench_episode(p, "sequential"),
    "episode_5s_1khz_step": lambda p: bench_episode(p, "step"),
    "sweep_1024": bench_sweep,
    "grad_vs_forward": bench_grad,
}


def run_benchmarks(names=None, progress=None) -> dict:
    """Run the named benchmarks (default: all) in float64 and return their results, each with
    `xla_small_loops` (whether `XLA_FLAGS` carries the small-loop option)."""
    params = WristParams()
    table = {**BENCHMARKS, **_extra_benchmarks()}
    names = list(table) if names is None else list(names)
    unknown = set(names) - set(table)
    if unknown:
        raise ValueError(f"unknown benchmark(s) {sorted(unknown)}; known: {sorted(table)}")
    # every entry says whether XLA compiled small loops as one function (softwrist/_xla_flags.py)
    small_loops = small_loop_flag_active()
    results = {}
    for name in names:
        if progress is not None:
            progress(name)
        results[name] = {**table[name](params), "xla_small_loops": small_loops}
    return results


def _extra_benchmarks() -> dict:
    """Benchmarks defined next to what they measure (imported lazily: the rig path needs
    OpenCV and softwrist_rig)."""
    from .hil import bench_hil_emulation, bench_rig_host_path

    return {"rig_host_path": bench_rig_host_path, "hil_emulation": bench_hil_emulation}


# ------------------------------------------------------------------ closed loop and sweeps
# (issue 10: the shipped network in the loop, vmapped/sharded sweeps, float32)
def _closed_loop_setup(
    params: WristParams, controller: str = "nn_e2e", duration: float = EPISODE_S
):
    from ._simulate import make_scenario, step_reference
    from .sweep._controllers import make_controller

    ctrl = make_controller(controller, params)
    scen = make_scenario(step_reference("ulnar", 30.0, duration=duration))
    return ctrl, scen


def bench_closed_loop(params: WristParams) -> dict:
    """A 5 s closed-loop episode at 1 kHz with the shipped `nn_e2e` network (`simulate`);
    baseline: the same loop stepped from Python, one jitted tick (plant step + observe +
    controller) per call."""
    from ._simulate import simulate

    ctrl, scen = _closed_loop_setup(params)
    cold, warm = _time(lambda: simulate(params, ctrl, scen), repeats=20)
    plant = WristPlant(params, dt=DT)
    from ._simulate import reference_deflection
    from ._tendon import plane_to_motor
    from .controllers import Observation

    r = jnp.asarray(reference_deflection(params, scen.reference[-1]))

    @jax.jit
    def tick(s, c):
        o = Observation(reference=r, reference_rate=jnp.zeros(2), reference_accel=jnp.zeros(2),
                        reference_angle=scen.reference[-1], measurement=plant.observe(s).tip_deflection)  # fmt: skip
        u, c = ctrl.step(c, o)
        return plant.step(s, plane_to_motor(u)), c

    s, c = plant.init(), ctrl.init()
    _block(tick(s, c))
    n = scen.reference.shape[0]
    t0 = time.perf_counter()
    for _ in range(n):
        s, c = tick(s, c)
    _block(s)
    baseline = time.perf_counter() - t0
    return dict(
        cold_s=cold, warm_s=warm, baseline_s=baseline, ratio=baseline / warm, target_warm_s=2e-3
    )


def _sweep_scenarios(params: WristParams, members: int, duration: float = EPISODE_S, seed: int = 0):
    """One shared scenario (the 30 deg ulnar step) and per-member stiffness factors (M, 5)."""
    from ._simulate import make_scenario, step_reference

    rng = np.random.default_rng(seed)
    base = make_scenario(step_reference("ulnar", 30.0, duration=duration))
    return base, jnp.asarray(rng.uniform(0.5, 1.5, size=(members, 5)))


def _member_fn(params, ctrl, base):
    """The sweep benchmarks' baseline: one closed-loop member as `simulate` runs it (its plant
    built inline, the network's broadcast sums). `run(scale (5,))` gives its tip deflection
    (T, 2)."""
    from ._simulate import simulate

    def run(scale):
        scen = eqx.tree_at(lambda s: s.stiffness_scale, base, scale)
        return simulate(params, ctrl, scen).tip_deflection

    return run


def _sweep_runner(params, ctrl, base, chunk: int, devices: int = 1):
    """What `softwrist sweep` runs for closed-loop members: their plants built first on one
    device (`_plants_many`), then the episodes in chunks of `chunk` per device (`lax.map` over
    vmapped chunks), the member axis sharded over the first `devices` devices, the networks'
    layers as matrix products and `BATCH_COMPILER_OPTIONS`. `run(scales (M, 5))` gives the tip
    deflection (M, T, 2) of every member."""
    from ._simulate import BATCH_COMPILER_OPTIONS, _plants_many_jit, _simulate
    from .controllers import with_products

    ctrl = with_products(ctrl, "dot")

    def one(plant, scale):
        scen = eqx.tree_at(lambda s: s.stiffness_scale, base, scale)
        return _simulate(plant, ctrl, scen, 1).tip_deflection

    def per_device(plants, scales):
        m = scales.shape[0]

        def split(x):
            return x.reshape(m // chunk, chunk, *x.shape[1:])

        out = jax.lax.map(lambda a: jax.vmap(one)(*a), (jax.tree.map(split, plants), split(scales)))
        return out.reshape(m, *out.shape[2:])

    mesh = Mesh(np.array(jax.devices()[:devices]), ("members",))
    sharding = NamedSharding(mesh, PartitionSpec("members"))
    episodes = eqx.filter_jit(jax.vmap(per_device), compiler_options=BATCH_COMPILER_OPTIONS)

    def run(scales):
        m = scales.shape[0]
        plants = _plants_many_jit(params, scales, jnp.zeros(m, scales.dtype), None, ctrl.dt, 1)

        def put(x):
            if not eqx.is_array(x):
                return x
            return jax.device_put(x.reshape(devices, m // devices, *x.shape[1:]), sharding)

        out = episodes(jax.tree.map(put, plants), put(scales))
        return out.reshape(m, *out.shape[2:])

    return run


def bench_sweep_closed_loop(params: WristParams, members: int = 1024, chunk: int = 64) -> dict:
    """`sweep_1024` closed loop: 1024 episodes of 5 s (nn_e2e, random per-spring stiffness
    factors in [0.5, 1.5]) as `softwrist sweep` runs them (`_sweep_runner`, one device, chunks
    of 64: on the idle 2-core CPU, 512 members in chunks of 32, 64, 128, 256 took 1.64, 1.60,
    1.66, 1.77 s); baseline: a Python loop of the jitted single episode (`simulate`'s form),
    timed over 64 members and scaled to 1024 (`baseline_members`)."""
    from ._simulate import COMPILER_OPTIONS

    ctrl, _ = _closed_loop_setup(params)
    base, scales = _sweep_scenarios(params, members)
    cold, warm = _time(_sweep_runner(params, ctrl, base, chunk), scales, repeats=3)
    single = jax.jit(_member_fn(params, ctrl, base), compiler_options=COMPILER_OPTIONS)
    _block(single(scales[0]))
    loop_n = min(members, 64)
    t0 = time.perf_counter()
    for k in range(loop_n):
        _block(single(scales[k]))
    baseline = (time.perf_counter() - t0) * members / loop_n
    return dict(cold_s=cold, warm_s=warm, baseline_s=baseline, ratio=baseline / warm, baseline_members=loop_n,
                target_warm_s=0.5, target_ratio=20.0)  # fmt: skip


_SHARD_SCRIPT = """
import json, sys
import jax
jax.config.update("jax_enable_x64", True)
from softwrist._params import WristParams
from softwrist._bench import _closed_loop_setup, _sweep_scenarios, _sweep_runner, _time
members, chunk = int(sys.argv[1]), int(sys.argv[2])
params = WristParams()
ctrl, _ = _closed_loop_setup(params)
base, scales = _sweep_scenarios(params, members)
out = {}
for n in (1, 2):  # the member axis split over n devices, each running its members in chunks
    out[n] = _time(_sweep_runner(params, ctrl, base, chunk, devices=n), scales, repeats=3)
print(json.dumps(out))
"""


def _python_json(code: str, *args: str, env: dict | None = None) -> dict:
    import json
    import os
    import subprocess
    import sys

    full = {**os.environ, **(env or {})}
    proc = subprocess.run(
        [sys.executable, "-c", code, *args], env=full, capture_output=True, text=True, check=False
    )
    if proc.returncode != 0:
        raise RuntimeError(f"benchmark subprocess failed: {proc.stderr.strip().splitlines()[-1:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def bench_sharded(params: WristParams, members: int = 256, chunk: int = 64) -> dict:
    """256 closed-loop members sharded over 2 host devices (`NamedSharding` on a 2-device
    `Mesh`) against the same on 1 device, in a subprocess with
    `XLA_FLAGS=--xla_force_host_platform_device_count=2`. `ratio` = 1-device / 2-device time."""
    out = _python_json(_SHARD_SCRIPT, str(members), str(chunk),
                       env={"XLA_FLAGS": "--xla_force_host_platform_device_count=2", "JAX_PLATFORMS": "cpu"})  # fmt: skip
    (_, w1), (c2, w2) = out["1"], out["2"]
    return dict(
        cold_s=c2, warm_s=w2, baseline_s=w1, ratio=w1 / w2, members=members, target_ratio=1.6
    )


_F32_SCRIPT = """
import json, sys
import jax, numpy as np
from softwrist._params import WristParams
from softwrist._bench import _closed_loop_setup, _time
from softwrist._simulate import simulate
params = WristParams()
ctrl, scen = _closed_loop_setup(params)
cold, warm = _time(lambda: simulate(params, ctrl, scen), repeats=20)
tip = np.asarray(simulate(params, ctrl, scen).tip_deflection)
assert tip.dtype == np.float32
np.save(sys.argv[1], tip.astype(np.float64))
print(json.dumps({"cold": cold, "warm": warm}))
"""


def bench_float32(params: WristParams) -> dict:
    """The closed-loop episode of `closed_loop_5s_1khz` in float32 (a subprocess without
    `jax_enable_x64`) against float64: `ratio` = float64 / float32 warm time, and the largest
    difference of the tip deflection (m) and its relative size."""
    import os
    import tempfile

    from ._simulate import simulate

    ctrl, scen = _closed_loop_setup(params)
    _, warm64 = _time(lambda: simulate(params, ctrl, scen), repeats=20)
    tip64 = np.asarray(simulate(params, ctrl, scen).tip_deflection)
    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, "tip32.npy")
        out = _python_json(_F32_SCRIPT, path, env={"JAX_ENABLE_X64": "0"})
        tip32 = np.load(path)
    err = float(np.max(np.abs(tip32 - tip64)))
    return dict(cold_s=out["cold"], warm_s=out["warm"], baseline_s=warm64, ratio=warm64 / out["warm"],
                max_abs_error_m=err, max_rel_error=err / float(np.max(np.abs(tip64))))  # fmt: skip


def _best(fn: Callable, *args, repeats: int = 30) -> float:
    """The fastest of `repeats` warm calls (s): a floor is a minimum, not a median."""
    _block(fn(*args))
    return min(_warm_times(fn, *args, repeats=repeats))


def bench_scan_floor(params: WristParams) -> dict:
    """What a `lax.scan` tick costs on this machine before any physics, against which the
    2 ms target for the 7000-tick closed-loop episode (2 s held pre-roll + 5 s) is judged:
    2 ms / 7000 = 0.29 us a tick. Per-tick times (us, best of 30) of 7000-tick scans:

    - `empty_us`: a scalar recurrence, one output per tick (the loop's own cost);
    - `modal_update_us`: [`softwrist.WristPlant.step`][] alone (the exact modal update of
      25 modes: per-mode 2 x 2, the two 25 x 4 input products, the tension lag; currents in,
      the state q out): the least a tick of this plant does;
    - `closed_loop_us`: `closed_loop_5s_1khz`'s episode per tick (`simulate`, nn_e2e).

    `warm_s` is the closed-loop episode, `baseline_s` the modal update's 7000 ticks and
    `ratio` = closed-loop / modal-update time (how far the whole tick is from its plant's
    floor)."""
    from ._simulate import simulate

    n = 7000
    plant = WristPlant(params, dt=DT)
    currents = jnp.asarray(_input_sequence(n, params))

    @jax.jit
    def empty(c):
        return jax.lax.scan(lambda x, ci: (0.999 * x + ci[0], x), jnp.zeros(()), c)[1]

    @jax.jit
    def modal(c):
        def body(state, current):
            state = plant.step(state, current)
            return state, state.q

        return jax.lax.scan(body, plant.init(), c)[1]

    ctrl, scen = _closed_loop_setup(params)
    t0 = time.perf_counter()
    _block(simulate(params, ctrl, scen))
    cold = time.perf_counter() - t0
    t_empty, t_modal = _best(empty, currents), _best(modal, currents)
    t_loop = _best(lambda: simulate(params, ctrl, scen))
    ticks = scen.reference.shape[0] + round(float(scen.hold) / DT)  # pre-roll + step: 7000
    return dict(
        cold_s=cold, warm_s=t_loop, baseline_s=t_modal, ratio=t_loop / t_modal,
        empty_us=1e6 * t_empty / n, modal_update_us=1e6 * t_modal / n,
        closed_loop_us=1e6 * t_loop / ticks, target_us=1e6 * 2e-3 / ticks,
    )  # fmt: skip


def bench_identify(params: WristParams, duration: float = EPISODE_S) -> dict:
    """`softwrist identify` of a 5 s camera-like log (a PID step on springs at 0.8, 0.5 mm
    noise; global factor and damping): the fit as shipped, Levenberg-Marquardt on the
    residual's materialised forward-mode Jacobian, against the baseline of optimistix's own
    `jax.linearize` path (whose `J^T r` is a transposed program). Cold includes compiling;
    `estimate_difference` is the two fits' largest log-parameter difference."""
    from ._compare import comparison_scenarios
    from ._simulate import simulate_many
    from .controllers import make_controller
    from .identify import _fit, log_data, measured_log

    batch = comparison_scenarios("ulnar", 30.0, stiffness_scale=0.8, duration=duration)
    episode_ = simulate_many(params, make_controller("pid", params), batch).member(0)
    data, timing = _fit._arrays([log_data(measured_log(episode_, 5e-4, 0, params=params))])
    names = _fit.parameter_names(False, False)
    theta0 = jnp.zeros(len(names))

    def fit(jacobian):
        return _fit._solve(theta0, data, params, names, timing, None, jnp.zeros(()), _fit.FIT_RTOL, 100,
                           jacobian)  # fmt: skip

    cold, warm = _time(fit, "forward", repeats=3)
    base_cold, base_warm = _time(fit, "linearize", repeats=3)
    ours, theirs = (np.asarray(fit(j)[0]) for j in ("forward", "linearize"))
    return dict(cold_s=cold, warm_s=warm, baseline_cold_s=base_cold, baseline_s=base_warm,
                ratio=base_warm / warm, cold_ratio=base_cold / cold,
                stiffness_scale=float(np.exp(ours[0])),
                estimate_difference=float(np.max(np.abs(ours - theirs))))  # fmt: skip


BENCHMARKS.update({
    "identify_5s": bench_identify,
    "closed_loop_5s_1khz": bench_closed_loop,
    "sweep_1024_closed_loop": bench_sweep_closed_loop,
    "sweep_sharded_2_vs_1": bench_sharded,
    "closed_loop_float32": bench_float32,
    # last: its closed loop is closed_loop_5s_1khz's program, so run before that one it would
    # leave it only a warm "cold" time
    "scan_floor": bench_scan_floor,
})  # fmt: skip
