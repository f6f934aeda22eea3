"""The Agent protocol every agent implements, and a registry of agents by name."""

from __future__ import annotations

import importlib
from typing import Any, Protocol, runtime_checkable

import numpy as np

from coronarybench.errors import InputError


@runtime_checkable
class Agent(Protocol):
    """What the evaluation protocol and the CLI need from an agent."""

    name: str

    def reset(self, seed: int | None = None) -> None:
        """Start a new episode (clear recurrent / controller state)."""

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        """Action in [-1, 1]² for the current observation (info may carry privileged state)."""


# Optional: an agent may also define `episode_stats() -> dict[str, int | float]`, read once at
# the end of each episode; the protocol keeps it per episode as `agent_stats` (e.g. the
# expert's failed tries by cause).


class RandomAgent:
    """Uniform random actions (a floor for the success rate); seeded per episode."""

    name = "random"

    def __init__(self, seed: int = 0) -> None:
        self._rng = np.random.default_rng(seed)

    def reset(self, seed: int | None = None) -> None:
        if seed is not None:
            self._rng = np.random.default_rng(seed)

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        return self._rng.uniform(-1.0, 1.0, 2).astype(np.float32)


class ConstantAgent:
    """The same action every step: by default full insertion, no rotation ("push only").

    A floor beside the random one: how many targets a wire reaches by being pushed along
    whatever branch it falls into. `rotation` > 0 spins it while it advances.
    """

    name = "forward"

    def __init__(self, insertion: float = 1.0, rotation: float = 0.0) -> None:
        for key, value in (("insertion", insertion), ("rotation", rotation)):
            if not -1.0 <= float(value) <= 1.0:
                raise InputError("forward agent", f"{key} must lie in [-1, 1], got {value}")
        self._action = np.array([insertion, rotation], dtype=np.float32)

    def reset(self, seed: int | None = None) -> None:
        pass

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        return self._action.copy()


# name -> "module:Class"; modules are imported on first use (learned agents pull in JAX).
_AGENTS: dict[str, str] = {
    "cem-mpc": "coronarybench.agents.cem:CEMMPCAgent",
    "expert": "coronarybench.agents.expert:ExpertAgent",
    "forward": "coronarybench.agents.base:ConstantAgent",
    "random": "coronarybench.agents.base:RandomAgent",
    "sac": "coronarybench.agents.learned:SACAgent",
    "td3": "coronarybench.agents.learned:TD3Agent",
}


def register_agent(name: str, target: str) -> None:
    """Register an agent class by its import path ``module:Class``."""
    _AGENTS[name] = target


def agent_names() -> list[str]:
    return sorted(_AGENTS)


def make_agent(name: str, **kwargs: Any) -> Agent:
    """Build a registered agent by name; unknown names raise InputError."""
    if name not in _AGENTS:
        raise InputError(name, f"unknown agent (choose from {', '.join(agent_names())})")
    module, cls = _AGENTS[name].split(":")
    return getattr(importlib.import_module(module), cls)(**kwargs)
