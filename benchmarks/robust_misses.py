"""Every held-out episode that misses a target of issue 9, from `softwrist compare --robust
--json` output: per loop and controller, how many of the 14 episodes meet all three criteria
(not diverged, settled within 3 s against the reference, steady-state error of the bending
angle at most 1e-3 rad in both planes: the file's `summary`, `failing` lists) and, for each
miss, the case and its numbers.

Run: `python benchmarks/robust_misses.py RESULT.json [RESULT.json ...] > record.md`; a loop
present in several files is taken from the last. Reads JSON only (no JAX), so it runs in a
second.
"""

from __future__ import annotations

import json
import math
import sys


def _num(x) -> float:
    return math.nan if x is None else float(x)


def why_missed(episode: dict, failing: dict) -> str:
    """Why one episode dict of the robust JSON misses, from its summary's `failing` lists (the
    criteria are applied once, in `softwrist._robust.robust_summary`); '' if it does not."""
    label = f"{episode['case']}/{episode['direction']}"
    if label in failing["diverged"]:
        return f"status {episode['status']}"
    why = []
    if label in failing["settling_over_3s"]:
        st = _num(episode.get("settling_time_angle_s"))
        why.append("not settled" if math.isnan(st) else f"settles in {st:.2f} s")
    if label in failing["steady_state_over_1e-3rad"]:
        ss = max(_num(episode.get("steady_state_error_rad")),
                 _num(episode.get("other_plane_steady_state_error_rad")))  # fmt: skip
        why.append(f"ss {ss:.2e} rad")
    return ", ".join(why)


def main(paths: list[str]) -> None:
    if not paths:
        raise SystemExit("usage: python benchmarks/robust_misses.py RESULT.json [...]")
    loops: dict[str, dict] = {}
    summaries: dict[str, dict] = {}
    for p in paths:
        with open(p) as f:
            run = json.load(f)
        loops.update(run["episodes"])
        summaries.update(run["summary"])
    total = n_total = 0
    for loop, ctrls in loops.items():
        print(f"## {loop}\n")
        print("| controller | met | misses (case/direction: why) |\n|---|---|---|")
        met_loop = n_loop = 0
        for name, res in ctrls.items():
            if not res.get("available", True):
                print(f"| `{name}` | unavailable | |")
                continue
            cases = res["cases"]
            misses = []
            failing = summaries[loop][name]["failing"]
            for e in cases:
                why = why_missed(e, failing)
                if why:
                    misses.append(f"{e['case']}/{e['direction']}: {why}")
            met = len(cases) - len(misses)
            met_loop += met
            n_loop += len(cases)
            print(f"| `{name}` | {met} of {len(cases)} | {'; '.join(misses)} |")
        print(f"\n{loop}: {met_loop} of {n_loop} controller-episodes met.\n")
        total += met_loop
        n_total += n_loop
    print(f"All loops: {total} of {n_total}.")


if __name__ == "__main__":
    main(sys.argv[1:])
