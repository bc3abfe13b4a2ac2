"""`softwrist reproduce`: the main job on the built-in simulated wrist, in stages.

    model -> dataset -> lm -> e2e -> compare -> sweep -> identify -> figures

- **model**: the wrist itself: static shapes in the four directions, the open-loop response to
  held currents, the paper's eight motions under the PID (Fig. 5), the zeros of the marker
  output against its offset, the natural frequencies.
- **dataset**: the closed-loop PID data set (`softwrist.training.make_pid_dataset`).
- **lm**: the paper's supervised fit with trainlm-like Levenberg-Marquardt, for the paper's
  error-only input and for (e, integral, derivative) (`fit_lm`; Fig. 4, Table 1).
- **e2e**: the (e, integral, derivative) network trained on, end to end through the closed loop
  (`train_e2e`); both networks of this run are then simulated on the nominal 30 deg ulnar step.
- **compare**: Table 2, every controller at 1 kHz and at the rig's camera loop
  (`softwrist.figures.rate_comparison`), and the loop margins of the shipped PID, SMC
  (its boundary layer's interior) and LQG designs on the full modal model
  (`softwrist.figures.design_margins(search=False)`; the design searches of `softwrist design`
  take minutes and are left to that command).
- **sweep**: steady-state error and settling time against a common spring-stiffness scale.
- **identify**: a simulated, noisy camera log of a PID step on a wrist with softer springs, and
  the spring scale identified from it (`softwrist.identify`) with its 95 % interval.
- **figures**: every figure and table, drawn by `softwrist.figures` (the functions the
  notebooks use): PNG with the plotted data as CSV, tables as Markdown and CSV.

Every stage shows a tqdm bar over its own steps; at the end a summary table (stage, time, key
figures) and the list of files written are printed, and `results.json` (every stage's figures
and times) is written atomically. `--stages` runs a subset; a stage's inputs are run first.

Times (README.md, "Quick start"): measured 2026-12-15 on the idle 2-core CPU, the full run
2 min 57 s and `--quick` 1 min 33 s (stages as the README gives them: model 25.5 s, dataset
11.9, lm 14.5, e2e 35.9, compare 60.7, sweep 1.1, identify 15.1, figures 7.5 s). A `--quick`
run measured 2026-12-22 on the 2-core CPU, on a host that ran everything ~1.4x slower than on
2026-12-15, took 89 s of stages (95 s wall): model 17.1, dataset 12.4, lm 7.4, e2e 12.2,
compare 12.3, sweep 0.0, identify 19.6, figures 8.2 s. Most of either run is XLA compiling one
closed loop per controller, rate and batch shape, so every closed-loop episode goes through
batches of compare's three scenarios (`_simulate_in_batches`), which the stages share.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from tqdm import tqdm

from ._atomic import atomic_open
from ._conventions import DIRECTIONS

__all__ = ["STAGES", "reproduce"]

#: the stages in run order.
STAGES = ("model", "dataset", "lm", "e2e", "compare", "sweep", "identify", "figures")
#: the parts of the former `--parts` option -> the stages that now make their files.
PARTS: dict[str, tuple[str, ...]] = {
    "plant": ("model",), "motions": ("model",), "training": ("lm",), "comparison": ("compare",),
    "stiffness_sweep": ("sweep",),
}  # fmt: skip
#: what each stage needs run before it.
NEEDS: dict[str, tuple[str, ...]] = {"lm": ("dataset",), "e2e": ("lm",)}

DIRECTION, ANGLE_DEG = "ulnar", 30.0
HIDDEN_SCALE = 0.8  # the identify stage's "true" spring scale (softer springs, as on the rig)


def _size(quick: bool) -> dict[str, Any]:
    from .controllers import CONTROLLER_NAMES

    # quick: a 1 s identification log (the first second of the 3 s step), the length
    # tests/test_identify.py fits (one compiled fit for both)
    if quick:
        return dict(episodes=8, lm_epochs=15, e2e=dict(steps=3, batch=2, duration=2.0),
                    duration=3.0, controllers=("pid", "nn"),
                    scenarios=("nominal", "disturbance"), scales=3,
                    sweep_controllers=("pid",), identify_duration=1.0)  # fmt: skip
    return dict(episodes=48, lm_epochs=300, e2e=dict(steps=100, batch=4, duration=3.0),
                duration=5.0, controllers=CONTROLLER_NAMES,
                scenarios=("nominal", "stiffness_minus_30pct", "disturbance"), scales=9,
                sweep_controllers=("pid", "nn_lm", "nn_e2e", "nn_ff", "nn_adaptive", "smc", "mrac",
                                   "model"), identify_duration=5.0)  # fmt: skip


def _bar(stage: str, total: int):
    return tqdm(total=total, desc=f"{stage:9s}", unit="step", leave=True)


# ----------------------------------------------------------------------------------- stages
def _dataset(ctx: dict, size: dict) -> dict:
    from .training import make_pid_dataset

    with _bar("dataset", 1) as bar:
        ds = make_pid_dataset(seed=0, n_episodes=size["episodes"], params=ctx["params"])
        bar.update(1)
    ctx["dataset"] = ds
    return {"samples": ds.n_samples, "episodes": size["episodes"]}


def _lm(ctx: dict, size: dict) -> dict:
    from .training import fit_lm

    out, hists, nets = {}, {}, {}
    features = ("error", "pid")
    with _bar("lm", len(features) * size["lm_epochs"]) as bar:
        for f in features:
            done = [0]

            def tick(_, done=done):
                done[0] += 1
                bar.update(1)

            net, h = fit_lm(ctx["dataset"], features=f, seed=0, params=ctx["params"],
                            max_epochs=size["lm_epochs"], progress=tick)  # fmt: skip
            bar.update(size["lm_epochs"] - done[0])  # an early stop skips the rest
            hists[f], nets[f] = h, net
            out[f] = {"R_train": h.r_train, "R_val": h.r_val, "R_test": h.r_test,
                      "R_all": h.r_all, "epochs": h.n_epochs, "stop": str(h.stop_reason),
                      "gradient": float(h.grad_norm[-1]), "mu": float(h.mu[-1])}  # fmt: skip
    ctx["histories"], ctx["networks"] = hists, nets
    return out


# XLA compiles one closed loop per controller class, loop rate and batch shape, and compiling
# is most of a quick run. So every closed-loop episode of the run goes through batches of
# compare's width (the three scenarios of `comparison_scenarios`, at the same length and static
# fields): the stages share one compiled loop per controller and rate, instead of compiling a
# single-episode loop here and an 8-episode one there.
_WIDTH = 3


def _step_batch(duration: float, stiffness_scale: float = 1.0):
    """Compare's batch (`comparison_scenarios`): member 0 is the nominal step."""
    from ._compare import comparison_scenarios

    return comparison_scenarios(DIRECTION, ANGLE_DEG, stiffness_scale=stiffness_scale,
                                duration=duration)  # fmt: skip


