"""Planners, trained policies and the evaluator, from Python."""

from __future__ import annotations

import json
import os
from typing import Any, Iterable, Sequence

import numpy as np

from . import _adr
from .env import field_kwargs


def shipped(rel: str | os.PathLike) -> str | None:
    """Path of a shipped file or directory (``"checkpoints/objectwise-randomized"``): relative to
    the working directory, else in the source tree the package was built from; ``None`` if
    neither holds it."""
    return _adr.shipped(os.fspath(rel))


def _checkpoint_path(path: str | os.PathLike) -> str:
    p = os.fspath(path)
    if os.path.exists(p):
        return p
    found = shipped(p)
    if found is None:
        raise FileNotFoundError(f"checkpoint {p}: no such file or directory")
    return found


def _load_net(path: str | os.PathLike) -> Any:
    """The network of the checkpoint at ``path`` (found as :func:`_checkpoint_path` finds it)."""
    return _adr.PolicyNet.load(_checkpoint_path(path))


class Policy:
    """A trained checkpoint's policy network (any of ``checkpoints/``, or a run directory).

    >>> pol = Policy.load("checkpoints/objectwise-randomized")
    >>> actions = pol.act(obs, masks)          # (B,) greedy valid actions, -1 where none
    >>> logits, values = pol.evaluate(obs)      # (B, N+1) raw logits, (B,) values

    ``obs`` is ``(B, obs_size)`` float32 (or one observation), ``masks`` ``(B, N+1)`` bool.
    The forward pass runs in Rust with the GIL released. ``predict`` follows SB3's signature.
    ``Policy(path)`` is ``Policy.load(path)``.
    """

    def __init__(self, net: Any):
        if isinstance(net, (str, os.PathLike)):
            net = _load_net(net)
        self._net = net
        self.name: str = net.name
        self.meta: dict[str, Any] = json.loads(net.meta_json)
        self.obs_size: int = net.obs_size
        self.n_actions: int = net.n_actions
        #: the observation layout the network reads: make its env with ``observation=`` this
        self.observation: str = net.observation

    @classmethod
    def load(cls, path: str | os.PathLike) -> "Policy":
        """Load a checkpoint directory; a relative path not found here is looked up in the
        source tree the package was built from (so ``"checkpoints/nominal"`` works anywhere)."""
        return cls(_load_net(path))

    def _batch(self, obs: Any) -> tuple[np.ndarray, bool]:
        x = np.asarray(obs, dtype=np.float32)
        single = x.ndim == 1
        if single:
            x = x[None, :]
        if x.ndim != 2:
            raise ValueError(f"obs: expected (B, {self.obs_size}) or ({self.obs_size},), got shape {x.shape}")
        return np.ascontiguousarray(x), single

    def evaluate(self, obs: Any) -> tuple[np.ndarray, np.ndarray]:
        """Raw logits and values of a batch of observations."""
        x, single = self._batch(obs)
        logits, values = self._net.evaluate(x)
        return (logits[0], values[0]) if single else (logits, values)

    def act(self, obs: Any, masks: Any) -> np.ndarray | int:
        """The valid action of highest logit for each observation (``-1`` where none is valid)."""
        x, single = self._batch(obs)
        m = np.asarray(masks, dtype=np.bool_)
        if m.ndim == 1:
            m = m[None, :]
        a = self._net.act(x, np.ascontiguousarray(m))
        return int(a[0]) if single else a

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
        action_masks: Any = None,
    ) -> tuple[np.ndarray | int, None]:
        """SB3-style ``predict``: greedy masked actions (``action_masks`` is required: the
        network never chooses a masked action)."""
        if action_masks is None:
            raise ValueError("action_masks: required (e.g. env.action_masks())")
        return self.act(observation, action_masks), None

    def __repr__(self) -> str:
        return f"Policy({self.name!r}, obs_size={self.obs_size}, n_actions={self.n_actions})"


def _planner_items(planners: str | Iterable[str]) -> list[str]:
    items = [planners] if isinstance(planners, str) else list(planners)
    for p in items:
        if not isinstance(p, str):
            raise TypeError(f"planners: expected strings like 'beam:width=16', got {p!r}")
    return items


