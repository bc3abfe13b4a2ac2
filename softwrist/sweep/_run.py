"""Executing a study: members grouped by what changes the compiled episode, chunked, vmapped,
sharded over the local JAX devices, spread over processes, resumable.

**Groups.** The controller, the scenario, the control rate and the delay fix the compiled
episode (controller structure, number of ticks, ring-buffer length); one group holds every member
that shares them. Within a group the members differ only in array leaves of the scenario (the
five stiffness factors, payload, noise level, noise key), so a chunk of a group is one `vmap` of
[`softwrist.simulate`][] and one compilation serves every chunk of the group.

**Chunks** hold `chunk_size` members (rounded up to a multiple of the local device count; the
last chunk of a group is padded with copies of its last member, whose results are dropped), so
memory is bounded by one chunk's records. Each chunk is sharded along its member axis with a
`NamedSharding` over a one-axis `Mesh` of the local devices, and its results are written to
`OUT/chunks/NNNNN.npz` atomically; a rerun with the same study (the config's digest) reuses every
chunk file present and computes only the missing ones, so a sweep killed at any point (even with
`kill -9`) resumes where it stopped.

**Processes.** With `jax.distributed` initialised (see `init_distributed`) chunk `i` belongs to
process `i mod P`; each process evaluates its chunks on its own devices, the per-member results
are gathered to every process with `multihost_utils.process_allgather`, and process 0 writes the
table and the plots. Chunk files go to each process's `OUT` (shared or not).

**Status** per member (`STATUSES`): `successful`; `diverged` (finite, but some tick's
bending angle exceeds the study's `divergence_limit_deg` in magnitude: the wrist would hit its
end stops, so the metrics describe a run the hardware cannot do); `nonfinite` (NaN or inf in the
record: the metrics are null). A diverged or nonfinite member never stops the sweep.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from .._atomic import atomic_open
from .._params import WristParams
from .._simulate import (
    BATCH_COMPILER_OPTIONS,
    DIRECTIONS,
    RESULTS,
    Scenario,
    SimulationResult,
    _plants_many_jit,
    _simulate,
    make_scenario,
    motion_reference,
    pulse_wrench,
    step_reference,
)
from ..controllers import with_products
from ._config import METRICS, PARAMETERS, StudyConfig
from ._controllers import episode_metrics, make_controller

STATUSES = ("successful", "diverged", "nonfinite")
_OPPOSITE = {"radial": "ulnar", "ulnar": "radial", "extension": "flexion", "flexion": "extension"}
_CHUNK_FORMAT = 1


@dataclasses.dataclass(frozen=True)
class Group:
    """Members sharing one compiled episode."""

    controller: str
    scenario: str
    rate_hz: float
    delay: int
    members: np.ndarray  # member ids, (n,)


@dataclasses.dataclass(frozen=True)
class Plan:
    """The members of a study and their chunks. `samples[name][m]` is parameter `name` of
    member `m`'s sample; `chunks[i] = (group index, member ids)`."""

    config: StudyConfig
    samples: dict[str, np.ndarray]
    sample_of: np.ndarray
    controller_of: np.ndarray
    scenario_of: np.ndarray
    groups: tuple[Group, ...]
    chunks: tuple[tuple[int, np.ndarray], ...]

    @property
    def num_members(self) -> int:
        return int(self.sample_of.shape[0])


def make_plan(config: StudyConfig, *, devices: int = 1, chunk_size: int | None = None) -> Plan:
    """Expand a study into members, groups and chunks (see the module docstring)."""
    samples = config.samples_table()
    n_s = len(samples["stiffness_scale"])
    n_c, n_x = len(config.controllers), len(config.scenarios)
    ids = np.arange(n_s * n_c * n_x)
    sample_of, controller_of, scenario_of = ids // (n_c * n_x), (ids // n_x) % n_c, ids % n_x
    size = config.chunk_size if chunk_size is None else chunk_size
    size = devices * math.ceil(size / devices)
    groups, chunks = [], []
    rates, delays = samples["control_rate_hz"][sample_of], samples["delay_ticks"][sample_of]
    keys = sorted(
        {(c, x, r, int(d)) for c, x, r, d in zip(controller_of, scenario_of, rates, delays)}
    )
    for c, x, r, d in keys:
        mine = ids[(controller_of == c) & (scenario_of == x) & (rates == r) & (delays == d)]
        groups.append(Group(config.controllers[c], config.scenarios[x], float(r), int(d), mine))
        for start in range(0, len(mine), size):
            chunks.append((len(groups) - 1, mine[start : start + size]))
    return Plan(
        config, samples, sample_of, controller_of, scenario_of, tuple(groups), tuple(chunks)
    )


