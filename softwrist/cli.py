"""The `softwrist` command line."""

from __future__ import annotations

import argparse
import json
import sys
import time

from ._cli_util import finite, finite_positive

DIRECTIONS = {
    # direction -> (plane, sign): plane 0 radial(+)/ulnar(-), plane 1 extension(+)/flexion(-)
    "radial": (0, 1.0),
    "ulnar": (0, -1.0),
    "extension": (1, 1.0),
    "flexion": (1, -1.0),
}


def _setup_jax():
    import jax

    jax.config.update("jax_enable_x64", True)


# ----------------------------------------------------------------------------- simulate
def _add_open_loop_arguments(p):
    p.add_argument("--direction", choices=sorted(DIRECTIONS), default="ulnar")
    p.add_argument(
        "--current", type=finite("--current"), default=None,
        help="open loop: hold this current (A) on each motor of the direction's tendon pair "
        "(given: open loop; absent: closed loop with --controller)",
    )
    p.add_argument("--duration", type=finite_positive("--duration"), default=5.0, help="seconds")
    p.add_argument(
        "--stiffness-scale", type=finite_positive("--stiffness-scale"), default=1.0,
        help="multiply all five spring stiffnesses (default 1.0)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--save", metavar="FILE", help="write the trajectory log (.npz)")


def open_loop(direction: str, current: float, duration: float, stiffness_scale: float = 1.0):
    """Open-loop run: hold `current` (A) on the direction's tendon pair for `duration` s at 1 kHz.

    **Returns:** a dict of numpy arrays (time, reference, angles, tip_deflection, currents,
    tensions) and the final values.
    """
    import equinox as eqx
    import jax
    import jax.numpy as jnp
    import numpy as np

    from ._params import WristParams
    from ._plant import WristPlant
    from ._tendon import plane_to_motor

    plane, sign = DIRECTIONS[direction]
    base = WristParams()
    params = base.replace(spring_stiffness=np.asarray(base.spring_stiffness) * stiffness_scale)
    n = int(round(duration / 1e-3))
    command = jnp.zeros(2).at[plane].set(sign * current)
    currents = jnp.broadcast_to(plane_to_motor(command), (n, 4))

    @eqx.filter_jit
    def run(params, currents):
        plant = WristPlant(params, dt=1e-3)
        states = plant.rollout(plant.init(), currents)
        return jax.vmap(plant.observe)(states)

    out = run(params, currents)
    return dict(
        time=np.arange(1, n + 1) * 1e-3,
        reference=np.zeros((n, 2)),
        angles=np.asarray(out.angles),
        tip_deflection=np.asarray(out.tip_deflection),
        currents=np.asarray(currents),
        tensions=np.asarray(out.tension),
    )


def _save_log(path, record, source, metadata):
    from ._trajlog import Trajectory, save_trajectory

    traj = Trajectory(
        time=record["time"],
        reference=record["reference"],
        angles=record["angles"],
        tip_deflection=record["tip_deflection"],
        currents=record["currents"],
        tensions=record["tensions"],
        header={"source": source, "metadata": metadata},
    )
    save_trajectory(path, traj)


def _run_open_loop(args) -> int:
    _setup_jax()
    import numpy as np

    t0 = time.perf_counter()
    rec = open_loop(args.direction, args.current, args.duration, args.stiffness_scale)
    result = {
        "mode": "open_loop",
        "direction": args.direction,
        "current_A": args.current,
        "duration_s": args.duration,
        "stiffness_scale": args.stiffness_scale,
        "final_angles_rad": rec["angles"][-1].tolist(),
        "final_angles_deg": np.rad2deg(rec["angles"][-1]).tolist(),
        "final_tip_deflection_m": rec["tip_deflection"][-1].tolist(),
        "seconds": time.perf_counter() - t0,
    }
    if args.save:
        _save_log(args.save, rec, "simulation", {k: v for k, v in result.items() if k != "seconds"})
        result["saved"] = args.save
    if args.json:
        print(json.dumps(result))
    else:
        a = result["final_angles_deg"]
        d = result["final_tip_deflection_m"]
        print(f"open loop, {args.current:g} A on the {args.direction} pair for {args.duration:g} s")
        print(f"final bending angle: plane 0 (radial+) {a[0]:+.3f} deg, plane 1 (extension+) {a[1]:+.3f} deg")
        print(f"final tip deflection: y {d[0] * 1e3:+.3f} mm, z {d[1] * 1e3:+.3f} mm")
        if args.save:
            print(f"trajectory written to {args.save}")
    return 0


