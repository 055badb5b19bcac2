"""A gymnasium vector env split into a few worker processes, each stepping a shard in a loop.

gymnasium's ``AsyncVectorEnv`` runs one process per env: 16 processes and 16 pipe round
trips per step on a 2-core machine. Here K workers (K = cores) each own a
``SyncVectorEnv`` shard and exchange observations, rewards and flags through shared
memory, so one step costs K small pipe messages. Autoreset stays disabled: the caller
resets done envs with ``options={"reset_mask": ...}`` as with ``SyncVectorEnv``.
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
    env_fns: Sequence[Callable[[], gym.Env]],
    lo: int,
    hi: int,
    buffers: dict[str, Any],
    info_keys: tuple[str, ...],
) -> None:
    """Serve ``step``/``reset`` commands for envs ``lo:hi`` until ``close``."""
    vec = SyncVectorEnv(list(env_fns), copy=False, autoreset_mode=AutoresetMode.DISABLED)
    views = {key: _view(spec)[lo:hi] for key, spec in buffers.items()}
    try:
        while True:
            cmd, payload = conn.recv()
            if cmd == "step":
                obs, reward, terminated, truncated, info = vec.step(views["action"])
                views["reward"][:] = reward
                views["terminated"][:] = terminated
                views["truncated"][:] = truncated
                for key in info_keys:
                    views[f"info/{key}"][:] = info[key]
            elif cmd == "reset":
                seeds, mask = payload
                options = None if mask is None else {"reset_mask": mask}
                obs, _ = vec.reset(seed=seeds, options=options)
            elif cmd == "close":
                break
            else:  # pragma: no cover - a programming error, not a user one
                raise ValueError(f"unknown worker command {cmd!r}")
            views["observation"][:] = obs
            conn.send(True)
    finally:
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
            "action": _shared_array(ctx, (n,), np.int64),
            "reward": _shared_array(ctx, (n,), np.float64),
            "terminated": _shared_array(ctx, (n,), np.bool_),
            "truncated": _shared_array(ctx, (n,), np.bool_),
            **{f"info/{key}": _shared_array(ctx, (n,), np.int64) for key in info_keys},
        }
        self._info_keys = info_keys
        self._views = {key: _view(spec) for key, spec in self._buffers.items()}
        bounds = np.linspace(0, n, num_workers + 1).astype(int)
        self._shards = [(int(lo), int(hi)) for lo, hi in zip(bounds[:-1], bounds[1:], strict=True)]
        self._conns: list[Connection] = []
        self._procs = []
        for lo, hi in self._shards:
            parent, child = ctx.Pipe()
            proc = ctx.Process(
                target=_worker,
                args=(child, env_fns[lo:hi], lo, hi, self._buffers, info_keys),
                daemon=True,
            )
            proc.start()
            child.close()
            self._conns.append(parent)
            self._procs.append(proc)
        self.closed = False

    def _broadcast(self, messages: list[tuple[str, Any]]) -> None:
        for conn, message in zip(self._conns, messages, strict=True):
            conn.send(message)
        for conn in self._conns:
            conn.recv()

    def reset(self, *, seed=None, options=None):
        if seed is None or isinstance(seed, int):
            seed = [None if seed is None else seed + i for i in range(self.num_envs)]
        mask = None if not options else options.get("reset_mask")
        messages = []
        for lo, hi in self._shards:
            shard_mask = None if mask is None else mask[lo:hi]
            if shard_mask is not None and not shard_mask.any():
                messages.append(None)
                continue
            messages.append(("reset", (list(seed[lo:hi]), shard_mask)))
        active = [(c, m) for c, m in zip(self._conns, messages, strict=True) if m is not None]
        for conn, message in active:
            conn.send(message)
        for conn, _ in active:
            conn.recv()
        return self._views["observation"].copy(), {}

    def step(self, actions):
        self._views["action"][:] = np.asarray(actions)
        self._broadcast([("step", None)] * len(self._conns))
        v = self._views
        return (
            v["observation"].copy(),
            v["reward"].copy(),
            v["terminated"].copy(),
            v["truncated"].copy(),
            {key: v[f"info/{key}"].copy() for key in self._info_keys},
        )

    def close(self, **kwargs) -> None:
        if self.closed:
            return
        for conn in self._conns:
            with contextlib.suppress(BrokenPipeError, OSError):
                conn.send(("close", None))
        for proc in self._procs:
            proc.join(timeout=5)
            if proc.is_alive():
                proc.terminate()
        self.closed = True
