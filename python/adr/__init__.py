"""adr: Active Debris Removal mission planning, with a Rust core.

A servicer in low Earth orbit chooses which of N debris to rendezvous with, in what
order, and when to refuel, under a delta-v budget and a mission-time limit.

- :class:`AdrEnv` -- one mission as a ``gymnasium.Env`` with ``action_masks()``
  (sb3-contrib's MaskablePPO finds it).
- :class:`VecEnv` -- N missions stepped in parallel in Rust (GIL released), as a
  ``gymnasium.vector.VectorEnv`` with same-step autoreset and batched masks;
  :mod:`adr.sb3` adapts it to Stable-Baselines3.
- :class:`Policy` -- a trained checkpoint (``checkpoints/...``), batched ``act``.
- :func:`plan` -- one mission planned by any registry planner (``"beam:width=16"``).
- :func:`evaluate` -- the evaluator's rows (``adr-eval``'s ``cases.csv``), for pandas.
"""

from . import _adr
from .env import AdrEnv
from .planning import Policy, evaluate, plan, shipped
from .vector import VecEnv

__version__ = _adr.__version__

#: The gymnasium id: ``gymnasium.make("adr/ADR-v0", scenario="time")``, and
#: ``gymnasium.make_vec("adr/ADR-v0", num_envs=16, vectorization_mode="vector_entry_point")``
#: for the Rust :class:`VecEnv`.
ENV_ID = "adr/ADR-v0"


def _register() -> None:
    import gymnasium

    if ENV_ID not in gymnasium.registry:
        gymnasium.register(
            id=ENV_ID,
            entry_point="adr.env:AdrEnv",
            vector_entry_point="adr.vector:VecEnv",
            disable_env_checker=True,
        )


_register()

__all__ = [
    "AdrEnv",
    "VecEnv",
    "Policy",
    "plan",
    "evaluate",
    "shipped",
    "ENV_ID",
    "__version__",
]
