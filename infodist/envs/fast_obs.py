"""MiniGrid observations computed with numpy, byte-identical to minigrid's own.

minigrid's ``gen_obs`` rebuilds the agent's view object by object every step (slice, rotate,
``process_vis``, encode) and ``FullyObsWrapper`` re-encodes the whole grid; together they are
most of a step (docs/envs.md, "Profile", measures it). Here the grid's encoding is kept as an
array, updated only in the one cell an action can change, the rotated view is one gather from
it, and ``process_vis``'s row-by-row visibility sweep is replayed from a lookup table indexed by
each row's (seen, transparent) bits.
"""

from __future__ import annotations

from functools import lru_cache
from itertools import chain
from typing import Any

import gymnasium as gym
import numpy as np
from minigrid.core.constants import COLOR_TO_IDX, DIR_TO_VEC, OBJECT_TO_IDX
from minigrid.core.grid import Grid

_WALL = (OBJECT_TO_IDX["wall"], COLOR_TO_IDX["grey"], 0)  # what minigrid's slice pads with
_EMPTY = (OBJECT_TO_IDX["empty"], 0, 0)
_AGENT = OBJECT_TO_IDX["agent"]
_RED = COLOR_TO_IDX["red"]
_DOOR = OBJECT_TO_IDX["door"]


@lru_cache(maxsize=4)
def visibility_tables(size: int) -> tuple[list[int], list[int], np.ndarray]:
    """Replays one row of ``Grid.process_vis`` for every input at once.

    Index ``seen << size | transparent`` (bit i = column i): ``visible[index]`` is the row's
    visibility after the left-to-right then right-to-left pass, ``above[index]`` the cells it
    marks seen in the row above. ``bits[b]`` unpacks a bit row to ``size`` booleans.
    """
    combos = np.arange(1 << (2 * size))
    columns = np.arange(size)
    seen = (combos[:, None] >> size >> columns & 1).astype(bool)
    transparent = (combos[:, None] >> columns & 1).astype(bool)
    above = np.zeros_like(seen)
    for i in range(size - 1):  # left to right, as in process_vis
        spread = seen[:, i] & transparent[:, i]
        seen[:, i + 1] |= spread
        above[:, i] |= spread
        above[:, i + 1] |= spread
    for i in range(size - 1, 0, -1):  # right to left
        spread = seen[:, i] & transparent[:, i]
        seen[:, i - 1] |= spread
        above[:, i] |= spread
        above[:, i - 1] |= spread
    weights = 1 << columns
    bits = (np.arange(1 << size)[:, None] >> columns & 1).astype(bool)
    return (seen @ weights).tolist(), (above @ weights).tolist(), bits


def encode_grid(grid: Grid) -> np.ndarray:
    """``grid.encode()`` (no visibility mask) in one pass over the cell list instead of a
    bounds-checked ``get`` per cell: the same array, about a third of the time. The codes
    stream into ``np.fromiter`` (a list of tuples through ``np.array`` costs half again)."""
    codes = chain.from_iterable(_EMPTY if obj is None else obj.encode() for obj in grid.grid)
    flat = np.fromiter(codes, dtype=np.uint8, count=3 * len(grid.grid))
    flat = flat.reshape(grid.height, grid.width, 3)
    return np.ascontiguousarray(flat.transpose(1, 0, 2))  # minigrid's [x, y] order


class GridCodes:
    """``grid.encode()`` as an array padded with walls, so any view is an in-bounds gather."""

    def __init__(self, grid: Grid, view_size: int) -> None:
        self.view_size = view_size
        pad = view_size - 1
        width, height = grid.width, grid.height
        self.codes = np.empty((width + 2 * pad, height + 2 * pad, 3), np.uint8)
        self.codes[:] = _WALL
        self.inner = self.codes[pad : pad + width, pad : pad + height]
        self.inner[:] = encode_grid(grid)
        self._cells = self.codes.reshape(-1, 3)  # a view: flat index (x + pad) * stride + y + pad
        stride = self.codes.shape[1]
        self._origin = pad * stride + pad
        self._stride = stride
        self._offsets = view_offsets(view_size, stride)
        self._weights = 1 << np.arange(view_size)

    def refresh(self, grid: Grid, x: int, y: int) -> None:
        """Re-encode cell (x, y) after an action may have changed it."""
        if 0 <= x < grid.width and 0 <= y < grid.height:
            obj = grid.get(x, y)
            self.inner[x, y] = _EMPTY if obj is None else obj.encode()

    def egocentric(self, agent_x: int, agent_y: int, agent_dir: int, carrying: Any) -> np.ndarray:
        """minigrid's ``gen_obs()["image"]``: the rotated view, unseen cells zeroed, the carried
        object (or empty) in the agent's cell."""
        size = self.view_size
        view = self._cells[
            self._origin + agent_x * self._stride + agent_y + self._offsets[agent_dir]
        ]
        objects = view[:, :, 0]
        transparent = (objects != _WALL[0]) & ((objects != _DOOR) | (view[:, :, 2] == 0))
        rows = (self._weights @ transparent).tolist()  # bit i of rows[j]: cell (i, j) transparent
        visible, above, bits = visibility_tables(size)
        seen = 1 << (size // 2)  # the agent sits at the middle of the bottom row
        visible_rows = [0] * size
        for j in range(size - 1, -1, -1):
            index = seen << size | rows[j]
            visible_rows[j] = visible[index]
            seen = above[index]
        view[~bits[visible_rows].T] = 0
        view[size // 2, size - 1] = _EMPTY if carrying is None else carrying.encode()
        return view

    def full(self, agent_x: int, agent_y: int, agent_dir: int) -> np.ndarray:
        """``FullyObsWrapper``'s image: the grid with the agent cell ``[10, 0, dir]``."""
        image = self.inner.copy()
        image[agent_x, agent_y] = (_AGENT, _RED, agent_dir)
        return image


@lru_cache(maxsize=4)
def view_offsets(size: int, stride: int) -> tuple[np.ndarray, ...]:
    """Per agent direction, flat-index offsets from the agent's cell to view cell (i, j), as
    minigrid maps them (``get_full_render``): ``size - 1 - j`` ahead, ``i - size // 2`` right."""
    i, j = np.meshgrid(np.arange(size), np.arange(size), indexing="ij")
    ahead, right = size - 1 - j, i - size // 2
    offsets = []
    for fx, fy in DIR_TO_VEC:
        rx, ry = -fy, fx
        offsets.append((fx * ahead + rx * right) * stride + (fy * ahead + ry * right))
    return tuple(offsets)


class FullGridObs(gym.ObservationWrapper):
    """``FullyObsWrapper`` + ``ImgObsWrapper`` for envs that keep :class:`GridCodes`."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        u = env.unwrapped
        self.observation_space = gym.spaces.Box(0, 255, (u.width, u.height, 3), np.uint8)

    def observation(self, observation: dict) -> np.ndarray:
        return self.env.unwrapped.full_image()
