"""Commanded motor current -> tendon tension -> stepper position target (engineering model).

The rig's steppers take *position* targets (rig/PROTOCOL.md, SET_TARGETS), but the controller
commands motor *currents* (paper section 4; ``softwrist._tendon``).  :class:`TendonStepperMap`
bridges the two with a tendon-displacement model:

    i_eff   = clip(i + pretension_current, 0, current_limit)                   A
    T       = torque_constant * i_eff / pulley_radius                          N   (as the plant)
    target  = zero_steps + direction * round(steps_per_mm * (pretension_offset_mm
                                                             + T / tendon_stiffness))   steps

i.e. the motor winds the tendon in until the series compliance of the tendon path (tendon
stretch, spool slack, the wrist springs seen through the tendon) carries the wanted tension.
It is an *engineering model to calibrate on the real rig* (measure tension vs. steps with a
spring scale for each motor, fit `tendon_stiffness` and `pretension_offset_mm`); the defaults
below are estimates, not measurements.  A tension-controlled rig would replace it.

Parameters live in a JSON rig config (:func:`load_rig_config`, :func:`save_rig_config`)::

    {"format": "softwrist-rig-config", "version": 1,
     "tendon_stepper": {"torque_constant": 0.25, ..., "direction": [1, 1, 1, 1]}}
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from pathlib import Path

import numpy as np

from ._atomic import atomic_open

__all__ = ["RIG_CONFIG_FORMAT", "TendonStepperMap", "load_rig_config", "save_rig_config"]

RIG_CONFIG_FORMAT = "softwrist-rig-config"
RIG_CONFIG_VERSION = 1
_INT32 = 2**31 - 1


@dataclasses.dataclass(frozen=True)
class TendonStepperMap:
    """Current (A) -> tension (N) -> step target, per motor (1, 2, 4, 5).

    **Fields** (defaults cite their source):

    - `torque_constant` 0.25 N m/A, `pulley_radius` 0.006 m, `current_limit` 1.5 A,
      `pretension_current` 0 A: as ``softwrist.WristParams`` (NEMA-17 class motor, 12 mm spool).
    - `steps_per_mm` 84.88: 200 full steps x 16 microsteps per turn of a 6 mm radius spool
      (3200 / (2 pi 6 mm)); set to your driver's microstepping.
    - `pretension_offset_mm` 0.5 mm: take-up that makes a slack tendon just taut (estimate).
    - `tendon_stiffness` 5.0 N/mm: series stiffness of the tendon path (estimate; calibrate).
    - `direction`: (4,) +1/-1, the step sign that winds each tendon in.
    - `zero_steps`: (4,) step counts at which each tendon is just slack, counted from the
      firmware's ZERO (0 when the user zeroes with the tendons just slack, the default).
    - `max_abs_steps` 6400: the firmware's absolute limit ``ABS_LIMIT`` (2 spool turns, 75 mm
      of tendon; rig/PROTOCOL.md): no position window may reach beyond it.
    - `limit_margin` 0.1: the position window (:meth:`position_window`) is the largest
      displacement the map can ask (full tension) plus this fraction of it, on the winding
      side, and the same fraction on the other (slack) side; both host and firmware enforce it.
    """

    torque_constant: float = 0.25
    pulley_radius: float = 0.006
    current_limit: float = 1.5
    pretension_current: float = 0.0
    steps_per_mm: float = 3200.0 / (2.0 * math.pi * 6.0)
    pretension_offset_mm: float = 0.5
    tendon_stiffness: float = 5.0
    direction: tuple[int, int, int, int] = (1, 1, 1, 1)
    zero_steps: tuple[int, int, int, int] = (0, 0, 0, 0)
    max_abs_steps: int = 6400
    limit_margin: float = 0.1

    def __post_init__(self):
        for name in ("torque_constant", "pulley_radius", "current_limit", "steps_per_mm",
                     "tendon_stiffness"):  # fmt: skip
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {getattr(self, name)}")
            object.__setattr__(self, name, v)
        for name in ("pretension_current", "pretension_offset_mm", "limit_margin"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be finite and >= 0, got {getattr(self, name)}")
            object.__setattr__(self, name, v)
        direction = _int_tuple(self.direction, "direction", 1)
        if any(d not in (-1, 1) for d in direction):
            raise ValueError(f"direction must be 4 values of +1 or -1, got {self.direction}")
        zero = _int_tuple(self.zero_steps, "zero_steps", _INT32)
        (max_abs,) = _int_tuple((self.max_abs_steps,), "max_abs_steps", _INT32, n=1)
        if max_abs < 1:
            raise ValueError(f"max_abs_steps must be in 1..2^31-1, got {self.max_abs_steps}")
        object.__setattr__(self, "direction", direction)
        object.__setattr__(self, "zero_steps", zero)
        object.__setattr__(self, "max_abs_steps", max_abs)
        lo, hi = self.position_window()
        worst = max(max(abs(v) for v in lo), max(abs(v) for v in hi))
        if worst > self.max_abs_steps:
            raise ValueError(
                f"at full tension ({self.max_tension:.3g} N) with a {self.limit_margin:g} margin "
                f"the position window reaches {worst} steps, beyond max_abs_steps "
                f"{self.max_abs_steps}: check steps_per_mm, tendon_stiffness and zero_steps"
            )

    @property
    def max_displacement_steps(self) -> float:
        """Largest winding displacement the map asks, at full tension, steps from slack."""
        return self.steps_per_mm * (
            self.pretension_offset_mm + self.max_tension / self.tendon_stiffness
        )

    def position_window(self) -> tuple[tuple[int, ...], tuple[int, ...]]:
        """Per-motor ``(lo, hi)`` step limits (module docstring; `limit_margin`), each holding
        the firmware zero 0 (SET_LIMITS requires ``lo <= 0 <= hi``)."""
        span = math.ceil(self.max_displacement_steps * (1.0 + self.limit_margin))
        slack = math.ceil(self.max_displacement_steps * self.limit_margin)
        lo, hi = [], []
        for z, d in zip(self.zero_steps, self.direction):
            a, b = sorted((z - d * slack, z + d * span))
            lo.append(min(a, 0))
            hi.append(max(b, 0))
        return tuple(lo), tuple(hi)

    def within_window(self, targets) -> bool:
        """Whether step targets (4,) lie inside :meth:`position_window`."""
        lo, hi = self.position_window()
        t = np.asarray(targets)
        return bool(np.all(t >= np.asarray(lo)) and np.all(t <= np.asarray(hi)))

    @property
    def max_tension(self) -> float:
        """Tension at `current_limit`, N."""
        return self.torque_constant * self.current_limit / self.pulley_radius

    def tension(self, currents) -> np.ndarray:
        """(4,) motor currents in A (any sign) -> (4,) tensions in N (>= 0, clipped)."""
        i = np.asarray(currents, dtype=np.float64)
        if i.shape != (4,):
            raise ValueError(f"currents must have shape (4,) (motors 1, 2, 4, 5), got {i.shape}")
        i = np.clip(i + self.pretension_current, 0.0, self.current_limit)
        return self.torque_constant * i / self.pulley_radius

    def saturated(self, currents) -> bool:
        """Whether any motor's current was clipped at `current_limit`."""
        return bool(np.any(np.asarray(currents) + self.pretension_current > self.current_limit))

    def tension_from_steps(self, positions) -> np.ndarray:
        """Step positions (..., 4) (motors 1, 2, 4, 5) -> tensions (..., 4) in N: the inverse of
        :meth:`steps_from_tension`, ``x = direction (p - zero_steps) / steps_per_mm`` mm of
        tendon wound in and ``T = clip(tendon_stiffness (x - pretension_offset_mm), 0,
        max_tension)`` (to within half a step of the commanded tension once a target is
        reached; on the way the firmware's motion profile)."""
        p = np.asarray(positions, dtype=np.float64)
        if p.ndim < 1 or p.shape[-1] != 4:
            raise ValueError(
                f"positions must have shape (..., 4) (motors 1, 2, 4, 5), got {p.shape}"
            )
        x_mm = np.asarray(self.direction) * (p - np.asarray(self.zero_steps)) / self.steps_per_mm
        t = self.tendon_stiffness * (x_mm - self.pretension_offset_mm)
        return np.clip(t, 0.0, self.max_tension)

    def steps_from_tension(self, tensions) -> np.ndarray:
        """(4,) tensions in N -> (4,) int64 absolute step targets."""
        t = np.asarray(tensions, dtype=np.float64)
        if t.shape != (4,) or not np.all(np.isfinite(t)) or np.any(t < 0):
            raise ValueError(f"tensions must be (4,) finite and >= 0 N, got {t}")
        disp_steps = np.rint(
            self.steps_per_mm * (self.pretension_offset_mm + t / self.tendon_stiffness)
        )
        return np.asarray(self.zero_steps) + np.asarray(self.direction) * disp_steps.astype(
            np.int64
        )

    def current_to_steps(self, currents) -> tuple[np.ndarray, np.ndarray]:
        """(4,) currents in A -> ((4,) int64 step targets, (4,) tensions in N)."""
        t = self.tension(currents)
        return self.steps_from_tension(t), t

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["direction"], d["zero_steps"] = list(self.direction), list(self.zero_steps)
        return d

    @classmethod
    def from_dict(cls, section, where: str = "tendon_stepper") -> TendonStepperMap:
        """The map of a ``tendon_stepper`` dict (a rig config's section, or the ``stepper`` of a
        run's header, :meth:`to_dict`); ``ValueError`` naming `where` for anything else."""
        if not isinstance(section, dict):
            raise ValueError(
                f"{where}: a tendon_stepper section is a JSON object, got {type(section).__name__}"
            )
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(section) - known)
        if unknown:
            raise ValueError(f"{where}: unknown tendon_stepper field(s) {', '.join(unknown)}")
        try:
            return cls(**section)
        except (TypeError, ValueError, OverflowError) as e:
            raise ValueError(f"{where}: {e}") from e


