"""Geometry of MultiRoom layouts, shared by the envs and the oracle."""

from __future__ import annotations

from minigrid.envs.multiroom import MultiRoom


def interior_cells(room: MultiRoom) -> list[tuple[int, int]]:
    """The (x, y) cells inside ``room``'s walls, in row-major order."""
    (left, top), (width, height) = map(int, room.top), map(int, room.size)
    xs, ys = range(left + 1, left + width - 1), range(top + 1, top + height - 1)
    return [(x, y) for y in ys for x in xs]


def exit_door_front(room: MultiRoom) -> tuple[int, int]:
    """The interior cell of ``room`` in front of its exit door."""
    (left, top), (width, _) = map(int, room.top), map(int, room.size)
    x, y = map(int, room.exitDoorPos)
    if x == left:
        return x + 1, y
    if x == left + width - 1:
        return x - 1, y
    if y == top:
        return x, y + 1
    return x, y - 1
