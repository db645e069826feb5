"""Act with several trained policies at once: each step, the valid action of highest summed
masked log-probability over the policies (a logit-average ensemble), on the evaluator's
fields. It needs no search: one forward pass per policy per step.

    python python/examples/policy_ensemble.py --policies objectwise-attention,objectwise-distilled \
        --seed 5000 --cases 40

Prints the mean debris visited per scenario. With --seed 5000 (held-out fields, not the test
cases) this was one of the tries of configs/README.md (E1).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import adr


def masked_log_probs(logits: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """log-softmax over the valid actions; -inf elsewhere."""
    z = np.where(mask, logits.astype(np.float64), -np.inf)
    z = z - z.max()
    return z - np.log(np.exp(z).sum())


def mean_visits(policies: list[adr.Policy], scenario: str, seeds: range) -> float:
    env = adr.AdrEnv(scenario=scenario)
    total = 0
    for s in seeds:
        obs, _ = env.reset(seed=s)  # the evaluator's case of seed s
        done, info = False, {}
        while not done:
            mask = env.action_masks()
            score = sum(masked_log_probs(p.evaluate(obs)[0], mask) for p in policies)
            obs, _, term, trunc, info = env.step(int(np.argmax(score)))
            done = term or trunc
        total += info["visited_count"]
    return total / len(seeds)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--policies", required=True, help="comma-separated checkpoint names or paths")
    ap.add_argument("--scenarios", default="nominal,time,fuel")
    ap.add_argument("--seed", type=int, default=5000, help="first field seed (5000: held-out)")
    ap.add_argument("--cases", type=int, default=40)
    a = ap.parse_args()
    names = [n for n in a.policies.split(",") if n]
    policies = [adr.Policy.load(n if "/" in n else f"checkpoints/{n}") for n in names]
    seeds = range(a.seed, a.seed + a.cases)
    t = time.perf_counter()
    for sc in a.scenarios.split(","):
        print(f"{sc}: {mean_visits(policies, sc, seeds):.3f}")
    print(f"{len(policies)} policies, {a.cases} cases per scenario, {time.perf_counter() - t:.1f} s")


if __name__ == "__main__":
    main()
