"""A trained agent as a plain object: greedy actions and critic features from numpy."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDict
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.modules import ActorValueOperator

from infodist.envs.vector_env import NUM_ACTIONS
from infodist.loop.checkpoint import load_checkpoint
from infodist.loop.models import (
    FEATURES_KEY,
    OBS_KEY,
    actor_critic_networks,
    categorical_log_pmf,
    make_actor_critic,
)
from infodist.runs.files import CHECKPOINT_NAME


class GreedyPolicy:
    """``act(obs)``: argmax actions; ``features(obs)``: the critic's penultimate 64-d layer."""

    def __init__(self, model: ActorValueOperator) -> None:
        self.model = model
        self._policy = model.get_policy_operator()
        self._value = model.get_value_operator()
        self.device = next(model.parameters()).device
        self._networks = actor_critic_networks(model)

    def _tensor(self, obs: np.ndarray) -> torch.Tensor:
        return torch.as_tensor(np.asarray(obs, dtype=np.uint8)).to(self.device)

    def _td(self, obs: np.ndarray) -> TensorDict:
        obs_t = self._tensor(obs)
        return TensorDict({OBS_KEY: obs_t}, batch_size=obs_t.shape[:1])

    @torch.no_grad()
    def act(self, obs: np.ndarray) -> np.ndarray:
        return self.act_tensor(self._tensor(obs)).cpu().numpy()

    @torch.no_grad()
    def act_tensor(self, obs: torch.Tensor) -> torch.Tensor:
        """``act`` on a tensor of observations, on its device (the batched engine's).

        On ``make_actor_critic``'s model the networks run on the tensor and the action is
        the mode of the policy's ``Categorical`` computed as torch computes it (the argmax
        of the softmax of the normalised logits): the same actions as the TensorDict path,
        without its per-call plumbing, which every periodic evaluation pays per step."""
        if self._networks is None:
            td = TensorDict({OBS_KEY: obs}, batch_size=obs.shape[:1])
            with set_exploration_type(ExplorationType.DETERMINISTIC):
                return self._policy(td).get("action")
        logits = self._networks.actor_head(self._networks.encoder(obs))
        log_pmf = categorical_log_pmf(logits, "GreedyPolicy")
        return torch.softmax(log_pmf, dim=-1).argmax(dim=-1)

    @torch.no_grad()
    def features(self, obs: np.ndarray) -> np.ndarray:
        return self._value(self._td(obs)).get(FEATURES_KEY).cpu().numpy()


def model_from_checkpoint(state: dict) -> ActorValueOperator:
    model = make_actor_critic(tuple(state["obs_shape"]), NUM_ACTIONS)
    model.load_state_dict(state["model"])
    model.eval()
    return model


def load_policy(path: str | Path) -> GreedyPolicy:
    """Load ``checkpoint.pt`` (or a run dir holding one) as a greedy policy."""
    path = Path(path)
    if path.is_dir():
        path = path / CHECKPOINT_NAME
    return GreedyPolicy(model_from_checkpoint(load_checkpoint(path)))
