"""`softwrist sweep CONFIG [--out DIR] [--json]` and the quick form
`softwrist sweep --stiffness-scale 0.5:1.5:21 --controller all`.

The lead's CLI wires `add_arguments(parser)` and `run(args)`; a bad config or argument raises
`ValueError("<key>: <what is wrong>")`, which the CLI prints as one line and exits 2.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
from collections.abc import Callable

from .._atomic import atomic_open
from ._config import StudyConfig, load_config, quick_config
from ._run import STATUSES, init_distributed, make_plan, run_plan
from ._table import results_table, write_plots, write_table


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The `sweep` command's arguments."""
    parser.add_argument("config", nargs="?", metavar="CONFIG", help="study TOML file (see sweeps/)")
    parser.add_argument("--out", metavar="DIR", help="output folder (default sweep-<study name>)")
    parser.add_argument("--json", action="store_true", help="print one JSON summary")
    parser.add_argument("--stiffness-scale", metavar="A:B:N",
                        help="quick global-stiffness sweep without a file: N scales from A to B")  # fmt: skip
    parser.add_argument("--controller", action="append", metavar="NAME",
                        help="with --stiffness-scale: controller (repeat, or 'all'; default all)")  # fmt: skip
    parser.add_argument(
        "--duration", type=float, default=5.0, help="with --stiffness-scale: episode seconds"
    )
    parser.add_argument("--chunk-size", type=int, help="members per chunk (overrides the config)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--coordinator", metavar="HOST:PORT",
                        help="jax.distributed coordinator (or SOFTWRIST_COORDINATOR)")  # fmt: skip
    parser.add_argument(
        "--num-processes",
        type=int,
        help="jax.distributed process count (or SOFTWRIST_NUM_PROCESSES)",
    )
    parser.add_argument(
        "--process-id", type=int, help="this process's id (or SOFTWRIST_PROCESS_ID)"
    )


def _config_from_args(args) -> StudyConfig:
    if args.config and args.stiffness_scale:
        raise ValueError("--stiffness-scale: give a CONFIG file or --stiffness-scale, not both")
    if args.config:
        if args.controller:
            raise ValueError(
                "--controller: only with --stiffness-scale (a CONFIG names its controllers)"
            )
        return load_config(args.config)
    if not args.stiffness_scale:
        raise ValueError("CONFIG: give a study file (sweeps/*.toml) or --stiffness-scale A:B:N")
    names = [n for c in (args.controller or ["all"]) for n in c.split(",") if n]
    return quick_config(args.stiffness_scale, names, duration_s=args.duration)


def run_sweep(
    config: StudyConfig,
    out: str,
    *,
    progress: bool = True,
    chunk_size: int | None = None,
    after_chunk: Callable[[int], None] | None = None,
) -> dict:
    """Run (or resume) a study into `out`: chunk files, then (process 0) the table, the plots and
    `study.json`. **Returns** the summary that `--json` prints. **Raises** `ValueError` if `out`
    holds another study's results."""  # fmt: skip
    import jax

    from .._x64 import require_float64

    require_float64()
    if chunk_size is not None and chunk_size < 1:
        raise ValueError(f"--chunk-size: must be >= 1, got {chunk_size}")
    study_path = os.path.join(out, "study.json")
    digest = config.digest()
    if os.path.exists(study_path):
        try:
            with open(study_path) as f:
                old = json.load(f).get("digest")
        except (OSError, ValueError):
            old = None
        if old != digest:
            raise ValueError(
                f"--out: {out} holds another study's results (digest {old}); use another folder"
            )
    os.makedirs(out, exist_ok=True)
    head = {"study": config.name, "digest": digest, "config": dataclasses.asdict(config)}
    if jax.process_index() == 0:
        with atomic_open(study_path, "w") as f:
            json.dump(head, f, indent=2)
    plan = make_plan(config, devices=len(jax.local_devices()), chunk_size=chunk_size)
    res = run_plan(plan, out, progress=progress, after_chunk=after_chunk)
    counts = {s: int((res.status == i).sum()) for i, s in enumerate(STATUSES)}
    summary = {
        "study": config.name, "out": out, "members": plan.num_members, "chunks": len(plan.chunks),
        "chunks_computed": res.computed, "chunks_reused": res.reused, "status": counts,
        "devices": len(jax.local_devices()), "processes": jax.process_count(), "seconds": res.seconds,
    }  # fmt: skip
    if jax.process_index() == 0:
        table_path = os.path.join(out, f"{config.name}.parquet")
        write_table(results_table(res), table_path)
        summary["table"] = table_path
        summary["plots"] = write_plots(res, out)
        with atomic_open(study_path, "w") as f:
            json.dump({**head, "summary": summary}, f, indent=2)
    return summary


def run(args) -> int:
    """Run the `sweep` command; **returns** the exit code (0). Bad input raises `ValueError`."""
    if args.chunk_size is not None and args.chunk_size < 1:
        raise ValueError(f"--chunk-size: must be >= 1, got {args.chunk_size}")
    config = _config_from_args(args)
    init_distributed(args.coordinator, args.num_processes, args.process_id)
    out = args.out or f"sweep-{config.name}"
    summary = run_sweep(
        config, out, progress=not (args.no_progress or args.json), chunk_size=args.chunk_size
    )
    if args.json:
        print(json.dumps(summary))
    elif "table" in summary:
        c = summary["status"]
        print(f"{summary['study']}: {summary['members']} members in {summary['chunks']} chunks "
              f"({summary['chunks_computed']} computed, {summary['chunks_reused']} reused) in "
              f"{summary['seconds']:.1f} s; {c['successful']} successful, {c['diverged']} diverged, "
              f"{c['nonfinite']} nonfinite")  # fmt: skip
        print(f"table: {summary['table']}")
        for p in summary["plots"]:
            print(f"plot: {p}")
    sys.stdout.flush()
    return 0