def scenario_inputs(config: StudyConfig, kind: str, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Reference (T, 2) rad and wrench (T, 4) of a named scenario at tick `dt` (s):
    `step` (the study's step), `push` (the step plus `pulse_wrench` against the motion, the
    paper's push by a hand), `drift` (the step plus a load moment against the motion growing
    linearly from 0 to `drift_moment_Nm` over the episode: a slowly filling held object), or one
    of the paper's motions (no load)."""
    d = config.duration_s
    if kind in ("step", "push", "drift"):
        ref = step_reference(config.direction, config.angle_deg, duration=d, dt=dt)
    else:
        ref = motion_reference(kind, config.angle_deg, duration=d, dt=dt)
    n = ref.shape[0]
    wrench = np.zeros((n, 4))
    if kind == "push":
        wrench = pulse_wrench(
            n, dt, force=config.push_force_N, direction=_OPPOSITE[config.direction]
        )
    elif kind == "drift":
        plane, sign = DIRECTIONS[config.direction]
        wrench[:, 2 + plane] = -sign * config.drift_moment_Nm * np.arange(n) / (n - 1)
    return ref, wrench


def _batched_scenario(base: Scenario, scale, payload, noise, keys) -> tuple[Scenario, Scenario]:
    """The group's scenario with per-member leaves, and its `vmap` axes (reference, wrench and
    prefilter shared; stiffness, payload, noise level and key per member)."""
    fields = {f.name: getattr(base, f.name) for f in dataclasses.fields(Scenario)}
    batched = Scenario(
        **{**fields, "stiffness_scale": scale, "payload": payload, "noise_std": noise, "key": keys}
    )
    axes = Scenario(**{**dict.fromkeys(fields), "delay": base.delay, "hold": base.hold,
                       "drift": base.drift, "orientation_tau": base.orientation_tau, "stiffness_scale": 0, "payload": 0, "noise_std": 0,
                       "key": 0})  # fmt: skip
    return batched, axes


_UNUSED = np.zeros((0,))
_RECORD = (
    "time",
    "reference",
    "reference_deflection",
    "reference_model",
    "angles",
    "tip_deflection",
)


@eqx.filter_jit(compiler_options=BATCH_COMPILER_OPTIONS)
def _episodes(plants, controller, scenarios, axes):
    res = jax.vmap(lambda p, s: _simulate(p, controller, s, 1), in_axes=(0, axes))(
        plants, scenarios
    )
    ok = jnp.all(jnp.isfinite(res.angles), axis=(1, 2)) & jnp.all(
        jnp.isfinite(res.tip_deflection), axis=(1, 2)
    )
    peak = jnp.max(jnp.abs(jnp.where(jnp.isfinite(res.angles), res.angles, 0.0)), axis=(1, 2))
    return {k: getattr(res, k) for k in _RECORD}, ok, peak


def run_group_chunk(
    plan: Plan,
    group: Group,
    members: np.ndarray,
    *,
    devices=None,
    params: WristParams | None = None,
) -> dict[str, np.ndarray]:
    """Run `members` (ids of one group) as one sharded, vmapped batch. **Returns** numpy arrays
    per member: the record fields of `_RECORD` (leading member axis), `finite` (bool) and
    `peak_angle` (rad, max |angle| over the finite ticks)."""  # fmt: skip
    cfg = plan.config
    params = WristParams() if params is None else params
    devices = jax.local_devices() if devices is None else list(devices)
    dt = 1.0 / group.rate_hz
    # the networks' layers as matrix products: one product for the whole chunk under vmap
    # (`TanhMLP.products`; the same network to rounding)
    controller = with_products(make_controller(group.controller, params, dt=dt), "dot")
    ref, wrench = scenario_inputs(cfg, group.scenario, dt)
    base = make_scenario(ref, wrench=wrench, delay=group.delay)
    # the group's last chunk is padded to the size of its others (module docstring): one
    # compiled batch for every chunk of the group
    full = max([len(m) for g, m in plan.chunks if plan.groups[g] is group], default=0)
    size = len(devices) * math.ceil(max(len(members), full) / len(devices))
    padded = np.concatenate([members, np.full(size - len(members), members[-1])])
    s = plan.samples
    si = plan.sample_of[padded]
    scale = s["stiffness_scale"][si][:, None] * np.stack(
        [s[f"spring_{i}"][si] for i in range(1, 6)], 1
    )
    keys = jax.vmap(lambda m: jax.random.fold_in(jax.random.PRNGKey(cfg.seed), m))(
        jnp.asarray(padded)
    )
    batched, axes = _batched_scenario(
        base,
        jnp.asarray(scale),
        jnp.asarray(s["payload_kg"][si]),
        jnp.asarray(s["noise_std_m"][si]),
        keys,
    )
    mesh = Mesh(np.array(devices), ("members",))
    split, whole = (
        NamedSharding(mesh, PartitionSpec("members")),
        NamedSharding(mesh, PartitionSpec()),
    )
    # The members' plants are built first on one device (`_plants_many`: one member at a time
    # past `_BATCHED_PLANTS_UP_TO`, which says why), then sharded with the scenarios: batched
    # inside the sharded program, jaxlib's eigendecompositions of two devices deadlocked (2 host
    # devices, chunks of 64; 2026-12-24, jaxlib 0.10.2).
    plants = _plants_many_jit(
        params, batched.stiffness_scale, batched.payload, None, controller.dt, 1
    )
    put = lambda x, a: jax.device_put(x, whole if a is None else split)
    batched = jax.tree.map(put, batched, axes, is_leaf=lambda x: x is None)
    plants = jax.tree.map(lambda x: put(x, 0) if eqx.is_array(x) else x, plants)
    record, ok, peak = _episodes(plants, controller, batched, axes)
    n = len(members)
    out = {k: np.asarray(v)[:n] for k, v in record.items()}
    out["finite"] = np.asarray(ok)[:n]
    out["peak_angle"] = np.asarray(peak)[:n]
    return out


def score(
    plan: Plan, group: Group, members: np.ndarray, raw: dict[str, np.ndarray]
) -> dict[str, np.ndarray]:
    """Metrics, validity mask and status of each member of a chunk from its records."""
    cfg = plan.config
    plane = DIRECTIONS[cfg.direction][0]
    n = len(members)
    values = np.zeros((n, len(METRICS)))
    valid = np.zeros((n, len(METRICS)), dtype=bool)
    status = np.zeros(n, dtype=np.int8)
    for i in range(n):
        if not raw["finite"][i]:
            status[i] = STATUSES.index("nonfinite")
            continue  # metrics stay null: valid = False
        # episode_metrics reads only the _RECORD fields; the others are not transferred
        # (the non-finite case is handled above; the divergence limit is the study's own)
        fields = {
            f: raw[f][i] if f in raw else _UNUSED
            for f in SimulationResult.__dataclass_fields__
            if f != "status"
        }
        one = SimulationResult(**fields, status=RESULTS.successful)
        m = episode_metrics(one, plane)
        m["max_angle_deg"] = math.degrees(float(raw["peak_angle"][i]))
        for j, key in enumerate(METRICS):
            if m[key] is not None:
                values[i, j], valid[i, j] = m[key], True
        if m["max_angle_deg"] > cfg.divergence_limit_deg:
            status[i] = STATUSES.index("diverged")
    return {"members": members.astype(np.int64), "values": values, "valid": valid, "status": status}


def _chunk_path(out: str, index: int) -> str:
    return os.path.join(out, "chunks", f"{index:05d}.npz")


def _read_chunk(path: str, digest: str, members: np.ndarray) -> dict[str, np.ndarray] | None:
    """A finished chunk's results, or None if absent, unreadable or from another study."""
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError):
        return None
    try:
        same = (int(data["format"]) == _CHUNK_FORMAT and bytes(data["digest"]).decode() == digest
                and np.array_equal(data["members"], members))  # fmt: skip
    except (KeyError, UnicodeDecodeError):
        return None
    return data if same else None


