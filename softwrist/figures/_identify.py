"""Figures of stiffness identification (`softwrist identify`): estimates against the truth with
their 95 % intervals, the identifiability spectrum, and a fit against its log.

The functions take plain arrays (factors on the nominal parameters, dimensionless; tip
deflections in m; times in s) and return a matplotlib `Figure`; they write nothing.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

__all__ = ["identifiability_figure", "identification_fit_figure", "identified_vs_true_figure"]

_Z95 = 1.959963984540054  # two-sided 95 % point of the standard normal


def identified_vs_true_figure(
    groups: Mapping[str, Mapping[str, Sequence[float] | np.ndarray]],
    *,
    xlabel: str = "true factor",
    title: str = "",
):
    """Identified against true factors with 95 % intervals, and the relative error.

    **Arguments:**

    - `groups`: `{label: {"true": (n,), "estimate": (n,), "low": (n,), "high": (n,)}}`, factors
      on the nominal parameters (dimensionless) and the bounds of their 95 % intervals (leave
      out `low`/`high` for points without intervals); each group is drawn with its own marker
      (e.g. simulated logs, HIL camera, HIL plant truth).
    - `xlabel`, `title`: labels.

    **Returns** a `Figure`: left, estimate against truth with interval bars and the identity
    line; right, `(estimate - true) / true` with the intervals on the same scale, and each
    group's interval coverage (the fraction of intervals that contain the truth) in the legend.
    """
    import matplotlib.pyplot as plt

    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(10.5, 4.2))
    lo_all, hi_all = [], []
    markers = "os^Dv<>"
    n_groups = max(len(groups), 1)
    for gi, (label, g) in enumerate(groups.items()):
        t, e = np.asarray(g["true"], float), np.asarray(g["estimate"], float)
        has_ci = "low" in g and "high" in g
        lo = np.asarray(g["low"], float) if has_ci else e
        hi = np.asarray(g["high"], float) if has_ci else e
        # spread points of equal truth a little so that repeated draws stay visible
        jitter = (gi - (n_groups - 1) / 2) * 0.004 * max(float(np.ptp(t)) if t.size else 0, 0.25)
        err = np.stack([e - lo, hi - e])
        kw = dict(fmt=markers[gi % len(markers)], ms=4, capsize=2, lw=1, color=f"C{gi % 10}")
        ax.errorbar(t + jitter, e, yerr=err, label=label, **kw)
        if has_ci and t.size:
            cover = np.mean((lo <= t) & (t <= hi))
            label = f"{label}: coverage {cover:.0%} of {t.size}"
        ax2.errorbar(t + jitter, (e - t) / t, yerr=err / t, label=label, **kw)
        # the identity line spans the truths and estimates (an unbounded interval must not
        # stretch the axes)
        finite = np.concatenate([t, e[np.isfinite(e)]])
        if finite.size:
            lo_all.append(finite.min())
            hi_all.append(finite.max())
    if lo_all:
        span = np.array([min(lo_all), max(hi_all)])
        pad = 0.05 * (span[1] - span[0] + 1e-12)
        ends = span + np.array([-pad, pad])
        ax.plot(ends, ends, "k-", lw=0.6, label="identified = true")
    ax.set_xlabel(xlabel)
    ax.set_ylabel("identified factor (95 % interval)")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    ax2.axhline(0, color="k", lw=0.6)
    ax2.set_xlabel(xlabel)
    ax2.set_ylabel("relative error (identified - true) / true")
    ax2.legend(fontsize=7)
    ax2.grid(alpha=0.3)
    fig.suptitle(title or "identified against true stiffness")
    fig.tight_layout()
    return fig


def identifiability_figure(
    spectra: Mapping[str, Sequence[float] | np.ndarray],
    *,
    tolerance: float = 0.05,
    title: str = "",
):
    """The identifiability spectrum: the singular values of each fit's sensitivity matrix (per
    unit log-parameter, in noise standard deviations; `Identification.singular_values`).

    A direction in log-parameter space with singular value `sigma` is known to `+-1.96 / sigma`
    (95 %); the dashed line `1.96 / tolerance` separates the directions resolved to within
    `tolerance` (relative) from the weak ones. **Arguments:** `spectra` `{label: (p,) singular
    values}`; `tolerance` (relative 95 % half-width, default 5 %). **Returns** a `Figure`."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 4))
    for gi, (label, sv) in enumerate(spectra.items()):
        sv = np.asarray(sv, float)
        ax.semilogy(np.arange(1, sv.size + 1), np.maximum(sv, 1e-300), "o-", color=f"C{gi % 10}",
                    label=f"{label} (condition {sv[0] / sv[-1]:.3g})" if sv[-1] > 0 else label)  # fmt: skip
    ax.axhline(_Z95 / tolerance, color="k", ls="--", lw=0.8,
               label=f"resolved to +-{tolerance:.0%} (95 %) above")  # fmt: skip
    ax.set_xlabel("direction (singular value index)")
    ax.set_ylabel("singular value of J / s (per unit log-parameter)")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3, which="both")
    ax.set_title(title or "identifiability spectrum", fontsize=10)
    fig.tight_layout()
    return fig


def identification_fit_figure(
    time: Sequence[float] | np.ndarray,
    measured: np.ndarray,
    predictions: Mapping[str, np.ndarray],
    *,
    title: str = "",
):
    """A log's measured tip deflection against model predictions, per plane.

    **Arguments:** `time` (T,) s; `measured` (T, 2) m (NaN where the marker was lost);
    `predictions` `{label: (T, 2) m}` (e.g. the nominal and the identified wrist). **Returns** a
    `Figure` with the two planes' deflections (mm) and each prediction's residual (mm), whose
    RMS is given in the legend."""
    import matplotlib.pyplot as plt

    t = np.asarray(time, float)
    y = np.asarray(measured, float)
    fig, axes = plt.subplots(2, 2, figsize=(11, 5.5), sharex=True)
    for plane in (0, 1):
        ax, axr = axes[0, plane], axes[1, plane]
        ax.plot(t, 1e3 * y[:, plane], ".", ms=2, color="0.4", label="measured")
        for gi, (label, p) in enumerate(predictions.items()):
            p = np.asarray(p, float)
            r = y[:, plane] - p[:, plane]
            rms = np.sqrt(np.nanmean(r**2))
            ax.plot(t, 1e3 * p[:, plane], "-", lw=1, color=f"C{gi % 10}", label=label)
            axr.plot(
                t, 1e3 * r, ".", ms=2, color=f"C{gi % 10}", label=f"{label}: RMS {1e3 * rms:.3g} mm"
            )
        ax.set_ylabel(f"tip deflection, plane {plane} (mm)")
        axr.set_ylabel("measured - model (mm)")
        axr.set_xlabel("time (s)")
        ax.legend(fontsize=7)
        axr.legend(fontsize=7)
        ax.grid(alpha=0.3)
        axr.grid(alpha=0.3)
    fig.suptitle(title or "fit against the log")
    fig.tight_layout()
    return fig
