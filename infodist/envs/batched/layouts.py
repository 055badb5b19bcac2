"""Layouts for the engine: drawn by the project's own gym envs, encoded as arrays.

A layout is what a ``reset(seed=s)`` of the gym env draws (minigrid's generator, the project's
decorations and its solvability check): the grid's encoding, the contents of its boxes and the
agent's start. The engine never re-implements generation, so its layouts are the gym env's by
construction (``tests/test_batched_env.py`` checks it seed by seed).

**The seed stream.** A :class:`LayoutStream` with seed ``seed`` hands out layouts in a fixed
order: layout ``k`` is the gym env's ``reset(seed=layout_seed(seed, k))``. The engine consumes
them in order: the first full reset gives env ``i`` layout ``i``; every later reset (an
auto-reset inside ``step`` or an explicit one) gives the reset envs, in increasing env index,
the next layouts. So a run is deterministic given its seed and actions.

**Cost.** A layout takes 0.3-1 ms of CPU per task (minigrid's generator and the solvability
check, ``oracle.plan_exists``; ``python -m scripts.bench_layouts``, docs/benchmarks.md), far
more than a batched step per env; with ``workers > 0`` chunks of layouts are generated ahead
of time in worker processes, in stream order, so generation leaves the step path (and the
stepping core).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from concurrent.futures import Future, ProcessPoolExecutor
from dataclasses import dataclass
from multiprocessing import get_all_start_methods, get_context

import gymnasium as gym
import numpy as np

from infodist.envs.batched.codes import NONE
from infodist.envs.fast_obs import encode_grid
from infodist.envs.oracle import off_path_cells
from infodist.envs.registry import resolve


def layout_seed(seed: int, index: int) -> int:
    """The gym seed of layout ``index`` of the stream ``seed`` (well separated streams)."""
    sequence = np.random.SeedSequence(entropy=seed, spawn_key=(index,))
    return int(sequence.generate_state(1, dtype=np.uint32)[0])


@dataclass
class Layouts:
    """``k`` layouts: ``grid`` and ``contents`` ``[k, W, H, 3]`` uint8 indexed ``[x, y]`` as
    ``Grid.encode()`` (``contents`` holds the encoding of what a box holds, type 0 where
    nothing), ``agent`` ``[k, 3]`` int64 ``(x, y, dir)``; with ``offpath`` (a stream asked for
    it) ``[k, W * H]`` int64: each layout's off-path cells of room 0 (``oracle.off_path_cells``)
    as ``x * H + y``, in the oracle's order, padded with -1."""

    grid: np.ndarray
    contents: np.ndarray
    agent: np.ndarray
    offpath: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.agent)

    @staticmethod
    def concat(parts: list[Layouts]) -> Layouts:
        offpath = None
        if all(p.offpath is not None for p in parts):
            offpath = np.concatenate([p.offpath for p in parts])
        return Layouts(
            np.concatenate([p.grid for p in parts]),
            np.concatenate([p.contents for p in parts]),
            np.concatenate([p.agent for p in parts]),
            offpath,
        )

    def _rows(self, rows: slice) -> Layouts:
        offpath = None if self.offpath is None else self.offpath[rows]
        return Layouts(self.grid[rows], self.contents[rows], self.agent[rows], offpath)

    def split(self, count: int) -> tuple[Layouts, Layouts]:
        return self._rows(slice(None, count)), self._rows(slice(count, None))


