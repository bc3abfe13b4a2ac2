"""The trajectory log: one file format for simulation, rig and hardware-in-the-loop runs.

`softwrist simulate --save`, the rig runtime and stiffness identification all write and read this
format, so that a metric computed on a simulated run and on a rig run means the same thing.

**File.** A NumPy `.npz` archive (a zip of `.npy` members; written compressed) that loads with
`numpy.load(path, allow_pickle=False)`: nothing in it ever needs pickle. Its members:

| member           | shape    | dtype          | unit | meaning                                  |
|------------------|----------|----------------|------|------------------------------------------|
| `time`           | `(T,)`   | float64        | s    | times, finite, strictly increasing       |
| `reference`      | `(T, 2)` | float64        | rad  | commanded bending angle per plane        |
| `angles`         | `(T, 2)` | float64        | rad  | measured/simulated angle per plane       |
| `tip_deflection` | `(T, 2)` | float64        | m    | tip deflection per plane                 |
| `currents`       | `(T, 4)` | float64        | A    | motor current, tendons 1, 2, 4, 5        |
| `tensions`       | `(T, 4)` | float64        | N    | tendon tension, same column order        |
| `header`         | `(n,)`   | uint8          | —    | UTF-8 bytes of the JSON header below     |
| *any other name* | any      | bool/int/float | any  | optional extra arrays (numeric only)     |

Tendons 1 and 2 drive radial deviation, 4 and 5 ulnar; 1 and 4 extension, 2 and 5 flexion (paper,
experimental set-up). Extra names must be Python identifiers other than the ones above.

**Header** (a JSON object):

- `format`: `"softwrist-trajectory"`; `version`: `1` (an integer, bumped on incompatible change).
- `source`: `"simulation"`, `"rig"` or `"hil"`.
- `units`: `{member: unit string}` for every array; the core units are fixed by the table above, and
  extras may be given a unit (default `""`).
- `columns`: column names of the 2-D core arrays (documentation for readers of the raw file).
- `nonfinite`: sorted names of the core arrays that hold NaN/inf; empty unless the file was saved
  with `allow_nonfinite=True` (e.g. marker lost by the camera).
- `metadata`: a free JSON object: controller, parameters, seed, git revision, ...

Writes are atomic: the archive goes to a temporary file in the destination directory, is flushed
and fsync'ed, then `os.replace`d over the destination, so a reader sees the old file or the new one
and never a partial one.
"""

from __future__ import annotations

import dataclasses
import json
import os
import re
import zipfile
import zlib
from collections.abc import Mapping
from typing import Any

import numpy as np

# the atomic writer is a leaf module too (it imports nothing of ours): the log stays on the ground floor
from ._atomic import atomic_open

__all__ = [
    "TRAJECTORY_FORMAT",
    "TRAJECTORY_FORMAT_VERSION",
    "Trajectory",
    "load_trajectory",
    "save_trajectory",
]

TRAJECTORY_FORMAT = "softwrist-trajectory"
TRAJECTORY_FORMAT_VERSION = 1