def _simulate_in_batches(params, controller, scenarios: Sequence[Any]):
    """`simulate_many` of the (unbatched) `scenarios` in batches of `_WIDTH`, the last padded
    with copies of its final member; **returns** one batched result of `len(scenarios)`."""
    import jax

    from ._simulate import simulate_many, stack_scenarios

    parts = []
    for i in range(0, len(scenarios), _WIDTH):
        chunk = list(scenarios[i : i + _WIDTH])
        chunk += [chunk[-1]] * (_WIDTH - len(chunk))
        parts.append(simulate_many(params, controller, stack_scenarios(chunk)))
    n = len(scenarios)
    return jax.tree.map(lambda *xs: np.concatenate([np.asarray(x) for x in xs])[:n], *parts)


def _e2e(ctx: dict, size: dict) -> dict:
    from ._episode import episode_metrics
    from ._simulate import simulate_many
    from .training import E2EConfig, train_e2e
    from .training._e2e import SHIPPED_MARGIN_WEIGHT

    # with the margin term the shipped nn_e2e was trained with (softwrist.training._e2e)
    cfg = E2EConfig(**size["e2e"], margin_weight=SHIPPED_MARGIN_WEIGHT)
    with _bar("e2e", cfg.steps + 2) as bar:
        net, hist = train_e2e(ctx["networks"]["pid"], ctx["params"], config=cfg,
                              progress=lambda _: bar.update(1))  # fmt: skip
        plane = DIRECTIONS[DIRECTION][0]
        batch = _step_batch(size["duration"])
        runs, metrics = {}, {}
        for label, ctrl in (("nn_lm (this run)", ctx["networks"]["pid"]),
                            ("nn_e2e (this run)", net)):  # fmt: skip
            res = simulate_many(ctx["params"], ctrl, batch, throw=False).member(0)
            runs[label], metrics[label] = res, episode_metrics(res, plane)
            bar.update(1)
    ctx["e2e_network"], ctx["own_runs"] = net, runs
    return {"steps": cfg.steps, "batch": cfg.batch, "loss_first": float(hist.loss[0]),
            "loss_last": float(hist.loss[-1]), "step_metrics": metrics}  # fmt: skip


