"""Steps per second from Python: the spec's reference env against adr.AdrEnv and adr.VecEnv,
and sb3-contrib's MaskablePPO on both, measured side by side and interleaved.

    python python/benches/bench.py                 # everything (MaskablePPO only if sb3-contrib is installed)
    python python/benches/bench.py --no-sb3 --out results/python_bench.json

Every figure is the median of --repeats runs; the runs of the compared setups alternate, so
machine noise falls on both. A "step" is what a masked agent needs per decision: the mask,
the step and the next observation.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

import adr

REPO = Path(__file__).resolve().parents[2]


def load_reference():
    spec = importlib.util.spec_from_file_location("adr_reference", REPO / "tests" / "data" / "adr_reference.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["adr_reference"] = mod
    spec.loader.exec_module(mod)
    return mod


def ref_single(ref, steps: int) -> float:
    """The reference env: mask, step, observation per decision; random valid actions."""
    rng = np.random.default_rng(0)
    env = ref.ADREnv(ref.P0, seed=0)
    t0 = time.perf_counter()
    for _ in range(steps):
        m = env.action_mask()
        if not m.any():
            env.reset()
            continue
        _, term, info = env.step(int(rng.choice(np.flatnonzero(m))))
        env.observation()
        if term or info.get("truncated"):
            env.reset()
    return steps / (time.perf_counter() - t0)


def adr_single(steps: int) -> float:
    rng = np.random.default_rng(0)
    env = adr.AdrEnv(seed=0)
    env.reset(seed=0)
    t0 = time.perf_counter()
    for _ in range(steps):
        m = env.action_masks()
        if not m.any():
            env.reset()
            continue
        _, _, term, trunc, _ = env.step(int(rng.choice(np.flatnonzero(m))))
        if term or trunc:
            env.reset()
    return steps / (time.perf_counter() - t0)


def adr_vec(n_envs: int, steps: int) -> float:
    """adr.VecEnv with its default copies (the numpy hand-over included); actions drawn in
    one vectorised numpy call (a uniformly random valid action per row)."""
    rng = np.random.default_rng(0)
    vec = adr.VecEnv(n_envs, seed=0)
    vec.reset(seed=0)
    calls = max(1, steps // n_envs)
    t0 = time.perf_counter()
    for _ in range(calls):
        m = vec.action_masks()
        actions = np.argmax(rng.random(m.shape) * m, axis=1)
        vec.step(actions)
    return calls * n_envs / (time.perf_counter() - t0)


def make_ref_gym_env(ref):
    import gymnasium as gym
    from gymnasium import spaces

    class RefEnv(gym.Env):
        """The reference model as a gymnasium env with action_masks (what the study ran)."""

        def __init__(self):
            self.env = ref.ADREnv(ref.P0, seed=0)
            n = ref.P0.n_debris
            self.observation_space = spaces.Box(-np.inf, np.inf, (14 + 12 * (n + 1),), np.float32)
            self.action_space = spaces.Discrete(n + 1)

        def reset(self, *, seed=None, options=None):
            super().reset(seed=seed)
            if seed is not None:
                self.env.rng = np.random.default_rng(seed)
            self.env.reset()
            return self.env.observation(), {}

        def step(self, a):
            r, term, info = self.env.step(int(a))
            trunc = bool(info.get("truncated", False))
            return self.env.observation(), r, bool(term), trunc, {}

        def action_masks(self):
            return self.env.action_mask()

    return RefEnv


def sb3_rate(make_env, n_envs: int, steps: int, batch_size: int) -> float:
    from sb3_contrib import MaskablePPO

    env = make_env(n_envs)
    model = MaskablePPO("MlpPolicy", env, batch_size=batch_size, seed=0, verbose=0)
    t0 = time.perf_counter()
    model.learn(steps)
    return steps / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--steps", type=int, default=4000, help="env steps per env measurement")
    ap.add_argument("--vec-envs", type=int, default=16)
    ap.add_argument("--no-sb3", action="store_true")
    ap.add_argument("--sb3-envs", type=int, default=4)
    ap.add_argument("--sb3-steps", type=int, default=16384, help="MaskablePPO steps (2 rollouts of 4 x 2048)")
    ap.add_argument("--out", type=Path, help="write the figures as JSON here")
    args = ap.parse_args()
    ref = load_reference()

    runs: dict[str, list[float]] = {"reference env": [], "adr.AdrEnv": [], f"adr.VecEnv({args.vec_envs})": []}
    for _ in range(args.repeats):
        runs["reference env"].append(ref_single(ref, args.steps // 4))
        runs["adr.AdrEnv"].append(adr_single(args.steps))
        runs[f"adr.VecEnv({args.vec_envs})"].append(adr_vec(args.vec_envs, args.steps * 10))

    sb3 = None
    if not args.no_sb3 and importlib.util.find_spec("sb3_contrib") is not None:
        import torch
        from stable_baselines3.common.vec_env import DummyVecEnv

        import adr.sb3

        RefEnv = make_ref_gym_env(ref)
        sb3 = {"torch": torch.__version__, "threads": torch.get_num_threads(), "envs": args.sb3_envs}
        for batch in (64, 2048):
            a = f"MaskablePPO batch {batch} on reference env"
            b = f"MaskablePPO batch {batch} on adr.sb3"
            runs[a], runs[b] = [], []
            for _ in range(args.repeats):
                runs[a].append(sb3_rate(lambda n: DummyVecEnv([RefEnv] * n), args.sb3_envs, args.sb3_steps, batch))
                runs[b].append(sb3_rate(lambda n: adr.sb3.make_vec_env(n), args.sb3_envs, args.sb3_steps, batch))

    med = {k: statistics.median(v) for k, v in runs.items()}
    base = med["reference env"]
    print(f"| setup | steps/s (median of {args.repeats}) | runs | vs reference |")
    print("|---|---|---|---|")
    for k, v in med.items():
        if k.startswith("MaskablePPO"):
            ref_key = k.replace("adr.sb3", "reference env")
            ratio = v / med[ref_key]
        else:
            ratio = v / base
        print(f"| {k} | {v:,.0f} | {', '.join(f'{x:,.0f}' for x in runs[k])} | {ratio:.1f}x |")
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(
            json.dumps(
                {
                    "machine": platform.machine(),
                    "python": platform.python_version(),
                    "cores": __import__("os").cpu_count(),
                    "sb3": sb3,
                    "args": {k: str(v) for k, v in vars(args).items()},
                    "runs": runs,
                    "median_steps_per_s": med,
                },
                indent=2,
            )
            + "\n"
        )


if __name__ == "__main__":
    main()