_SOURCES = ("simulation", "rig", "hil")
_TENDONS = ["tendon_1", "tendon_2", "tendon_4", "tendon_5"]
_PLANES = ["plane_1", "plane_2"]
# name -> (width or None for 1-D, unit, column names)
_CORE: dict[str, tuple[int | None, str, list[str] | None]] = {
    "time": (None, "s", None),
    "reference": (2, "rad", _PLANES),
    "angles": (2, "rad", _PLANES),
    "tip_deflection": (2, "m", _PLANES),
    "currents": (4, "A", _TENDONS),
    "tensions": (4, "N", _TENDONS),
}
# the closed-loop extras a simulation record carries (name -> unit)
_SIM_UNITS = {
    "reference_deflection": "m",
    "reference_model": "m",
    "measurement": "m",
    "plane_current": "A",
}
_SIM_FIELDS = ("time", "reference", "angles", "tip_deflection", "currents", "tensions", *_SIM_UNITS)
# what a rig run keeps besides the core columns
_RIG_UNITS = {
    "reference_deflection": "m",
    "error": "m",
    "plane_command": "A",
    "targets": "steps",
    "tick_cost": "s",
    "control_dt": "s",
    "orientation_correction": "m",
}
_RIG_EXTRAS = (*_RIG_UNITS, "target_valid", "flags")
# the firmware's reply to each tick, kept under the names of the HIL log's (the position-driven
# input of identification, `softwrist.identify`): runtime field -> (extra, unit)
_RIG_FIRMWARE = {
    "positions": ("step_positions", "steps"),
    "uptime_ms": ("firmware_uptime_ms", "ms"),
}
_HEADER_MEMBER = "header"
# what a damaged zip archive raises from numpy/zipfile/zlib besides ValueError (measured by
# fuzzing: a flipped byte in a member's compressed stream, its header or the central directory)
_ZIP_ERRORS = (
    zipfile.BadZipFile,
    zlib.error,
    OSError,
    EOFError,
    KeyError,
    NotImplementedError,
    UnicodeDecodeError,
    OverflowError,
    MemoryError,
    TypeError,
    RuntimeError,
)
_HEADER_KEYS = ("format", "version", "source", "units", "columns", "nonfinite", "metadata")
_EXTRA_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_NUMERIC_KINDS = "biuf"


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, copy=True)
    a.setflags(write=False)
    return a


def _check_core(name: str, value: Any, n: int | None) -> np.ndarray:
    width, unit, _ = _CORE[name]
    a = np.asarray(value)
    if a.dtype.kind not in "iuf":
        raise ValueError(f"`{name}` must be a real numeric array, got dtype {a.dtype}.")
    a = a.astype(np.float64)
    expected = "(T,)" if width is None else f"(T, {width})"
    ok = a.ndim == 1 if width is None else (a.ndim == 2 and a.shape[1] == width)
    if not ok:
        raise ValueError(f"`{name}` [{unit}] must have shape {expected}, got {a.shape}.")
    if n is not None and a.shape[0] != n:
        raise ValueError(f"`{name}` has {a.shape[0]} samples but `time` has {n}.")
    return a


def _check_extra(name: Any, value: Any) -> np.ndarray:
    if not isinstance(name, str) or not _EXTRA_NAME.match(name):
        raise ValueError(f"extra array name {name!r} must be a Python identifier.")
    if name in _CORE or name == _HEADER_MEMBER:
        raise ValueError(f"extra array name {name!r} is reserved by the format.")
    a = np.asarray(value)
    if a.dtype.kind not in _NUMERIC_KINDS:
        raise ValueError(f"extra array {name!r} must be numeric (bool/int/float), got {a.dtype}.")
    return a