def _compare(ctx: dict, size: dict) -> dict:
    from .figures import RATES, design_margins, rate_comparison

    tables, records = {}, {}
    with _bar("compare", len(RATES) + 1) as bar:
        for rate in RATES:
            keep: dict[str, Any] | None = records if rate == next(iter(RATES)) else None
            tables[rate] = rate_comparison(rate, direction=DIRECTION, angle_deg=ANGLE_DEG,
                                           duration=size["duration"],
                                           controllers=size["controllers"],
                                           scenarios=size["scenarios"], params=ctx["params"],
                                           records=keep)  # fmt: skip
            bar.update(1)
        margins = design_margins(ctx["params"], search=False)
        bar.update(1)
    ctx["tables"], ctx["records"], ctx["margins"] = tables, records, margins
    return {"tables": tables, "margins": margins}


def _sweep(ctx: dict, size: dict) -> dict:
    from ._episode import episode_metrics
    from ._simulate import make_scenario, step_reference
    from .controllers import make_controller

    # the step of compare with every spring scaled; the controllers keep their nominal design
    scales = np.linspace(0.6, 1.4, size["scales"])
    names = size["sweep_controllers"]
    params, plane = ctx["params"], DIRECTIONS[DIRECTION][0]
    ref = step_reference(DIRECTION, ANGLE_DEG, duration=size["duration"])
    scenarios = [make_scenario(ref, stiffness_scale=float(s)) for s in scales]
    results: dict[str, Any] = {}
    with _bar("sweep", len(names)) as bar:
        for name in names:
            res = _simulate_in_batches(params, make_controller(name, params), scenarios)
            results[name] = [episode_metrics(res.member(i), plane) for i in range(len(scales))]
            bar.update(1)
    ctx["sweep"] = (scales, results)
    return {"scales": scales.tolist(), "results": results}


def _identify(ctx: dict, size: dict) -> dict:
    import jax

    from ._simulate import SimulationFailed, simulate_many, status_names
    from .controllers import make_controller
    from .identify import identify, log_data, measured_log

    params = ctx["params"]
    noise = 5e-4
    with _bar("identify", 2) as bar:
        # the step at the run's episode length (the compiled loop of the other stages), the log
        # its first `identify_duration` s (the loop is causal: the shorter episode's record)
        batch = _step_batch(max(size["duration"], size["identify_duration"]),
                            stiffness_scale=HIDDEN_SCALE)  # fmt: skip
        episode = simulate_many(params, make_controller("pid", params), batch).member(0)
        if status_names(episode.status) != "successful":
            raise SimulationFailed(f"identify: the PID step on the softer wrist ended "
                                   f"{status_names(episode.status)}")  # fmt: skip
        n = round(size["identify_duration"] / float(np.asarray(episode.time)[1]))
        episode = jax.tree.map(lambda a: a[:n] if np.ndim(a) else a, episode)
        log = log_data(measured_log(episode, noise, 0, params=params))
        bar.update(1)
        ident = identify([log])
        bar.update(1)
    scale = ident.factors["stiffness_scale"]
    lo, hi = ident.ci95["stiffness_scale"]
    return {"true_stiffness_scale": HIDDEN_SCALE, "identified": scale, "ci95": [lo, hi],
            "noise_std_m": noise, "converged": ident.converged,
            "residual_rms_m": ident.residual_rms_m}  # fmt: skip


