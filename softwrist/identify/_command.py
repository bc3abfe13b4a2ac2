"""`softwrist identify LOG... [--per-spring] [--json]` and `softwrist excite --out PLAN`.

The lead's CLI wires `add_arguments` / `run` (identify) and `add_excite_arguments` /
`run_excite` (excite); bad input raises `ValueError("<key>: <what is wrong>")`, printed by the
CLI as one line (exit 2).
"""

from __future__ import annotations

import argparse
import json
import math

import numpy as np


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The `identify` command's arguments."""
    parser.add_argument(
        "logs",
        nargs="+",
        metavar="LOG",
        help="trajectory logs (.npz: simulate --save, rig sim, rig run)",
    )
    parser.add_argument(
        "--per-spring",
        action="store_true",
        help="one factor per spring (default: one global scale)",
    )
    parser.add_argument("--hand-mass", action="store_true", help="also identify the hand mass")
    parser.add_argument(
        "--params", metavar="FILE", help="nominal parameters (JSON; default the built-in wrist)"
    )
    parser.add_argument(
        "--out", metavar="FILE", help="write the identified parameters (JSON, for train --params)"
    )
    parser.add_argument("--profile", action="store_true",
                        help="check the first parameter's interval against its profile likelihood")  # fmt: skip
    parser.add_argument("--tolerance", type=float, default=0.05,
                        help="relative 95 %% half-width below which a parameter is identifiable (default 0.05)")  # fmt: skip
    parser.add_argument(
        "--max-steps", type=int, default=100, help="Levenberg-Marquardt steps (default 100)"
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def identify_logs(
    paths,
    *,
    per_spring=False,
    hand_mass=False,
    params_file=None,
    tolerance=0.05,
    max_steps=100,
    profile=False,
) -> tuple[dict, object]:
    """Identify from log files; **returns** `(summary dict as --json prints it, Identification)`."""  # fmt: skip
    from .._x64 import require_float64

    require_float64()
    from ._fit import identifiability, identify, profile_interval
    from ._logs import read_logs
    from ._params_json import load_params_json

    if isinstance(max_steps, bool) or not isinstance(max_steps, int) or max_steps < 1:
        raise ValueError(f"--max-steps: must be an integer >= 1, got {max_steps!r}")
    base = load_params_json(params_file) if params_file else None
    logs = read_logs(list(paths))
    ident = identify(logs, per_spring=per_spring, hand_mass=hand_mass, base=base, tolerance=tolerance,
                     max_steps=max_steps)  # fmt: skip
    report = identifiability(logs, ident)
    f = ident.factors
    k_nom = np.asarray(ident.base.spring_stiffness)
    names = [f"spring_{i}" for i in range(1, 6)]
    if per_spring:
        k_ci = [[ident.ci95[n][0] * k, ident.ci95[n][1] * k] for n, k in zip(names, k_nom)]
        scale = float(np.exp(np.mean([math.log(f[n]) for n in names])))
    else:
        lo, hi = ident.ci95["stiffness_scale"]
        k_ci = [[lo * k, hi * k] for k in k_nom]
        scale = f["stiffness_scale"]
    p = ident.params
    summary = {
        "stiffness_scale": scale,
        "stiffness": np.asarray(p.spring_stiffness).tolist(),
        "stiffness_ci95": k_ci,
        "parameters": f,
        "ci95": {n: list(v) for n, v in ident.ci95.items()},
        "identifiable": ident.identifiable,
        "damping_alpha": float(p.damping_alpha),
        "damping_beta": float(p.damping_beta),
        "hand_mass_kg": float(p.hand_mass),
        "iterations": ident.iterations,
        "converged": ident.converged,
        "seconds": ident.seconds,
        "residual_rms_m": ident.residual_rms_m,
        "noise_std_m": ident.noise_std_m,
        "samples": ident.samples,
        "logs": [d.path for d in logs],
        "report": report,
    }
    if profile:
        summary["profile"] = profile_interval(logs, ident, 0)
    return summary, ident


def _json_safe(x):
    """Infinite bounds (an unidentifiable parameter's interval, a zero singular value) become
    JSON `null`; the `identifiable` flags say why."""
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_safe(v) for v in x]
    return x