def plan(
    field: Any = None,
    mission: str | dict[str, float] = "nominal",
    planner: str = "greedy-ratio",
    *,
    n_debris: int = 50,
    dv_max_km_s: float | None = None,
    duration_days: float | None = None,
    seed: int | None = None,
    mcts_simulations: int = 200,
) -> list[dict[str, Any]]:
    """Plan one mission with one planner of the registry and return the plan, one dict per
    step with the columns of ``adr-eval --trace``: ``step``, ``action`` (N = refuel),
    ``dv_m_s``, ``dt_s``, ``t_s``, ``dv_left_m_s``, ``h_coe_km``, ``plane_mode``, ``reward``.

    Args:
        field: a seed (the evaluator's field of that seed), a CSV path, or an (N, 4) array of
            ``[altitude_km, inclination_deg, raan_deg, u0_deg]`` rows; ``None`` uses ``seed``.
        mission: the scenario (``"nominal"``, ``"time"``, ``"fuel"``), or a dict with
            ``dv_max_km_s`` and/or ``duration_days`` (over the nominal mission); the keyword
            arguments of the same names override either.
        planner: ``NAME[:KEY=VALUE,...]`` as on ``adr-eval --planners``, e.g. ``"beam:width=16"``
            or ``"puct:policy=objectwise-randomized,sims=400"`` (a shipped checkpoint by its bare
            name, from any directory); ``"beam:…,polish=N,deadline=S"`` bounds the search's
            seconds instead of fixing its plans.
        seed: seed of the planner's randomness (and of the field when ``field`` is ``None``);
            by default the field's seed when ``field`` is one (as the evaluator seeds a case),
            else 0. So ``plan(1000 + k, ...)`` is ``adr-eval``'s case k for every planner.
    """
    if not isinstance(planner, str):
        raise TypeError(f"planner: expected a string like 'beam:width=16', got {planner!r}")
    scenario = mission
    if isinstance(mission, dict):
        unknown = set(mission) - {"dv_max_km_s", "duration_days"}
        if unknown:
            raise ValueError(f"mission: unknown key(s) {sorted(unknown)}; expected 'dv_max_km_s', 'duration_days'")
        scenario = "nominal"
        dv_max_km_s = mission.get("dv_max_km_s") if dv_max_km_s is None else dv_max_km_s
        duration_days = mission.get("duration_days") if duration_days is None else duration_days
    elif not isinstance(mission, str):
        raise TypeError(f"mission: expected a scenario name or a dict, got {mission!r}")
    if seed is None:
        seed = int(field) if isinstance(field, (int, np.integer)) and not isinstance(field, bool) else 0
    steps = _adr.plan_json(
        planner,
        scenario=scenario,
        n_debris=n_debris,
        dv_max_km_s=dv_max_km_s,
        duration_days=duration_days,
        seed=seed,
        mcts_simulations=mcts_simulations,
        **field_kwargs(field),
    )
    return json.loads(steps)


def evaluate(
    planners: str | Iterable[str] = (),
    *,
    checkpoints: Sequence[str | os.PathLike] = (),
    scenarios: str | Iterable[str] = ("nominal", "time", "fuel"),
    cases: int = 100,
    seed: int = 1000,
    n_debris: int = 50,
    fields: str | os.PathLike | None = None,
    mcts_simulations: int = 200,
) -> list[dict[str, Any]]:
    """Run planners and checkpoints on the evaluator's cases, as ``adr-eval`` does, and return
    one dict per (scenario, planner, case): the columns of its ``cases.csv`` (``scenario``,
    ``planner``, ``case_index``, ``case``, ``visits``, ``refuels``, ``reward``, ``steps``,
    ``dv_used_m_s``, ``time_used_h``, ``invalid_action``, ``seconds``, ``plan``).
    ``pandas.DataFrame(rows)`` takes them as they are.

    Case k of seed s is the field of seed ``s + k`` (``--seed``, ``--cases``); ``fields`` is a
    directory of field CSVs instead (``--fields``). Cases run in parallel on all cores, with
    the GIL released.
    """
    scen = [scenarios] if isinstance(scenarios, str) else list(scenarios)
    scen = [s for item in scen for s in item.split(",")]
    cks = [_checkpoint_path(c) for c in checkpoints]
    rows = _adr.evaluate_json(
        _planner_items(planners),
        cks,
        scen,
        cases=cases,
        seed=seed,
        n_debris=n_debris,
        fields=None if fields is None else os.fspath(fields),
        mcts_simulations=mcts_simulations,
    )
    return json.loads(rows)
