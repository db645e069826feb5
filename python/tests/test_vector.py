"""adr.VecEnv: equal to single envs stepped one by one, same-step autoreset, masks, the GIL."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import adr


def random_valid(rng: np.random.Generator, masks: np.ndarray) -> np.ndarray:
    return np.array([rng.choice(np.flatnonzero(m)) if m.any() else 0 for m in masks], dtype=np.int64)


@pytest.mark.parametrize("kwargs", [{}, {"scenario": "time"}, {"randomize": True}])
def test_vec_env_equals_single_envs_stepped_one_by_one(kwargs):
    """Env i of VecEnv(seed=s) replays AdrEnv().reset(seed=s+i), through its autoresets: the
    observations, rewards, flags, final observations and infos are equal."""
    n, seed = 5, 40
    vec = adr.VecEnv(n, n_debris=12, **kwargs)
    singles = [adr.AdrEnv(n_debris=12, **kwargs) for _ in range(n)]
    obs, _ = vec.reset(seed=seed)
    for i, e in enumerate(singles):
        o, _ = e.reset(seed=seed + i)
        np.testing.assert_array_equal(obs[i], o)
    assert vec.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    rng = np.random.default_rng(0)
    resets = 0
    for step in range(150):
        masks = vec.action_masks()
        for i, e in enumerate(singles):
            np.testing.assert_array_equal(masks[i], e.action_masks())
        actions = random_valid(rng, masks)
        obs, rew, term, trunc, info = vec.step(actions)
        for i, e in enumerate(singles):
            o, r, t, tr, inf = e.step(int(actions[i]))
            assert (rew[i], term[i], trunc[i]) == (r, t, tr), (step, i)
            for k in ("dv_used_km_s", "dt_used_s", "t_s", "dv_rem_km_s", "visited_count", "n_refuel"):
                assert info[k][i] == inf[k], (step, i, k)
            assert info["plane_mode"][i] == inf["plane_mode"]
            if t or tr:
                resets += 1
                assert info["_final_obs"][i]
                np.testing.assert_array_equal(info["final_obs"][i], o)
                assert info["final_info"]["visited_count"][i] == inf["visited_count"]
                o, _ = e.reset()
            else:
                assert "final_obs" not in info or not info["_final_obs"][i]
            np.testing.assert_array_equal(obs[i], o, err_msg=f"step {step} env {i}")
    assert resets >= 5


def test_masks_never_allow_an_invalid_action():
    vec = adr.VecEnv(8, n_debris=10, scenario="fuel", seed=3)
    rng = np.random.default_rng(1)
    for _ in range(200):
        actions = random_valid(rng, vec.action_masks())
        _, _, _, _, info = vec.step(actions)
        assert not info["invalid_action"].any()


def test_copy_false_returns_the_in_place_buffers():
    vec = adr.VecEnv(3, n_debris=6, copy=False)
    obs, _ = vec.reset(seed=1)
    obs2, *_ = vec.step(random_valid(np.random.default_rng(0), vec.action_masks()))
    assert obs2 is obs or np.shares_memory(obs2, obs)
    copied = adr.VecEnv(3, n_debris=6)
    a, _ = copied.reset(seed=1)
    b, *_ = copied.step(random_valid(np.random.default_rng(0), copied.action_masks()))
    assert not np.shares_memory(a, b)


def test_finished_episodes_are_reported():
    vec = adr.VecEnv(4, n_debris=5, seed=0)
    vec.reset(seed=0)
    rng = np.random.default_rng(0)
    ended = 0
    for _ in range(60):
        _, _, term, trunc, _ = vec.step(random_valid(rng, vec.action_masks()))
        ended += int((term | trunc).sum())
    eps = vec.finished_episodes()
    assert len(eps) == ended > 0
    assert all(e["visits"] - 0.5 * e["refuels"] == pytest.approx(e["reward"]) for e in eps)


def test_step_releases_the_gil():
    """While one thread is inside VecEnv.step, another runs Python code: its loop iterations
    land inside the step calls' time windows (impossible if step held the GIL)."""
    vec = adr.VecEnv(1024, n_debris=50, seed=0)
    vec.reset(seed=0)
    actions = [random_valid(np.random.default_rng(k), vec.action_masks()) for k in range(1)]
    windows: list[tuple[float, float]] = []
    stop = threading.Event()

    def stepper():
        acts = actions[0]
        for _ in range(6):
            t0 = time.perf_counter()
            vec.step(acts)
            windows.append((t0, time.perf_counter()))
            acts = random_valid(np.random.default_rng(len(windows)), vec.action_masks())
        stop.set()

    ticks: list[float] = []
    th = threading.Thread(target=stepper)
    th.start()
    while not stop.is_set():
        ticks.append(time.perf_counter())
    th.join()
    inside = sum(1 for t in ticks for (a, b) in windows if a + 1e-4 < t < b - 1e-4)
    assert inside > 100, f"{inside} Python iterations ran during {len(windows)} step calls"
