"""`softwrist export`: the neuro-controller's weights in the rig's softwrist-mlp format
(`rig/WEIGHTS.md`): JSON, npz or a C header for the AVR."""

from __future__ import annotations

import argparse

from ._common import CLIError, finite_positive, writable_output

__all__ = ["register", "run"]

_positive = finite_positive


def register(sub) -> argparse.ArgumentParser:
    """`softwrist export`: NeuroController weights -> softwrist-mlp file for the rig."""
    p = sub.add_parser(
        "export",
        help="write the neuro-controller's weights in the rig's softwrist-mlp format",
        description="Convert a softwrist NeuroController weight file (default: the shipped "
        "nn_lm network of the loop --dt asks for: nn_lm_rig.eqx at the rig's 0.01 s, else "
        "nn_lm.eqx) into a softwrist-mlp file (rig/WEIGHTS.md) for the rig runtime or the AVR.",
    )
    p.add_argument("--format", choices=("json", "npz", "c-header"), required=True)
    p.add_argument("--out", metavar="FILE", required=True, help="output file")
    p.add_argument(
        "--weights",
        metavar="SRC",
        help="softwrist-neuro file (default: the shipped nn_lm of the --dt loop)",
    )
    p.add_argument(
        "--dt", type=_positive("--dt"), default=None,
        help="export for this control period, s; default the controller's own. Without "
        "--weights, 0.01 (the 100 Hz rig loop) exports the network trained for that loop; any "
        "other value re-times the 1 kHz one (softwrist._export, 'Re-timing')",
    )  # fmt: skip
    p.add_argument("--note", default="", help="free text stored in the file's metadata")
    p.set_defaults(func=run)
    return p


def _is_rig_dt(dt: float | None) -> bool:
    from ..controllers._designs import RIG_DT

    return dt is not None and abs(dt - RIG_DT) <= 1e-9 * RIG_DT


def run(args) -> int:
    from softwrist_rig.controller import load_weights

    from .._export import export_controller
    from ..controllers import load_neuro_controller, load_shipped_network
    from ..controllers._adaptive import SHIPPED_LOOPS
    from ..controllers._designs import RIG_DT

    writable_output(args.out, "--out")

    # without --weights: the shipped network of the loop asked for (1 kHz or the rig's), else
    # the 1 kHz one re-timed to --dt
    loop_dt = RIG_DT if _is_rig_dt(args.dt) else 1e-3
    try:
        if args.weights is not None:
            ctrl = load_neuro_controller(args.weights)
        else:
            ctrl = load_shipped_network("nn_lm", dt=loop_dt)
    except (OSError, ValueError) as e:
        raise CLIError(f"cannot read --weights: {e}") from None
    source = f"shipped:nn_lm{SHIPPED_LOOPS[loop_dt]}.eqx"
    meta = {"note": args.note, "weights": args.weights or source}
    try:
        path = export_controller(ctrl, args.out, args.format, dt=args.dt, metadata=meta)
    except (OSError, ValueError) as e:
        raise CLIError(str(e)) from None

    spec = load_weights(path)
    print(
        f"wrote {path} ({args.format}, layers {list(spec.layer_sizes)}, dt {spec.dt:g} s, sha256 {spec.sha256[:16]}...)"
    )
    return 0