def _int_tuple(values, name: str, bound: int, n: int = 4) -> tuple[int, ...]:
    """`values` as `n` Python ints of magnitude <= `bound`; ``ValueError`` for anything else
    (non-integral, non-finite, 1e400, strings, wrong length)."""
    try:
        vals = list(values)
    except TypeError:
        raise ValueError(f"{name} must hold {n} integers, got {values!r:.80}") from None
    if len(vals) != n:
        raise ValueError(f"{name} must hold {n} integers, got {values!r:.80}")
    out = []
    for v in vals:
        if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
            raise ValueError(f"{name} must hold {n} integers, got {v!r:.40}")
        f = float(v) if not isinstance(v, (int, np.integer)) else None
        if f is not None and not (math.isfinite(f) and f == round(f)):
            raise ValueError(f"{name} must hold {n} integers, got {v!r:.40}")
        i = int(v)
        if abs(i) > bound:
            raise ValueError(f"{name} values must lie within +-{bound}, got {i}")
        out.append(i)
    return tuple(out)


def save_rig_config(path: str | os.PathLike, stepper: TendonStepperMap, **sections) -> Path:
    """Write a rig config JSON atomically; extra keyword sections are stored as given."""
    doc = {"format": RIG_CONFIG_FORMAT, "version": RIG_CONFIG_VERSION, **sections}
    doc["tendon_stepper"] = stepper.to_dict()
    path = Path(path)
    with atomic_open(path, "w") as f:
        json.dump(doc, f, indent=1, allow_nan=False)
        f.write("\n")
    return path


