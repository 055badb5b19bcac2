"""Greedy evaluation on fresh layouts, the loop's and every command's.

Episode k always uses layout seed ``episode_seeds(S, N)[k]``, so the numbers do not
depend on how many envs step in lockstep.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from gymnasium.vector import AutoresetMode, SyncVectorEnv

from infodist.envs import make_env

#: Offset between training and evaluation seed streams, so evaluation layouts are fresh.
EVAL_STREAM = 7_919


def episode_seeds(seed: int, episodes: int) -> list[int]:
    """Layout seeds of the evaluation episodes: a stream disjoint from the training one."""
    rng = np.random.SeedSequence([seed, EVAL_STREAM])
    return [int(s) for s in rng.generate_state(episodes, dtype=np.uint32)]


def evaluate_greedy(
    act: Callable[[np.ndarray], np.ndarray],
    env_name: str,
    episodes: int,
    seed: int,
    full_obs: bool = False,
    num_envs: int = 20,
) -> dict[str, float]:
    """Run ``episodes`` greedy episodes on layouts ``episode_seeds(seed, episodes)``."""
    seeds = episode_seeds(seed, episodes)
    width = min(num_envs, episodes)
    vec = SyncVectorEnv(
        [lambda: make_env(env_name, full_obs=full_obs)] * width,
        autoreset_mode=AutoresetMode.DISABLED,
    )
    returns = np.zeros(episodes)
    lengths = np.zeros(episodes, dtype=np.int64)
    successes = np.zeros(episodes, dtype=bool)
    slot_episode = np.arange(width)
    obs, _ = vec.reset(seed=seeds[:width])
    next_episode = width
    active = np.ones(width, dtype=bool)
    try:
        while active.any():
            obs, reward, terminated, truncated, _ = vec.step(act(obs))
            idx = slot_episode[active]
            returns[idx] += reward[active]
            lengths[idx] += 1
            successes[idx] |= terminated[active] & (reward[active] > 0)
            done = terminated | truncated
            if not done.any():
                continue
            # Autoreset is off, so every done slot is reset (idle slots on an unseeded layout
            # whose results are ignored) before the vector env may step again.
            reset_seeds: list[int | None] = [None] * width
            for slot in np.flatnonzero(done & active):
                if next_episode < episodes:
                    slot_episode[slot] = next_episode
                    reset_seeds[slot] = seeds[next_episode]
                    next_episode += 1
                else:
                    active[slot] = False
            new_obs, _ = vec.reset(seed=reset_seeds, options={"reset_mask": done})
            obs = np.where(done[:, None, None, None], new_obs, obs)
    finally:
        vec.close()
    return {
        "success_rate": float(successes.mean()),
        "mean_return": float(returns.mean()),
        "mean_length": float(lengths.mean()),
        "episodes": int(episodes),
    }