@dataclasses.dataclass(frozen=True, eq=False)
class Trajectory:
    """One logged run, in the units of the module docstring's table.

    Arrays are copied to read-only float64 arrays (extras keep their dtype) and shapes are checked
    on construction; finiteness is checked by `save_trajectory`.

    **Arguments:**

    - `time`: shape `(T,)`, s, finite and strictly increasing, `T ≥ 1`.
    - `reference`: shape `(T, 2)`, rad, commanded bending angle per plane.
    - `angles`: shape `(T, 2)`, rad, measured (rig) or simulated bending angle per plane.
    - `tip_deflection`: shape `(T, 2)`, m.
    - `currents`: shape `(T, 4)`, A, columns tendons 1, 2, 4, 5.
    - `tensions`: shape `(T, 4)`, N, columns tendons 1, 2, 4, 5.
    - `header`: a dict with at least `source` (`"simulation"`, `"rig"` or `"hil"`); optionally
      `metadata` (a JSON-serialisable dict) and `units` for extras. `format`, `version`, `columns`,
      `nonfinite` and the core `units` are filled in by `save_trajectory`; a loaded trajectory
      carries the full header of its file.
    - `extras`: optional `{name: numeric array}` of any shape.
    """

    time: np.ndarray
    reference: np.ndarray
    angles: np.ndarray
    tip_deflection: np.ndarray
    currents: np.ndarray
    tensions: np.ndarray
    header: dict[str, Any]
    extras: Mapping[str, np.ndarray] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        time = _check_core("time", self.time, None)
        if time.shape[0] < 1:
            raise ValueError("`time` must hold at least one sample.")
        if not np.all(np.isfinite(time)):
            raise ValueError("`time` contains NaN or inf.")
        if not np.all(np.diff(time) > 0):
            raise ValueError("`time` must be strictly increasing.")
        object.__setattr__(self, "time", _frozen(time))
        for name in _CORE:
            if name != "time":
                object.__setattr__(
                    self, name, _frozen(_check_core(name, getattr(self, name), time.shape[0]))
                )
        if not isinstance(self.header, Mapping):
            raise TypeError(f"`header` must be a dict, got {type(self.header).__name__}.")
        object.__setattr__(self, "header", dict(self.header))
        if not isinstance(self.extras, Mapping):
            raise TypeError(f"`extras` must be a mapping, got {type(self.extras).__name__}.")
        extras = {name: _frozen(_check_extra(name, a)) for name, a in self.extras.items()}
        object.__setattr__(self, "extras", extras)

    # ----------------------------------------------------------------- the one set of builders
    @classmethod
    def from_simulation(cls, result: Any, *, metadata: Mapping | None = None) -> Trajectory:
        """The record of one closed-loop episode: a `softwrist.SimulationResult` (unbatched;
        this module imports nothing of softwrist, so it reads the result's fields by name).
        Extras: `reference_deflection`, `reference_model`, `measurement` (m), `plane_current`
        (A). Put the episode's status into `metadata` (`softwrist.status_names`). The metadata's
        `plant_start` defaults to `"static"`: a simulated episode starts at rest in a static
        equilibrium, after its pre-roll that of the first tick's currents (what
        `softwrist identify` starts its fit from)."""
        arr = {name: np.asarray(getattr(result, name)) for name in _SIM_FIELDS}
        meta = {"plant_start": "static", **dict(metadata or {})}
        return cls(
            time=arr["time"], reference=arr["reference"], angles=arr["angles"],
            tip_deflection=arr["tip_deflection"], currents=arr["currents"], tensions=arr["tensions"],
            header={"source": "simulation", "units": dict(_SIM_UNITS), "metadata": meta},
            extras={name: arr[name] for name in _SIM_UNITS},
        )  # fmt: skip

    @classmethod
    def from_open_loop(
        cls, record: Mapping[str, np.ndarray], *, metadata: Mapping | None = None
    ) -> Trajectory:
        """The record of an open-loop run (`softwrist.simulate_open_loop`'s dict)."""
        return cls(
            **{name: record[name] for name in _CORE},
            header={
                "source": "simulation",
                "metadata": {"mode": "open_loop", **dict(metadata or {})},
            },
        )

    @classmethod
    def from_rig_run(
        cls,
        arrays: Mapping[str, np.ndarray],
        runtime_header: Mapping[str, Any],
        *,
        source: str = "rig",
        metadata: Mapping | None = None,
        truth: Mapping[str, np.ndarray] | None = None,
        extras: Mapping[str, np.ndarray] | None = None,
        units: Mapping[str, str] | None = None,
    ) -> Trajectory:
        """The record of a rig run (`softwrist_rig.runtime.RigRuntime.run`'s `(arrays, header)`).

        On the rig the angles and tip deflection are the camera's measurement (NaN on ticks
        where the marker was lost). In the hardware-in-the-loop run (`source="hil"`) `truth`
        gives the plant's own `time`, `angles`, `tip_deflection` and `tensions`, which then take
        the core columns, and the measurement moves to the extras `measured_angles` /
        `measured_tip_deflection`. `reference_deflection` (m) is always kept, so
        `softwrist.episode_metrics` measures settling against the same reference as in
        simulation. The firmware's reply to each tick, its step `positions` and its clock
        `uptime_ms`, becomes the extras `step_positions` (steps) and `firmware_uptime_ms` (ms):
        what identification drives the position-driven plant with (`softwrist.identify`); a HIL
        run's `extras` (the positions its plant was given) take precedence."""
        n = len(arrays["time"])
        if n == 0:
            raise ValueError("the run recorded no ticks")
        t = np.asarray(arrays["time"], dtype=np.float64)
        if n > 1 and not np.all(np.diff(t) > 0):  # the clock never stands still, but be safe
            t = np.arange(n) * float(runtime_header["dt"])
        core = {
            "time": t, "reference": arrays["reference"], "angles": arrays["angles"],
            "tip_deflection": arrays["tip_deflection"], "currents": arrays["currents"],
            "tensions": arrays["tensions"],
        }  # fmt: skip
        ex = {k: arrays[k] for k in _RIG_EXTRAS if k in arrays}
        un = {k: v for k, v in _RIG_UNITS.items() if k in ex}
        for field, (name, unit) in _RIG_FIRMWARE.items():
            if field in arrays:
                ex[name], un[name] = np.asarray(arrays[field], dtype=np.int64), unit
        if truth is not None:
            ex["measured_angles"], ex["measured_tip_deflection"] = (
                core["angles"],
                core["tip_deflection"],
            )
            un.update(measured_angles="rad", measured_tip_deflection="m")
            for name in ("angles", "tip_deflection", "tensions"):
                core[name] = np.asarray(truth[name])[:n]
            tt = np.asarray(truth["time"], dtype=np.float64)[:n]
            if np.all(np.diff(tt) > 0):
                core["time"] = tt
        ex.update(extras or {})
        un.update(units or {})
        meta = {**dict(metadata or {}), "runtime": dict(runtime_header)}
        return cls(**core, header={"source": source, "metadata": meta, "units": un}, extras=ex)

    @property
    def num_samples(self) -> int:
        """Number of samples `T`."""
        return int(self.time.shape[0])


