"""Jump-Start RL's roll-in (Uchendu et al. 2022) with the paper's adaptive horizon.

A guide policy acts for the first h steps of each episode, then the learner takes over.
Per env worker, h starts at R, falls by 1 after a solved episode and rises by 1 after a
failed one, kept in [0, R] (paper section 3.3).

Mechanics in a ``TransformedEnv``: after every reset and step the transform writes
``guide_step`` (the *coming* step is the guide's: ``episode_length < h``), so it is a root
key of each collected frame; the inverse pass then replaces the learner's sampled action by
the guide's greedy one wherever ``guide_step`` holds, before the base env steps. The
collected ``action`` / ``action_log_prob`` of every frame stay the learner's own sample: on
learner steps that is exactly PPO's data, guide steps are dropped from training through
``train_mask`` (``infodist.methods.jsrl``). On the batched engine :class:`BatchedRollIn` does
the same in the tensor loop (``infodist.loop.tensor_rollout``), with the same horizon state.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.data import Categorical, Composite
from torchrl.envs import Transform
from torchrl.envs.utils import ExplorationType, set_exploration_type

from infodist.loop.models import OBS_KEY

#: Root key of each collected frame: True where the guide chose the executed action.
GUIDE_STEP_KEY = "guide_step"


def update_horizon(
    horizon: torch.Tensor, done: torch.Tensor, success: torch.Tensor, max_horizon: int
) -> torch.Tensor:
    """The paper's roll-in rule, for each env whose episode just ended:

    h <- clip(h - 1, 0, R) if solved, clip(h + 1, 0, R) if failed.
    """
    step = torch.where(success, -1, 1)
    updated = (horizon + step).clamp(0, max_horizon)
    return torch.where(done, updated, horizon)


class JumpStartRollIn(Transform):
    """Guide roll-in for the first h steps of every episode, with adaptive per-env h.

    The guide acts greedily: it is its best policy, and it draws nothing from the global RNG,
    so with h = 0 the learner's sampling stream, hence the whole run, is plain PPO's.
    """

    def __init__(self, max_horizon: int = 10, guide: TensorDictModuleBase | None = None) -> None:
        super().__init__(in_keys=[], out_keys=[GUIDE_STEP_KEY])
        self.max_horizon = int(max_horizon)
        self.guide = guide
        self.horizon: torch.Tensor | None = None  # [num_envs] int64, set at the first reset

    # -- state ------------------------------------------------------------------------------
    def _horizon_for(self, num_envs: int) -> torch.Tensor:
        if self.horizon is None:
            self.horizon = torch.full((num_envs,), self.max_horizon, dtype=torch.int64)
        return self.horizon

    def mean_horizon(self) -> float:
        if self.horizon is None:
            return float(self.max_horizon)
        return float(self.horizon.float().mean())

    def _flag(self, td: TensorDictBase) -> TensorDictBase:
        length = td.get("episode_length").squeeze(-1)
        guided = length < self._horizon_for(length.shape[0])
        td.set(GUIDE_STEP_KEY, guided.unsqueeze(-1))
        return td

    # -- Transform API ----------------------------------------------------------------------
    def _reset(
        self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase
    ) -> TensorDictBase:
        return self._flag(tensordict_reset)

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        done = next_tensordict.get("done").squeeze(-1)
        if done.any():
            success = next_tensordict.get("success").squeeze(-1)
            self.horizon = update_horizon(
                self._horizon_for(done.shape[0]), done, success, self.max_horizon
            )
        return self._flag(next_tensordict)

    def _inv_call(self, tensordict: TensorDictBase) -> TensorDictBase:
        guided = tensordict.get(GUIDE_STEP_KEY).squeeze(-1)
        if not guided.any():
            return tensordict
        if self.guide is None:
            raise RuntimeError("JumpStartRollIn has no guide policy; set .guide before stepping")
        obs = tensordict.get(OBS_KEY)[guided]
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            guide_action = self.guide(TensorDict({OBS_KEY: obs}, [obs.shape[0]]))
        action = tensordict.get("action").clone()
        action[guided] = guide_action.get("action")
        tensordict.set("action", action)
        return tensordict

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        shape = (*observation_spec.shape, 1)
        observation_spec[GUIDE_STEP_KEY] = Categorical(2, shape=shape, dtype=torch.bool)
        return observation_spec

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Offline (replay-buffer) use: nothing to do, the flag is written while stepping."""
        return tensordict


class BatchedRollIn:
    """``JumpStartRollIn``'s roll-in as a step of the batched loop (``TensorStep``), sharing
    the transform's guide and per-env horizon (so the hook's state and metrics are one).

    Per step: :meth:`flags` marks the coming step as the guide's where ``episode_length < h``
    (the frame's ``guide_step``), :meth:`act` executes the guide's greedy action there (the
    collected action stays the learner's sample, as in the gym path), :meth:`observe` moves h
    of every env whose episode ended.
    """

    def __init__(self, roll_in: JumpStartRollIn) -> None:
        self.roll_in = roll_in

    def _horizon(self, like: torch.Tensor) -> torch.Tensor:
        r = self.roll_in
        r.horizon = r._horizon_for(like.shape[0]).to(like.device)
        return r.horizon

    def flags(self, current: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        length = current["episode_length"].squeeze(-1)
        return {GUIDE_STEP_KEY: (length < self._horizon(length))[:, None]}

    def act(self, frame: dict[str, torch.Tensor], action: torch.Tensor) -> torch.Tensor:
        guided = frame[GUIDE_STEP_KEY].squeeze(-1)
        if not bool(guided.any()):
            return action
        if self.roll_in.guide is None:
            raise RuntimeError("JumpStartRollIn has no guide policy; set .guide before stepping")
        obs = frame[OBS_KEY][guided]
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            guide = self.roll_in.guide(TensorDict({OBS_KEY: obs}, [obs.shape[0]], obs.device))
        executed = action.clone()
        executed[guided] = guide.get("action").to(action.dtype)
        return executed

    def observe(self, out: dict[str, torch.Tensor]) -> None:
        done = out["done"].squeeze(-1)
        if bool(done.any()):
            r = self.roll_in
            r.horizon = update_horizon(
                self._horizon(done), done, out["success"].squeeze(-1), r.max_horizon
            )
