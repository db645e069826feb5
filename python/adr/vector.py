"""N ADR missions stepped in parallel in Rust, as a ``gymnasium.vector.VectorEnv``."""

from __future__ import annotations

from typing import Any, Sequence

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from . import _adr

#: The per-step ``info`` keys, arrays of length ``num_envs`` (``plane_mode`` is "A"/"B").
STEP_INFO_KEYS = (
    "dv_used_km_s",
    "dt_used_s",
    "h_coe_km",
    "plane_mode",
    "t_s",
    "dv_rem_km_s",
    "visited_count",
    "n_refuel",
    "invalid_action",
)


class VecEnv(gym.vector.VectorEnv):
    """``num_envs`` :class:`adr.AdrEnv` missions stepped together by Rust threads.

    Autoreset is **same-step** (``metadata["autoreset_mode"] == AutoresetMode.SAME_STEP``):
    when an episode ends, ``step`` returns the first observation of the next episode, and
    ``info["final_obs"][i]`` (with ``info["_final_obs"][i]`` true) holds the observation that
    ended it; ``info["final_info"]`` holds that step's info. The ``info`` of every step also
    has the arrays of :data:`STEP_INFO_KEYS`. ``action_masks()`` gives the ``(num_envs, N+1)``
    masks of the current states.

    ``reset(seed=s)`` reseeds environment i with ``s + i`` (gymnasium's rule; a list gives one
    seed per environment), so environment i replays ``AdrEnv().reset(seed=s + i)`` and the
    episodes that follow it. Stepping releases the GIL. The arrays are filled in place in
    Rust-owned buffers; with ``copy=True`` (the default) every call returns fresh copies, with
    ``copy=False`` the buffers themselves, overwritten by the next step.

    Keyword arguments are :class:`adr.AdrEnv`'s (``scenario``, ``n_debris``, ``randomize``,
    ``dv_max_km_s``, ``duration_days``, ...).
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, num_envs: int = 16, *, seed: int = 0, copy: bool = True, **env_kwargs: Any):
        if not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs: must be a positive int, got {num_envs!r}")
        if seed < 0:
            raise ValueError(f"seed: must be >= 0, got {seed}")
        self._vec = _adr.VecEnv(n_envs=int(num_envs), seed=seed, **env_kwargs)
        self.num_envs = int(num_envs)
        self.copy = copy
        self.n_debris = self._vec.n_debris
        self.single_observation_space = spaces.Box(
            low=-np.inf, high=np.inf, shape=(self._vec.obs_size,), dtype=np.float32
        )
        self.single_action_space = spaces.Discrete(self._vec.n_actions)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.render_mode = None
        # the "_key" masks of the per-step info (every env has every key): one shared array
        self._everyone = np.ones(self.num_envs, dtype=np.bool_)
        self._everyone.flags.writeable = False

    def _out(self, a: np.ndarray) -> np.ndarray:
        return a.copy() if self.copy else a

    def reset(
        self, *, seed: int | Sequence[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        if options:
            raise ValueError(
                "options: VecEnv.reset takes none; give the mission as constructor arguments, "
                "or use AdrEnv for per-episode fields"
            )
        if seed is None:
            seeds = None
        elif isinstance(seed, (int, np.integer)):
            if seed < 0:
                raise ValueError(f"seed: must be >= 0, got {seed}")
            self._np_random, self._np_random_seed = gym.utils.seeding.np_random(int(seed))
            seeds = [int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = [None if s is None else int(s) for s in seed]
        obs = self._vec.reset(seeds)
        return self._out(obs), {}

    def step(
        self, actions: Any
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        acts = np.asarray(actions)
        if acts.shape != (self.num_envs,):
            raise ValueError(f"actions: expected shape ({self.num_envs},), got {acts.shape}")
        if not np.issubdtype(acts.dtype, np.integer):
            raise ValueError(f"actions: expected integers, got dtype {acts.dtype}")
        obs, rewards, terminated, truncated = self._vec.step(acts.astype(np.int64, copy=False))
        info = self._step_info()
        terminated, truncated = terminated.copy(), truncated.copy()
        done = terminated | truncated
        if done.any():
            final = self._vec.final_obs()
            final_obs = np.full(self.num_envs, None, dtype=object)
            for i in np.flatnonzero(done):
                final_obs[i] = final[i].copy()
            # the finished episodes' last step: the same arrays (this step's copies), masked
            final_info = {k: info[k] for k in STEP_INFO_KEYS}
            for k in STEP_INFO_KEYS:
                final_info[f"_{k}"] = done
            info["final_obs"], info["_final_obs"] = final_obs, done
            info["final_info"], info["_final_info"] = final_info, done
        return (
            self._out(obs),
            rewards.astype(np.float64),
            terminated,
            truncated,
            info,
        )

    def _step_info(self) -> dict[str, Any]:
        raw = self._vec.step_info()
        info: dict[str, Any] = {}
        everyone = self._everyone
        for k in STEP_INFO_KEYS:
            if k == "plane_mode":
                info[k] = np.where(raw["plane_mode_b"], "B", "A")
            else:
                info[k] = raw[k].copy()
            info[f"_{k}"] = everyone
        return info

    def action_masks(self) -> np.ndarray:
        """The masks of the current states: ``(num_envs, N+1)`` bools."""
        return self._out(self._vec.action_masks())

    def finished_episodes(self) -> list[dict[str, float]]:
        """Episodes finished since the last call: ``env``, ``reward``, ``length``, ``visits``, ``refuels``."""
        keys = ("env", "reward", "length", "visits", "refuels")
        return [dict(zip(keys, e)) for e in self._vec.finished_episodes()]