def _json_default(obj: Any) -> Any:
    # Seeds and parameters often arrive as NumPy scalars; store them as plain JSON numbers.
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"{type(obj).__name__} is not JSON serialisable")


def _build_header(traj: Trajectory, nonfinite: list[str]) -> dict[str, Any]:
    given = traj.header
    unknown = sorted(set(given) - set(_HEADER_KEYS))
    if unknown:
        raise ValueError(f"`header` has unknown keys {unknown}; put free data under 'metadata'.")
    if given.get("format", TRAJECTORY_FORMAT) != TRAJECTORY_FORMAT:
        raise ValueError(
            f"`header['format']` must be {TRAJECTORY_FORMAT!r}, got {given['format']!r}."
        )
    if given.get("version", TRAJECTORY_FORMAT_VERSION) != TRAJECTORY_FORMAT_VERSION:
        raise ValueError(
            f"`header['version']` is {given['version']!r}; this softwrist writes version "
            f"{TRAJECTORY_FORMAT_VERSION}."
        )
    source = given.get("source")
    if source not in _SOURCES:
        raise ValueError(f"`header['source']` must be one of {_SOURCES}, got {source!r}.")
    metadata = given.get("metadata", {})
    if not isinstance(metadata, Mapping):
        raise TypeError(f"`header['metadata']` must be a dict, got {type(metadata).__name__}.")
    units_given = dict(given.get("units", {}))
    units: dict[str, str] = {}
    for name, (_, unit, _) in _CORE.items():
        if units_given.pop(name, unit) != unit:
            raise ValueError(f"`header['units'][{name!r}]` is fixed to {unit!r} by the format.")
        units[name] = unit
    for name in traj.extras:
        unit = units_given.pop(name, "")
        if not isinstance(unit, str):
            raise TypeError(f"`header['units'][{name!r}]` must be a string, got {unit!r}.")
        units[name] = unit
    if units_given:
        raise ValueError(
            f"`header['units']` names arrays not in the trajectory: {sorted(units_given)}."
        )
    return {
        "format": TRAJECTORY_FORMAT,
        "version": TRAJECTORY_FORMAT_VERSION,
        "source": source,
        "units": units,
        "columns": {name: cols for name, (_, _, cols) in _CORE.items() if cols is not None},
        "nonfinite": nonfinite,
        "metadata": dict(metadata),
    }


