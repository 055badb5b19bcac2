"""Batched observations: minigrid's egocentric view (``gen_obs``) and the full grid.

The grids live padded with ``view - 1`` grey walls on every side (what ``Grid.slice`` returns
outside the grid), flattened to cells ``x * stride + y``, so every env's rotated view is one
gather at ``agent cell + offsets[dir]``. ``Grid.process_vis`` (``see_through_walls=False``, as
the project's envs use) is replayed row by row from the agent's row up: each row's visibility
after minigrid's left-to-right then right-to-left pass, and the cells it marks seen in the row
above, are looked up in tables indexed by the row's (seen, transparent) bits
(:func:`infodist.envs.fast_obs.visibility_tables`, tested byte-identical to minigrid): seven
vectorised lookups for all envs at once.
"""

from __future__ import annotations

import numpy as np

from infodist.envs.batched.arrays import Array, ArrayOps
from infodist.envs.batched.codes import AGENT, DOOR, EMPTY_CODE, NONE, OPEN, RED, WALL
from infodist.envs.fast_obs import view_offsets, visibility_tables


class ViewTables:
    """The constant tables of a ``view``-sized egocentric view on a padded grid of column
    stride ``stride``, as arrays of ``ops``."""

    def __init__(self, view: int, stride: int, ops: ArrayOps) -> None:
        self.view = view
        self.offsets = ops.constant(  # [4, view * view], view cell (i, j) at i * view + j
            [o.reshape(-1).tolist() for o in view_offsets(view, stride)], "int64"
        )
        visible, above, bits = visibility_tables(view)
        self.visible = ops.constant(visible, "int64")
        # pre-shifted: the next row's key is ``above_key[key] | row_bits``
        self.above_key = ops.constant(np.asarray(above, dtype=np.int64) << view, "int64")
        self.hidden = ops.constant(~np.asarray(bits), "bool")  # [2**view, view]: bit unset
        self.weights = ops.constant(1 << np.arange(view), "float32")
        self.start_key = 1 << (view // 2) << view  # the agent's cell, mid bottom row, is seen
        self.empty = ops.constant(EMPTY_CODE, "uint8")


def egocentric(
    ops: ArrayOps,
    cells: Array,
    agent_index: Array,
    agent_dir: Array,
    carrying: Array,
    tables: ViewTables,
) -> Array:
    """``gen_obs()["image"]`` of ``k`` envs: ``[k, view, view, 3]`` uint8.

    ``cells`` ``[M, 3]`` is every env's padded grid flattened into one array whose last row
    is ``(0, 0, 0)`` (what an unseen cell shows), ``agent_index`` ``[k]`` each env's agent cell
    in it, ``carrying`` ``[k, 3]`` the carried object's code (type 0: none).
    """
    n, size = agent_index.shape[0], tables.view
    index = agent_index[:, None] + tables.offsets[agent_dir]  # [k, size * size]
    view = ops.rows(cells, index.reshape(-1)).reshape(n, size, size, 3)  # [k, i, j, 3]
    objects = view[..., 0]
    transparent = (objects != WALL) & ((objects != DOOR) | (view[..., 2] == OPEN))
    # row j's bits: bit i = cell (i, j) transparent (exact in float32: at most 2**view - 1)
    row_bits = ops.int64(ops.float32(ops.swap12(transparent)) @ tables.weights)  # [k, j]
    keys = [row_bits[:, size - 1] | tables.start_key]
    for j in range(size - 2, -1, -1):  # process_vis: from the agent's row up
        keys.append(ops.take(tables.above_key, keys[-1]) | row_bits[:, j])
    visible_rows = ops.take(tables.visible, ops.stack(keys[::-1], 1))  # [k, j]
    hidden = ops.rows(tables.hidden, visible_rows.reshape(-1)).reshape(n, size, size)
    # gather again, unseen cells from the all-zero last row (cheaper than masking 3 channels)
    index = ops.where(ops.swap12(hidden).reshape(n, -1), cells.shape[0] - 1, index)
    image = ops.rows(cells, index.reshape(-1)).reshape(n, size, size, 3)
    image[:, size // 2, size - 1] = ops.where(carrying[:, :1] == NONE, tables.empty, carrying)
    return image


def full_grid(
    ops: ArrayOps, grid: Array, agent_x: Array, agent_y: Array, agent_dir: Array
) -> Array:
    """``FullyObsWrapper``'s image of every env: the unpadded grid ``[N, W, H, 3]`` (copied)
    with the agent's cell ``(10, red, dir)``."""
    image = ops.copy(grid)
    rows = ops.arange(grid.shape[0])
    image[rows, agent_x, agent_y, 0] = AGENT
    image[rows, agent_x, agent_y, 1] = RED
    image[rows, agent_x, agent_y, 2] = ops.uint8(agent_dir)
    return image
