"""Divide rewards by a running std of discounted returns (goal_prox's ``pf_reward_norm``).

A learned difference reward is small (about ``1 - delta`` per step of progress) and its scale
drifts as the proximity function is refit; goal_prox rescales it like OpenAI baselines'
``VecNormalize`` does for returns: per env, ``G <- gamma * G + r`` (reset after each episode),
the running variance of ``G`` is tracked, and each reward is divided by ``sqrt(var + eps)``.
The mean is not subtracted, so the sign of a reward (progress or regress) is kept.
"""

from __future__ import annotations

from typing import Any

import torch
from tensordict import TensorDictBase
from tensordict.utils import NestedKey
from torchrl.envs import Transform
from torchrl.envs.transforms.rnd import RunningMeanStd


class ReturnNormalization(Transform):
    """Stateful: per-env discounted returns and their running variance; in ``state_dict``."""

    def __init__(
        self, gamma: float = 0.99, epsilon: float = 1e-8, reward_key: NestedKey = "reward"
    ) -> None:
        super().__init__(in_keys=[reward_key], out_keys=[reward_key])
        self.gamma = float(gamma)
        self.epsilon = float(epsilon)
        self.reward_key = reward_key
        self.return_stats = RunningMeanStd(shape=())
        self.returns = torch.zeros(0)

    def _normalize_step(self, reward: torch.Tensor, done: torch.Tensor) -> torch.Tensor:
        """One env step of ``[num_envs, 1]`` rewards; updates the statistics first, as goal_prox."""
        if self.returns.shape != reward.shape:
            self.returns = torch.zeros_like(reward)
        self.returns = self.returns * self.gamma + reward
        self.return_stats.update(self.returns)
        normalized = reward / torch.sqrt(self.return_stats.var + self.epsilon)
        self.returns = self.returns * (~done).to(reward.dtype)
        return normalized

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """A collected ``[num_envs, steps]`` batch, normalised step by step in time order."""
        nxt = tensordict.get("next")
        reward, done = nxt.get(self.reward_key), nxt.get("done")
        out = torch.stack(
            [self._normalize_step(reward[:, t], done[:, t]) for t in range(reward.shape[1])],
            dim=1,
        )
        nxt.set(self.reward_key, out)
        return tensordict

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase):
        reward = next_tensordict.get(self.reward_key)
        done = next_tensordict.get("done")
        next_tensordict.set(self.reward_key, self._normalize_step(reward, done))
        return next_tensordict

    def get_extra_state(self) -> dict[str, Any]:
        return {"returns": self.returns.clone()}

    def set_extra_state(self, state: dict[str, Any]) -> None:
        self.returns = state["returns"].clone()
