"""A gymnasium vector env split into a few worker processes, each stepping a shard in a loop.

gymnasium's ``AsyncVectorEnv`` runs one process per env: 16 processes and 16 pipe round
trips per step on a 2-core machine. Here K workers (K = cores) each own a
``SyncVectorEnv`` shard and exchange observations, rewards and flags through shared
memory, so one step costs K small pipe messages. Autoreset stays disabled: the caller
resets done envs with ``options={"reset_mask": ...}`` as with ``SyncVectorEnv``.

Shards can also be stepped one at a time (``step_shard_async`` / ``step_shard_wait``), each
worker resetting its done envs right after the step (their reset observations come back
separately): that lets a caller compute the actions of one shard while the others step
(``infodist.loop.rollout.PipelinedRollout``).
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
from collections.abc import Callable, Sequence
from multiprocessing.connection import Connection
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, SyncVectorEnv


def _shared_array(ctx, shape: tuple[int, ...], dtype: np.dtype):
    raw = ctx.RawArray("b", int(np.prod(shape)) * np.dtype(dtype).itemsize)
    return raw, shape, np.dtype(dtype)


def _view(spec) -> np.ndarray:
    raw, shape, dtype = spec
    return np.frombuffer(raw, dtype=dtype).reshape(shape)


def _worker(
    conn: Connection,
    shards: dict[int, tuple[int, int, Sequence[Callable[[], gym.Env]]]],
    buffers: dict[str, Any],
    info_keys: tuple[str, ...],
) -> None:
    """Serve ``(command, shard, payload)`` messages for this worker's shards until ``close``.

    Each shard is a ``SyncVectorEnv`` over envs ``lo:hi``; every command is acknowledged by
    sending the shard index back, in the order the commands arrived.
    """
    vecs, views = {}, {}
    for shard, (lo, hi, fns) in shards.items():
        vecs[shard] = SyncVectorEnv(list(fns), copy=False, autoreset_mode=AutoresetMode.DISABLED)
        views[shard] = {key: _view(spec)[lo:hi] for key, spec in buffers.items()}
    try:
        while True:
            cmd, shard, payload = conn.recv()
            if cmd == "close":
                break
            vec, view = vecs[shard], views[shard]
            if cmd in ("step", "step_reset"):
                obs, reward, terminated, truncated, info = vec.step(view["action"])
                view["reward"][:] = reward
                view["terminated"][:] = terminated
                view["truncated"][:] = truncated
                for key in info_keys:
                    view[f"info/{key}"][:] = info[key]
                # copy=False: the step's observations live in the buffer reset() rewrites.
                view["observation"][:] = obs
                done = terminated | truncated
                if cmd == "step_reset" and done.any():
                    fresh, _ = vec.reset(options={"reset_mask": done})
                    view["reset_observation"][:] = fresh
            elif cmd == "reset":
                seeds, mask = payload
                options = None if mask is None else {"reset_mask": mask}
                obs, _ = vec.reset(seed=seeds, options=options)
                view["observation"][:] = obs
            else:  # pragma: no cover - a programming error, not a user one
                raise ValueError(f"unknown worker command {cmd!r}")
            conn.send(shard)
    finally:
        for vec in vecs.values():
            vec.close()
        conn.close()


class ShardedVectorEnv(gym.vector.VectorEnv):
    """``num_envs`` envs stepped by ``num_workers`` processes, with SyncVectorEnv semantics."""

    def __init__(
        self,
        env_fns: Sequence[Callable[[], gym.Env]],
        num_workers: int,
        context: str | None = None,
        info_keys: tuple[str, ...] = (),
        shards_per_worker: int = 1,
    ) -> None:
        self.num_envs = len(env_fns)
        probe = env_fns[0]()
        self.single_observation_space = probe.observation_space
        self.single_action_space = probe.action_space
        probe.close()
        self.observation_space = gym.vector.utils.batch_space(
            self.single_observation_space, self.num_envs
        )
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, self.num_envs)
        self.metadata = {"autoreset_mode": AutoresetMode.DISABLED}
        # fork: workers start in milliseconds and never touch torch, so it is safe here.
        if context is None:
            context = "fork" if "fork" in mp.get_all_start_methods() else "spawn"
        ctx = mp.get_context(context)
        n = self.num_envs
        obs_space = self.single_observation_space
        self._buffers = {
            "observation": _shared_array(ctx, (n, *obs_space.shape), obs_space.dtype),
            "reset_observation": _shared_array(ctx, (n, *obs_space.shape), obs_space.dtype),
            "action": _shared_array(ctx, (n,), np.int64),
            "reward": _shared_array(ctx, (n,), np.float64),
            "terminated": _shared_array(ctx, (n,), np.bool_),
            "truncated": _shared_array(ctx, (n,), np.bool_),
            **{f"info/{key}": _shared_array(ctx, (n,), np.int64) for key in info_keys},
        }
        self._info_keys = info_keys
        self._views = {key: _view(spec) for key, spec in self._buffers.items()}
        num_shards = num_workers * shards_per_worker
        if num_shards > n:
            raise ValueError(f"{num_shards} env shards need at least as many envs, got {n}")
        bounds = np.linspace(0, n, num_shards + 1).astype(int)
        self._shards = [(int(lo), int(hi)) for lo, hi in zip(bounds[:-1], bounds[1:], strict=True)]
        #: The worker connection that serves each shard.
        self._conns: list[Connection] = []
        self._procs = []
        for worker in range(num_workers):
            owned = range(worker * shards_per_worker, (worker + 1) * shards_per_worker)
            specs = {i: (*self._shards[i], env_fns[slice(*self._shards[i])]) for i in owned}
            parent, child = ctx.Pipe()
            proc = ctx.Process(
                target=_worker, args=(child, specs, self._buffers, info_keys), daemon=True
            )
            proc.start()
            child.close()
            self._conns.extend([parent] * shards_per_worker)
            self._procs.append(proc)
        self.closed = False

    def _send(self, cmd: str, shard: int, payload: Any = None) -> None:
        self._conns[shard].send((cmd, shard, payload))

    def _wait(self, shard: int) -> None:
        acked = self._conns[shard].recv()
        assert acked == shard, f"worker acknowledged shard {acked}, expected {shard}"

    def _broadcast(self, messages: list[tuple[str, Any] | None]) -> None:
        """One message per shard (None: skip it), then wait for all, in shard order."""
        active = [i for i, message in enumerate(messages) if message is not None]
        for shard in active:
            cmd, payload = messages[shard]
            self._send(cmd, shard, payload)
        for shard in active:
            self._wait(shard)

    def reset(self, *, seed=None, options=None):
        if seed is None or isinstance(seed, int):
            seed = [None if seed is None else seed + i for i in range(self.num_envs)]
        mask = None if not options else options.get("reset_mask")
        messages: list[tuple[str, Any] | None] = []
        for lo, hi in self._shards:
            shard_mask = None if mask is None else mask[lo:hi]
            if shard_mask is not None and not shard_mask.any():
                messages.append(None)
                continue
            messages.append(("reset", (list(seed[lo:hi]), shard_mask)))
        self._broadcast(messages)
        return self._views["observation"].copy(), {}

    def step(self, actions):
        self._views["action"][:] = np.asarray(actions)
        self._broadcast([("step", None)] * len(self._shards))
        v = self._views
        return (
            v["observation"].copy(),
            v["reward"].copy(),
            v["terminated"].copy(),
            v["truncated"].copy(),
            {key: v[f"info/{key}"].copy() for key in self._info_keys},
        )

    @property
    def shards(self) -> list[tuple[int, int]]:
        """The ``(lo, hi)`` env index range of each shard (``shards_per_worker`` per worker)."""
        return list(self._shards)

    def step_shard_async(self, shard: int, actions: np.ndarray) -> None:
        """Start stepping the envs of ``shard``; its done envs are reset right after."""
        lo, hi = self._shards[shard]
        self._views["action"][lo:hi] = actions
        self._send("step_reset", shard)

    def step_shard_wait(self, shard: int) -> tuple[np.ndarray, ...]:
        """``(obs, reward, terminated, truncated, info, reset_obs)`` of ``shard``'s envs;
        ``reset_obs`` rows are meaningful only where the env was done (it was reset)."""
        self._wait(shard)
        lo, hi = self._shards[shard]
        v = self._views
        return (
            v["observation"][lo:hi].copy(),
            v["reward"][lo:hi].copy(),
            v["terminated"][lo:hi].copy(),
            v["truncated"][lo:hi].copy(),
            {key: v[f"info/{key}"][lo:hi].copy() for key in self._info_keys},
            v["reset_observation"][lo:hi].copy(),
        )

    def close(self, **kwargs) -> None:
        if self.closed:
            return
        for conn in dict.fromkeys(self._conns):
            with contextlib.suppress(BrokenPipeError, OSError):
                conn.send(("close", None, None))
        for proc in self._procs:
            proc.join(timeout=5)
            if proc.is_alive():
                proc.terminate()
        self.closed = True
