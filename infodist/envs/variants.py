"""The M2 transfer targets: MultiRoom layouts edited to need an object or skill never seen in M1.

Each follows a recipe that minigrid itself uses: lava tiles (LavaGapEnv), a locked door with its
key in the start room (DoorKey / BlockedUnlockPickup), a ball blocking the doorway
(BlockedUnlockPickup), and the key hidden in a box (BabyAI KeyInBox).
"""

from __future__ import annotations

from typing import Any

from minigrid.core.world_object import Ball, Box, Key, Lava, WorldObj

from infodist.envs.layout import exit_door_front, interior_cells
from infodist.envs.multiroom import MultiRoomTask
from infodist.envs.oracle import shortest_path_cells


class LavaMultiRoom(MultiRoomTask):
    """Up to ``lava_per_room`` lava tiles in each room; stepping onto lava ends the episode with
    reward 0. Tiles never go on the start cell, the goal or a cell beside a door (a lava-sealed
    doorway would only cost a redraw). With ``lava_off_path`` they also avoid one shortest path
    of the lava-free layout, so the optimum stays as short as without lava; otherwise layouts
    the lava makes unsolvable are redrawn by the base class."""

    def __init__(
        self, rooms: int = 2, lava_per_room: int = 2, lava_off_path: bool = False, **kwargs: Any
    ) -> None:
        self.lava_per_room = lava_per_room
        self.lava_off_path = lava_off_path
        super().__init__(rooms=rooms, **kwargs)

    def _decorate(self) -> bool:
        keep_clear = {tuple(self.agent_pos), tuple(self.goal_pos)}
        for room in self.rooms[1:]:
            x, y = room.entryDoorPos
            keep_clear.update({(x + 1, y), (x - 1, y), (x, y + 1), (x, y - 1)})
        if self.lava_off_path:
            keep_clear.update(shortest_path_cells(self))
        placed = 0
        for room in self.rooms:
            free = [
                c for c in interior_cells(room) if c not in keep_clear and self.grid.get(*c) is None
            ]
            count = min(self.lava_per_room, len(free))
            for index in self.np_random.choice(len(free), size=count, replace=False):
                self.put_obj(Lava(), *free[index])
            placed += count
        return placed > 0


class KeyMultiRoom(MultiRoomTask):
    """The door out of room 0 is locked; its key lies somewhere in room 0."""

    def _decorate(self) -> bool:
        door = self.door(1)
        door.is_locked = True
        self.place_obj(self._key_holder(Key(door.color)), self.rooms[0].top, self.rooms[0].size)
        return True

    def _key_holder(self, key: Key) -> WorldObj:
        """What is placed in room 0 to give the agent the key: here the key itself."""
        return key


class BallMultiRoom(MultiRoomTask):
    """A ball stands in room 0 in front of the exit door: pick it up (and drop it, or carry it)
    before the door can be toggled. The ball goes first and the agent is re-placed if it stood
    there; the other order can start the agent on the ball, which minigrid's reset rejects."""

    def _decorate(self) -> bool:
        cell = exit_door_front(self.rooms[0])
        self.put_obj(Ball(self._rand_color()), *cell)
        if tuple(self.agent_pos) == cell:
            self.place_agent(self.rooms[0].top, self.rooms[0].size)
        return True


class BoxMultiRoom(KeyMultiRoom):
    """As :class:`KeyMultiRoom`, but the key is inside a box (toggle the box to reveal the key,
    pick it up, toggle the door)."""

    def _key_holder(self, key: Key) -> WorldObj:
        return Box(self._rand_color(), contains=key)
