#!/usr/bin/env python3
"""Print the README's main results table from results/summary.json (and the offline searches of
results/best-known-search/summary.json), in the README's format. Usage:
python3 results/readme_table.py [summary.json ...]"""
import json
import sys


def secs(s):
    if s >= 1:
        return f"{s:.2f} s"
    if s >= 0.01:
        return f"{s * 1000:.0f} ms"
    if s >= 0.001:
        return f"{s * 1000:.1f} ms"
    return f"{s * 1e6:.0f} µs"


def main(paths):
    print("| planner | nominal | time | fuel | s/case (median: nominal / time / fuel) "
          "| gap to best known (nominal / time / fuel) |")
    print("|---|---:|---:|---:|---|---|")
    for path in paths:
        d = json.load(open(path))
        cell = {(r["scenario"], r["planner"]): r for r in d["summary"]}
        run = d.get("run") or {}
        seen = lambda k: list(dict.fromkeys(r[k] for r in d["summary"]))
        scen = run.get("scenarios") or seen("scenario")
        for p in run.get("planners") or seen("planner"):
            rows = [cell[(s, p)] for s in scen]
            vis = " | ".join(f"{r['visits_mean']:.2f}" for r in rows)
            sec = " / ".join(secs(r["seconds_median"]) for r in rows)
            gap = " / ".join(
                f"{r['gap_pct']:.1f} %" if r.get("gap_pct") is not None else "—" for r in rows
            )
            print(f"| `{p}` | {vis} | {sec} | {gap} |")


if __name__ == "__main__":
    main(sys.argv[1:] or ["results/summary.json", "results/best-known-search/summary.json"])