def _model(ctx: dict, size: dict) -> dict:
    import jax
    import jax.numpy as jnp

    from . import figures as F
    from ._plant import WristPlant, build_plant
    from ._simulate import MOTIONS, make_scenario, motion_reference
    from ._tendon import plane_to_motor
    from .controllers import make_controller

    params = ctx["params"]
    with _bar("model", 4) as bar:
        shapes = {}
        for name, (plane, sign) in DIRECTIONS.items():
            degs = (15.0, 30.0, 45.0)
            angles = np.zeros((3, 2))
            angles[:, plane] = sign * np.deg2rad(degs)
            pos, _ = F.static_shapes(params, angles)
            shapes[name] = list(zip(degs, pos))
        bar.update(1)
        plant = build_plant(params)
        n = round(size["duration"] / plant.dt)

        @jax.jit
        def open_loop(p, commands):
            pl = WristPlant(p)

            def one(c):
                states = pl.rollout(pl.init(), jnp.broadcast_to(plane_to_motor(c), (n, 4)))
                return jax.vmap(pl.angles)(states)

            return jax.vmap(one)(commands)

        cmds = np.zeros((4, 2))
        for i, (plane, sign) in enumerate(DIRECTIONS.values()):
            cmds[i, plane] = sign * 0.2
        ang = np.asarray(open_loop(params, jnp.asarray(cmds)))
        curves = {name: np.rad2deg(ang[i, :, plane])
                  for i, (name, (plane, _)) in enumerate(DIRECTIONS.items())}  # fmt: skip
        bar.update(1)
        scenarios = [make_scenario(motion_reference(m, duration=size["duration"])) for m in MOTIONS]
        res = _simulate_in_batches(params, make_controller("pid", params), scenarios)
        d = size["duration"]
        snaps = F.motion_snapshots(params, res, [0.3, 0.6, 1.0, 2.0, d - 0.05])
        bar.update(1)
        zeros = F.marker_zeros(params, np.linspace(0.0, 3 * float(params.marker_offset), 16))
        bar.update(1)
    f_bend, f_ax = (np.asarray(f) for f in plant.natural_frequencies())
    ctx["model"] = {"shapes": shapes, "open_loop": (np.arange(1, n + 1) * plant.dt, curves),
                    "motions": snaps, "zeros": zeros}  # fmt: skip
    final = {m: float(np.rad2deg(np.max(np.abs(np.asarray(res.angles[i]))))) for i, m in
             enumerate(MOTIONS)}  # fmt: skip
    return {"bending_frequencies_hz": f_bend.tolist(), "axial_frequencies_hz": f_ax.tolist(),
            "open_loop_final_angle_deg_at_0.2A": {k: float(v[-1]) for k, v in curves.items()},
            "motion_peak_angle_deg": final,
            "critical_marker_offset_m": zeros["critical_offset_m"],
            "wrist_length_m": float(params.length)}  # fmt: skip


