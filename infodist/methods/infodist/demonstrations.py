"""Expert demonstrations for the proximity function: successful episodes of a teacher or the oracle.

InfODist distils a teacher (a plain-PPO agent that solves the task) into a fresh student
through a learned reward, so the expert data are the teacher's own successful episodes; the
exact BFS planner (``infodist.envs.oracle``) is an alternative expert. A dataset is a flat
TensorDict of states (terminal goal state included) with the episode each belongs to, its
time index ``t`` and the episode length ``T``, cached on disk so reruns and resumes reuse it.

On the batched engine (``backend="batched"``) every episode of a chunk of demonstration
layouts is played at once, the demonstrator acting on the ``[k, ...]`` batch of observations
(:func:`play_batched`): the same layouts, actions and states as the episode-by-episode gym
path for a deterministic demonstrator (the oracle, a greedy teacher), so both give the same
dataset (``tests/test_demonstrations_batched.py``). A sampling teacher draws its actions one
episode after another from its generator, which a batch cannot replay, so it stays on gym.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Protocol

import gymnasium as gym
import numpy as np
import torch
from filelock import FileLock
from tensordict import TensorDict
from torchrl.envs.utils import ExplorationType, set_exploration_type

from infodist.envs import make_env
from infodist.envs.batched import BatchedEngine, LayoutStream
from infodist.envs.batched.layouts import generate_seeds, layout_env
from infodist.envs.oracle import shortest_actions
from infodist.errors import InfodistError
from infodist.loop.checkpoint import atomic_torch_save, load_checkpoint
from infodist.loop.models import LOGITS_KEY, OBS_KEY
from infodist.loop.policy import model_from_checkpoint
from infodist.methods.infodist.targets import proximity_targets

#: Offset of the demonstration layout stream (training uses ``seed``, evaluation 7_919).
DEMO_STREAM = 4_243
DEMONSTRATORS = ("teacher", "oracle")
ACTION_MODES = ("greedy", "sample")
BACKENDS = ("gym", "batched")
#: Demonstration layouts played at once on the batched engine (bounds its memory).
BATCH_EPISODES = 512


class Demonstrator(Protocol):
    """Chooses the actions of one episode at a time."""

    def start(self, env: gym.Env) -> None:
        """Called right after each reset."""

    def act(self, obs: np.ndarray) -> int: ...


class BatchDemonstrator(Protocol):
    """Chooses the actions of many episodes at once (the batched engine's path)."""

    #: Whether a batch replays exactly what :meth:`Demonstrator.act` would choose.
    batchable: bool

    def prepare(self, env: gym.Env) -> object:
        """Per-episode data, from the gym env just reset to the episode's layout."""

    def act_batch(self, obs: torch.Tensor, t: int, episodes: list) -> torch.Tensor:
        """The ``[k]`` actions at step ``t`` of ``k`` episodes (``episodes``: their
        :meth:`prepare` data) given their ``[k, ...]`` observations."""


class TeacherDemonstrator:
    """A trained agent's argmax (``greedy``) or sampled (``sample``) actions."""

    def __init__(self, checkpoint: str | Path, mode: str = "greedy", seed: int = 0) -> None:
        if mode not in ACTION_MODES:
            raise InfodistError(f"demo action mode must be one of {ACTION_MODES}, got {mode!r}")
        self.policy = model_from_checkpoint(load_checkpoint(checkpoint)).get_policy_operator()
        self.mode = mode
        # A private generator: sampled demos never shift the training run's RNG streams.
        self.generator = torch.Generator().manual_seed(seed)

    def start(self, env: gym.Env) -> None:
        pass

    @property
    def batchable(self) -> bool:
        return self.mode == "greedy"

    def prepare(self, env: gym.Env) -> None:
        return None

    @torch.no_grad()
    def act_batch(self, obs: torch.Tensor, t: int, episodes: list) -> torch.Tensor:
        """The greedy actions of a batch (``sample`` draws per episode: gym path only)."""
        if not self.batchable:
            raise InfodistError("a sampling teacher's demonstrations are played on gym envs")
        device = next(self.policy.parameters()).device  # the checkpoint's (the CPU)
        td = TensorDict({OBS_KEY: obs.to(device)}, batch_size=[len(obs)], device=device)
        with set_exploration_type(ExplorationType.DETERMINISTIC):
            return self.policy(td).get(LOGITS_KEY).argmax(-1).to(obs.device)

    @torch.no_grad()
    def act(self, obs: np.ndarray) -> int:
        td = TensorDict({OBS_KEY: torch.as_tensor(obs[None], dtype=torch.uint8)}, batch_size=[1])
        with set_exploration_type(ExplorationType.DETERMINISTIC):
            logits = self.policy(td).get(LOGITS_KEY)[0]
        if self.mode == "greedy":
            return int(logits.argmax())
        return int(torch.multinomial(logits.softmax(-1), 1, generator=self.generator))


class OracleDemonstrator:
    """Replays the exact planner's shortest action sequence, computed at each reset."""

    def __init__(self) -> None:
        self.plan: deque[int] = deque()

    def start(self, env: gym.Env) -> None:
        self.plan = deque(shortest_actions(env))

    def act(self, obs: np.ndarray) -> int:
        return self.plan.popleft()

    batchable = True

    def prepare(self, env: gym.Env) -> list[int]:
        return shortest_actions(env)

    def act_batch(self, obs: torch.Tensor, t: int, episodes: list) -> torch.Tensor:
        """Step ``t`` of each episode's plan (0, a turn, once a plan is done: that episode
        has ended and its steps are not recorded)."""
        actions = [plan[t] if t < len(plan) else 0 for plan in episodes]
        return torch.tensor(actions, dtype=torch.int64, device=obs.device)


def demo_layout_seeds(seed: int, count: int) -> list[int]:
    """Layout seeds of the demonstration episodes, disjoint from training and evaluation."""
    stream = np.random.SeedSequence([seed, DEMO_STREAM])
    return [int(s) for s in stream.generate_state(count, dtype=np.uint32)]


def play_episode(
    env: gym.Env, layout_seed: int, demonstrator: Demonstrator, full_grid: bool = False
):
    """One episode; returns its observations (terminal one included) and whether it succeeded.

    ``full_grid`` records the full grid of each state while the demonstrator still acts on the
    env's own observation (a full-view proximity beside a 7x7 policy)."""

    def record(obs: np.ndarray) -> np.ndarray:
        return np.array(env.unwrapped.full_image()) if full_grid else obs

    obs, _ = env.reset(seed=layout_seed)
    demonstrator.start(env)
    states = [record(obs)]
    while True:
        obs, reward, terminated, truncated, _ = env.step(demonstrator.act(obs))
        states.append(record(obs))
        if terminated or truncated:
            return states, bool(terminated and reward > 0)


@torch.no_grad()
def play_batched(
    demonstrator: BatchDemonstrator,
    env_name: str,
    layout_seeds: list[int],
    full_obs: bool = False,
    full_grid: bool = False,
    device: torch.device | str = "cpu",
) -> list[tuple[np.ndarray, bool]]:
    """:func:`play_episode` of every layout seed at once on the batched engine: per episode
    its states (terminal one included) and whether it succeeded, in the seeds' order."""
    prepared: list = []
    layouts = generate_seeds(
        layout_env(env_name),
        layout_seeds,
        each=lambda env: prepared.append(demonstrator.prepare(env)),
    )
    stream = LayoutStream(env_name, 0)
    stream.preload(layouts)
    k = len(layout_seeds)
    engine = BatchedEngine(stream, k, device)
    engine.reset()
    full = full_obs or full_grid
    obs = engine.observe_full() if full_obs else engine.observe()
    states = [engine.observe_full() if full_grid else obs]
    active = torch.ones(k, dtype=torch.bool, device=engine.device)
    lengths = torch.zeros(k, dtype=torch.int64, device=engine.device)
    success = torch.zeros(k, dtype=torch.bool, device=engine.device)
    t = 0
    while bool(active.any()):
        actions = demonstrator.act_batch(obs, t, prepared)
        result = engine.step(actions, full=full, reset_done=False)
        obs = result.full if full_obs else result.observation
        states.append(result.full if full_grid else obs)
        lengths += active.long()
        success |= active & result.terminated & (result.reward > 0)
        active &= ~(result.terminated | result.truncated)
        t += 1
    stream.close()
    stacked = torch.stack(states, 1).cpu().numpy()  # [k, steps + 1, ...]
    ends = lengths.cpu().tolist()
    return [(stacked[i, : ends[i] + 1], bool(ok)) for i, ok in enumerate(success.cpu().tolist())]


def episodes_to_tensordict(episodes: list[list[np.ndarray]]) -> TensorDict:
    """Flatten episodes into ``observation``, ``episode``, ``t`` and ``length`` entries."""
    obs = torch.as_tensor(np.stack([s for ep in episodes for s in ep]), dtype=torch.uint8)
    lengths = [len(ep) for ep in episodes]
    return TensorDict(
        {
            "observation": obs,
            "episode": torch.cat([torch.full((n,), i) for i, n in enumerate(lengths)]),
            "t": torch.cat([torch.arange(n) for n in lengths]),
            "length": torch.cat([torch.full((n,), n) for n in lengths]),
        },
        batch_size=[len(obs)],
    )


def collect_demonstrations(
    demonstrator: Demonstrator,
    env_name: str,
    count: int,
    seed: int,
    full_obs: bool = False,
    max_episodes: int | None = None,
    record_full_grid: bool = False,
    backend: str = "gym",
    device: torch.device | str = "cpu",
) -> TensorDict:
    """The first ``count`` successful episodes on the demonstration layouts of ``seed``
    (states as the env shows them, or with ``record_full_grid`` as full grids); ``backend``
    ``batched`` plays them on the batched engine on ``device`` (module docstring)."""
    if backend not in BACKENDS:
        raise InfodistError(f"demonstration backend must be one of {BACKENDS}, got {backend!r}")
    max_episodes = max_episodes or 10 * count
    seeds = demo_layout_seeds(seed, max_episodes)
    if backend == "batched" and getattr(demonstrator, "batchable", False):
        episodes = _successes_batched(
            demonstrator, env_name, seeds, count, full_obs, record_full_grid, device
        )
    else:
        episodes = _successes_gym(demonstrator, env_name, seeds, count, full_obs, record_full_grid)
    if len(episodes) == count:
        return episodes_to_tensordict(episodes)
    raise InfodistError(
        f"the demonstrator solved only {len(episodes)} of {max_episodes} {env_name} episodes, "
        f"fewer than the {count} demonstrations asked for; train a stronger teacher "
        "(method.teacher_frames), lower method.demo_count, or use method.demonstrator=oracle"
    )


def _successes_gym(
    demonstrator: Demonstrator,
    env_name: str,
    seeds: list[int],
    count: int,
    full_obs: bool,
    record_full_grid: bool,
) -> list[list[np.ndarray]]:
    """The first ``count`` successful episodes on ``seeds``, one gym episode at a time."""
    env = make_env(env_name, full_obs=full_obs)
    kept: list[list[np.ndarray]] = []
    try:
        for layout_seed in seeds:
            states, success = play_episode(env, layout_seed, demonstrator, record_full_grid)
            if success:
                kept.append(states)
                if len(kept) == count:
                    break
    finally:
        env.close()
    return kept


def _successes_batched(
    demonstrator: BatchDemonstrator,
    env_name: str,
    seeds: list[int],
    count: int,
    full_obs: bool,
    record_full_grid: bool,
    device: torch.device | str,
) -> list[np.ndarray]:
    """:func:`_successes_gym` on the batched engine, chunks of seeds in their order (so the
    kept episodes do not depend on the chunk sizes): each chunk sized from the success rate
    so far to what is still missing, at most ``BATCH_EPISODES``."""
    kept: list[np.ndarray] = []
    start, played, solved = 0, 0, 0
    while start < len(seeds) and len(kept) < count:
        rate = max(solved / played if played else 1.0, 0.05)
        size = min(BATCH_EPISODES, max(16, math.ceil((count - len(kept)) / rate * 1.1)))
        chunk = seeds[start : start + size]
        start += len(chunk)
        episodes = play_batched(demonstrator, env_name, chunk, full_obs, record_full_grid, device)
        successes = [states for states, success in episodes if success]
        kept.extend(successes)
        played, solved = played + len(chunk), solved + len(successes)
    return kept[:count]


def demonstration_targets(demos: TensorDict, delta: float) -> torch.Tensor:
    """Each state's ``proximity_targets(T, delta)[t]``, from its stored ``t`` and ``length``."""
    lengths, steps = demos.get("length"), demos.get("t")
    targets = torch.empty(len(steps))
    for length in lengths.unique().tolist():
        rows = lengths == length
        targets[rows] = proximity_targets(int(length), delta)[steps[rows]]
    return targets


def load_or_collect(
    path: Path, collect: Callable[[], TensorDict], state_shape: tuple[int, ...] | None = None
) -> TensorDict:
    """The dataset at ``path``, collecting and saving it first (under a file lock) if absent.

    A stored file is checked before use: a torch file of demonstrations whose states have
    ``state_shape``; anything else stops with an error naming the file.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    with FileLock(str(path) + ".lock"):
        if not path.exists():
            atomic_torch_save(collect(), path)
    try:
        demos = torch.load(path, weights_only=False)
        shape = tuple(demos.get("observation").shape[1:])
    except Exception as exc:  # noqa: BLE001 - any unreadable file gets the same advice
        raise InfodistError(
            f"cached demonstrations {str(path)!r} are unreadable ({exc.__class__.__name__}); "
            "delete the file to collect them again"
        ) from None
    if state_shape is not None and shape != tuple(state_shape):
        raise InfodistError(
            f"cached demonstrations {str(path)!r} hold states of shape {shape}, not the "
            f"{tuple(state_shape)} this run's proximity sees; delete the file to collect "
            "them again"
        )
    return demos


def demonstrations_path(
    directory: Path,
    env_name: str,
    demonstrator: str,
    mode: str,
    count: int,
    seed: int,
    states: str = "view",
) -> Path:
    """``demos-<env>-<teacher-greedy|teacher-sample|oracle>-n<count>-seed<seed>[-<states>].pt``.

    ``states`` names what the stored observations are (``view``: the env's own, ``full``: the
    full grid recorded beside a 7x7 view), so datasets of different shapes never share a file.
    """
    source = f"teacher-{mode}" if demonstrator == "teacher" else demonstrator
    suffix = "" if states == "view" else f"-{states}"
    return Path(directory) / f"demos-{env_name}-{source}-n{count}-seed{seed}{suffix}.pt"
