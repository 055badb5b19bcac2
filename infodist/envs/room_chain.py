"""MultiRoom's room chain, drawn as minigrid draws it, in a fraction of the time.

``MultiRoomEnv._gen_grid`` places a chain of rooms by rejection (random sizes, positions and
exit walls, up to 8 tries per room), draws their walls and doors, then places the agent and
the goal by rejection; ~38 ``Generator.integers`` calls and ~90 ``Grid.set`` calls per layout,
most of a layout's CPU (``python -m scripts.bench_layouts``). :func:`draw_room_chain` makes the
same draws in the same order from a :class:`~infodist.envs.rng_words.WordStream` and writes
the grid's cell list directly, so it leaves the env exactly as minigrid's ``_gen_grid`` does:
the same grid, rooms, agent, goal (positions as ``np.int64``, as minigrid's draws return
them) and generator state. ``tests/test_room_chain.py`` compares the two (600 seeds per
task, 10,000 behind ``slow``); ``MultiRoomTask(minigrid_generator=True)`` uses minigrid's own.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from minigrid.core.constants import COLOR_NAMES
from minigrid.core.grid import Grid
from minigrid.core.world_object import Door, Goal, Wall
from minigrid.envs.multiroom import MultiRoom

from infodist.envs.rng_words import WordStream

MIN_ROOM_SIZE = 4  # minigrid's MultiRoomEnv: rooms of 4..maxRoomSize cells a side, walls included
TRIES_PER_ROOM = 8  # exit walls tried before a room gives up on its successor
MISSION = "traverse the rooms to get to the goal"

#: A room while the chain is drawn: (left, top, width, height, entry door (x, y)).
Room = tuple[int, int, int, int, tuple[int, int]]


def _place_chain(
    draw: WordStream,
    rooms_left: int,
    rooms: list[Room],
    entry_wall: int,
    entry: tuple[int, int],
    max_size: int,
    width: int,
    height: int,
) -> bool:
    """One room entered through ``entry`` on wall ``entry_wall`` (0 east, 1 south, 2 west,
    3 north), then its successors; False where this room does not fit (nothing placed)."""
    size_x = MIN_ROOM_SIZE + draw.below(max_size + 1 - MIN_ROOM_SIZE)
    size_y = MIN_ROOM_SIZE + draw.below(max_size + 1 - MIN_ROOM_SIZE)
    ex, ey = entry
    if not rooms:
        left, top = ex, ey
    elif entry_wall == 0:
        left, top = ex - size_x + 1, ey - size_y + 2 + draw.below(size_y - 2)
    elif entry_wall == 1:
        left, top = ex - size_x + 2 + draw.below(size_x - 2), ey - size_y + 1
    elif entry_wall == 2:
        left, top = ex, ey - size_y + 2 + draw.below(size_y - 2)
    else:
        left, top = ex - size_x + 2 + draw.below(size_x - 2), ey
    if left < 0 or top < 0 or left + size_x > width or top + size_y >= height:
        return False
    for other_left, other_top, other_w, other_h, _ in rooms[:-1]:  # the previous room may touch
        apart = (
            left + size_x < other_left
            or other_left + other_w <= left
            or top + size_y < other_top
            or other_top + other_h <= top
        )
        if not apart:
            return False
    rooms.append((left, top, size_x, size_y, entry))
    if rooms_left == 1:
        return True
    walls = [w for w in range(4) if w != entry_wall]
    for _ in range(TRIES_PER_ROOM):
        exit_wall = walls[draw.below(3)]
        if exit_wall == 0:
            door = (left + size_x - 1, top + 1 + draw.below(size_y - 2))
        elif exit_wall == 1:
            door = (left + 1 + draw.below(size_x - 2), top + size_y - 1)
        elif exit_wall == 2:
            door = (left, top + 1 + draw.below(size_y - 2))
        else:
            door = (left + 1 + draw.below(size_x - 2), top)
        placed = _place_chain(
            draw, rooms_left - 1, rooms, (exit_wall + 2) % 4, door, max_size, width, height
        )
        if placed:
            break
    return True


def _free_cell(
    draw: WordStream, cells: list[Any], room: Room, width: int, height: int, taken: tuple
) -> tuple[int, int]:
    """A cell of ``room``'s rectangle drawn by rejection until it is empty and not ``taken``
    (``MiniGridEnv.place_obj``'s loop)."""
    left, top = max(room[0], 0), max(room[1], 0)
    span_x = min(left + room[2], width) - left
    span_y = min(top + room[3], height) - top
    while True:
        x = left + draw.below(span_x)
        y = top + draw.below(span_y)
        if cells[y * width + x] is None and (x, y) != taken:
            return x, y


def draw_room_chain(env: Any, width: int, height: int) -> None:
    """``MultiRoomEnv._gen_grid(env, width, height)``: the same draws, the same env state."""
    with WordStream(env.np_random) as draw:
        low, high = env.minNumRooms, env.maxNumRooms + 1
        count = low + draw.below(high - low)
        chain: list[Room] = []
        while len(chain) < count:
            attempt: list[Room] = []
            entry = (draw.below(width - 2), draw.below(width - 2))
            _place_chain(draw, count, attempt, 2, entry, env.maxRoomSize, width, height)
            if len(attempt) > len(chain):
                chain = attempt

        grid = Grid(width, height)
        cells = grid.grid
        wall = Wall()
        previous_color = None
        for index, (left, top, size_x, size_y, (dx, dy)) in enumerate(chain):
            bottom, right = (top + size_y - 1) * width, left + size_x - 1
            for x in range(left, left + size_x):
                cells[top * width + x] = wall
                cells[bottom + x] = wall
            for y in range(top, top + size_y):
                cells[y * width + left] = wall
                cells[y * width + right] = wall
            if index:
                colors = sorted(c for c in COLOR_NAMES if c != previous_color)
                previous_color = colors[draw.below(len(colors))]
                cells[dy * width + dx] = Door(previous_color)

        agent = _free_cell(draw, cells, chain[0], width, height, (-1, -1))
        agent_dir = draw.below(4)
        goal_cell = _free_cell(draw, cells, chain[-1], width, height, agent)
    goal = Goal()
    cells[goal_cell[1] * width + goal_cell[0]] = goal

    def point(xy: tuple[int, int]) -> tuple[np.int64, np.int64]:
        return np.int64(xy[0]), np.int64(xy[1])

    doors = [point(room[4]) for room in chain]
    env.rooms = [
        MultiRoom(
            point(room[:2]),
            point(room[2:4]),
            doors[i],
            doors[i + 1] if i + 1 < len(chain) else None,
        )
        for i, room in enumerate(chain)
    ]
    env.grid = grid
    env.agent_pos = point(agent)
    env.agent_dir = np.int64(agent_dir)
    goal.init_pos = goal.cur_pos = env.goal_pos = point(goal_cell)
    env.mission = MISSION
