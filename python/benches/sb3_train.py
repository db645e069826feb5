"""SB3-contrib's MaskablePPO on the spec's Python reference env, in the layout of
``adr-train --bench`` (16 envs x 128 steps per rollout, 10 epochs, the study's network: separate
2x256 tanh policy and value MLPs), at minibatch 64 (SB3's default) and 2048: the other side of
the training-throughput comparison. ``--hidden 64,64`` gives SB3's default MlpPolicy.

    python python/benches/sb3_train.py              # then: adr-train --bench (the "Mlp ... auto" lines)
    python python/benches/sb3_train.py --repeats 3 --steps 8192
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench  # noqa: E402  (the reference env as a gymnasium env, shared with bench.py)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--steps", type=int, default=4096, help="training steps per measurement (2 rollouts)")
    ap.add_argument("--envs", type=int, default=16)
    ap.add_argument("--n-steps", type=int, default=128)
    ap.add_argument("--hidden", default="256,256", help="hidden layers of the policy and value MLPs")
    args = ap.parse_args()
    from sb3_contrib import MaskablePPO
    from stable_baselines3.common.vec_env import DummyVecEnv

    hidden = [int(h) for h in args.hidden.split(",")]
    ref_env = bench.make_ref_gym_env(bench.load_reference())
    for batch in (64, 2048):
        rates = []
        for _ in range(args.repeats):
            env = DummyVecEnv([ref_env] * args.envs)
            model = MaskablePPO(
                "MlpPolicy",
                env,
                n_steps=args.n_steps,
                batch_size=batch,
                n_epochs=10,
                policy_kwargs={"net_arch": {"pi": hidden, "vf": hidden}},
                seed=0,
                verbose=0,
            )
            t0 = time.perf_counter()
            model.learn(args.steps)
            rates.append(args.steps / (time.perf_counter() - t0))
        print(f"MaskablePPO batch {batch}: {statistics.median(rates):.0f} steps/s (runs {[round(r) for r in rates]})")


if __name__ == "__main__":
    main()
