"""Off-path visitation (the paper's Figure 5a): how often an agent wanders off-task.

Each episode draws one cell of the first room that is not on the oracle's shortest path
and counts the agent's visits to it; a policy that explores task-irrelevant states
visits it more. The count travels in ``info["offpath_visits"]`` (running, per step). The
batched engine counts the same way (``BatchedMiniGridEnv(offpath_visits=True)``).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from infodist.envs.batched import OFFPATH_VISITS_KEY as INFO_KEY
from infodist.envs.oracle import off_path_cells

__all__ = ["INFO_KEY", "OffPathVisitCounter", "off_path_cells"]


class OffPathVisitCounter(gym.Wrapper):
    """Counts visits to one random off-path cell of room 0, drawn anew every episode."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.cell: tuple[int, int] | None = None
        self.visits = 0
        self._rng = np.random.default_rng()

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        candidates = off_path_cells(self.env)
        self.cell = candidates[self._rng.integers(len(candidates))] if candidates else None
        self.visits = 0
        info[INFO_KEY] = self.visits
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        if self.cell is not None and tuple(self.env.unwrapped.agent_pos) == self.cell:
            self.visits += 1
        info[INFO_KEY] = self.visits
        return obs, reward, terminated, truncated, info
