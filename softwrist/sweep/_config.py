"""Study configurations: a TOML file (or the quick `--stiffness-scale A:B:N` form) parsed and
validated into a frozen [`StudyConfig`][], and expanded into the study's members.

**File layout** (every key is checked; an unknown one is an error naming it):

```toml
[study]
name = "stiffness_global"          # names the output files
duration_s = 5.0                   # episode length (s)
divergence_limit_deg = 80.0        # |bending angle| above this at any tick: status "diverged"
chunk_size = 64                    # members per vmapped chunk (rounded up to the device count)
seed = 0                           # Latin hypercube and measurement-noise seed
controllers = ["all"]              # names of softwrist.sweep.CONTROLLERS, or "all"
scenarios = ["step", "push"]       # step, push, drift and the paper's motions ("Ulnar-2", ...)
metrics = ["steady_state_error_rad", "settling_time_s"]   # softwrist.sweep.METRICS
plot_x = "stiffness_scale"         # parameter on the plots' x axis (default: the first)

[sampling]
method = "grid"                    # "grid": Cartesian product; "lhs": Latin hypercube
samples = 64                       # lhs only: number of samples

[parameters]                       # one entry per swept parameter (softwrist.sweep.PARAMETERS)
stiffness_scale = { start = 0.5, stop = 1.5, num = 21 }   # grid: linspace (inclusive)
payload_kg = { values = [0.0, 0.2, 0.5] }                 # grid: explicit values
spring_1 = { low = 0.5, high = 1.5 }                      # lhs: uniform range

[scenario]                         # how the named scenarios are built (all optional)
direction = "ulnar"
angle_deg = 30.0
push_force_N = 2.0                 # the paper's push: pulse_wrench against the motion
drift_moment_Nm = 0.05             # drift: a load moment growing linearly to this at the end
```

**Members.** One member is one (parameter sample, controller, scenario) episode; members are
ordered sample-major, then controller, then scenario, and numbered from 0.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
import os
from typing import Any

import numpy as np
import tomllib

from .._simulate import MOTIONS
from ._controllers import CONTROLLER_NAMES, FIXED_RATE_CONTROLLERS, METRIC_KEYS

#: Swept parameters and what they mean (units in the name).
PARAMETERS: dict[str, str] = {
    "stiffness_scale": "factor on all five spring stiffnesses",
    **{
        f"spring_{i}": f"factor on spring {i}'s stiffness (times stiffness_scale)"
        for i in range(1, 6)
    },
    "payload_kg": "mass added at the hand's centre of mass (kg)",
    "control_rate_hz": "controller rate (Hz); the episode is sampled at it",
    "delay_ticks": "measurement delay (controller ticks, integer)",
    "noise_std_m": "white measurement noise on the tip deflection (m)",
}
_DEFAULTS = {"stiffness_scale": 1.0, "payload_kg": 0.0, "control_rate_hz": 1000.0, "delay_ticks": 0,
             "noise_std_m": 0.0, **{f"spring_{i}": 1.0 for i in range(1, 6)}}  # fmt: skip
#: Metrics a study may name: `episode_metrics`'s and the largest bending angle.
METRICS = (*METRIC_KEYS, "max_angle_deg")
SCENARIO_KINDS = ("step", "push", "drift")

_STUDY_KEYS = ("name", "duration_s", "divergence_limit_deg", "chunk_size", "seed", "controllers",
               "scenarios", "metrics", "plot_x", "description")  # fmt: skip
_SAMPLING_KEYS = ("method", "samples")
_SCENARIO_KEYS = ("direction", "angle_deg", "push_force_N", "drift_moment_Nm")
_TOP_KEYS = ("study", "sampling", "parameters", "scenario")


def _err(key: str, what: str) -> ValueError:
    return ValueError(f"{key}: {what}")


def _unknown(table: dict, known, where: str) -> None:
    for k in table:
        if k not in known:
            raise _err(f"{where}.{k}" if where else k, f"unknown key (known: {', '.join(known)})")


def _number(value: Any, key: str, *, positive=False, nonneg=False, integer=False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise _err(key, f"must be a finite number, got {value!r}")
    if integer and value != int(value):
        raise _err(key, f"must be an integer, got {value!r}")
    if positive and value <= 0:
        raise _err(key, f"must be > 0, got {value!r}")
    if nonneg and value < 0:
        raise _err(key, f"must be >= 0, got {value!r}")
    return float(value)


def _check_value(name: str, value: float, key: str) -> float:
    if name == "stiffness_scale" or name.startswith("spring_"):
        if value <= 0:
            raise _err(
                key, f"stiffness must be > 0 (a factor on the nominal springs), got {value!r}"
            )
    elif name == "control_rate_hz":
        if value <= 0:
            raise _err(key, f"rate must be > 0 Hz, got {value!r}")
    elif name == "delay_ticks":
        if value < 0 or value != int(value):
            raise _err(key, f"delay must be an integer >= 0, got {value!r}")
    elif value < 0:
        raise _err(key, f"must be >= 0, got {value!r}")
    return value


@dataclasses.dataclass(frozen=True)
class StudyConfig:
    """A validated study (see the module docstring for each field's meaning and unit).

    `grid` maps each grid parameter to its values; `ranges` maps each Latin-hypercube parameter
    to `(low, high)`.
    """

    name: str
    duration_s: float
    divergence_limit_deg: float
    chunk_size: int
    seed: int
    controllers: tuple[str, ...]
    scenarios: tuple[str, ...]
    metrics: tuple[str, ...]
    method: str
    samples: int
    grid: dict[str, tuple[float, ...]]
    ranges: dict[str, tuple[float, float]]
    plot_x: str
    direction: str = "ulnar"
    angle_deg: float = 30.0
    push_force_N: float = 2.0
    drift_moment_Nm: float = 0.05
    description: str = ""

    @property
    def parameter_names(self) -> tuple[str, ...]:
        return tuple(self.grid) + tuple(self.ranges)

    def digest(self) -> str:
        """A hash of everything that changes the results (not `chunk_size`: chunks are stored
        per member, so a different chunk size still resumes)."""
        d = dataclasses.asdict(self)
        d.pop("description")
        return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]

    def samples_table(self) -> dict[str, np.ndarray]:
        """The parameter samples, `{name: (S,) array}` for every name of `PARAMETERS` (the
        defaults where a parameter is not swept)."""
        if self.method == "grid":
            names = list(self.grid)
            combos = np.array(list(itertools.product(*self.grid.values())), dtype=float)
            combos = combos.reshape(-1, len(names))
            table = {n: combos[:, i] for i, n in enumerate(names)}
        else:
            rng = np.random.default_rng(self.seed)
            table = {}
            for name, (lo, hi) in self.ranges.items():
                # Latin hypercube: one sample per stratum, strata shuffled per dimension
                u = (rng.permutation(self.samples) + rng.uniform(size=self.samples)) / self.samples
                table[name] = lo + (hi - lo) * u
        count = len(next(iter(table.values())))
        return {n: table.get(n, np.full(count, float(_DEFAULTS[n]))) for n in PARAMETERS}


def _parse_parameter(name: str, spec: Any, method: str) -> tuple[str, Any]:
    key = f"parameters.{name}"
    if name not in PARAMETERS:
        raise _err(key, f"unknown parameter (known: {', '.join(PARAMETERS)})")
    if not isinstance(spec, dict):
        raise _err(key, "must be a table such as { start = 0.5, stop = 1.5, num = 11 }")
    if method == "lhs":
        _unknown(spec, ("low", "high"), key)
        if set(spec) != {"low", "high"}:
            raise _err(key, "a Latin-hypercube parameter needs low and high")
        lo = _check_value(name, _number(spec["low"], f"{key}.low"), f"{key}.low")
        hi = _check_value(name, _number(spec["high"], f"{key}.high"), f"{key}.high")
        if not lo < hi:
            raise _err(key, f"empty range: low {lo} must be below high {hi}")
        if name in ("control_rate_hz", "delay_ticks"):
            raise _err(key, "rate and delay change the compiled episode; sweep them on a grid")
        return "range", (lo, hi)
    _unknown(spec, ("values", "start", "stop", "num"), key)
    if "values" in spec:
        if set(spec) != {"values"}:
            raise _err(key, "give either values or start/stop/num, not both")
        vals = spec["values"]
        if not isinstance(vals, list) or not vals:
            raise _err(f"{key}.values", "empty range: give a non-empty list")
        out = tuple(_check_value(name, _number(v, f"{key}.values"), f"{key}.values") for v in vals)
    else:
        missing = [k for k in ("start", "stop", "num") if k not in spec]
        if missing:
            raise _err(key, f"missing {', '.join(missing)} (or give values = [...])")
        start = _check_value(name, _number(spec["start"], f"{key}.start"), f"{key}.start")
        stop = _check_value(name, _number(spec["stop"], f"{key}.stop"), f"{key}.stop")
        num = _number(spec["num"], f"{key}.num", integer=True)
        if num < 1 or start > stop or (num > 1 and start == stop):
            raise _err(
                key, f"empty range: need start <= stop and num >= 1, got {start}:{stop}:{num:g}"
            )
        out = tuple(float(v) for v in np.linspace(start, stop, int(num)))
    if name == "delay_ticks":
        out = tuple(float(int(v)) for v in out)
    return "grid", out


def parse_config(data: dict, *, source: str = "config") -> StudyConfig:
    """Validate a parsed TOML document (see the module docstring). **Raises** `ValueError`
    `"<key>: <what is wrong>"` for the first problem found."""
    if not isinstance(data, dict):
        raise _err(source, "must be a TOML table")
    _unknown(data, _TOP_KEYS, "")
    for t in _TOP_KEYS:
        if t in data and not isinstance(data[t], dict):
            raise _err(t, "must be a table")
    study = data.get("study", {})
    _unknown(study, _STUDY_KEYS, "study")
    if "name" not in study:
        raise _err("study.name", "missing (it names the output files)")
    name = study["name"]
    if not isinstance(name, str) or not name or not all(c.isalnum() or c in "-_" for c in name):
        raise _err(
            "study.name", f"must be a non-empty word of letters, digits, - and _, got {name!r}"
        )
    duration = _number(study.get("duration_s", 5.0), "study.duration_s", positive=True)
    limit = _number(
        study.get("divergence_limit_deg", 80.0), "study.divergence_limit_deg", positive=True
    )
    chunk = _number(study.get("chunk_size", 64), "study.chunk_size", positive=True, integer=True)
    seed = _number(study.get("seed", 0), "study.seed", nonneg=True, integer=True)

    controllers = study.get("controllers", ["all"])
    if isinstance(controllers, str):
        controllers = [controllers]
    if not isinstance(controllers, list) or not controllers:
        raise _err("study.controllers", 'must be a non-empty list of names or "all"')
    if "all" in controllers:
        controllers = [c for c in CONTROLLER_NAMES if c != "nn"]  # nn is nn_lm under another name
    for c in controllers:
        if c not in CONTROLLER_NAMES:
            raise _err(
                "study.controllers",
                f"unknown controller {c!r} (known: {', '.join(CONTROLLER_NAMES)}, all)",
            )
    scenarios = study.get("scenarios", ["step"])
    if not isinstance(scenarios, list) or not scenarios:
        raise _err("study.scenarios", "must be a non-empty list")
    for s in scenarios:
        if s not in SCENARIO_KINDS and s not in MOTIONS:
            raise _err(
                "study.scenarios",
                f"unknown scenario {s!r} (known: {', '.join(SCENARIO_KINDS + MOTIONS)})",
            )
    metrics = study.get("metrics", ["steady_state_error_rad", "settling_time_s", "rmse_m"])
    if not isinstance(metrics, list) or not metrics:
        raise _err("study.metrics", "must be a non-empty list")
    for m in metrics:
        if m not in METRICS:
            raise _err("study.metrics", f"unknown metric {m!r} (known: {', '.join(METRICS)})")

    sampling = data.get("sampling", {})
    _unknown(sampling, _SAMPLING_KEYS, "sampling")
    method = sampling.get("method", "grid")
    if method not in ("grid", "lhs"):
        raise _err("sampling.method", f"must be 'grid' or 'lhs', got {method!r}")
    samples = 0
    if method == "lhs":
        if "samples" not in sampling:
            raise _err("sampling.samples", "missing (number of Latin-hypercube samples)")
        samples = int(_number(sampling["samples"], "sampling.samples", positive=True, integer=True))
    elif "samples" in sampling:
        raise _err("sampling.samples", "only for method = 'lhs'")

    params = data.get("parameters", {})
    if not params:
        raise _err("parameters", "empty: name at least one parameter to sweep")
    grid: dict[str, tuple[float, ...]] = {}
    ranges: dict[str, tuple[float, float]] = {}
    for pname, spec in params.items():
        kind, value = _parse_parameter(pname, spec, method)
        (grid if kind == "grid" else ranges)[pname] = value
    if "control_rate_hz" in grid:
        fixed = [c for c in controllers if c in FIXED_RATE_CONTROLLERS]
        if fixed and any(r != 1000.0 for r in grid["control_rate_hz"]):
            raise _err(
                "study.controllers",
                f"{', '.join(fixed)} run at 1000 Hz only; drop them from a rate study",
            )
        for r in grid["control_rate_hz"]:
            if duration * r < 2:
                raise _err(
                    "parameters.control_rate_hz", f"{r} Hz gives fewer than 2 ticks in {duration} s"
                )
    elif duration * 1000 < 2:
        raise _err("study.duration_s", "too short for two ticks at 1 kHz")

    names = list(grid) + list(ranges)
    plot_x = study.get("plot_x", names[0])
    if plot_x not in names:
        raise _err("study.plot_x", f"must be one of the swept parameters {names}, got {plot_x!r}")

    scen = data.get("scenario", {})
    _unknown(scen, _SCENARIO_KEYS, "scenario")
    direction = scen.get("direction", "ulnar")
    if direction not in ("radial", "ulnar", "extension", "flexion"):
        raise _err(
            "scenario.direction", f"must be radial, ulnar, extension or flexion, got {direction!r}"
        )
    angle = _number(scen.get("angle_deg", 30.0), "scenario.angle_deg", positive=True)
    if angle >= 80:
        raise _err("scenario.angle_deg", f"must be below 80 deg, got {angle}")
    description = study.get("description", "")
    if not isinstance(description, str):
        raise _err("study.description", "must be a string")
    return StudyConfig(
        name=name, duration_s=duration, divergence_limit_deg=limit, chunk_size=int(chunk),
        seed=int(seed), controllers=tuple(controllers), scenarios=tuple(scenarios),
        metrics=tuple(metrics), method=method, samples=samples, grid=grid, ranges=ranges,
        plot_x=plot_x, direction=direction, angle_deg=angle,
        push_force_N=_number(scen.get("push_force_N", 2.0), "scenario.push_force_N", nonneg=True),
        drift_moment_Nm=_number(scen.get("drift_moment_Nm", 0.05), "scenario.drift_moment_Nm", nonneg=True),
        description=description,
    )  # fmt: skip


def load_config(path: str | os.PathLike) -> StudyConfig:
    """Read and validate a study TOML file. **Raises** `ValueError` naming the bad key (or the
    file, for a missing file or a TOML syntax error)."""
    path = os.fspath(path)
    try:
        with open(path, "rb") as f:
            data = tomllib.load(f)
    except FileNotFoundError:
        raise _err(path, "no such file") from None
    except tomllib.TOMLDecodeError as e:
        raise _err(path, f"not valid TOML ({e})") from None
    return parse_config(data, source=path)


def parse_range(text: str, key: str = "--stiffness-scale") -> dict:
    """`"A:B:N"` (N values from A to B inclusive) or `"A"` -> a grid parameter spec."""
    parts = text.split(":")
    try:
        nums = [float(p) for p in parts]
    except ValueError:
        raise _err(key, f"must be START:STOP:NUM or one value, got {text!r}") from None
    if len(nums) == 1:
        return {"values": nums}
    if len(nums) != 3:
        raise _err(key, f"must be START:STOP:NUM or one value, got {text!r}")
    return {"start": nums[0], "stop": nums[1], "num": nums[2]}


def quick_config(
    stiffness_scale: str,
    controllers: list[str],
    *,
    duration_s: float = 5.0,
    scenarios: tuple[str, ...] = ("step",),
    chunk_size: int = 64,
) -> StudyConfig:
    """The config of `softwrist sweep --stiffness-scale A:B:N --controller NAME...`: a global
    stiffness grid on the named scenarios."""  # fmt: skip
    spec = parse_range(stiffness_scale)
    try:
        return parse_config({
            "study": {"name": "stiffness_quick", "duration_s": duration_s, "chunk_size": chunk_size,
                      "controllers": controllers, "scenarios": list(scenarios)},
            "parameters": {"stiffness_scale": spec},
        })  # fmt: skip
    except ValueError as e:
        msg = str(e)
        msg = msg.replace("parameters.stiffness_scale", "--stiffness-scale").replace(
            "study.controllers", "--controller"
        )
        raise ValueError(msg) from None
