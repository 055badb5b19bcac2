"""A fixed set of states visited by a vanilla-RL expert, for measuring feature rank."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from gymnasium.vector import AutoresetMode, SyncVectorEnv

from infodist.envs import make_env
from infodist.envs.batched import BatchedEngine
from infodist.envs.batched.layouts import SeedListStream
from infodist.loop.checkpoint import atomic_torch_save
from infodist.loop.evaluation import episode_seeds
from infodist.loop.policy import load_policy

#: Episodes played in lockstep (a result-changing width: it decides which states come first).
WIDTH = 16
BACKENDS = ("gym", "batched")


def collect_expert_states(
    checkpoint: Path,
    env_name: str,
    count: int,
    seed: int = 0,
    full_obs: bool = False,
    backend: str = "gym",
) -> np.ndarray:
    """``count`` observations from greedy episodes of ``checkpoint`` on fresh layouts, the
    same on the gym envs and on the batched engine (``backend``)."""
    if backend not in BACKENDS:
        raise ValueError(f"expert-state backend must be one of {BACKENDS}, got {backend!r}")
    if backend == "batched":
        return collect_expert_states_batched(checkpoint, env_name, count, seed, full_obs)
    policy = load_policy(checkpoint)
    width = WIDTH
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


@torch.no_grad()
def collect_expert_states_batched(
    checkpoint: Path, env_name: str, count: int, seed: int = 0, full_obs: bool = False
) -> np.ndarray:
    """:func:`collect_expert_states` on the batched engine: ``WIDTH`` envs in lockstep whose
    done envs take the next episode seeds in increasing env index, as the gym loop's."""
    policy = load_policy(checkpoint)
    stream = SeedListStream(env_name, episode_seeds(seed + 1, 10 * count), chunk=WIDTH)
    engine = BatchedEngine(stream, WIDTH, policy.device)
    engine.reset()
    states: list[torch.Tensor] = []
    try:
        while sum(len(s) for s in states) < count:
            obs = engine.observe_full() if full_obs else engine.observe()
            states.append(obs)
            engine.step(policy.act_tensor(obs))  # done envs take the next seeds
    finally:
        stream.close()
    return torch.cat(states)[:count].cpu().numpy()


def cached_expert_states(
    checkpoint: Path, env_name: str, count: int, full_obs: bool = False, backend: str = "gym"
) -> torch.Tensor:
    """Expert states stored beside the expert's checkpoint, collected on first use (on
    ``backend``: the same states either way)."""
    path = Path(checkpoint).with_name(f"expert_states-{env_name}-{count}.pt")
    if path.exists():
        return torch.load(path)
    states = collect_expert_states(checkpoint, env_name, count, full_obs=full_obs, backend=backend)
    states = torch.from_numpy(states)
    atomic_torch_save(states, path)
    return states
