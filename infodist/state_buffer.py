"""A FIFO ring buffer of observations and their proximity targets.

goal_prox keeps the student's recent successful and failed states in two ``deque(maxlen=...)``;
this is the same thing on preallocated tensors, so sampling is one index and a checkpoint is
a handful of tensors.
"""

from __future__ import annotations

from typing import Any

import torch


class StateBuffer:
    """Holds the last ``capacity`` (observation, target) pairs added."""

    def __init__(self, capacity: int, obs_shape: tuple[int, ...]) -> None:
        if capacity < 1:
            raise ValueError(f"capacity must be positive, got {capacity}")
        self.capacity = capacity
        self.obs = torch.zeros((capacity, *obs_shape), dtype=torch.uint8)
        self.targets = torch.zeros(capacity)
        self._next = 0
        self._size = 0

    def __len__(self) -> int:
        return self._size

    def add(self, obs: torch.Tensor, targets: torch.Tensor) -> None:
        """Append states, overwriting the oldest once full (only the last ``capacity`` kept)."""
        obs, targets = obs[-self.capacity :], targets[-self.capacity :]
        index = (self._next + torch.arange(len(obs))) % self.capacity
        self.obs[index] = obs.to(torch.uint8)
        self.targets[index] = targets.float()
        self._next = (self._next + len(obs)) % self.capacity
        self._size = min(self._size + len(obs), self.capacity)

    def sample(self, count: int) -> tuple[torch.Tensor, torch.Tensor]:
        """``count`` distinct entries (all of them if fewer), drawn from torch's global RNG."""
        index = torch.randperm(self._size)[:count]
        return self.obs[index], self.targets[index]

    def state_dict(self) -> dict[str, Any]:
        size = self._size
        return {
            "obs": self.obs[:size].clone(),
            "targets": self.targets[:size].clone(),
            "next": self._next,
            "size": size,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        size = int(state["size"])
        self.obs[:size] = state["obs"][:size]
        self.targets[:size] = state["targets"][:size]
        self._next, self._size = int(state["next"]), size