def _write_chunk(path: str, digest: str, scored: dict[str, np.ndarray]) -> None:
    with atomic_open(path, "wb", make_parents=True) as f:
        np.savez(
            f,
            format=np.int64(_CHUNK_FORMAT),
            digest=np.frombuffer(digest.encode(), np.uint8),
            **scored,
        )


@dataclasses.dataclass(frozen=True)
class SweepResults:
    """Per-member results of a whole study (arrays over members, in member order) and what this
    process did: `computed` / `reused` chunk counts."""

    plan: Plan
    values: np.ndarray  # (N, len(METRICS)) float
    valid: np.ndarray  # (N, len(METRICS)) bool: False = null
    status: np.ndarray  # (N,) int8 index into STATUSES
    computed: int
    reused: int
    seconds: float


def run_plan(
    plan: Plan,
    out: str,
    *,
    progress: bool = True,
    params: WristParams | None = None,
    after_chunk: Callable[[int], None] | None = None,
) -> SweepResults:
    """Evaluate this process's chunks of `plan` (reusing finished chunk files in `out`), gather
    every process's results and return them (see the module docstring)."""  # fmt: skip
    t0 = time.perf_counter()
    digest = plan.config.digest()
    pid, nproc = jax.process_index(), jax.process_count()
    mine = [i for i in range(len(plan.chunks)) if i % nproc == pid]
    n = plan.num_members
    values = np.zeros((n, len(METRICS)))
    valid = np.zeros((n, len(METRICS)), dtype=bool)
    status = np.zeros(n, dtype=np.int8)
    computed = reused = 0
    todo = []
    for i in mine:
        data = _read_chunk(_chunk_path(out, i), digest, plan.chunks[i][1])
        if data is None:
            todo.append(i)
            continue
        reused += 1
        m = data["members"]
        values[m], valid[m], status[m] = data["values"], data["valid"], data["status"]
    bar = None
    if progress and todo:
        from tqdm import tqdm

        bar = tqdm(total=len(todo), desc=f"{plan.config.name} chunks", unit="chunk", leave=False)
    for i in todo:
        g, members = plan.chunks[i]
        group = plan.groups[g]
        scored = score(plan, group, members, run_group_chunk(plan, group, members, params=params))
        _write_chunk(_chunk_path(out, i), digest, scored)
        values[members], valid[members], status[members] = (
            scored["values"],
            scored["valid"],
            scored["status"],
        )
        computed += 1
        if bar is not None:
            bar.update(1)
        if after_chunk is not None:
            after_chunk(i)
    if bar is not None:
        bar.close()
    if nproc > 1:
        values, valid, status = _gather(plan, values, valid, status)
    return SweepResults(plan, values, valid, status, computed, reused, time.perf_counter() - t0)


