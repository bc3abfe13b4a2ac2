"""Open-loop schedules for the rig: the excitation plans that ``softwrist excite`` writes, read
without JAX or ``softwrist``.

A plan file (``.npz``, no pickle; written by ``softwrist.identify.save_plan``) holds ``time``
(T,) s, ``plane_current`` (T, 2) signed plane currents in A (plane 0 radial +, plane 1
extension +), ``currents`` (T, 4) A, ``segment`` (T,) and ``header`` (UTF-8 JSON bytes:
``{"format": "softwrist-excitation", "version": 1, "dt", "segments", ...}``).

:class:`PlanSchedule` turns it into the callable ``RigRuntime(plan=...)`` takes: ``t -> (2,)``,
the plane current of the sample that ``t`` falls in (zero-order hold on the plan's grid), the
last one after the end. The runtime sends it every tick at the loop's rate, so a plan must be
made at the loop's period (``softwrist excite --dt 0.01 --f-high 20`` for the 100 Hz loop:
the chirp must stay well below the loop's Nyquist frequency); :func:`load_plan` checks it when
given the loop's ``dt``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os

import numpy as np

__all__ = ["PLAN_FORMAT", "PLAN_VERSION", "PlanSchedule", "load_plan"]

PLAN_FORMAT = "softwrist-excitation"
PLAN_VERSION = 1


@dataclasses.dataclass(frozen=True)
class PlanSchedule:
    """An excitation plan as a schedule: `dt` (s), `plane_current` (T, 2) A, `header` (dict)."""

    dt: float
    plane_current: np.ndarray
    header: dict

    @property
    def duration_s(self) -> float:
        """The plan's length (s): T samples of `dt`."""
        return self.plane_current.shape[0] * self.dt

    def __call__(self, t: float) -> np.ndarray:
        """The plane currents (2,) A of the sample `t` (s since the start) falls in."""
        k = min(max(math.floor(t / self.dt + 1e-9), 0), self.plane_current.shape[0] - 1)
        return self.plane_current[k].copy()


def load_plan(
    path: str | os.PathLike,
    *,
    dt: float | None = None,
    current_limit: float | None = None,
) -> PlanSchedule:
    """Read a plan file (module docstring).

    **Arguments:** `dt`: the loop period (s) the plan must have been made for (checked when
    given); `current_limit`: A, every motor current the plan's plane currents make must stay
    within it (checked when given).

    **Raises** ``ValueError("<path>: <field>: <what is wrong>")`` for any file that is not such
    a plan: unreadable or corrupt zip, pickled members, missing or misshaped arrays, non-finite
    currents, another format or version, a `dt` other than the loop's.
    """
    path = os.fspath(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: np.asarray(z[k]) for k in z.files}
    except Exception as e:  # a corrupt zip raises zlib, zipfile and key errors too
        raise ValueError(
            f"{path}: not a readable excitation plan ({type(e).__name__}: {e})"
        ) from None
    try:
        header = json.loads(bytes(data.pop("header").astype(np.uint8)).decode("utf-8"))
    except (KeyError, ValueError, TypeError, UnicodeDecodeError):
        raise ValueError(f"{path}: header: missing or not JSON") from None
    if not isinstance(header, dict):
        raise ValueError(f"{path}: header: not a JSON object")
    if header.get("format") != PLAN_FORMAT or header.get("version") != PLAN_VERSION:
        raise ValueError(f"{path}: header: not a {PLAN_FORMAT} version {PLAN_VERSION} file")
    plan_dt = header.get("dt")
    if isinstance(plan_dt, bool) or not isinstance(plan_dt, (int, float)):
        raise ValueError(f"{path}: header: dt must be a number of seconds, got {plan_dt!r}")
    if not (math.isfinite(plan_dt) and plan_dt > 0):
        raise ValueError(f"{path}: header: dt must be finite and > 0, got {plan_dt!r}")
    u = data.get("plane_current")
    if u is None:
        raise ValueError(f"{path}: plane_current: missing")
    if u.ndim != 2 or u.shape[1] != 2 or u.shape[0] < 1 or u.dtype.kind not in "fi":
        raise ValueError(f"{path}: plane_current: must be (T, 2) numbers, got {u.shape} {u.dtype}")
    u = u.astype(np.float64)
    if not np.all(np.isfinite(u)):
        raise ValueError(f"{path}: plane_current: NaN or inf")
    # the busiest motor of a row carries |u_0| + |u_1| (`controller.plane_to_motor`)
    peak = float(np.max(np.sum(np.abs(u), axis=1)))
    if current_limit is not None and peak > current_limit:
        raise ValueError(
            f"{path}: plane_current: a motor current of {peak:.3g} A exceeds the current limit "
            f"{current_limit:g} A"
        )
    if dt is not None and abs(plan_dt - dt) > 1e-9 * dt:
        raise ValueError(
            f"{path}: header: the plan is sampled every {plan_dt:g} s, the loop runs every {dt:g} s "
            f"(make it for the loop: softwrist excite --dt {dt:g})"
        )
    return PlanSchedule(float(plan_dt), u, header)
