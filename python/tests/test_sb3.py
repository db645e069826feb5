"""adr.sb3: the Rust VecEnv under Stable-Baselines3 and sb3-contrib's MaskablePPO (skipped
where sb3-contrib, and so torch, is not installed)."""

from __future__ import annotations

import numpy as np
import pytest

sb3_contrib = pytest.importorskip("sb3_contrib")

import adr  # noqa: E402
import adr.sb3  # noqa: E402
from sb3_contrib.common.maskable.utils import get_action_masks, is_masking_supported  # noqa: E402


def test_masks_reach_maskable_ppo_and_episodes_follow_sb3_conventions():
    env = adr.sb3.make_vec_env(4, n_debris=8, seed=0)
    assert is_masking_supported(env)
    env.seed(7)
    obs = env.reset()
    single = adr.AdrEnv(n_debris=8)
    o, _ = single.reset(seed=7 + 2)
    np.testing.assert_array_equal(obs[2], o)
    rng = np.random.default_rng(0)
    episodes = 0
    for _ in range(80):
        masks = get_action_masks(env)
        assert masks.shape == (4, 9)
        actions = np.array([rng.choice(np.flatnonzero(m)) for m in masks])
        env.step_async(actions)
        obs, rewards, dones, infos = env.step_wait()
        assert obs.shape == (4, 122) and rewards.dtype == np.float32
        for i in np.flatnonzero(dones):
            assert infos[i]["terminal_observation"].shape == (122,)
            assert infos[i]["episode"]["l"] >= 1
            episodes += 1
    assert episodes > 0


def test_maskable_ppo_trains_on_the_rust_vec_env():
    from sb3_contrib import MaskablePPO

    env = adr.sb3.make_vec_env(4, n_debris=8, seed=0)
    model = MaskablePPO("MlpPolicy", env, n_steps=32, batch_size=64, n_epochs=1, seed=0, verbose=0)
    model.learn(256)
    obs = env.reset()
    masks = env.action_masks()
    actions, _ = model.predict(obs, action_masks=masks, deterministic=True)
    assert all(masks[i, a] for i, a in enumerate(actions))
    assert len(model.ep_info_buffer) > 0