def _control_cli():
    try:
        from . import _cli_control
    except ImportError:
        return None
    return _cli_control


def _add_simulate(sub):
    p = sub.add_parser(
        "simulate",
        help="simulate the wrist (open loop with --current, else closed loop)",
        description="Simulate the built-in wrist. With --current: open loop, a held current on "
        "one tendon pair. Otherwise closed loop with --controller, printing step metrics.",
        conflict_handler="resolve",
    )
    _add_open_loop_arguments(p)
    control = _control_cli()
    if control is not None:
        control.add_simulate_arguments(p)
    p.set_defaults(func=_run_simulate)


def _run_simulate(args) -> int:
    control = _control_cli()
    if args.current is None and control is not None:
        _setup_jax()
        return control.run_simulate(args)
    if args.current is None:
        args.current = 0.2
    return _run_open_loop(args)


# ------------------------------------------------------------------------------- bench
def _add_bench(sub):
    p = sub.add_parser("bench", help="run the benchmarks (ratios against baselines, warm and cold)")
    p.add_argument("names", nargs="*", help="benchmarks to run (default: all)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--out", metavar="FILE", help="also write the JSON to FILE (atomically)")
    p.set_defaults(func=_run_bench)


def _run_bench(args) -> int:
    _setup_jax()
    from ._bench import run_benchmarks

    names = args.names or None

    def progress(name):
        if not args.json:
            print(f"running {name} ...", file=sys.stderr, flush=True)

    try:
        results = run_benchmarks(names, progress=progress)
    except ValueError as e:
        print(f"softwrist bench: {e}", file=sys.stderr)
        return 2
    text = json.dumps(results, indent=None if args.json else 2)
    if args.out:
        from ._atomic import atomic_open

        with atomic_open(args.out, "w") as f:
            f.write(json.dumps(results, indent=2) + "\n")
    if args.json:
        print(text)
    else:
        print("| benchmark | warm (ms) | cold (s) | baseline (ms) | ratio |")
        print("|---|---|---|---|---|")
        for name, r in results.items():
            print(
                f"| {name} | {r['warm_s'] * 1e3:.3f} | {r['cold_s']:.2f} | "
                f"{r['baseline_s'] * 1e3:.1f} | {r['ratio']:.1f} |"
            )
    return 0


# ---------------------------------------------------------------------------- reproduce
def _add_reproduce(sub):
    p = sub.add_parser(
        "reproduce",
        help="the main job: simulate the built-in wrist and regenerate the paper's figures",
    )
    p.add_argument("--out", default="paper_figs", help="folder for figures and results (default paper_figs)")
    p.add_argument("--quick", action="store_true", help="shorter runs (for smoke tests)")
    p.add_argument(
        "--parts", nargs="+", metavar="PART",
        help="only these parts (plant, comparison, motions, ...; default: all)",
    )
    p.set_defaults(func=_run_reproduce)


def _run_reproduce(args) -> int:
    _setup_jax()
    from ._reproduce import reproduce

    try:
        reproduce(args.out, quick=args.quick, parts=args.parts)
    except ValueError as e:
        print(f"softwrist reproduce: {e}", file=sys.stderr)
        return 2
    return 0


# --------------------------------------------------------------------------------- main
def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="softwrist",
        description="Tendon-driven soft continuum wrist: simulation, control, benchmarks.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    _add_simulate(sub)
    control = _control_cli()
    if control is not None:
        pc = sub.add_parser("compare", help="run all controllers on the Table-2 scenarios")
        control.add_compare_arguments(pc)
        pc.set_defaults(func=lambda a: (_setup_jax(), control.run_compare(a))[1])
    _add_bench(sub)
    _add_reproduce(sub)
    from . import _cli_rig, _cli_train

    pt = sub.add_parser("train", help="train the neuro-controller (lm, adam, e2e)")
    _cli_train.add_train_arguments(pt)
    pt.set_defaults(func=lambda a: (_setup_jax(), _cli_train.run_train(a))[1])

    _cli_rig.add_export_arguments(sub)
    _cli_rig.add_rig_arguments(sub)

    from . import _design

    pd = sub.add_parser("design", help="design every baseline on the full modal model, with margins")
    _design.add_design_arguments(pd)
    pd.set_defaults(func=lambda a: (_setup_jax(), _design.run_design(a))[1])
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 0
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
