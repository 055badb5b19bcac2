"""The batched engine as one TorchRL env, and the numpy array API of ``MiniGridVecEnv``.

Keys and shapes are ``MiniGridVecEnv``'s (``infodist.envs.vector_env``): ``observation``
(the 7x7x3 view, or with ``full_obs`` the 13x13x3 grid), ``success``, ``episode_return``,
``episode_length``, optionally ``full_grid`` and ``offpath_visits`` (the gym
``OffPathVisitCounter``'s running count: each episode draws one off-path cell of room 0 and
counts the agent's visits to it); in ``next`` also ``reward``, ``done``, ``terminated`` and
``truncated``, every flag and scalar ``[N, 1]``.

**Resets.** The engine resets an env inside the step that ends its episode (as EnvPool and
Brax-style envs do), so ``next`` holds the terminal observation and the fresh one is ready
at once: a following ``_reset`` whose ``_reset`` mask names that env (TorchRL's
``step_and_maybe_reset``, ``rollout``, or the fast loop's ``reset_arrays(done)``) returns it
without drawing another layout. A mask naming an env whose episode did not just end resets it
to the stream's next layout; a full reset (no mask) redraws every env. Layout order: see
:mod:`infodist.envs.batched.layouts`. Stepping a done env without a reset steps its new
episode.
"""

from __future__ import annotations

import time

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from infodist.envs import NUM_ACTIONS
from infodist.envs.batched.engine import BatchedEngine
from infodist.envs.batched.layouts import LayoutStream, PartitionedStream
from infodist.envs.vector_env import FULL_GRID_KEY

#: Key of the running off-path visit count (``offpath_visits=True``; the gym wrapper's info key).
OFFPATH_VISITS_KEY = "offpath_visits"


