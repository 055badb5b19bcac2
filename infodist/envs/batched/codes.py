"""minigrid's integer encoding (object type, colour, state) and the tables the engine indexes.

Every grid cell is the 3 bytes ``WorldObj.encode()`` gives (``(1, 0, 0)`` for an empty cell);
a carried object, or a box's contents, is the same 3 bytes with type 0 for "nothing".
"""

from __future__ import annotations

from minigrid.core.actions import Actions
from minigrid.core.constants import COLOR_TO_IDX, DIR_TO_VEC, OBJECT_TO_IDX, STATE_TO_IDX

NONE = OBJECT_TO_IDX["unseen"]  # 0: no carried object / empty box (never a grid cell)
EMPTY = OBJECT_TO_IDX["empty"]
WALL = OBJECT_TO_IDX["wall"]
FLOOR = OBJECT_TO_IDX["floor"]
DOOR = OBJECT_TO_IDX["door"]
KEY = OBJECT_TO_IDX["key"]
BALL = OBJECT_TO_IDX["ball"]
BOX = OBJECT_TO_IDX["box"]
GOAL = OBJECT_TO_IDX["goal"]
LAVA = OBJECT_TO_IDX["lava"]
AGENT = OBJECT_TO_IDX["agent"]
NUM_TYPES = max(OBJECT_TO_IDX.values()) + 1

OPEN, CLOSED, LOCKED = STATE_TO_IDX["open"], STATE_TO_IDX["closed"], STATE_TO_IDX["locked"]
RED, GREY = COLOR_TO_IDX["red"], COLOR_TO_IDX["grey"]

#: What minigrid's ``Grid.slice`` puts outside the grid (a grey wall).
WALL_CODE = (WALL, GREY, 0)
EMPTY_CODE = (EMPTY, 0, 0)

LEFT, RIGHT, FORWARD = int(Actions.left), int(Actions.right), int(Actions.forward)
PICKUP, DROP, TOGGLE, DONE = (
    int(Actions.pickup),
    int(Actions.drop),
    int(Actions.toggle),
    int(Actions.done),
)

#: ``WorldObj.can_overlap`` by type (a door: only when open, handled apart).
OVERLAP_TYPES = (EMPTY, FLOOR, GOAL, LAVA)
#: ``WorldObj.can_pickup`` by type.
PICKUP_TYPES = (KEY, BALL, BOX)


def type_table(types: tuple[int, ...]) -> list[bool]:
    """A lookup table over object types, true for ``types``."""
    return [t in types for t in range(NUM_TYPES)]


def direction_steps(stride: int) -> list[int]:
    """Per agent direction, the flat-index step to the cell in front (``x * stride + y``)."""
    return [int(dx) * stride + int(dy) for dx, dy in DIR_TO_VEC]
