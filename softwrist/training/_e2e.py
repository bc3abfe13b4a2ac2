"""End-to-end training of the neuro-controller through the closed loop, with atomic checkpoints
and resume.

**End to end** ([`train_e2e`][]). From the supervised weights, the controller's layers are trained
by backpropagating through whole closed-loop episodes (`softwrist.simulate_many`, one
`lax.scan` over the exact plant per episode, `jax.vmap` over a batch) with optax Adam on
`eqx.filter(layers, eqx.is_inexact_array)`. The loss of a batch is

    L = mean_{b, k, plane} ((y - y_m) / s_y)^2 + w_u mean_{b, k, plane} (u / current_limit)^2,

`y` the true tip deflection, `y_m` the second-order reference-model output of
`softwrist._simulate` (the same model `tracking_rmse_m` uses), `s_y = 1 mm`, `u` the signed plane
current, `w_u` the effort weight (`E2EConfig.effort_weight`). A network of a point on the hand
(`NeuroController.offset` = `a` > 0) is trained on that point: `y = y_5 + a theta` against the
reference model of `r_5 + a theta_r` (the same model run on the target angle,
`angle_reference_model`, times `a`, added to the deflection's). Each step draws a new batch from
`(seed, step)` alone (a step of 5-45 deg in one of the four directions, every spring scaled by
one factor uniform in `1 +- 30 %` and then each by its own factor uniform in `1 +- 20 %`, a
payload `0-0.2 kg`, on half of the episodes a push of 2 N for 0.3 s against the motion at a time
uniform in 1.5-2.5 s: the training set of `softwrist._robust`, whose held-out set is disjoint
from it), so a resumed run sees the same batches as an uninterrupted one.
Full BPTT: the carry is ~60 numbers per episode, so storing the 3000 ticks of 8 episodes takes a
few MB; no truncation or checkpointed scan is needed. One `eqx.filter_jit` covers the gradient and
the Adam update.

**Checkpoints** ([`save_checkpoint`][], [`load_checkpoint`][]): one file, a UTF-8 JSON header line
(`{"format": "softwrist-e2e-checkpoint", "version": 1, "step", "config", "losses"}`) followed by
`equinox.tree_serialise_leaves` of `(network, opt_state)` (version 2; version 1 stored the whole
controller) (NumPy records, no pickle), written
atomically (temporary file, fsync, `os.replace`). `train_e2e(checkpoint=path)` writes it every
`checkpoint_every` steps and, when the file exists with the same config, resumes from it.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import time
from collections.abc import Callable
from typing import Any, final

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax

from .._atomic import atomic_open
from .._conventions import DIRECTIONS, OPPOSITE_DIRECTIONS
from .._params import WristParams
from .._simulate import (
    _reference_model_run,
    make_scenario,
    pulse_wrench,
    simulate_many,
    stack_scenarios,
    step_reference,
)
from ..controllers import NeuroController

CHECKPOINT_FORMAT = "softwrist-e2e-checkpoint"
CHECKPOINT_VERSION = 2
TRACKING_SCALE = 1e-3  # m: errors in mm keep the loss O(1) for a ~15 mm step
#: The margin weight the shipped 1 kHz `nn_e2e` was trained with (`softwrist train`'s default
#: at 1 kHz, and `softwrist reproduce`'s): the smaller of the two weights tried (1 and 10) that
#: brings the linearised loop's peak sensitivity to the baselines' design criterion, Ms <= 2,
#: on the nominal model (measured 2026-12-23: Ms 1.99-2.18 over the six holding currents;
#: weight 1 left 2.47-3.27; benchmarks/e2e-margin-2026-12-23.md).
SHIPPED_MARGIN_WEIGHT = 10.0


@dataclasses.dataclass(frozen=True)
class E2EConfig:
    """Settings of [`train_e2e`][] (all JSON-able; stored in the checkpoint).

    - `steps`: Adam steps; `batch`: episodes per step; `duration` (s) per episode.
    - `learning_rate`: Adam step size on the raw weights; `clip`: global gradient-norm clip.
    - `effort_weight`: `w_u` of the loss (module docstring).
    - `amplitude_deg`: (min, max) step size (deg); `stiffness_spread`: springs scaled by a factor
      uniform in `1 +- spread`; `spring_spread`: then each spring by its own factor uniform in
      `1 +- spring_spread`; `payload_max` (kg).
    - `push_force` (N), `push_length` (s), `push_start` (min, max) s, `push_fraction`: the one
      push shape, on that fraction of the episodes (0 turns it off).
    - `noise_std` (m), `delay` (ticks): the measurement of the loop trained for (the rig's
      0.2 mm and 3 ticks for a rig-rate network; 0 at 1 kHz).
    - `reference_omega` (rad/s): the reference model the loss tracks (default the simulator's
      `REFERENCE_OMEGA = 5`, critically damped).
    - `margin_weight`, `ms_max`: with `margin_weight > 0` the loss also penalises the peak
      sensitivity of the network's linearised loop on the nominal full model, at each
      holding current of the nominal poses ([`margin_penalty`][]); 0 (default) leaves the loss
      as it was, and the config's JSON (hence old checkpoints) without the two keys.
    - `seed`: the batches are drawn from `(seed, step)`.
    - `checkpoint_every`: steps between checkpoints.
    """

    steps: int = 150
    batch: int = 8
    duration: float = 3.0
    learning_rate: float = 3e-3
    clip: float = 1.0
    effort_weight: float = 1e-3
    amplitude_deg: tuple[float, float] = (5.0, 45.0)
    stiffness_spread: float = 0.3
    spring_spread: float = 0.2
    payload_max: float = 0.2
    push_force: float = 2.0
    push_length: float = 0.3
    push_start: tuple[float, float] = (1.5, 2.5)
    push_fraction: float = 0.5
    noise_std: float = 0.0
    delay: int = 0
    reference_omega: float = 5.0
    seed: int = 0
    checkpoint_every: int = 10
    margin_weight: float = 0.0
    ms_max: float = 2.0

    def __post_init__(self):
        for name in ("steps", "batch", "checkpoint_every"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"E2EConfig.{name} must be an int >= 1, got {v!r}")
        for name in ("duration", "learning_rate", "clip", "reference_omega"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"E2EConfig.{name} must be a positive number, got {v!r}")
        if not (
            self.effort_weight >= 0
            and self.payload_max >= 0
            and 0 <= self.stiffness_spread < 0.9
            and 0 <= self.spring_spread < 0.9
        ):
            raise ValueError(
                "E2EConfig: effort_weight, payload_max >= 0 and 0 <= stiffness_spread, "
                "spring_spread < 0.9 required"
            )
        push_ok = (
            self.push_force >= 0
            and self.push_length > 0
            and 0 <= self.push_fraction <= 1
            and 0 <= self.push_start[0] <= self.push_start[1]
        )
        if not push_ok:
            raise ValueError(
                "E2EConfig: push_force >= 0, push_length > 0, 0 <= push_fraction <= 1 and "
                f"0 <= push_start min <= max required, got {self.push_force}, "
                f"{self.push_length}, {self.push_fraction}, {self.push_start}"
            )
        if not (self.noise_std >= 0 and isinstance(self.delay, int) and self.delay >= 0):
            raise ValueError("E2EConfig: noise_std >= 0 (m) and delay an int >= 0 required")
        if not (
            isinstance(self.margin_weight, (int, float))
            and math.isfinite(self.margin_weight)
            and self.margin_weight >= 0
            and isinstance(self.ms_max, (int, float))
            and math.isfinite(self.ms_max)
            and self.ms_max > 1
        ):
            raise ValueError(
                "E2EConfig: margin_weight >= 0 and a finite ms_max > 1 required, got "
                f"{self.margin_weight!r}, {self.ms_max!r}"
            )
        lo, hi = self.amplitude_deg
        if not 0 <= lo <= hi < 80:
            raise ValueError(
                f"E2EConfig.amplitude_deg must satisfy 0 <= min <= max < 80, got {self.amplitude_deg}"
            )

    def to_json(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["amplitude_deg"] = list(self.amplitude_deg)
        d["push_start"] = list(self.push_start)
        if self.margin_weight == 0:  # the loss without the term: the JSON of before it existed
            del d["margin_weight"], d["ms_max"]
        return d


@final
class E2EHistory(eqx.Module):
    """Record of [`train_e2e`][]: `loss` (steps,) the batch loss before each update,
    `wall_time` (steps,) s since the start of the call (entries before a resume carry the
    times of the earlier run), `resumed_from` the step a resume started at (0: fresh)."""

    loss: np.ndarray
    wall_time: np.ndarray
    resumed_from: int


def e2e_batch(config: E2EConfig, step: int, *, dt: float = 1e-3):
    """The batch of step `step`: `config.batch` step references drawn from
    `numpy.random.default_rng((seed, step))` (module docstring). **Returns** a batched `Scenario`."""
    rng = np.random.default_rng((config.seed, step))
    dirs = list(DIRECTIONS)
    out = []
    for _i in range(config.batch):
        d = dirs[int(rng.integers(0, 4))]
        angle = float(rng.uniform(*config.amplitude_deg))
        scale = float(rng.uniform(1 - config.stiffness_spread, 1 + config.stiffness_spread))
        springs = rng.uniform(1 - config.spring_spread, 1 + config.spring_spread, 5)
        payload = float(rng.uniform(0.0, config.payload_max))
        push_at = float(rng.uniform(*config.push_start))
        pushed = bool(rng.random() < config.push_fraction) and config.push_force > 0
        ref = step_reference(d, angle, duration=config.duration, dt=dt)
        wrench = None
        if pushed:
            wrench = pulse_wrench(ref.shape[0], dt, force=config.push_force,
                                  direction=OPPOSITE_DIRECTIONS[d], start=push_at,
                                  length=config.push_length)  # fmt: skip
        out.append(make_scenario(ref, stiffness_scale=scale * springs, payload=payload,
                                 wrench=wrench, noise_std=config.noise_std, delay=config.delay,
                                 seed=int(rng.integers(0, 2**31 - 1)),
                                 prefilter_omega=config.reference_omega))  # fmt: skip
    return stack_scenarios(out)


def angle_reference_model(scenario, dt: float) -> jax.Array:
    """The reference model of `softwrist._simulate` (the scenario's `prefilter_omega`,
    `prefilter_zeta`) run on the target angles `scenario.reference` (T, 2) rad of one
    scenario, from the straight wrist at rest: its output (T, 2) rad at the ticks, as
    `SimulationResult.reference_model` is for the deflection."""
    ref = scenario.reference
    return _reference_model_run(scenario, ref, jnp.zeros(2, dtype=ref.dtype), dt)[0]


def e2e_loss(controller, params: WristParams, scenarios, effort_weight) -> jax.Array:
    """The end-to-end loss (module docstring) of `controller` on a batched `Scenario`
    (dimensionless; differentiable w.r.t. the controller's arrays and `params`). The tracked
    output is the one the controller regulates: a network of a point on the hand
    (`NeuroController.offset` > 0) is trained on that point."""
    res = simulate_many(params, controller, scenarios)
    y, target = res.tip_deflection, res.reference_model
    offset = getattr(controller, "offset", 0.0)
    if offset != 0:
        model = jax.vmap(lambda sc: angle_reference_model(sc, controller.dt))(scenarios)
        y = y + offset * res.angles
        target = target + offset * model
    track = jnp.mean(((y - target) / TRACKING_SCALE) ** 2)
    effort = jnp.mean((res.plane_current / controller.current_limit) ** 2)
    return track + effort_weight * effort


class MarginData(eqx.Module):
    """What [`margin_penalty`][] needs of the plant, computed once per training run
    ([`margin_data`][]): `z` the unit-circle points `exp(j w dt)` of a frequency grid, `plant`
    the nominal full model's response there (disc-5 deflection, or the point of a network of a
    point on the hand, per plane current, with the
    loop's delay), `currents` the plane currents that hold the nominal poses."""

    z: jax.Array
    plant: jax.Array
    currents: jax.Array


def margin_data(
    params: WristParams, dt: float, delay: int = 0, points: int = 600, offset: float = 0.0
) -> MarginData:
    """[`MarginData`][] for the loop of period `dt` (s) with `delay` ticks, on `points`
    log-spaced frequencies from 0.01 rad/s to just below Nyquist; the plant's output is disc
    5's deflection, or with `offset` > 0 (m) the point that far beyond it on the hand."""
    from .._design import _plant_response, holding_currents

    output, a = ("marker", offset) if offset > 0 else ("deflection", params.marker_offset)
    pr = _plant_response(params, dt, delay, output, float(a), points)
    currents = holding_currents(params)
    return MarginData(
        z=jnp.asarray(np.exp(1j * pr.omega * dt)),
        plant=jnp.asarray(pr.resp),
        currents=jnp.asarray(currents),
    )


def margin_penalty(controller: NeuroController, data: MarginData, ms_max) -> jax.Array:
    """`mean_c relu(Ms_c - ms_max)^2` over the holding currents `c` of `data`: `Ms_c` the
    peak of `|1 / (1 + C_c P)|` on the grid, `C_c` the network's law linearised at zero error
    and error rate with the integral that commands `c` (`softwrist._design.holding_integral`:
    bisection, and the implicit derivative of how that integral moves with the weights), as
    the discrete PID of the shared filters (`softwrist._design.pid_frequency_response`).
    Differentiable in the weights; what `softwrist._design.network_margins` reports, as a
    loss. A peak below `ms_max` on a stable loop keeps the Nyquist curve `1/ms_max` away from
    -1 (gain margin >= `ms_max/(ms_max-1)`, phase margin >= `2 asin(1/(2 ms_max))`)."""
    from .._design import _features_at, _raw_law, holding_integral, pid_frequency_response

    if controller.features != "pid":
        raise ValueError("margin_penalty needs a network on (e, I, D) features")
    law, z = _raw_law(controller), data.z
    a = jnp.exp(-controller.dt / controller.tau_d).astype(z.dtype)

    def peak(c):
        x = _features_at(holding_integral(controller, c))
        kp, ki, kd = jax.jacfwd(law)(x).astype(z.dtype)
        ctrl = pid_frequency_response(kp, ki, kd, a, controller.dt, z)
        return jnp.max(jnp.abs(1.0 / (1.0 + ctrl * data.plant)))

    ms = jax.vmap(peak)(data.currents)
    return jnp.mean(jnp.maximum(ms - ms_max, 0.0) ** 2)


def _trainable(controller):
    return controller.mlp


def _with(controller, layers):
    return eqx.tree_at(_trainable, controller, layers)


def _optimiser(learning_rate, clip):
    return optax.chain(optax.clip_by_global_norm(clip), optax.adam(learning_rate))


@eqx.filter_jit
def _e2e_step(controller, opt_state, params, scenarios, hyper, margin=None):
    # one training step: loss, gradient w.r.t. the layers, Adam update (STYLE practice 6). The
    # optimiser is built inside the trace from array hyper-parameters, so a new config does not
    # recompile (optax closures would hash as new static arguments). `margin`: None, or
    # (MarginData, weight, ms_max) for the margin term of the loss.
    effort_weight, learning_rate, clip = hyper
    optimiser = _optimiser(learning_rate, clip)
    layers, frozen = eqx.partition(_trainable(controller), eqx.is_inexact_array)

    def loss_fn(lay):
        ctrl = _with(controller, eqx.combine(lay, frozen))
        loss = e2e_loss(ctrl, params, scenarios, effort_weight)
        if margin is not None:
            data, weight, ms_max = margin
            loss = loss + weight * margin_penalty(ctrl, data, ms_max)
        return loss

    loss, grads = eqx.filter_value_and_grad(loss_fn)(layers)
    with jax.numpy_dtype_promotion("standard"):  # optax mixes its int32 step count with floats
        updates, opt_state = optimiser.update(grads, opt_state, layers)
    new_layers = eqx.apply_updates(_trainable(controller), updates)
    return _with(controller, new_layers), opt_state, loss


def save_checkpoint(path, controller, opt_state, *, step: int, config: E2EConfig, losses) -> None:
    """Write an e2e checkpoint (module docstring) atomically."""
    header = {
        "format": CHECKPOINT_FORMAT, "version": CHECKPOINT_VERSION, "step": int(step),
        "config": config.to_json(), "losses": [float(v) for v in losses[:step]],
    }  # fmt: skip
    with atomic_open(path, make_parents=True) as fh:
        fh.write((json.dumps(header) + "\n").encode("utf-8"))
        eqx.tree_serialise_leaves(fh, (_trainable(controller), opt_state))


def load_checkpoint(path, controller, opt_state):
    """Read a checkpoint into the skeletons `(controller, opt_state)` (same structure as saved).
    **Returns** `(controller, opt_state, header)`. **Raises** `ValueError` for another format,
    version or structure."""
    path = os.fspath(path)
    with open(path, "rb") as fh:
        try:
            header = json.loads(fh.readline().decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as err:
            raise ValueError(f"{path}: not a softwrist e2e checkpoint (bad JSON header)") from err
        if not isinstance(header, dict) or header.get("format") != CHECKPOINT_FORMAT:
            raise ValueError(f"{path}: not a softwrist e2e checkpoint")
        if header.get("version") != CHECKPOINT_VERSION:
            raise ValueError(
                f"{path}: checkpoint version {header.get('version')!r}, expected {CHECKPOINT_VERSION}"
            )
        try:
            mlp, opt_state = eqx.tree_deserialise_leaves(fh, (_trainable(controller), opt_state))
        except Exception as err:
            raise ValueError(
                f"{path}: checkpoint arrays do not match this controller ({err})"
            ) from err
    return _with(controller, mlp), opt_state, header


def train_e2e(
    controller: NeuroController,
    params: WristParams | None = None,
    *,
    config: E2EConfig = E2EConfig(),
    checkpoint: str | os.PathLike[str] | None = None,
    progress: Callable[[dict[str, float]], None] | None = None,
) -> tuple[NeuroController, E2EHistory]:
    """Train `controller`'s layers end to end through the closed loop (module docstring).

    **Arguments:** `controller` (the starting [`NeuroController`][], e.g. from [`fit_lm`][]);
    `params` (nominal wrist, default `WristParams()`); `config` ([`E2EConfig`][]); `checkpoint`
    (file path: written every `config.checkpoint_every` steps and at the end; if it exists with
    the same config the run resumes from it); `progress` (called after every step with `step`,
    `loss`, `seconds`).

    **Returns:** `(controller, history)` after `config.steps` steps. A resumed run returns the
    same controller as an uninterrupted one (the batches depend only on `(seed, step)`).
    """
    if not isinstance(controller, NeuroController):
        raise ValueError(f"controller must be a NeuroController, got {type(controller).__name__}")
    if not isinstance(config, E2EConfig):
        raise ValueError(f"config must be an E2EConfig, got {type(config).__name__}")
    params = WristParams() if params is None else params
    opt_state = _optimiser(1.0, 1.0).init(eqx.filter(_trainable(controller), eqx.is_inexact_array))
    t0 = time.perf_counter()
    losses: list[float] = []
    times: list[float] = []
    start = 0
    if checkpoint is not None and os.path.exists(checkpoint):
        ctrl_c, opt_c, header = load_checkpoint(checkpoint, controller, opt_state)
        if header.get("config") != config.to_json():
            raise ValueError(
                f"{checkpoint}: written with another config; delete it or pass the same config"
            )
        controller, opt_state, start = ctrl_c, opt_c, int(header["step"])
        losses = list(header["losses"])
        times = [float("nan")] * start
    hyper = tuple(
        jnp.asarray(float(v)) for v in (config.effort_weight, config.learning_rate, config.clip)
    )
    margin = None
    if config.margin_weight > 0:
        data = margin_data(params, controller.dt, config.delay, offset=controller.offset)
        margin = (data, jnp.asarray(float(config.margin_weight)), jnp.asarray(float(config.ms_max)))
    for step in range(start, config.steps):
        scen = e2e_batch(config, step, dt=controller.dt)
        controller, opt_state, loss = _e2e_step(controller, opt_state, params, scen, hyper, margin)
        losses.append(float(loss))
        times.append(time.perf_counter() - t0)
        done = step + 1
        if checkpoint is not None and (done % config.checkpoint_every == 0 or done == config.steps):
            save_checkpoint(
                checkpoint, controller, opt_state, step=done, config=config, losses=losses
            )
        if progress is not None:
            progress({"step": done, "loss": losses[-1], "seconds": times[-1]})
    return controller, E2EHistory(
        loss=np.asarray(losses), wall_time=np.asarray(times), resumed_from=start
    )