def _figures(ctx: dict, size: dict) -> dict:
    from . import figures as F

    out, params = ctx["out"], ctx["params"]
    written: list[str] = []
    counts = {"model": 4, "histories": 5, "records": 1, "tables": 2, "margins": 1, "sweep": 1}
    bar = _bar("figures", sum(v for k, v in counts.items() if k in ctx))

    def save(fig, stem):
        written.extend(F.save_figure(fig, os.path.join(out, stem)))
        bar.update(1)

    def table(header_rows, stem, title):
        written.extend(F.save_table(*header_rows, os.path.join(out, stem), title=title))
        bar.update(1)

    with bar:
        if "model" in ctx:
            m = ctx["model"]
            save(F.wrist_shapes_figure(m["shapes"]), "wrist_shapes")
            save(F.open_loop_figure(*m["open_loop"], title="Open loop: 0.2 A held on one "
                                    "tendon pair"), "open_loop_step")  # fmt: skip
            save(F.motions_figure(m["motions"], disc_radius=float(params.disc_radius)),
                 "model_motions")  # fmt: skip
            save(F.output_zeros_figure(m["zeros"], marker_offset_m=float(params.marker_offset)),
                 "model_output_zeros")  # fmt: skip
        if "histories" in ctx:
            for f, h in ctx["histories"].items():  # one history's Fig. 4 (the former file names)
                save(F.training_figure(h), f"training_lm_{f}")
            save(F.regression_figure(ctx["histories"]), "training_regression")
            save(F.training_state_figure(ctx["histories"]), "training_state")
            table(F.table1_rows(ctx["histories"], ctx["networks"]), "table1",
                  "Table 1: NN training")  # fmt: skip
        if "records" in ctx:
            runs = {**ctx["records"], **ctx.get("own_runs", {})}
            save(F.step_response_figure(runs, plane=DIRECTIONS[DIRECTION][0],
                                        title=f"{ANGLE_DEG:g} deg {DIRECTION} step"),
                 "step_response")  # fmt: skip
        if "tables" in ctx:
            table(F.table2_rows(ctx["tables"]), "table2", "Table 2: 30 deg ulnar step, both rates")
            path = os.path.join(out, "table2.json")  # {rate: {scenario: {controller: metrics}}}
            with atomic_open(path, "w") as f:
                json.dump(_jsonable(ctx["tables"]), f, indent=2, allow_nan=False)
                f.write("\n")
            written.append(path)
            save(F.rates_figure(ctx["tables"], scenarios=("nominal", "disturbance")),
                 "table2_rates")  # fmt: skip
        if "margins" in ctx:
            table(F.design_margin_rows(ctx["margins"]), "design_margins",
                  "Loop margins of the shipped designs on the full modal model")  # fmt: skip
        if "sweep" in ctx:
            save(F.stiffness_sweep_figure(*ctx["sweep"]), "stiffness_sweep")
    ctx["written"].extend(written)
    return {"files": [os.path.basename(p) for p in written]}


_RUN: dict[str, Callable[[dict, dict], dict]] = {
    "model": _model, "dataset": _dataset, "lm": _lm, "e2e": _e2e, "compare": _compare, "sweep": _sweep,
    "identify": _identify, "figures": _figures,
}  # fmt: skip


# ------------------------------------------------------------------------------- the summary
def _g(v: Any, unit: str = "") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "never"
    return f"{v:.3g}{unit}"


