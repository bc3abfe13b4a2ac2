"""The HIL benchmarks: `rig_host_path` (the host's cost of one rig tick) and `hil_emulation`
(the simulator's share of one HIL tick)."""

from __future__ import annotations

import math
import time

import jax
import jax.numpy as jnp
import numpy as np

from softwrist_rig.controller import MLPController
from softwrist_rig.runtime import marker_pose_from_wrist
from softwrist_rig.stepper import TendonStepperMap
from softwrist_rig.tracking import WristPoseEstimator

from .._params import WristParams
from ._scene import (
    DEFAULT_INTRINSICS,
    MARKER_ID,
    MARKER_LENGTH_M,
    MARKER_OFFSET_M,
    TRACKERS,
    ZERO_POSE,
    make_tracker,
)

__all__ = ["bench_hil_emulation", "bench_rig_host_path"]


def _bench_frames(k, d, truth: WristPoseEstimator, n: int, seed: int = 0) -> list[np.ndarray]:
    """`n` 640x480 frames of a smooth wrist motion (+-0.4 rad in both planes, Lissajous)."""
    rng = np.random.default_rng(seed)
    frames = []
    from softwrist_rig.synthetic import render_marker

    for i in range(n):
        s = 2 * math.pi * i / n
        angles = np.array([0.4 * math.sin(s), 0.4 * math.sin(2 * s + 0.5)])
        rv, tv = marker_pose_from_wrist(truth, angles)
        frames.append(render_marker(k, d, rv, tv, MARKER_LENGTH_M, marker_id=MARKER_ID, rng=rng))
    return frames


