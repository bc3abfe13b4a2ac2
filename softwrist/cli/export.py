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
        "nn_lm.eqx) into a softwrist-mlp file (rig/WEIGHTS.md) for the rig runtime or the AVR.",
    )
    p.add_argument("--format", choices=("json", "npz", "c-header"), required=True)
    p.add_argument("--out", metavar="FILE", required=True, help="output file")
    p.add_argument(
        "--weights", metavar="SRC", help="softwrist-neuro file (default: shipped weights)"
    )
    p.add_argument(
        "--dt", type=_positive("--dt"), default=None,
        help="export for another control period, s (e.g. 0.01 for the 100 Hz rig loop); default "
        "the controller's own; see softwrist._export, 'Re-timing'",
    )  # fmt: skip
    p.add_argument("--note", default="", help="free text stored in the file's metadata")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    from softwrist_rig.controller import load_weights

    from .._export import export_controller
    from ..controllers import load_neuro_controller

    writable_output(args.out, "--out")

    try:
        ctrl = load_neuro_controller(args.weights)
    except (OSError, ValueError) as e:
        raise CLIError(f"cannot read --weights: {e}") from None
    meta = {"note": args.note, "weights": args.weights or "shipped:nn_lm.eqx"}
    try:
        path = export_controller(ctrl, args.out, args.format, dt=args.dt, metadata=meta)
    except (OSError, ValueError) as e:
        raise CLIError(str(e)) from None

    spec = load_weights(path)
    print(
        f"wrote {path} ({args.format}, layers {list(spec.layer_sizes)}, dt {spec.dt:g} s, sha256 {spec.sha256[:16]}...)"
    )
    return 0