def encode_layout(env: gym.Env) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The current state of a (reset, not yet stepped) gym env as ``(grid, contents, agent)``."""
    u = env.unwrapped
    # where reset's observation encoded the grid (the project envs' kept ``GridCodes``), copy
    # it rather than encode the grid a second time
    codes = getattr(u, "_codes", None)
    grid = codes.inner.copy() if codes is not None else encode_grid(u.grid)
    contents = np.zeros_like(grid)
    for cell, obj in enumerate(u.grid.grid):
        if obj is not None and obj.type == "box" and obj.contains is not None:
            contents[cell % u.width, cell // u.width] = obj.contains.encode()
    if u.carrying is not None:
        raise ValueError("a layout starts with empty hands")
    x, y = map(int, u.agent_pos)
    return grid, contents, np.array([x, y, int(u.agent_dir)], dtype=np.int64)


def layout_env(name: str) -> gym.Env:
    """The bare gym env layouts are drawn with: no observation wrapper, and reset computes no
    observation (``MultiRoomTask.observe``; the layout is encoded from the grid)."""
    env = gym.make(resolve(name).gym_id).unwrapped
    env.observe = False
    return env


def encode_off_path(env: gym.Env) -> np.ndarray:
    """``oracle.off_path_cells`` of a reset gym env as ``x * H + y``, padded to ``W * H`` with
    -1 (the off-path visit counter's candidates, drawn once per episode)."""
    u = env.unwrapped
    cells = np.full(u.width * u.height, -1, dtype=np.int64)
    found = [x * u.height + y for x, y in off_path_cells(env)]
    cells[: len(found)] = found
    return cells


def generate_seeds(
    env: gym.Env,
    seeds: list[int],
    offpath: bool = False,
    each: Callable[[gym.Env], object] | None = None,
) -> Layouts:
    """The layouts ``env.reset(seed=s)`` draws, one per seed (``offpath``: with their off-path
    cells, which cost the oracle's search per layout); ``each`` is called with the env just
    reset to every layout (per-layout data a caller needs from the gym env, e.g. a plan)."""
    grids, contents, agents, off = [], [], [], []
    for seed in seeds:
        env.reset(seed=seed)
        grid, content, agent = encode_layout(env)
        if each is not None:
            each(env)
        grids.append(grid)
        contents.append(content)
        agents.append(agent)
        if offpath:
            off.append(encode_off_path(env))
    return Layouts(
        np.stack(grids), np.stack(contents), np.stack(agents), np.stack(off) if offpath else None
    )


_WORKER_ENVS: dict[str, gym.Env] = {}
#: fork where there is one: a layout worker runs minigrid and numpy only (never torch), starts
#: in milliseconds, and needs no ``if __name__ == "__main__"`` guard in the user's script, as
#: the gym backend's env workers (``infodist.envs.sharded_vector_env``).
WORKER_START = "fork" if "fork" in get_all_start_methods() else "spawn"


def generate_chunk(name: str, seed: int, start: int, count: int, offpath: bool = False) -> Layouts:
    """Layouts ``start .. start + count - 1`` of the stream ``seed`` (a worker's job)."""
    if name not in _WORKER_ENVS:
        _WORKER_ENVS[name] = layout_env(name)
    return generate_chunk_with(_WORKER_ENVS[name], seed, start, count, offpath)


class LayoutStream:
    """The layouts of task ``name`` in the order of the seed stream ``seed``.

    ``workers=0`` generates on demand in this process, ``chunk`` layouts at a time;
    ``workers > 0`` keeps ``ahead`` chunks in flight in that many worker processes, so layouts
    are ready before a step asks for them. Either way :meth:`take` returns the same layouts.
    ``offpath`` adds each layout's off-path cells (:class:`Layouts`).
    """

    def __init__(
        self,
        name: str,
        seed: int = 0,
        workers: int = 0,
        chunk: int = 64,
        ahead: int = 4,
        offpath: bool = False,
    ) -> None:
        self.name = name
        self.seed = seed
        self.offpath = offpath
        self.chunk = chunk
        self.ahead = max(ahead, workers)
        env = layout_env(name)
        self.width, self.height, self.max_steps = env.width, env.height, env.max_steps
        self._env = env
        self._buffer: deque[Layouts] = deque()
        self._buffered = 0
        self._next_chunk = 0  # first layout index not yet requested
        self.taken = 0  # layouts handed out so far
        self._pool = (
            ProcessPoolExecutor(workers, mp_context=get_context(WORKER_START)) if workers else None
        )
        self._futures: deque[Future] = deque()
        self._fill()

    def _request(self) -> None:
        start, self._next_chunk = self._next_chunk, self._next_chunk + self.chunk
        if self._pool is None:
            layouts = generate_chunk_with(self._env, self.seed, start, self.chunk, self.offpath)
            self._push(layouts)
        else:
            self._futures.append(
                self._pool.submit(
                    generate_chunk, self.name, self.seed, start, self.chunk, self.offpath
                )
            )

    def _push(self, layouts: Layouts) -> None:
        self._buffer.append(layouts)
        self._buffered += len(layouts)

    def _fill(self) -> None:
        while self._pool is not None and len(self._futures) < self.ahead:
            self._request()

    def _ensure(self, count: int, refill: bool) -> None:
        """Generate (or wait for the pool's) layouts until ``count`` are buffered; ``refill``
        keeps the pool's queue full while waiting."""
        while self._buffered < count:
            if self._pool is None:
                self._request()
            else:
                self._push(self._futures.popleft().result())
                if refill:
                    self._fill()

    def prefetch(self, count: int) -> None:
        """Generate (and wait for) layouts until ``count`` are ready: ahead-of-time pools."""
        self._ensure(count, refill=True)

    def preload(self, layouts: Layouts) -> None:
        """Hand out ``layouts`` next: the stream's next ones generated elsewhere (a cache on
        disk, another process); only before any generation of this stream was requested."""
        if self._next_chunk != self.taken or self._futures:
            raise RuntimeError("preload() needs a stream with nothing generated yet")
        self._push(layouts)
        self._next_chunk += len(layouts)

    def take_for(self, envs: np.ndarray) -> Layouts:
        """The next layouts for ``envs`` (one each, in their order)."""
        return self.take(len(envs))

    def take(self, count: int) -> Layouts:
        """The next ``count`` layouts of the stream."""
        self._ensure(count, refill=False)
        self._fill()
        parts, need = [], count
        while need:
            head = self._buffer.popleft()
            if len(head) > need:
                head, rest = head.split(need)
                self._buffer.appendleft(rest)
            parts.append(head)
            need -= len(head)
        self._buffered -= count
        self.taken += count
        return parts[0] if len(parts) == 1 else Layouts.concat(parts)

    def close(self) -> None:
        if self._pool is not None:
            for future in self._futures:
                future.cancel()
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = None


class SeedListStream(LayoutStream):
    """The layouts of an explicit list of gym seeds, in its order, generated on demand in
    this process: an engine replaying a gym loop that resets its envs with given seeds
    (evaluation, demonstration and analysis layouts) instead of the training stream."""

    def __init__(self, name: str, seeds: list[int], chunk: int = 64) -> None:
        self.seeds = [int(s) for s in seeds]
        super().__init__(name, seed=0, workers=0, chunk=chunk)

    def _request(self) -> None:
        start = self._next_chunk
        if start >= len(self.seeds):
            raise IndexError(f"all {len(self.seeds)} seeds of this layout list are taken")
        self._next_chunk = start + self.chunk
        self._push(generate_seeds(self._env, self.seeds[start : self._next_chunk]))


def generate_chunk_with(
    env: gym.Env, seed: int, start: int, count: int, offpath: bool = False
) -> Layouts:
    """:func:`generate_chunk` with a given env (the in-process path)."""
    seeds = [layout_seed(seed, k) for k in range(start, start + count)]
    return generate_seeds(env, seeds, offpath)


class PartitionedStream:
    """Several runs' layout streams behind one engine: envs ``[k n, (k + 1) n)`` draw from
    stream ``k`` (seed ``seeds[k]``), in increasing env index, exactly as a run's own engine
    of ``n`` envs draws from its stream: so a run stepped inside a population gets the
    layouts it gets alone."""

    def __init__(
        self, name: str, seeds: list[int], envs_per_stream: int, offpath: bool = False
    ) -> None:
        self.offpath = offpath
        self.streams = [LayoutStream(name, seed, offpath=offpath) for seed in seeds]
        self.envs_per_stream = envs_per_stream
        first = self.streams[0]
        self.width, self.height, self.max_steps = first.width, first.height, first.max_steps

    def take_for(self, envs: np.ndarray) -> Layouts:
        """The next layouts of each env's own stream, for ``envs`` in increasing order."""
        runs = np.asarray(envs) // self.envs_per_stream
        parts = [self.streams[run].take(int((runs == run).sum())) for run in np.unique(runs)]
        return parts[0] if len(parts) == 1 else Layouts.concat(parts)

    def close(self) -> None:
        for stream in self.streams:
            stream.close()


__all__ = [
    "NONE",
    "LayoutStream",
    "Layouts",
    "PartitionedStream",
    "SeedListStream",
    "encode_layout",
    "generate_seeds",
    "layout_seed",
]
