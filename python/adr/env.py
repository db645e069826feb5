"""One ADR mission as a ``gymnasium.Env``."""

from __future__ import annotations

import os
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from . import _adr


def field_kwargs(field: Any) -> dict[str, Any]:
    """The Rust keyword for a field given as an int seed, a CSV path, or an (N, 4) array.

    Rows are ``[altitude_km, inclination_deg, raan_deg, u0_deg]``, row k = debris k.
    """
    if field is None:
        return {}
    if isinstance(field, (bool, np.bool_)):
        raise TypeError("field: expected a seed (int), a CSV path or an (N, 4) array, got a bool")
    if isinstance(field, (int, np.integer)):
        if field < 0:
            raise ValueError(f"field: a seed must be >= 0, got {field}")
        return {"field_seed": int(field)}
    if isinstance(field, (str, os.PathLike)):
        # a missing or malformed file is the Rust reader's FileNotFoundError / ValueError
        return {"field_csv": os.fspath(field)}
    arr = np.asarray(field, dtype=np.float64)
    if arr.ndim != 2:
        raise ValueError(
            f"field: expected an (N, 4) array of [altitude_km, inclination_deg, raan_deg, "
            f"u0_deg] rows, got shape {arr.shape}"
        )
    return {"field": np.ascontiguousarray(arr)}


class AdrEnv(gym.Env):
    """The multi-debris rendezvous mission of ``ADR_ENV_SPEC.md`` (spec section 5).

    Observation: ``Box(float32, (14 + 12 (N+1),))``. Action: ``Discrete(N+1)``; action k < N
    visits debris k, action N refuels at the station. ``action_masks()`` gives the valid
    actions, as sb3-contrib's MaskablePPO expects; a masked action ends the episode with
    reward 0 and ``info["invalid_action"] = True`` (the spec's rule).

    Reward: +1 per visit, -0.5 per refuel. ``info`` holds the step's ``dv_used_km_s``,
    ``dt_used_s``, ``h_coe_km``, ``plane_mode`` ("A"/"B"), ``t_s``, ``dv_rem_km_s``,
    ``visited_count``, ``n_refuel`` and ``invalid_action``.

    ``reset(seed=s)`` reseeds the environment's own generator: without domain randomisation
    the field is then the evaluator's test case of seed s (``adr-eval --seed 1000`` case k
    is ``reset(seed=1000 + k)``). ``options`` may give ``"field"`` (a seed, a CSV path or an
    (N, 4) array of ``[altitude_km, inclination_deg, raan_deg, u0_deg]``),
    ``"dv_max_km_s"`` and ``"duration_days"``; they override the drawn episode.

    Args:
        scenario: ``"nominal"`` (3 km/s, 7 d), ``"time"`` (3 km/s, 3 d) or ``"fuel"``
            (1 km/s, 7 d).
        n_debris: number of debris N.
        randomize: draw the budget and duration at every reset (domain randomisation).
        dv_max_km_s, duration_days: fixed overrides of the scenario's mission.
        dv_range_km_s, duration_range_days: ranges of the randomisation (default 1-3.5 km/s,
            1-7 days).
        reserve_return: also mask debris whose visit leaves less delta-v than the return bound.
        observation: the observation layout, ``"spec"`` (spec section 5.5, 14 + 12 (N+1) floats)
            or ``"lookahead"`` (each object row widened with four features of the state its
            action leads to, 14 + 16 (N+1) floats: what a checkpoint trained with
            ``policy.observation = "lookahead"`` reads; ``Policy.observation`` says which).
        seed: seed of the first episode's generator.
    """

    metadata = {"render_modes": ["ansi"]}

    def __init__(
        self,
        scenario: str = "nominal",
        n_debris: int = 50,
        randomize: bool = False,
        dv_max_km_s: float | None = None,
        duration_days: float | None = None,
        dv_range_km_s: tuple[float, float] | None = None,
        duration_range_days: tuple[float, float] | None = None,
        reserve_return: bool = False,
        observation: str = "spec",
        seed: int = 0,
        render_mode: str | None = None,
    ):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode: {render_mode!r} is not one of {self.metadata['render_modes']}")
        self._env = _adr.Env(
            scenario=scenario,
            n_debris=n_debris,
            randomize=randomize,
            dv_max_km_s=dv_max_km_s,
            duration_days=duration_days,
            dv_range_km_s=dv_range_km_s,
            duration_range_days=duration_range_days,
            reserve_return=reserve_return,
            observation=observation,
            seed=seed,
        )
        self.render_mode = render_mode
        self.scenario = scenario
        self.n_debris = self._env.n_debris
        self.observation_space = spaces.Box(
            low=-np.inf, high=np.inf, shape=(self._env.obs_size,), dtype=np.float32
        )
        self.action_space = spaces.Discrete(self._env.n_actions)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        if seed is not None and (
            isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)) or seed < 0
        ):
            raise ValueError(f"seed: expected a non-negative int, got {seed!r}")
        super().reset(seed=seed)
        kwargs: dict[str, Any] = {}
        for key, value in (options or {}).items():
            if key == "field":
                kwargs.update(field_kwargs(value))
            elif key in ("dv_max_km_s", "duration_days"):
                kwargs[key] = None if value is None else float(value)
            else:
                raise ValueError(
                    f"options: unknown key {key!r}; expected 'field', 'dv_max_km_s', 'duration_days'"
                )
        obs = self._env.reset(seed=seed, **kwargs)
        dv_max, duration_s = self._env.mission
        return obs, {"dv_max_km_s": dv_max, "duration_s": duration_s}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        return self._env.step(int(action))

    def action_masks(self) -> np.ndarray:
        """Valid actions of the current state: bool array of length N+1."""
        return self._env.action_masks()

    def field(self) -> np.ndarray:
        """The episode's debris, an (N, 4) array of ``[altitude_km, inclination_deg, raan_deg, u0_deg]``."""
        return self._env.field()

    @property
    def mission(self) -> tuple[float, float]:
        """The episode's ``(dv_max_km_s, duration_s)``."""
        return self._env.mission

    def render(self) -> str | None:
        if self.render_mode != "ansi":
            return None
        st = self._env.state()
        return (
            f"t = {st['t_s'] / 3600:.2f} h, dv left = {st['dv_rem_km_s'] * 1000:.1f} m/s, "
            f"visited {st['visited_count']}/{self.n_debris}, refuels {st['n_refuel']}"
        )

    def state(self) -> dict[str, Any]:
        """``t_s``, ``dv_rem_km_s``, ``visited_count``, ``n_refuel``, ``steps`` and ``done``."""
        return self._env.state()