def _key_figures(stage: str, r: dict) -> str:
    if stage == "model":
        f = r["bending_frequencies_hz"]
        return (f"first bending modes {f[0]:.3g}, {f[1]:.3g} Hz; critical marker offset "
                f"{r['critical_marker_offset_m'] * 1e3:.1f} mm")  # fmt: skip
    if stage == "dataset":
        return f"{r['samples']} samples, {r['episodes']} episodes"
    if stage == "lm":
        return ", ".join(f"R_all {f} {r[f]['R_all']:.4f} ({r[f]['epochs']} ep)"
                         for f in ("error", "pid") if f in r)  # fmt: skip
    if stage == "e2e":
        m = r["step_metrics"].get("nn_e2e (this run)", {})
        return (f"loss {r['loss_first']:.3g} -> {r['loss_last']:.3g}; step settling "
                f"{_g(m.get('settling_time_s'), ' s')}")  # fmt: skip
    if stage == "compare":
        nominal = next(iter(r["tables"].values()))["nominal"]
        best = min((m["settling_time_s"], n) for n, m in nominal.items()
                   if m.get("settling_time_s") is not None) if nominal else None  # fmt: skip
        return (f"{len(nominal)} controllers x {len(r['tables'])} rates; fastest at 1 kHz: "
                + (f"{best[1]} {best[0]:.2f} s" if best else "none settled"))  # fmt: skip
    if stage == "sweep":
        return f"{len(r['results'])} controllers x {len(r['scales'])} scales"
    if stage == "identify":
        lo, hi = r["ci95"]
        return (f"stiffness scale {r['identified']:.4f} [{lo:.4f}, {hi:.4f}] "
                f"(true {r['true_stiffness_scale']:g})")  # fmt: skip
    if stage == "figures":
        return f"{len(r['files'])} files"
    return ""


def summary_table(results: dict) -> str:
    """The printed summary: one row per stage that ran (stage, time s, key figures)."""
    rows = [(s, results[s]["seconds"], _key_figures(s, results[s])) for s in STAGES if s in results]
    lines = [f"{'stage':10s} {'time (s)':>9s}  key figures", "-" * 72]
    lines += [f"{s:10s} {t:9.1f}  {k}" for s, t, k in rows]
    lines.append(f"{'total':10s} {sum(t for _, t, _ in rows):9.1f}")
    return "\n".join(lines)


def _with_needs(stages: Sequence[str]) -> list[str]:
    want = set(stages)
    for s in list(want):
        stack = [s]
        while stack:
            for need in NEEDS.get(stack.pop(), ()):
                if need not in want:
                    want.add(need)
                    stack.append(need)
    return [s for s in STAGES if s in want]


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, (np.floating, float)):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, (np.integer, np.bool_)):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    return obj


def reproduce(
    out: str = "paper_figs",
    quick: bool = False,
    stages: Sequence[str] | None = None,
    parts: Sequence[str] | None = None,
) -> dict:
    """Run the stages (module docstring; `stages` a subset of `STAGES`, default all, with their
    inputs), write the figures, tables and `results.json` into `out`, print the summary.

    `parts` (deprecated, the former option): names of `PARTS`, run as their stages plus
    `figures`.

    **Returns** the results (as written to `results.json`: per stage its key figures and
    `seconds`, plus `files`, the names written). **Raises** `ValueError` for an unknown stage
    or part.
    """
    from ._params import WristParams

    if parts is not None:
        bad = [p for p in parts if p not in PARTS]
        if bad:
            raise ValueError(f"unknown part(s) {', '.join(bad)}; known: {', '.join(PARTS)}")
        stages = [*(s for p in parts for s in PARTS[p]), *(stages or ()), "figures"]
    names = list(STAGES) if stages is None else list(dict.fromkeys(stages))
    unknown = [s for s in names if s not in STAGES]
    if unknown:
        raise ValueError(f"unknown stage(s) {', '.join(unknown)}; known: {', '.join(STAGES)}")
    names = _with_needs(names)
    os.makedirs(out, exist_ok=True)
    size = _size(quick)
    ctx: dict[str, Any] = {"out": out, "params": WristParams(), "written": []}
    results: dict[str, Any] = {"quick": quick, "stages": names}
    for stage in names:
        t0 = time.perf_counter()
        r = _RUN[stage](ctx, size)
        r["seconds"] = time.perf_counter() - t0
        results[stage] = _jsonable(r)
    path = os.path.join(out, "results.json")
    with atomic_open(path, "w") as f:
        json.dump(results, f, indent=2, allow_nan=False)
        f.write("\n")
    files = sorted({os.path.basename(p) for p in ctx["written"]} | {"results.json"})
    results["files"] = files
    print(summary_table(results))
    print(f"files written to {out}/:")
    for name in files:
        print(f"  {name}")
    return results