def _nonfinite_fields(traj: Trajectory) -> list[str]:
    return sorted(n for n in _CORE if not np.all(np.isfinite(getattr(traj, n))))


def save_trajectory(
    path: str | os.PathLike[str],
    traj: Trajectory,
    *,
    allow_nonfinite: bool = False,
) -> None:
    """Write `traj` to `path` atomically in the format of the module docstring.

    The path is used as given (no `.npz` is appended). The archive is written to a temporary file in
    the same directory, fsync'ed and moved over `path` with `os.replace`; on any failure the
    temporary file is removed and an existing file at `path` is left untouched.

    **Arguments:**

    - `path`: destination file.
    - `traj`: the trajectory; its `header` needs `source`, and may carry `metadata` and extra units.
    - `allow_nonfinite`: if False (default), NaN/inf in `reference`, `angles`, `tip_deflection`,
      `currents` or `tensions` raise `ValueError`; if True they are written and listed in the
      header's `nonfinite`. (`time` must always be finite; extras are not checked.)

    **Returns:**

    Nothing.
    """
    if not isinstance(traj, Trajectory):
        raise TypeError(f"`traj` must be a Trajectory, got {type(traj).__name__}.")
    nonfinite = _nonfinite_fields(traj)
    if nonfinite and not allow_nonfinite:
        raise ValueError(
            f"NaN or inf in {nonfinite}; pass allow_nonfinite=True to save it anyway "
            "(it is then recorded in the header)."
        )
    header = _build_header(traj, nonfinite)
    try:
        text = json.dumps(header, allow_nan=False, default=_json_default, sort_keys=True)
    except (TypeError, ValueError) as e:
        raise ValueError(f"`header` is not JSON serialisable (no NaN/inf allowed): {e}") from e
    arrays: dict[str, np.ndarray] = {name: getattr(traj, name) for name in _CORE}
    arrays.update(traj.extras)
    arrays[_HEADER_MEMBER] = np.frombuffer(text.encode("utf-8"), dtype=np.uint8)

    with atomic_open(path, "wb") as f:
        np.savez_compressed(f, **arrays)


