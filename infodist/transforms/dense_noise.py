"""The "Dense" control: the sparse reward plus zero-mean Gaussian noise at every step.

The reward becomes dense but carries no information about the task, which separates the
effect of reward density from that of informativeness (paper section 4, Fig. 5b). Applied to
the collected batch before GAE, with its own generator so the noise neither draws from nor
shifts the global RNG streams that seed the policy and the minibatches.
"""

from __future__ import annotations

from typing import Any

import torch
from tensordict import TensorDictBase
from torchrl.envs import Transform

REWARD_KEY = ("next", "reward")


class GaussianRewardNoise(Transform):
    """``r_t <- r_t + eps_t``, ``eps_t ~ N(0, std^2)`` i.i.d. over envs and steps."""

    def __init__(self, std: float, seed: int = 0) -> None:
        if std < 0:
            raise ValueError(f"GaussianRewardNoise std={std!r} must be >= 0")
        super().__init__(in_keys=[REWARD_KEY], out_keys=[REWARD_KEY])
        self.std = float(std)
        self.generator = torch.Generator().manual_seed(int(seed))

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        reward = tensordict.get(REWARD_KEY)
        noise = torch.randn(reward.shape, generator=self.generator, dtype=reward.dtype)
        tensordict.set(REWARD_KEY, reward + self.std * noise)
        return tensordict

    # The generator's position is this transform's only state: kept in its state_dict so a
    # checkpoint that saves the transform resumes the same noise stream.
    def get_extra_state(self) -> Any:
        return {"generator": self.generator.get_state()}

    def set_extra_state(self, state: Any) -> None:
        self.generator.set_state(state["generator"])
