"""Greedy evaluation on fresh layouts, the loop's and every command's.

Episode k always uses layout seed ``episode_seeds(S, N)[k]``, so the numbers do not
depend on how many envs step in lockstep.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence

import numpy as np
import torch
from gymnasium.vector import AutoresetMode, SyncVectorEnv

from infodist.envs import make_env
from infodist.envs.batched import BatchedEngine, LayoutStream
from infodist.envs.batched.layouts import Layouts, generate_seeds, layout_env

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


@functools.lru_cache(maxsize=32)
def evaluation_layouts(env_name: str, seed: int, episodes: int) -> Layouts:
    """The layouts ``evaluate_greedy`` resets its envs to (``episode_seeds``), drawn once per
    run: every periodic evaluation of a run plays the same layouts. Room for every run of a
    population of up to 32 (200 layouts are ~0.2 MB; a population evaluates its runs in turn,
    so a smaller cache than its size would redraw every run's layouts at every evaluation)."""
    return generate_seeds(layout_env(env_name), episode_seeds(seed, episodes))


def evaluate_greedy_batched(
    act: Callable[[torch.Tensor], torch.Tensor],
    env_name: str,
    episodes: int,
    seed: int,
    full_obs: bool = False,
    device: torch.device | str = "cpu",
) -> dict[str, float]:
    """``evaluate_greedy`` on the batched engine: every episode at once, one env each, on the
    same layouts, so a greedy policy scores what it scores on the gym envs (a test checks
    it); ``act`` maps a batch of observations to actions on ``device``."""
    return evaluate_greedy_batched_runs([act], env_name, episodes, [seed], full_obs, device)[0]


@torch.no_grad()
def evaluate_greedy_batched_runs(
    acts: Sequence[Callable[[torch.Tensor], torch.Tensor]],
    env_name: str,
    episodes: int,
    seeds: Sequence[int],
    full_obs: bool = False,
    device: torch.device | str = "cpu",
) -> list[dict[str, float]]:
    """:func:`evaluate_greedy_batched` of K policies, policy ``k`` on the layouts of
    ``seeds[k]``, in one engine: run k's episodes are envs ``[k E, (k + 1) E)``, so a
    population's evaluation steps the engine once per step, not once per run (on a GPU, K
    times fewer small kernels). Each env's transitions do not depend on the others and each
    policy sees its own ``[E, ...]`` rows, so run k scores exactly what it scores alone."""
    stream = LayoutStream(env_name, seeds[0])
    stream.preload(Layouts.concat([evaluation_layouts(env_name, s, episodes) for s in seeds]))
    total = len(acts) * episodes
    engine = BatchedEngine(stream, total, device)
    engine.reset()
    obs = engine.observe_full() if full_obs else engine.observe()
    active = torch.ones(total, dtype=torch.bool, device=engine.device)
    lengths = torch.zeros(total, dtype=torch.int64, device=engine.device)
    successes = torch.zeros(total, dtype=torch.bool, device=engine.device)
    while bool(active.any()):
        actions = [act(rows) for act, rows in zip(acts, obs.split(episodes), strict=True)]
        result = engine.step(
            actions[0] if len(actions) == 1 else torch.cat(actions), full=full_obs, reset_done=False
        )
        lengths += active.long()
        successes |= active & result.terminated & (result.reward > 0)
        active &= ~(result.terminated | result.truncated)
        obs = result.full if full_obs else result.observation
    stream.close()
    length, success = lengths.cpu().numpy(), successes.cpu().numpy()
    # The only reward is the goal's, 1 - 0.9 t / T: computed in float64 as minigrid does.
    returns = np.where(success, 1 - 0.9 * (length / engine.max_steps), 0.0)
    return [
        {
            "success_rate": float(success[rows].mean()),
            "mean_return": float(returns[rows].mean()),
            "mean_length": float(length[rows].mean()),
            "episodes": int(episodes),
        }
        for rows in (slice(k * episodes, (k + 1) * episodes) for k in range(len(acts)))
    ]