def _read_header(path: str, raw: np.ndarray) -> dict[str, Any]:
    if raw.dtype != np.uint8 or raw.ndim != 1:
        raise ValueError(
            f"{path}: 'header' must be a 1-D uint8 array, got {raw.dtype} {raw.shape}."
        )
    try:
        header = json.loads(raw.tobytes().decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ValueError(f"{path}: 'header' is not UTF-8 JSON: {e}") from e
    if not isinstance(header, dict):
        raise ValueError(f"{path}: 'header' must be a JSON object.")
    if header.get("format") != TRAJECTORY_FORMAT:
        raise ValueError(
            f"{path}: not a {TRAJECTORY_FORMAT!r} file (header format {header.get('format')!r})."
        )
    version = header.get("version")
    if version != TRAJECTORY_FORMAT_VERSION or isinstance(version, bool):
        raise ValueError(
            f"{path}: trajectory format version {version!r} found, but this softwrist reads "
            f"version {TRAJECTORY_FORMAT_VERSION} only."
        )
    missing = [k for k in _HEADER_KEYS if k not in header]
    if missing:
        raise ValueError(f"{path}: header lacks {missing}.")
    for key, kind in (("units", dict), ("columns", dict), ("metadata", dict), ("nonfinite", list)):
        if not isinstance(header[key], kind):
            # A malformed file, not a wrong argument type: ValueError like every other refusal.
            msg = f"{path}: header {key!r} must be a JSON {kind.__name__}."
            raise ValueError(msg)
    if not all(isinstance(n, str) for n in header["nonfinite"]):
        raise ValueError(f"{path}: header 'nonfinite' must list array names.")
    if header["source"] not in _SOURCES:
        raise ValueError(f"{path}: header source {header['source']!r} is not one of {_SOURCES}.")
    for name, (_, unit, _) in _CORE.items():
        if header["units"].get(name) != unit:
            raise ValueError(
                f"{path}: unit of {name!r} is {header['units'].get(name)!r}, expected {unit!r}."
            )
    return header


def load_trajectory(path: str | os.PathLike[str]) -> Trajectory:
    """Read and validate a trajectory log written by `save_trajectory`.

    Refuses (with `ValueError` naming the problem): files that are not `.npz` archives, pickled or
    object arrays, a missing or malformed header, another format name or version, wrong core
    units, wrong shapes or dtypes, non-numeric extras, and NaN/inf in core arrays that the header
    does not declare in `nonfinite`.

    **Arguments:**

    - `path`: the file.

    **Returns:**

    The `Trajectory`, with `header` the file's full header.
    """
    path = os.fspath(path)
    try:
        archive = np.load(path, allow_pickle=False)
    except ValueError as e:  # numpy refuses pickled (or unrecognisable) files this way
        raise ValueError(f"{path}: refused, not an .npz archive without pickle ({e}).") from e
    except _ZIP_ERRORS as e:
        raise ValueError(f"{path}: not a readable .npz archive ({type(e).__name__}: {e}).") from e
    if not isinstance(archive, np.lib.npyio.NpzFile):
        raise ValueError(f"{path}: a single .npy array, not a .npz archive.")
    with archive:
        arrays: dict[str, np.ndarray] = {}
        for name in archive.files:
            try:
                value = archive[name]
            except ValueError as e:  # object arrays need pickle; numpy refuses them here
                raise ValueError(f"{path}: array {name!r} refused, needs pickle ({e}).") from e
            except _ZIP_ERRORS as e:
                raise ValueError(
                    f"{path}: array {name!r} is corrupt ({type(e).__name__}: {e})."
                ) from e
            if not isinstance(value, np.ndarray):  # NpzFile hands back raw bytes for non-.npy
                raise ValueError(f"{path}: member {name!r} is not a .npy array.")
            arrays[name] = value
    if _HEADER_MEMBER not in arrays:
        raise ValueError(f"{path}: no 'header' member; not a {TRAJECTORY_FORMAT!r} file.")
    header = _read_header(path, arrays.pop(_HEADER_MEMBER))
    missing = [n for n in _CORE if n not in arrays]
    if missing:
        raise ValueError(f"{path}: missing arrays {missing}.")
    for name in _CORE:
        if arrays[name].dtype.kind != "f":
            raise ValueError(f"{path}: `{name}` must be floating point, got {arrays[name].dtype}.")
    extras = {n: a for n, a in arrays.items() if n not in _CORE}
    try:
        traj = Trajectory(**{n: arrays[n] for n in _CORE}, header=header, extras=extras)
    except ValueError as e:
        raise ValueError(f"{path}: {e}") from e
    found = _nonfinite_fields(traj)
    undeclared = sorted(set(found) - set(header["nonfinite"]))
    if undeclared:
        raise ValueError(f"{path}: NaN or inf in {undeclared}, not declared in the header.")
    return traj