def run(args) -> int:
    """Run `identify`; **returns** the exit code (0)."""
    summary, ident = identify_logs(args.logs, per_spring=args.per_spring, hand_mass=args.hand_mass,
                                   params_file=args.params, tolerance=args.tolerance,
                                   max_steps=args.max_steps, profile=args.profile)  # fmt: skip
    if args.out:
        from ._params_json import save_params_json

        meta = {
            k: summary[k] for k in ("parameters", "ci95", "identifiable", "residual_rms_m", "logs")
        }
        save_params_json(args.out, ident.params, metadata={"identification": _json_safe(meta)})  # pyright: ignore[reportAttributeAccessIssue]
        summary["saved"] = args.out
    if args.json:
        print(json.dumps(_json_safe(summary), allow_nan=False, default=float))
        return 0
    print(f"identified from {len(summary['logs'])} log(s), {summary['samples']} samples, "
          f"{summary['iterations']} Levenberg-Marquardt steps in {summary['seconds']:.2f} s; "
          f"residual RMS {summary['residual_rms_m'] * 1e3:.3f} mm")  # fmt: skip
    for n, v in summary["parameters"].items():
        lo, hi = summary["ci95"][n]
        ok = "" if summary["identifiable"][n] else "   (not identifiable)"
        print(f"  {n:16s} {v:.4f}  95 % [{lo:.4f}, {hi:.4f}]{ok}")
    print("  stiffness (N m/rad): " + ", ".join(f"{k:.4f}" for k in summary["stiffness"]))
    for w in summary["report"]["warnings"]:
        print(f"warning: {w}")
    for a in summary["report"]["advice"]:
        print(f"advice: {a}")
    if "profile" in summary:
        pr = summary["profile"]
        print(f"profile likelihood of {pr['parameter']}: 95 % [{pr['ci95'][0]:.4f}, {pr['ci95'][1]:.4f}] "
              f"(Gauss-Newton [{pr['gauss_newton_ci95'][0]:.4f}, {pr['gauss_newton_ci95'][1]:.4f}])")  # fmt: skip
    if args.out:
        print(f"parameters written to {args.out}")
    return 0


def add_excite_arguments(parser: argparse.ArgumentParser) -> None:
    """The `excite` command's arguments."""
    parser.add_argument(
        "--out", required=True, metavar="PLAN", help="excitation plan to write (.npz)"
    )
    parser.add_argument("--dt", type=float, default=1e-3, help="tick (s, default 0.001)")
    parser.add_argument("--chirp-s", type=float, default=6.0, help="length of each chirp (s)")
    parser.add_argument("--f-low", type=float, default=0.5, help="chirp start frequency (Hz)")
    parser.add_argument("--f-high", type=float, default=60.0, help="chirp end frequency (Hz)")
    parser.add_argument(
        "--amplitude", type=float, default=0.04, help="chirp amplitude (A, signed plane current)"
    )
    parser.add_argument("--step-current", type=float, default=0.12, help="step current (A)")
    parser.add_argument(
        "--hold", type=float, default=0.75, help="step hold and free-decay time (s)"
    )
    parser.add_argument(
        "--simulate", metavar="LOG", help="also write the log of running the plan in simulation"
    )
    parser.add_argument(
        "--stiffness-scale", type=float, default=1.0, help="with --simulate: hidden spring factor"
    )
    parser.add_argument(
        "--noise-std", type=float, default=5e-4, help="with --simulate: marker noise (m)"
    )
    parser.add_argument("--seed", type=int, default=0, help="with --simulate: noise seed")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def run_excite(args) -> int:
    """Run `excite`; **returns** the exit code (0)."""
    from .._x64 import require_float64

    require_float64()
    from .._params import WristParams
    from ._excite import excitation_plan, save_plan, simulate_plan
    from ._logs import measured_log

    plan = excitation_plan(dt=args.dt, chirp_s=args.chirp_s, f_low=args.f_low, f_high=args.f_high,
                           amplitude=args.amplitude, step_current=args.step_current, hold=args.hold)  # fmt: skip
    save_plan(args.out, plan)
    out = {
        "plan": args.out,
        "duration_s": float(len(plan["time"]) * args.dt),
        "segments": plan["header"]["segments"],
    }
    if args.simulate:
        from .._trajlog import save_trajectory

        s = args.stiffness_scale
        if not (math.isfinite(s) and s > 0):
            raise ValueError(f"--stiffness-scale: must be finite and > 0, got {s}")
        base = WristParams()
        hidden = base.replace(spring_stiffness=np.asarray(base.spring_stiffness) * s)
        traj = simulate_plan(hidden, plan)
        save_trajectory(args.simulate, measured_log(traj, args.noise_std, args.seed,
                                                    metadata={"stiffness_scale": s, "excitation": plan["header"]}))  # fmt: skip
        out["log"] = args.simulate
    if args.json:
        print(json.dumps(out))
    else:
        print(
            f"excitation plan ({out['duration_s']:.1f} s, {len(out['segments'])} segments) written to {args.out}"
        )
        if args.simulate:
            print(f"simulated log written to {args.simulate}")
    return 0
