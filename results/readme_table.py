#!/usr/bin/env python3
"""Print the README's main results table from results/summary.json, the offline searches of
results/best-known-search/summary.json, the 5 M-plan row of results/best-known-long/ (run
in two parts: nominal and reduced fuel, reduced time) and the very wide reduced-time beams of
results/best-known-wide/time/, in the README's format. A planner's
scenarios may come from several files (one row, in the first file's scenario order); rows are
in the order the planners first appear. Usage: python3 results/readme_table.py [summary.json ...]"""
import json
import sys

DEFAULT = [
    "results/summary.json",
    "results/best-known-search/summary.json",
    "results/best-known-long/nominal-fuel/summary.json",
    "results/best-known-long/time/summary.json",
    "results/best-known-wide/time/summary.json",
]
SCENARIOS = ["nominal", "time", "fuel"]


def secs(s):
    if s >= 1:
        return f"{s:.2f} s"
    if s >= 0.01:
        return f"{s * 1000:.0f} ms"
    if s >= 0.001:
        return f"{s * 1000:.1f} ms"
    return f"{s * 1e6:.0f} µs"


def load(paths):
    """The summaries' rows by (scenario, planner), and the planners in first-seen order."""
    cell, order = {}, []
    for path in paths:
        d = json.load(open(path))
        run = d.get("run") or {}
        listed = run.get("planners") or [r["planner"] for r in d["summary"]]
        for p in listed:
            if p not in order:
                order.append(p)
        for r in d["summary"]:
            key = (r["scenario"], r["planner"])
            if key in cell:
                sys.exit(f"{path}: {key} is in an earlier file too")
            cell[key] = r
    return cell, order


def main(paths):
    cell, order = load(paths)
    print("| planner | nominal | time | fuel | s/case (median: nominal / time / fuel) "
          "| gap to best known (nominal / time / fuel) |")
    print("|---|---:|---:|---:|---|---|")
    for p in order:
        rows = [cell.get((s, p)) for s in SCENARIOS]
        vis = " | ".join(f"{r['visits_mean']:.2f}" if r else "—" for r in rows)
        sec = " / ".join(secs(r["seconds_median"]) if r else "—" for r in rows)
        gap = " / ".join(
            f"{r['gap_pct']:.1f} %" if r and r.get("gap_pct") is not None else "—" for r in rows
        )
        print(f"| `{p}` | {vis} | {sec} | {gap} |")


if __name__ == "__main__":
    main(sys.argv[1:] or DEFAULT)
