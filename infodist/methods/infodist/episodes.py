"""Cut collected ``[num_envs, steps]`` batches into finished episodes.

An episode's states are ``s_0 .. s_{T-1}`` with the terminal observation (the goal state of a
success, stored under ``("next", "observation")`` at the done step) as the last one. Episodes
that straddle a batch boundary are carried over per env until they finish.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDictBase


@dataclass
class Episode:
    states: torch.Tensor  # [T, H, W, C] uint8, terminal observation included
    success: bool
    terminated: bool = False  # ended in a terminal state (goal, lava), not a time-out


class EpisodeSplitter:
    """Stateful: keeps each env's unfinished episode between batches."""

    def __init__(self, obs_key: str = "observation") -> None:
        self.obs_key = obs_key
        self._pending: list[torch.Tensor] | None = None

    def reset(self) -> None:
        """Forget unfinished episodes (a new collector starts every env afresh)."""
        self._pending = None

    def split(self, batch: TensorDictBase) -> list[Episode]:
        obs = batch.get(self.obs_key)
        next_obs = batch.get(("next", self.obs_key))
        done = batch.get(("next", "done")).reshape(batch.shape)
        success = batch.get(("next", "success")).reshape(batch.shape)
        terminated = batch.get(("next", "terminated"), None)
        terminated = success if terminated is None else terminated.reshape(batch.shape)
        num_envs = batch.shape[0]
        if self._pending is None or len(self._pending) != num_envs:
            self._pending = [obs[e, :0] for e in range(num_envs)]
        episodes: list[Episode] = []
        for env in range(num_envs):
            start = 0
            for end in torch.nonzero(done[env]).flatten().tolist():
                states = torch.cat(
                    [self._pending[env], obs[env, start : end + 1], next_obs[env, end : end + 1]]
                )
                episodes.append(
                    Episode(states, bool(success[env, end]), bool(terminated[env, end]))
                )
                self._pending[env] = obs[env, :0]
                start = end + 1
            self._pending[env] = torch.cat([self._pending[env], obs[env, start:]])
        return episodes
