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
from typing import Any

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from infodist.devices import check_device
from infodist.envs import NUM_ACTIONS
from infodist.envs.batched.engine import BatchedEngine
from infodist.envs.batched.layouts import LayoutStream, PartitionedStream
from infodist.envs.vector_env import FULL_GRID_KEY
from infodist.errors import ConfigError

#: Key of the running off-path visit count (``offpath_visits=True``; the gym wrapper's info key).
OFFPATH_VISITS_KEY = "offpath_visits"


def _whole(value: Any, low: int) -> bool:
    """``value`` is an integer (Python's or numpy's, not a bool) of at least ``low``."""
    return not isinstance(value, bool) and isinstance(value, int | np.integer) and value >= low


def check_arguments(num_envs: Any, seed: Any, device: Any, layout_workers: Any) -> None:
    """A one-line ``ConfigError`` naming the bad value and what is allowed (not an index
    error from deep inside the engine, or torch's assertion about a missing CUDA build)."""
    if not _whole(num_envs, 1):
        raise ConfigError(f"num_envs={num_envs!r}: the number of envs must be an integer >= 1")
    if not _whole(seed, 0):
        raise ConfigError(f"seed={seed!r}: the seed must be an integer >= 0")
    if not _whole(layout_workers, 0):
        raise ConfigError(
            f"layout_workers={layout_workers!r}: the number of layout processes must be an "
            "integer >= 0 (0: generate in this process)"
        )
    check_device(str(device))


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
        check_arguments(num_envs, seed, device, layout_workers)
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
        # the episode statistics and the current observations in the engine's own arrays
        # (numpy on the CPU: a step's bookkeeping is ~30 tiny operations); what leaves the
        # env is converted (sharing memory) at the end of each call
        self.ops = ops = self.engine.ops
        self._return = ops.zeros((n,), "float32")
        self._length = ops.zeros((n,), "int64")
        self._visits = ops.zeros((n,), "int64")
        self._visit_cell = ops.full((n,), -1, "int64")
        self._cell_draws = torch.Generator(device=d)
        self._cell_draws.manual_seed(int(seed))
        self._fresh = ops.zeros((n,), "bool")  # reset by the last step
        self._current: dict[str, Any] = {}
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

    def _observations(self, envs: Any | None, full: Any | None = None) -> dict[str, Any]:
        """The observation entries of ``envs`` (all when None) in the engine's current state
        (``full``: their full grid if already computed), in the engine's arrays."""
        engine = self.engine
        if self.full_obs or self.full_grid:
            full = engine.observe_full_raw(envs) if full is None else full
        out = {"observation": full if self.full_obs else engine.observe_raw(envs)}
        if self.full_grid:
            out[FULL_GRID_KEY] = full
        return out

    def _stats(self, success: Any) -> dict[str, Any]:
        copy = self.ops.copy
        stats = {
            "success": success[:, None],
            "episode_return": copy(self._return[:, None]),
            "episode_length": copy(self._length[:, None]),
        }
        if self.offpath_visits:
            stats[OFFPATH_VISITS_KEY] = copy(self._visits[:, None])
        return stats

    def _draw_visit_cells(self, envs: Any) -> None:
        """A new episode in ``envs`` (an index array of the engine's): one of its layout's
        off-path cells each, uniformly (-1 where the layout has none), and no visits yet."""
        if not self.offpath_visits:
            return
        ops = self.ops
        cells = self.engine.offpath[envs]
        count = (cells >= 0).sum(1)
        u = ops.from_torch(torch.rand(len(envs), generator=self._cell_draws, device=self.device))
        # float32 products and the clamp as torch computes them, on either backend
        pick = ops.minimum(ops.int64(u * ops.float32(count)), ops.maximum(count - 1, 0))
        chosen = cells[ops.arange(len(envs)), pick]
        self._visit_cell[envs] = ops.where(count > 0, chosen, -1)
        self._visits[envs] = 0

    def _handed_out(self, arrays: dict[str, Any]) -> dict[str, torch.Tensor]:
        """The engine arrays as torch tensors on the device (numpy's share their memory: the
        env never writes into an array once handed out)."""
        to_torch = self.ops.to_torch
        return {key: to_torch(value) for key, value in arrays.items()}

    def reset_tensors(self, mask: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        """Reset all envs, or those where ``mask`` holds (see the module's note on resets);
        returns the observation entries of every env, ``[N, ...]`` tensors on the device."""
        ops = self.ops
        if mask is None or not self._current:
            self.engine.reset()
            self._fresh[:] = False
            self._return[:] = 0
            self._length[:] = 0
            self._draw_visit_cells(ops.arange(self.num_envs))
            none = ops.zeros((self.num_envs,), "bool")
            self._current = {**self._observations(None), **self._stats(none)}
            return self._handed_out(self._current)
        mask = ops.from_torch(torch.as_tensor(mask, dtype=torch.bool)).reshape(self.num_envs)
        # in place through a local: ``self._fresh &= ...`` would re-set the attribute
        # through EnvBase.__setattr__
        fresh = self._fresh
        stale = ops.nonzero(mask & ~fresh)
        fresh &= ~mask
        if len(stale):
            self.engine.reset(stale)
            self._current = self._with_fresh_episodes(self._current, stale)
        return self._handed_out(self._current)

    def _with_fresh_episodes(self, current: dict[str, Any], envs: Any) -> dict[str, Any]:
        """``current`` with ``envs`` (just reset in the engine) at the start of an episode:
        their fresh observations, statistics zeroed (a copy; ``current`` is handed out)."""
        self._return[envs] = 0.0
        self._length[envs] = 0
        self._draw_visit_cells(envs)
        current = {key: self.ops.copy(value) for key, value in current.items()}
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
        ops, engine = self.ops, self.engine
        result = engine.step_raw(ops.index(actions), full=self.full_obs or self.full_grid)
        # in place through locals: ``self._x += ...`` would re-set the attribute through
        # EnvBase.__setattr__, a few per cent of a step at 16 envs
        returns, lengths, visits = self._return, self._length, self._visits
        returns += result.reward
        lengths += 1
        if self.offpath_visits:
            visits += result.agent_cell == self._visit_cell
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
        self._fresh[:] = done
        if bool(done.any()):
            current = self._with_fresh_episodes(current, ops.nonzero(done))
        self._current = current
        return self._handed_out(out)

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
