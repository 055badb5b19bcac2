"""FIFO ring buffers: observations with their proximity targets, and transitions.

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


#: What follows a stored transition's next state (``TransitionBuffer.kinds``).
BOOTSTRAP, GOAL, DEAD = 0, 1, 2


class TransitionBuffer:
    """The last ``capacity`` transitions ``(s, s')`` of finished episodes, each with the kind of
    ``s'``: ``GOAL`` (the episode's success step), ``DEAD`` (terminated without success, e.g.
    lava) or ``BOOTSTRAP`` (any other state, a time-out's last one included: the episode was
    cut, the state is not terminal)."""

    def __init__(self, capacity: int, obs_shape: tuple[int, ...]) -> None:
        self.states = StateBuffer(capacity, obs_shape)  # s, with kind as its "target"
        self.next_obs = torch.zeros((capacity, *obs_shape), dtype=torch.uint8)

    def __len__(self) -> int:
        return len(self.states)

    def add_episode(self, states: torch.Tensor, success: bool, terminated: bool) -> None:
        """``states`` = ``s_0 .. s_T`` of one finished episode (terminal observation last)."""
        if len(states) < 2:
            return
        kinds = torch.full((len(states) - 1,), float(BOOTSTRAP))
        if success:
            kinds[-1] = GOAL
        elif terminated:
            kinds[-1] = DEAD
        start = self.states._next
        self.states.add(states[:-1], kinds)
        count = min(len(kinds), self.states.capacity)
        index = (start + torch.arange(count)) % self.states.capacity  # as StateBuffer.add
        self.next_obs[index] = states[1:][-count:].to(torch.uint8)

    def sample(self, count: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """``count`` distinct transitions: ``(s, s', kind of s')``, from torch's global RNG."""
        index = torch.randperm(len(self))[:count]
        kinds = self.states.targets[index].long()
        return self.states.obs[index], self.next_obs[index], kinds

    def state_dict(self) -> dict[str, Any]:
        return {**self.states.state_dict(), "next_obs": self.next_obs[: len(self)].clone()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.states.load_state_dict(state)
        self.next_obs[: len(self)] = state["next_obs"][: len(self)]
