"""Stable-Baselines3 adapter: the Rust vectorized environment as an SB3 ``VecEnv``.

Imports stable_baselines3 only when this module is imported::

    from sb3_contrib import MaskablePPO
    import adr.sb3

    env = adr.sb3.make_vec_env(16, scenario="nominal", seed=0)
    model = MaskablePPO("MlpPolicy", env, seed=0)
    model.learn(100_000)

Masks reach MaskablePPO through ``env_method("action_masks")`` (sb3-contrib's
``get_action_masks``), served from one batched Rust buffer. Finished episodes follow SB3's
conventions: ``infos[i]["terminal_observation"]``, ``infos[i]["TimeLimit.truncated"]``, and
``infos[i]["episode"] = {"r", "l", "t"}`` as ``Monitor`` writes it (so ``ep_rew_mean`` is
logged without wrapping).
"""

from __future__ import annotations

import time
from typing import Any, Sequence

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env.base_vec_env import VecEnv as _Sb3VecEnv

from . import _adr


class AdrVecEnv(_Sb3VecEnv):
    """``n_envs`` ADR missions as an SB3 ``VecEnv`` (see the module's docstring).

    Keyword arguments are :class:`adr.AdrEnv`'s (``scenario``, ``n_debris``, ``randomize``, ...).
    SB3's ``seed(s)`` makes the next ``reset`` reseed env i with ``s + i``.
    """

    def __init__(self, n_envs: int = 16, *, seed: int = 0, **env_kwargs: Any):
        self._vec = _adr.VecEnv(n_envs=n_envs, seed=seed, **env_kwargs)
        self.render_mode = None
        obs_space = spaces.Box(low=-np.inf, high=np.inf, shape=(self._vec.obs_size,), dtype=np.float32)
        super().__init__(n_envs, obs_space, spaces.Discrete(self._vec.n_actions))
        self._actions: np.ndarray | None = None
        self._t0 = time.time()

    # -- the VecEnv interface ------------------------------------------------------------------
    def reset(self) -> np.ndarray:
        seeds = None if all(s is None for s in self._seeds) else list(self._seeds)
        obs = self._vec.reset(seeds)
        self._seeds = [None] * self.num_envs
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return obs.copy()

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions).astype(np.int64, copy=False).reshape(self.num_envs)

    def step_wait(self):
        if self._actions is None:
            raise RuntimeError("step_wait called before step_async")
        obs, rewards, terminated, truncated = self._vec.step(self._actions)
        self._actions = None
        dones = terminated | truncated
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if dones.any():
            final = self._vec.final_obs()
            for i in np.flatnonzero(dones):
                infos[i]["terminal_observation"] = final[i].copy()
                infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
            elapsed = round(time.time() - self._t0, 6)
            for env, reward, length, visits, refuels in self._vec.finished_episodes():
                infos[env]["episode"] = {"r": reward, "l": length, "t": elapsed}
                infos[env]["visits"] = visits
                infos[env]["refuels"] = refuels
        return obs.copy(), rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        pass

    def action_masks(self) -> np.ndarray:
        """The ``(n_envs, N+1)`` masks of the current states."""
        return self._vec.action_masks().copy()

    def _indices(self, indices: None | int | Sequence[int]) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        if isinstance(indices, (int, np.integer)):
            return [int(indices)]
        return [int(i) for i in indices]

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        idx = self._indices(indices)
        if attr_name == "render_mode":
            return [None for _ in idx]
        if attr_name == "action_masks":
            return [self.action_masks for _ in idx]
        if attr_name in ("n_debris", "obs_size", "n_actions"):
            return [getattr(self._vec, attr_name) for _ in idx]
        raise AttributeError(f"AdrVecEnv: environments have no attribute {attr_name!r}")

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        raise AttributeError(f"AdrVecEnv: attribute {attr_name!r} cannot be set on the Rust environments")

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        idx = self._indices(indices)
        if method_name == "action_masks":
            masks = self._vec.action_masks()
            return [masks[i].copy() for i in idx]
        raise AttributeError(f"AdrVecEnv: environments have no method {method_name!r}")

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._indices(indices)]

    def has_attr(self, attr_name: str) -> bool:
        return attr_name in ("render_mode", "action_masks", "n_debris", "obs_size", "n_actions")


def make_vec_env(n_envs: int = 16, *, seed: int = 0, **env_kwargs: Any) -> AdrVecEnv:
    """An :class:`AdrVecEnv` of ``n_envs`` missions (keyword arguments: :class:`adr.AdrEnv`'s)."""
    return AdrVecEnv(n_envs, seed=seed, **env_kwargs)