def load_rig_config(path: str | os.PathLike) -> TendonStepperMap:
    """Read the ``tendon_stepper`` section of a rig config (other sections are ignored)."""

    def refuse(token):
        raise ValueError(f"{path}: rig config contains {token}")

    try:
        doc = json.loads(Path(path).read_bytes().decode("utf-8"), parse_constant=refuse)
    except (UnicodeDecodeError, RecursionError) as e:
        raise ValueError(f"{path}: rig config is not UTF-8 JSON ({type(e).__name__})") from None
    except json.JSONDecodeError as e:
        raise ValueError(f"{path}: rig config is not valid JSON ({e})") from None
    if not isinstance(doc, dict):
        raise ValueError(f"{path}: a rig config is a JSON object, got {type(doc).__name__}")
    if doc.get("format") != RIG_CONFIG_FORMAT:
        raise ValueError(
            f"{path}: not a {RIG_CONFIG_FORMAT} file (format {doc.get('format')!r:.40})"
        )
    if doc.get("version") != RIG_CONFIG_VERSION:
        raise ValueError(
            f"{path}: unsupported rig config version {doc.get('version')!r} "
            f"(this softwrist_rig reads {RIG_CONFIG_VERSION})"
        )
    section = doc.get("tendon_stepper")
    if not isinstance(section, dict):
        raise ValueError(f"{path}: missing 'tendon_stepper' section")
    return TendonStepperMap.from_dict(section, str(path))