def bench_rig_host_path(
    params: WristParams | None = None, *, frames: int = 300, repeat: int = 3
) -> dict:
    """Host cost of one rig tick (`softwrist_rig.runtime.benchmark_host_path`): 640x480 frame ->
    detect + pose -> wrist state -> MLP (the shipped NeuroController exported for 100 Hz) ->
    tendon model -> SET_TARGETS frame bytes; no camera I/O, no sleeping.

    Options: `default` (full-frame MarkerTracker, edge refinement: the baseline), `subpix`,
    `roi` (RoiTracker + edges: identical poses) and `roi-subpix`; `frames` frames of a smooth
    motion, each timed `repeat` times. **Returns** the `softwrist bench` keys for `roi`
    (`warm_s` = its median, `cold_s` = its first tick on a fresh tracker, `baseline_s` = the
    default tracker's median, `ratio` = baseline / ours), `p50_s`/`p99_s`, the target (2 ms
    p99) and `options`: per option p50/p99 (s) and the worst angle error (deg)."""
    from softwrist_rig.runtime import benchmark_host_path

    from .._export import controller_to_spec
    from ..controllers import load_neuro_controller

    params = WristParams() if params is None else params
    k, d = DEFAULT_INTRINSICS
    truth = WristPoseEstimator(ZERO_POSE, marker_offset_m=MARKER_OFFSET_M)
    images = _bench_frames(k, d, truth, frames)
    spec = controller_to_spec(load_neuro_controller(None, params), dt=0.01)
    stepper = TendonStepperMap()
    options = {}
    cold = None
    for name in TRACKERS:
        trk = make_tracker(k, d, name)
        first = benchmark_host_path(trk, truth, MLPController(spec), stepper, images[:1], repeat=1)
        t = benchmark_host_path(trk, truth, MLPController(spec), stepper, images, repeat=repeat)
        errs, prev = [], None
        for i, img in enumerate(images[:: max(1, frames // 60)]):
            pose = trk.estimate(img, prev)
            if pose is not None:
                prev = pose
                s = 2 * math.pi * (i * max(1, frames // 60)) / frames
                want = np.array([0.4 * math.sin(s), 0.4 * math.sin(2 * s + 0.5)])
                errs.append(float(np.max(np.abs(truth.estimate(pose).angles_rad - want))))
        options[name] = {
            "p50_s": float(np.median(t)), "p99_s": float(np.percentile(t, 99)),
            "max_angle_error_deg": math.degrees(max(errs)) if errs else None,
        }  # fmt: skip
        if name == "roi":
            cold = float(first[0])
    ours, base = options["roi"], options["default"]
    return {
        "cold_s": cold,
        "warm_s": ours["p50_s"],
        "baseline_s": base["p50_s"],
        "ratio": base["p50_s"] / ours["p50_s"],
        "p50_s": ours["p50_s"],
        "p99_s": ours["p99_s"],
        "target_p99_s": 2e-3,
        "ours": "roi",
        "baseline": "default",
        "options": options,
    }


def bench_hil_emulation(params: WristParams | None = None, *, ticks: int = 300) -> dict:
    """The simulator's share of one 200 Hz HIL tick (`softwrist rig sim --rate 200`): advance the
    plant 5 ms (5 substeps of the position-driven mode) and render the 640x480 frame of the
    marker where it has put it; no firmware, tracker or controller.

    **Ours:** `EmulatedWrist.step` (one compiled program, flat vectors in and out) and the HIL
    camera (`SyntheticCamera(noise_frames=HIL_NOISE_FRAMES)`: noise from a bank drawn once, only
    the marker's box computed). **Baseline:** the same advance through the module's
    `filter_jit` (`softwrist.hil._bridge._advance`, state and outputs leaf by leaf) and a fresh
    noise draw per frame, as the HIL ran before 2026-12-20. Both over the same `ticks` ticks of
    a smooth tension ramp. **Returns** `warm_s`/`baseline_s` (p50 per tick), `ratio`,
    `cold_s` (the compile of ours, `EmulatedWrist.warm_up`, plus its first tick), `p99_s`, and per part
    (`plant`, `render`) p50 of ours and of the baseline."""
    from softwrist_rig.synthetic_camera import SyntheticCamera

    from ._bridge import EmulatedWrist, _advance
    from ._run import HIL_NOISE_FRAMES

    params = WristParams() if params is None else params
    k, d = DEFAULT_INTRINSICS
    truth = WristPoseEstimator(ZERO_POSE, marker_offset_m=MARKER_OFFSET_M)
    wrist = EmulatedWrist(params)
    tension0 = np.array([6.0, 3.0, 5.0, 2.0])
    tensions = [tension0 + 0.5 * math.sin(2 * math.pi * i / ticks) for i in range(ticks)]

    def run(fast: bool) -> tuple[np.ndarray, np.ndarray, float]:
        state = wrist.init(tension0)
        plant_state, t_prev = state.plant, jnp.asarray(tension0)
        pose = {"v": marker_pose_from_wrist(truth, np.zeros(2))}
        cam = SyntheticCamera(k, d, MARKER_LENGTH_M, lambda: pose["v"], marker_id=MARKER_ID,
                              seed=1, noise_frames=HIL_NOISE_FRAMES if fast else 0)  # fmt: skip
        t_plant, t_render = np.zeros(ticks), np.zeros(ticks)
        for i, tension in enumerate(tensions):
            t0 = time.perf_counter()
            if fast:
                state, out = wrist.step(state, tension, 5 * (i + 1))
                angles = np.asarray(out.angles)
            else:
                t_new = jnp.asarray(tension)
                plant_state, out = _advance(
                    wrist, plant_state, t_prev, t_new, jnp.asarray(5, jnp.int32)
                )
                t_prev = t_new
                angles = np.asarray(out.angles)
            t1 = time.perf_counter()
            pose["v"] = marker_pose_from_wrist(truth, angles)
            cam.read()
            t_plant[i], t_render[i] = t1 - t0, time.perf_counter() - t1
        return t_plant, t_render, float(t_plant[0] + t_render[0])

    t0 = time.perf_counter()
    wrist.warm_up()  # the compile of ours, counted in its cold time
    compile_s = time.perf_counter() - t0
    z = jnp.zeros(4)
    jax.block_until_ready(_advance(wrist, wrist.plant.init(), z, z, jnp.asarray(5, jnp.int32)))
    p_ours, r_ours, first = run(True)
    cold = compile_s + first
    p_base, r_base, _ = run(False)
    ours, base = p_ours + r_ours, p_base + r_base
    return {
        "cold_s": cold,
        "warm_s": float(np.median(ours)),
        "baseline_s": float(np.median(base)),
        "ratio": float(np.median(base) / np.median(ours)),
        "p99_s": float(np.percentile(ours, 99)),
        "parts": {
            "plant": {"ours_s": float(np.median(p_ours)), "baseline_s": float(np.median(p_base))},
            "render": {"ours_s": float(np.median(r_ours)), "baseline_s": float(np.median(r_base))},
        },
    }
