"""Train sb3-contrib's MaskablePPO on the Rust vectorized env, then evaluate it with adr.

    pip install "./python[examples]"     # sb3-contrib, torch, matplotlib, pandas
    python python/examples/sb3_maskable_ppo.py --steps 200000

The policy is SB3's default MlpPolicy (two hidden layers of 64); pass --net 256 for the
study's 2x256. Evaluation plays the trained policy greedily on the evaluator's test cases
(case k of seed 1000 is AdrEnv().reset(seed=1000 + k)) and compares it, with pandas, to
greedy-ratio from adr.evaluate on the same cases.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import pandas as pd
from sb3_contrib import MaskablePPO

import adr
import adr.sb3


def play(model, scenario: str, cases: int, seed: int) -> list[dict]:
    rows = []
    env = adr.AdrEnv(scenario=scenario)
    for k in range(cases):
        obs, _ = env.reset(seed=seed + k)
        visits = 0
        while env.action_masks().any():
            a, _ = model.predict(obs, action_masks=env.action_masks(), deterministic=True)
            obs, _, term, trunc, info = env.step(int(a))
            visits = info["visited_count"]
            if term or trunc:
                break
        rows.append({"scenario": scenario, "planner": "sb3-maskable-ppo", "case_index": k, "visits": visits})
    return rows


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=200_000)
    ap.add_argument("--envs", type=int, default=16)
    ap.add_argument("--net", type=int, default=64, help="hidden width (two layers)")
    ap.add_argument("--cases", type=int, default=100)
    ap.add_argument("--randomize", action="store_true", help="domain randomisation of the mission")
    args = ap.parse_args()

    env = adr.sb3.make_vec_env(args.envs, seed=0, randomize=args.randomize)
    model = MaskablePPO(
        "MlpPolicy", env, seed=0, verbose=1,
        policy_kwargs={"net_arch": [args.net, args.net]},
    )
    t0 = time.perf_counter()
    model.learn(args.steps)
    wall = time.perf_counter() - t0
    print(f"trained {args.steps} steps in {wall:.0f} s ({args.steps / wall:,.0f} steps/s)")

    rows = []
    for scenario in ("nominal", "time", "fuel"):
        rows += play(model, scenario, args.cases, seed=1000)
    rows += adr.evaluate("greedy-ratio", cases=args.cases)
    df = pd.DataFrame(rows)
    print(df.pivot_table(index="planner", columns="scenario", values="visits", aggfunc=np.mean).round(2))


if __name__ == "__main__":
    main()
