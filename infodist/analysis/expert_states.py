"""A fixed set of states visited by a vanilla-RL expert, for measuring feature rank."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from gymnasium.vector import AutoresetMode, SyncVectorEnv

from infodist.envs import make_env
from infodist.loop.checkpoint import atomic_torch_save
from infodist.loop.evaluation import episode_seeds
from infodist.loop.policy import load_policy


def collect_expert_states(
    checkpoint: Path, env_name: str, count: int, seed: int = 0, full_obs: bool = False
) -> np.ndarray:
    """``count`` observations from greedy episodes of ``checkpoint`` on fresh layouts."""
    policy = load_policy(checkpoint)
    width = 16
    seeds = iter(episode_seeds(seed + 1, 10 * count))
    vec = SyncVectorEnv(
        [lambda: make_env(env_name, full_obs=full_obs)] * width,
        autoreset_mode=AutoresetMode.DISABLED,
    )
    obs, _ = vec.reset(seed=[next(seeds) for _ in range(width)])
    states: list[np.ndarray] = []
    try:
        while sum(len(s) for s in states) < count:
            states.append(obs.copy())
            obs, _, terminated, truncated, _ = vec.step(policy.act(obs))
            done = terminated | truncated
            if done.any():
                fresh, _ = vec.reset(
                    seed=[next(seeds) if d else None for d in done], options={"reset_mask": done}
                )
                obs = np.where(done[:, None, None, None], fresh, obs)
    finally:
        vec.close()
    return np.concatenate(states)[:count]


def cached_expert_states(
    checkpoint: Path, env_name: str, count: int, full_obs: bool = False
) -> torch.Tensor:
    """Expert states stored beside the expert's checkpoint, collected on first use."""
    path = Path(checkpoint).with_name(f"expert_states-{env_name}-{count}.pt")
    if path.exists():
        return torch.load(path)
    states = torch.from_numpy(collect_expert_states(checkpoint, env_name, count, full_obs=full_obs))
    atomic_torch_save(states, path)
    return states
