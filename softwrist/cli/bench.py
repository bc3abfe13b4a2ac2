"""`softwrist bench`: the benchmarks, as ratios against baselines in the same run, warm and cold."""

from __future__ import annotations

import argparse
import json
import sys

from ._common import writable_output

__all__ = ["register", "run"]


def register(sub) -> argparse.ArgumentParser:
    p = sub.add_parser("bench", help="run the benchmarks (ratios against baselines, warm and cold)")
    p.add_argument("names", nargs="*", help="benchmarks to run (default: all)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--out", metavar="FILE", help="also write the JSON to FILE (atomically)")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    from .._atomic import atomic_open
    from .._bench import run_benchmarks

    writable_output(args.out, "--out")

    def progress(name):
        if not args.json:
            print(f"running {name} ...", file=sys.stderr, flush=True)

    results = run_benchmarks(args.names or None, progress=progress)
    if args.out:
        with atomic_open(args.out, "w") as f:
            f.write(json.dumps(results, indent=2) + "\n")
    if args.json:
        print(json.dumps(results))
        return 0
    print("| benchmark | warm (ms) | cold (s) | baseline (ms) | ratio |")
    print("|---|---|---|---|---|")
    for name, r in results.items():
        print(
            f"| {name} | {r['warm_s'] * 1e3:.3f} | {r['cold_s']:.2f} | {r['baseline_s'] * 1e3:.1f} | {r['ratio']:.1f} |"
        )
    return 0
