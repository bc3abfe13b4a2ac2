"""The results table of a study and its plots.

**Table** (`OUT/<name>.parquet`, Apache Parquet through pyarrow; Parquet rather than CSV because
it keeps nulls distinct from numbers, keeps column types, and is read by pandas, polars, R and
DuckDB alike): one row per member, columns

- `member` (int64), `controller`, `scenario` (string);
- the swept parameters by name (float64; `delay_ticks` int64) and `stiffness_factor_1..5`
  (float64, the effective factor on each spring);
- the metrics of `METRICS` (float64, **null** where a metric is undefined: never settled, no net
  step, or a nonfinite member);
- `status` (string, one of `STATUSES`).

The file's schema metadata holds the study's digest and its config as JSON.

**Plots** (PNG, atomic): `OUT/<name>_<scenario>.png`, one panel per metric of the study, the
metric against the study's `plot_x` parameter, one line per controller (and per value of any
other grid parameter); members that did not succeed are drawn as crosses. For a Latin hypercube
over the springs, `OUT/<name>_sensitivity.png`: per controller and spring, the standardised
regression coefficient of the first metric on the log stiffness factor of each spring (successful
members only), i.e. how many standard deviations the metric moves per standard deviation of that
spring.
"""

from __future__ import annotations

import dataclasses
import json
import os

import numpy as np

from .._atomic import atomic_open
from ._config import METRICS
from ._run import STATUSES, SweepResults, parameter_columns


def results_table(results: SweepResults):
    """The study's `pyarrow.Table` (see the module docstring)."""
    import pyarrow as pa

    plan, cfg = results.plan, results.plan.config
    cols: dict[str, pa.Array] = {
        "member": pa.array(np.arange(plan.num_members, dtype=np.int64)),
        "controller": pa.array([cfg.controllers[i] for i in plan.controller_of]),
        "scenario": pa.array([cfg.scenarios[i] for i in plan.scenario_of]),
    }
    for name, v in parameter_columns(plan).items():
        cols[name] = pa.array(v.astype(np.int64) if name == "delay_ticks" else v)
    for j, key in enumerate(METRICS):
        if key in cfg.metrics or key == "max_angle_deg":
            cols[key] = pa.array(results.values[:, j], mask=~results.valid[:, j])
    cols["status"] = pa.array([STATUSES[s] for s in results.status])
    meta = {"softwrist_study_digest": cfg.digest(),
            "softwrist_study_config": json.dumps(dataclasses.asdict(cfg))}  # fmt: skip
    return pa.table(cols).replace_schema_metadata(meta)


def write_table(table, path: str) -> None:
    """Write a `pyarrow.Table` to Parquet atomically."""
    import pyarrow.parquet as pq

    with atomic_open(path, "wb", make_parents=True) as f:
        pq.write_table(table, f)


def read_table(path: str):
    """Read a study's table back (a `pyarrow.Table`)."""
    import pyarrow.parquet as pq

    return pq.read_table(path)


def _save(fig, path: str) -> None:
    import matplotlib.pyplot as plt

    with atomic_open(path, "wb", make_parents=True) as f:
        fig.savefig(f, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)


def write_plots(results: SweepResults, out: str) -> list[str]:
    """Draw the study's plots into `out` (see the module docstring); **returns** their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plan, cfg = results.plan, results.plan.config
    params = parameter_columns(plan)
    x_all = params[cfg.plot_x] if cfg.plot_x in params else params["stiffness_factor_1"]
    others = [n for n in cfg.grid if n != cfg.plot_x]
    ok = results.status == STATUSES.index("successful")
    paths = []
    for xi, scen in enumerate(cfg.scenarios):
        fig, axes = plt.subplots(
            1, len(cfg.metrics), figsize=(4.2 * len(cfg.metrics), 3.6), squeeze=False
        )
        for ax, key in zip(axes[0], cfg.metrics):
            j = METRICS.index(key)
            for ci, ctrl in enumerate(cfg.controllers):
                sel = (plan.controller_of == ci) & (plan.scenario_of == xi)
                combos = sorted({tuple(params[o][m] for o in others) for m in np.flatnonzero(sel)})
                for combo in combos:
                    m = sel.copy()
                    for o, v in zip(others, combo):
                        m &= params[o] == v
                    idx = np.flatnonzero(m)
                    idx = idx[np.argsort(x_all[idx])]
                    label = ctrl + "".join(f", {o}={v:g}" for o, v in zip(others, combo))
                    y = np.where(results.valid[idx, j], results.values[idx, j], np.nan)  # plot gaps
                    good = ok[idx]
                    line = ax.plot(x_all[idx][good], y[good], "o-" if cfg.method == "grid" else "o",
                                   ms=3, label=label)[0]  # fmt: skip
                    if np.any(~good):
                        ax.plot(x_all[idx][~good], y[~good], "x", color=line.get_color(), ms=5)
            ax.set_xlabel(cfg.plot_x)
            ax.set_ylabel(key)
            if key in (
                "steady_state_error_rad",
                "other_plane_peak_error_rad",
                "other_plane_steady_state_error_rad",
                "steady_state_error_m",
                "rmse_m",
                "tracking_rmse_m",
            ):
                ax.set_yscale("log")
        axes[0][0].legend(fontsize=6)
        fig.suptitle(f"{cfg.name}: scenario {scen} (x: not successful)")
        path = os.path.join(out, f"{cfg.name}_{scen}.png")
        _save(fig, path)
        paths.append(path)
    springs = [n for n in cfg.ranges if n.startswith("spring_")]
    if cfg.method == "lhs" and springs:
        j = METRICS.index(cfg.metrics[0])
        fig, ax = plt.subplots(figsize=(7, 3.8))
        width = 0.8 / len(cfg.controllers)
        for ci, ctrl in enumerate(cfg.controllers):
            sel = (plan.controller_of == ci) & ok & results.valid[:, j]
            x = np.stack([np.log(params[f"stiffness_factor_{s[-1]}"][sel]) for s in springs], 1)
            y = results.values[sel, j]
            coef = _standardised_coefficients(x, y)
            ax.bar(np.arange(len(springs)) + ci * width, coef, width, label=ctrl)
        ax.set_xticks(np.arange(len(springs)) + 0.4 - width / 2, springs)
        ax.set_ylabel(f"standardised effect on {cfg.metrics[0]}")
        ax.axhline(0, color="k", lw=0.5)
        ax.legend(fontsize=7)
        fig.suptitle(
            f"{cfg.name}: sensitivity to each spring (Latin hypercube, successful members)"
        )
        path = os.path.join(out, f"{cfg.name}_sensitivity.png")
        _save(fig, path)
        paths.append(path)
    return paths


def _standardised_coefficients(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Least-squares coefficients of standardised `y` on standardised columns of `x` (zeros
    where there are too few members or no spread)."""
    if x.shape[0] <= x.shape[1] + 1:
        return np.zeros(x.shape[1])
    sx, sy = x.std(0), y.std()
    if sy == 0 or np.any(sx == 0):
        return np.zeros(x.shape[1])
    coef, *_ = np.linalg.lstsq((x - x.mean(0)) / sx, (y - y.mean()) / sy, rcond=None)
    return coef