class BatchedMiniGridEnv(EnvBase):
    """``num_envs`` envs of task ``env_name`` with batch size ``[num_envs]`` on ``device``.

    ``layout_workers > 0`` generates layouts ahead of time in that many processes
    (:class:`~infodist.envs.batched.layouts.LayoutStream`); the layouts are the same.
    ``layouts`` passes the stream in (a population's ``PartitionedStream``: one per run).
    ``offpath_visits`` counts visits to one off-path cell per episode (module docstring); the
    cells are drawn from a generator seeded with ``seed``. ``compile_step`` runs the
    engine's transition as one ``torch.compile``'d graph, under both APIs (the same
    transitions, a first step that compiles). ``array_backend`` is the engine's
    (``infodist.envs.batched.arrays``: numpy on the CPU by default; the same transitions).
    TorchRL's own ``compile=`` kwarg compiles ``step_and_maybe_reset`` around it (the
    TensorDict path only).
    """

    _batch_locked = True

    def __init__(
        self,
        env_name: str,
        num_envs: int,
        seed: int = 0,
        device: torch.device | str = "cpu",
        full_obs: bool = False,
        full_grid: bool = False,
        layout_workers: int = 0,
        layouts: LayoutStream | PartitionedStream | None = None,
        offpath_visits: bool = False,
        compile_step: bool = False,
        array_backend: str = "auto",
    ) -> None:
        super().__init__(batch_size=torch.Size([num_envs]), device=torch.device(device))
        self.env_name = env_name
        self.num_envs = n = num_envs
        self.full_obs = full_obs
        self.full_grid = full_grid
        self.layout_workers = layout_workers
        self.offpath_visits = offpath_visits
        if layouts is None:
            layouts = LayoutStream(env_name, seed, workers=layout_workers, offpath=offpath_visits)
        elif offpath_visits and not layouts.offpath:
            raise ValueError("offpath_visits needs a layout stream made with offpath=True")
        self.engine = BatchedEngine(
            layouts, num_envs, self.device, compile=compile_step, array_backend=array_backend
        )
        d = self.device
        self._return = torch.zeros(n, dtype=torch.float32, device=d)
        self._length = torch.zeros(n, dtype=torch.int64, device=d)
        self._visits = torch.zeros(n, dtype=torch.int64, device=d)
        self._visit_cell = torch.full((n,), -1, dtype=torch.int64, device=d)
        self._cell_draws = torch.Generator(device=d)
        self._cell_draws.manual_seed(int(seed))
        self._fresh = torch.zeros(n, dtype=torch.bool, device=d)  # reset by the last step
        self._current: dict[str, torch.Tensor] = {}
        grid_shape = (self.engine.width, self.engine.height, 3)
        obs_shape = grid_shape if full_obs else (7, 7, 3)
        shape = (n,)
        self.observation_spec = Composite(
            observation=Bounded(0, 255, shape=shape + obs_shape, dtype=torch.uint8, device=d),
            success=Categorical(2, shape=shape + (1,), dtype=torch.bool, device=d),
            episode_return=Unbounded(shape=shape + (1,), dtype=torch.float32, device=d),
            episode_length=Unbounded(shape=shape + (1,), dtype=torch.int64, device=d),
            shape=shape,
            device=d,
        )
        if offpath_visits:
            self.observation_spec[OFFPATH_VISITS_KEY] = Unbounded(
                shape=shape + (1,), dtype=torch.int64, device=d
            )
        if full_grid:
            self.observation_spec[FULL_GRID_KEY] = Bounded(
                0, 255, shape=shape + grid_shape, dtype=torch.uint8, device=d
            )
        self.action_spec = Categorical(NUM_ACTIONS, shape=shape, dtype=torch.int64, device=d)
        self.reward_spec = Unbounded(shape=shape + (1,), dtype=torch.float32, device=d)
        flag = Categorical(2, shape=shape + (1,), dtype=torch.bool, device=d)
        self.full_done_spec = Composite(
            done=flag.clone(),
            terminated=flag.clone(),
            truncated=flag.clone(),
            shape=shape,
            device=d,
        )

    # -- EnvBase API -------------------------------------------------------------------------
    def _set_seed(self, seed: int | None) -> None:
        """A new layout stream from ``seed``; the next reset starts it (layouts 0..N-1)."""
        seed = 0 if seed is None else seed
        self.engine.layouts.close()
        self.engine.layouts = LayoutStream(
            self.env_name, seed, workers=self.layout_workers, offpath=self.offpath_visits
        )
        self._cell_draws.manual_seed(int(seed))

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        mask = None
        if tensordict is not None and "_reset" in tensordict:
            mask = tensordict.get("_reset").reshape(self.num_envs)
        return TensorDict(self.reset_tensors(mask), batch_size=self.batch_size, device=self.device)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        out = self.step_tensors(tensordict.get("action"))
        return TensorDict(out, batch_size=self.batch_size, device=self.device)

    # -- tensor API ----------------------------------------------------------------------------
    @property
    def observation_keys(self) -> tuple[str, ...]:
        keys = ("observation", "success", "episode_return", "episode_length")
        keys = (*keys, OFFPATH_VISITS_KEY) if self.offpath_visits else keys
        return (*keys, FULL_GRID_KEY) if self.full_grid else keys

    def _observations(self, envs: torch.Tensor | None, full: torch.Tensor | None = None):
        """The observation entries of ``envs`` (all when None) in the engine's current state
        (``full``: their full grid if already computed)."""
        if self.full_obs or self.full_grid:
            full = self.engine.observe_full(envs) if full is None else full
        out = {"observation": full if self.full_obs else self.engine.observe(envs)}
        if self.full_grid:
            out[FULL_GRID_KEY] = full
        return out

    def _stats(self, success: torch.Tensor) -> dict[str, torch.Tensor]:
        stats = {
            "success": success[:, None],
            "episode_return": self._return[:, None].clone(),
            "episode_length": self._length[:, None].clone(),
        }
        if self.offpath_visits:
            stats[OFFPATH_VISITS_KEY] = self._visits[:, None].clone()
        return stats

    def _draw_visit_cells(self, envs: torch.Tensor) -> None:
        """A new episode in ``envs``: one of its layout's off-path cells each, uniformly (-1
        where the layout has none), and no visits yet."""
        if not self.offpath_visits:
            return
        cells = self.engine.offpath_cells(envs)
        count = (cells >= 0).sum(1)
        u = torch.rand(len(envs), generator=self._cell_draws, device=self.device)
        pick = (u * count).long().clamp(max=(count - 1).clamp(min=0))
        chosen = cells.gather(1, pick[:, None]).squeeze(1)
        self._visit_cell[envs] = torch.where(count > 0, chosen, -1)
        self._visits[envs] = 0

    def reset_tensors(self, mask: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        """Reset all envs, or those where ``mask`` holds (see the module's note on resets);
        returns the observation entries of every env, ``[N, ...]`` tensors on the device."""
        if mask is None or not self._current:
            self.engine.reset()
            self._fresh.zero_()
            self._return.zero_()
            self._length.zero_()
            self._draw_visit_cells(torch.arange(self.num_envs, device=self.device))
            none = torch.zeros(self.num_envs, dtype=torch.bool, device=self.device)
            self._current = {**self._observations(None), **self._stats(none)}
            return dict(self._current)
        mask = torch.as_tensor(mask, device=self.device).reshape(self.num_envs).bool()
        stale = (mask & ~self._fresh).nonzero().view(-1)
        self._fresh.logical_and_(~mask)
        if len(stale):
            self.engine.reset(stale)
            self._current = self._with_fresh_episodes(self._current, stale)
        return dict(self._current)

    def _with_fresh_episodes(
        self, current: dict[str, torch.Tensor], envs: torch.Tensor
    ) -> dict[str, torch.Tensor]:
        """``current`` with ``envs`` (just reset in the engine) at the start of an episode:
        their fresh observations, statistics zeroed (a copy; ``current`` is handed out)."""
        self._return[envs] = 0.0
        self._length[envs] = 0
        self._draw_visit_cells(envs)
        current = {key: value.clone() for key, value in current.items()}
        for key, value in self._observations(envs).items():
            current[key][envs] = value
        current["success"][envs] = False
        current["episode_return"][envs] = 0.0
        current["episode_length"][envs] = 0
        if self.offpath_visits:
            current[OFFPATH_VISITS_KEY][envs] = 0
        return current

    def step_tensors(self, actions: torch.Tensor) -> dict[str, torch.Tensor]:
        """Step every env; returns the ``next`` entries (observation, statistics, reward and
        ``[N, 1]`` flags). Envs that are done are reset at once (module note)."""
        engine = self.engine
        result = engine.step(actions, full=self.full_obs or self.full_grid)
        # in-place methods, not ``+=``: an augmented assignment re-sets the attribute through
        # EnvBase.__setattr__, a few per cent of a step at 16 envs
        self._return.add_(result.reward)
        self._length.add_(1)
        if self.offpath_visits:
            self._visits.add_(result.agent_cell == self._visit_cell)
        success = result.terminated & (result.reward > 0)
        view = result.full if self.full_obs else result.observation
        out = {"observation": view, **self._stats(success)}
        if self.full_grid:
            out[FULL_GRID_KEY] = result.full
        done = result.reset
        out["reward"] = result.reward[:, None]
        out["terminated"] = result.terminated[:, None]
        out["truncated"] = result.truncated[:, None]
        out["done"] = done[:, None]
        current = {key: out[key] for key in self.observation_keys}
        self._fresh.copy_(done)
        if bool(done.any()):
            current = self._with_fresh_episodes(current, done.nonzero().view(-1))
        self._current = current
        return out

    # -- numpy API (MiniGridVecEnv.reset_arrays / step_arrays) ---------------------------------
    def reset_arrays(self, mask: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """``MiniGridVecEnv.reset_arrays``: the same keys, shapes and dtypes, as numpy."""
        tensor_mask = None if mask is None else torch.from_numpy(np.asarray(mask, dtype=bool))
        return _numpy(self.reset_tensors(tensor_mask))

    def step_arrays(self, actions: np.ndarray) -> dict[str, np.ndarray]:
        """``MiniGridVecEnv.step_arrays``: the same keys, shapes and dtypes, as numpy."""
        return _numpy(self.step_tensors(torch.as_tensor(np.asarray(actions))))

    @property
    def shards(self) -> list[tuple[int, int]]:
        return [(0, self.num_envs)]

    def close(self, *, raise_if_closed: bool = True) -> None:
        self.engine.layouts.close()
        super().close(raise_if_closed=raise_if_closed)


def random_action_rate(env: BatchedMiniGridEnv, frames: int, seed: int = 0) -> float:
    """Env steps/s of ``env`` under uniform random actions, layout generation included (a
    run's engine generates its layouts in the step): the ceiling of a loop over it."""
    g = torch.Generator(device=env.device)
    g.manual_seed(seed)
    env.reset_tensors()
    steps, start = 0, time.perf_counter()
    while steps < frames:
        actions = torch.randint(0, NUM_ACTIONS, (env.num_envs,), generator=g, device=env.device)
        out = env.step_tensors(actions)
        env.reset_tensors(out["done"][:, 0])
        steps += env.num_envs
    if env.device.type == "cuda":
        torch.cuda.synchronize(env.device)
    return steps / (time.perf_counter() - start)


def _numpy(tensors: dict[str, torch.Tensor]) -> dict[str, np.ndarray]:
    return {key: value.cpu().numpy() for key, value in tensors.items()}


def make_batched_env(
    name: str, num_envs: int, seed: int = 0, device: torch.device | str = "cpu", **kwargs
) -> BatchedMiniGridEnv:
    """``num_envs`` envs of task ``name`` (config name or gym id) stepped at once on
    ``device``: a TorchRL env with batch size ``[num_envs]`` (:class:`BatchedMiniGridEnv`;
    ``kwargs``: ``full_obs``, ``full_grid``, ``layout_workers``, ``offpath_visits``,
    ``compile_step``, ``array_backend``)."""
    return BatchedMiniGridEnv(name, num_envs, seed=seed, device=device, **kwargs)
