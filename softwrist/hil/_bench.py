"""The `rig_host_path` benchmark: the host's cost of one rig tick."""

from __future__ import annotations

import math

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

__all__ = ["bench_rig_host_path"]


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