def _gather(plan: Plan, values, valid, status):
    """Every process's members, on every process: all-gather the per-member arrays (each
    process's rows are zero except for its own chunks) and keep each member's owner's row."""
    from jax.experimental import multihost_utils

    nproc = jax.process_count()
    owner = np.zeros(plan.num_members, dtype=np.int64)
    for i, (_, members) in enumerate(plan.chunks):
        owner[members] = i % nproc
    allv = np.asarray(multihost_utils.process_allgather(values))  # (P, N, M)
    allm = np.asarray(multihost_utils.process_allgather(valid.astype(np.int8))).astype(bool)
    alls = np.asarray(multihost_utils.process_allgather(status))
    rows = np.arange(plan.num_members)
    return allv[owner, rows], allm[owner, rows], alls[owner, rows]


def init_distributed(
    coordinator: str | None, num_processes: int | None, process_id: int | None
) -> bool:
    """Initialise `jax.distributed` when a coordinator is given (flags, else the environment
    variables `SOFTWRIST_COORDINATOR`, `SOFTWRIST_NUM_PROCESSES`, `SOFTWRIST_PROCESS_ID`).
    **Returns** whether it did. Must run before any other JAX computation."""
    env = os.environ
    coordinator = coordinator or env.get("SOFTWRIST_COORDINATOR")
    if not coordinator:
        if num_processes not in (None, 1) or process_id not in (None, 0):
            raise ValueError("--coordinator: needed with --num-processes / --process-id")
        return False
    try:
        nproc = int(num_processes if num_processes is not None else env["SOFTWRIST_NUM_PROCESSES"])
        pid = int(process_id if process_id is not None else env["SOFTWRIST_PROCESS_ID"])
    except KeyError as e:
        raise ValueError(f"--num-processes/--process-id: not given and {e.args[0]} unset") from None
    except ValueError:
        raise ValueError("--num-processes/--process-id: must be integers") from None
    if nproc < 1 or not 0 <= pid < nproc:
        raise ValueError(f"--process-id: must lie in [0, {nproc}), got {pid}")
    if jax.distributed.is_initialized():
        return True
    jax.distributed.initialize(coordinator_address=coordinator, num_processes=nproc, process_id=pid)
    return True


def parameter_columns(plan: Plan) -> dict[str, np.ndarray]:
    """Each member's parameters: the swept ones by name, plus its five effective stiffness
    factors (`stiffness_factor_1..5` = stiffness_scale * spring_i)."""
    s, si = plan.samples, plan.sample_of
    cols = {name: s[name][si] for name in PARAMETERS if name in plan.config.parameter_names}
    for i in range(1, 6):
        cols[f"stiffness_factor_{i}"] = s["stiffness_scale"][si] * s[f"spring_{i}"][si]
    return cols
