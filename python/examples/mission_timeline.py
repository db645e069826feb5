"""Plot one mission plan as a timeline: delta-v left against mission time, one marker per
visit and refuel, for a few planners on the same field.

    python python/examples/mission_timeline.py --case 0 --scenario nominal --out timeline.png

Each plan comes from adr.plan (the same planners and parameters as adr-eval --planners).
"""

from __future__ import annotations

import argparse

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import adr  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--case", type=int, default=0, help="test case k: the field of seed 1000 + k")
    ap.add_argument("--scenario", default="nominal")
    ap.add_argument("--planners", nargs="+", default=["greedy-ratio", "rollout", "beam:width=16,top_k=8"])
    ap.add_argument("--out", default="timeline.png")
    args = ap.parse_args()

    fig, ax = plt.subplots(figsize=(10, 4.5))
    for spec in args.planners:
        steps = adr.plan(1000 + args.case, args.scenario, spec)
        t = [0.0] + [s["t_s"] / 3600 for s in steps]
        dv = [steps[0]["dv_left_m_s"] + steps[0]["dv_m_s"] if steps else 0.0] + [s["dv_left_m_s"] for s in steps]
        visits = sum(1 for s in steps if s["reward"] > 0)
        (line,) = ax.step(t, dv, where="post", label=f"{spec}: {visits} visits")
        refuel = [(s["t_s"] / 3600, s["dv_left_m_s"]) for s in steps if s["reward"] < 0]
        ax.plot(t[1:], dv[1:], "o", ms=3, color=line.get_color())
        if refuel:
            ax.plot(*zip(*refuel), "s", ms=8, mfc="none", color=line.get_color())
    ax.set_xlabel("mission time (h)")
    ax.set_ylabel("delta-v left (m/s)")
    ax.set_title(f"case {args.case}, {args.scenario}: dots are visits, squares refuels")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(args.out, dpi=120)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
