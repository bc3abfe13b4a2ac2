"""Figures of parameter studies (`softwrist sweep`), drawn from the study's results table.

Both functions take the table as columns (`{name: list}`, e.g. `pyarrow.Table.to_pydict()` of
`softwrist.sweep.read_table(path)`; nulls as `None`) and return a matplotlib `Figure`; they
write nothing. Members that did not succeed (status `diverged` or `nonfinite`) are never drawn
as if they had a metric: the metric lines join successful members only, and every member's
status is drawn in its own panel, so a gap in a line is always explained.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

__all__ = ["spring_sensitivity", "spring_sensitivity_figure", "sweep_metric_figure"]

#: Metrics drawn on a log axis (errors span decades between controllers).
_LOG_METRICS = ("steady_state_error_rad", "steady_state_error_m", "rmse_m", "tracking_rmse_m")
_STATUS_MARKERS = {"successful": "o", "diverged": "x", "nonfinite": "s"}


def _column(columns: Mapping[str, Sequence], name: str) -> np.ndarray:
    if name not in columns:
        raise ValueError(f"{name}: not a column of the table (columns: {', '.join(columns)})")
    return np.asarray(columns[name], dtype=object)


def _floats(values: np.ndarray) -> np.ndarray:
    """Object array with `None` for null -> float array with NaN for null (for plotting only)."""
    return np.array([np.nan if v is None else float(v) for v in values], dtype=float)


def sweep_metric_figure(
    columns: Mapping[str, Sequence],
    *,
    x: str = "stiffness_scale",
    metrics: Sequence[str] = ("settling_time_s", "steady_state_error_rad", "rmse_m"),
    scenario: str | None = None,
    title: str = "",
):
    """Each metric against the swept parameter `x`, one line per controller, and a status panel.

    **Arguments:**

    - `columns`: the study's table as columns (module docstring): needs `controller`,
      `scenario`, `status`, `x` and each of `metrics`.
    - `x`: the parameter on the horizontal axis (e.g. `stiffness_scale`, the factor on all five
      springs, dimensionless).
    - `metrics`: metric columns (units in their names: s, rad, m); errors are drawn on a log
      axis.
    - `scenario`: the scenario to draw (default: the first in the table).
    - `title`: figure title.

    **Returns** a `Figure` with one panel per metric (a line through the successful members of
    each controller; a member whose metric is undefined, e.g. never settled, leaves a gap
    marked by an open circle on the axis floor) and a last panel with every member's status per
    controller (o successful, x diverged, square nonfinite).
    """
    import matplotlib.pyplot as plt

    ctrl = _column(columns, "controller")
    scen = _column(columns, "scenario")
    status = _column(columns, "status")
    xs = _floats(_column(columns, x))
    scenario = scen[0] if scenario is None else scenario
    sel_s = scen == scenario
    if not np.any(sel_s):
        raise ValueError(f"scenario: {scenario!r} is not in the table")
    controllers = list(dict.fromkeys(ctrl[sel_s].tolist()))
    fig, axes = plt.subplots(
        1, len(metrics) + 1, figsize=(3.9 * (len(metrics) + 1), 3.6), squeeze=False
    )
    axes = axes[0]
    colors = {c: f"C{i % 10}" for i, c in enumerate(controllers)}
    for ax, key in zip(axes, metrics):
        y_all = _floats(_column(columns, key))
        for c in controllers:
            idx = np.flatnonzero(sel_s & (ctrl == c))
            idx = idx[np.argsort(xs[idx])]
            ok = status[idx] == "successful"
            y = np.where(
                ok, y_all[idx], np.nan
            )  # not successful: a gap, explained in the status panel
            ax.plot(xs[idx], y, "o-", ms=3, lw=1.2, color=colors[c], label=c)
            undefined = ok & np.isnan(y_all[idx])  # succeeded, but the metric does not exist
            if np.any(undefined):
                ax.plot(xs[idx][undefined], np.zeros(int(undefined.sum())), "o", mfc="none",
                        color=colors[c], ms=6, transform=ax.get_xaxis_transform(), clip_on=False)  # fmt: skip
        ax.set_xlabel(x)
        ax.set_ylabel(key)
        if key in _LOG_METRICS:
            ax.set_yscale("log")
        ax.grid(alpha=0.3)
    ax = axes[-1]
    for row, c in enumerate(controllers):
        idx = np.flatnonzero(sel_s & (ctrl == c))
        for name, marker in _STATUS_MARKERS.items():
            m = idx[status[idx] == name]
            if m.size:
                ax.plot(xs[m], np.full(m.size, row), marker, color=colors[c], ms=5,
                        mfc="none" if name == "nonfinite" else None,
                        label=name if row == 0 or name != "successful" else None)  # fmt: skip
    ax.set_yticks(range(len(controllers)), controllers)
    ax.set_ylim(-0.7, len(controllers) - 0.3)
    ax.set_xlabel(x)
    ax.set_title("status: o successful, x diverged, □ nonfinite", fontsize=8)
    ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle(title or f"scenario {scenario}: metrics against {x} (gaps: see status)")
    fig.tight_layout()
    return fig


def spring_sensitivity(
    columns: Mapping[str, Sequence], metric: str, *, scenario: str | None = None
) -> dict[str, np.ndarray]:
    """How much each spring's stiffness moves `metric`, per controller, from a Latin hypercube
    over the five spring factors (successful members with a defined metric only).

    The coefficients `b` of the least-squares fit `metric ~ a + sum_i b_i ln(k_i / k_i0)` over
    the members (`k_i / k_i0` = column `stiffness_factor_i`): `b_i` is the metric's change (in
    its own unit) per unit log factor of spring `i`; `-b_i ln 2` is the change when spring `i`
    alone is halved. **Returns** `{"controller": (C,) names, "coefficient": (C, 5), "members":
    (C,) members used}` (NaN coefficients where fewer than 7 members are usable)."""
    ctrl = _column(columns, "controller")
    scen = _column(columns, "scenario")
    status = _column(columns, "status")
    y_all = _floats(_column(columns, metric))
    logk = np.stack(
        [np.log(_floats(_column(columns, f"stiffness_factor_{i}"))) for i in range(1, 6)], 1
    )
    scenario = scen[0] if scenario is None else scenario
    controllers = list(dict.fromkeys(ctrl[scen == scenario].tolist()))
    coef = np.full((len(controllers), 5), np.nan)
    used = np.zeros(len(controllers), dtype=np.int64)
    for ci, c in enumerate(controllers):
        sel = (scen == scenario) & (ctrl == c) & (status == "successful") & np.isfinite(y_all)
        used[ci] = int(sel.sum())
        if used[ci] >= 7:  # five slopes and an intercept, with one degree of freedom left
            a = np.concatenate([np.ones((used[ci], 1)), logk[sel]], 1)
            coef[ci] = np.linalg.lstsq(a, y_all[sel], rcond=None)[0][1:]
    return {"controller": np.asarray(controllers), "coefficient": coef, "members": used}


def spring_sensitivity_figure(
    columns: Mapping[str, Sequence],
    metric: str = "rmse_m",
    *,
    scenario: str | None = None,
    title: str = "",
):
    """`metric` against each spring's own factor (top row: one panel per spring, a point per
    successful member, a colour per controller), then per controller and spring the change of
    `metric` when that spring alone is halved (`-b_i ln 2` of [`spring_sensitivity`][], in the
    metric's unit), next to the status counts of the members. **Returns** a `Figure`."""
    import matplotlib.pyplot as plt

    sens = spring_sensitivity(columns, metric, scenario=scenario)
    names, coef = sens["controller"], sens["coefficient"]
    ctrl = _column(columns, "controller")
    scen = _column(columns, "scenario")
    status = _column(columns, "status")
    y_all = _floats(_column(columns, metric))
    scenario = scen[0] if scenario is None else scenario
    fig = plt.figure(figsize=(12, 6.6))
    grid = fig.add_gridspec(2, 10, height_ratios=(1, 1.15))
    top = [fig.add_subplot(grid[0, 2 * i : 2 * i + 2]) for i in range(5)]
    ok = (scen == scenario) & (status == "successful") & np.isfinite(y_all)
    members = [ok & (ctrl == c) for c in names]
    for i, axs in enumerate(top):
        factor = _floats(_column(columns, f"stiffness_factor_{i + 1}"))
        for ci, (c, sel) in enumerate(zip(names, members)):
            axs.plot(factor[sel], y_all[sel], ".", ms=4, color=f"C{ci % 10}",
                     label=c if i == 0 else None)  # fmt: skip
        axs.set_xlabel(f"spring {i + 1} factor")
        axs.grid(alpha=0.3)
        if i:
            axs.sharey(top[0])
            axs.tick_params(labelleft=False)
    top[0].set_ylabel(metric)
    top[0].legend(fontsize=6)
    ax = fig.add_subplot(grid[1, :7])
    ax2 = fig.add_subplot(grid[1, 7:])
    width = 0.8 / max(len(names), 1)
    for ci, c in enumerate(names):
        ax.bar(np.arange(5) + ci * width, -coef[ci] * np.log(2.0), width,
               label=f"{c} ({sens['members'][ci]} members)", color=f"C{ci % 10}")  # fmt: skip
    ax.set_xticks(np.arange(5) + 0.4 - width / 2, [f"spring {i}" for i in range(1, 6)])
    ax.axhline(0, color="k", lw=0.5)
    ax.set_ylabel(f"change of {metric}\nwhen this spring is halved")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3, axis="y")
    bottom = np.zeros(len(names))
    for name in _STATUS_MARKERS:
        counts = np.array(
            [np.sum((scen == scenario) & (ctrl == c) & (status == name)) for c in names]
        )
        ax2.barh(np.arange(len(names)), counts, left=bottom, label=name,
                 color={"successful": "0.75", "diverged": "C3", "nonfinite": "k"}[name])  # fmt: skip
        bottom = bottom + counts
    ax2.set_yticks(np.arange(len(names)), names)
    ax2.set_xlabel("members")
    ax2.legend(fontsize=7)
    ax2.set_title("status", fontsize=9)
    fig.suptitle(title or f"scenario {scenario}: sensitivity of {metric} to each spring")
    fig.tight_layout()
    return fig
