"""PPO's hyper-parameters, apart from the PPO code: the config schema (``infodist.config``)
reads them without importing torch, so a sweep's launcher plans its jobs before (and while)
its workers import it."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class PPOConfig:
    """PPO hyper-parameters (torch-ac / rl-starter-files names in parentheses)."""

    lr: float = 1e-3
    adam_eps: float = 1e-8
    epochs: int = 4
    minibatch_size: int = 256
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_epsilon: float = 0.2
    entropy_coef: float = 0.01
    value_coef: float = 0.5
    max_grad_norm: float = 0.5
    normalize_advantage: bool = False
    clip_value_loss: bool = True
