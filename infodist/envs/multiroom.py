"""The MultiRoom task as ITER defined it (M1), and the base every variant (M2) builds on.

ITER's MiniGrid-MultiRoom-N2-v0 is ``MultiRoomEnv(2, 2, maxRoomSize=7)`` on a 13x13 grid with
20 steps per room; its N3 keeps the same 13x13 grid and room size, which we follow. Variants
edit the generated layout in :meth:`MultiRoomTask._decorate`; every layout is then checked with
the exact oracle and redrawn until it is solvable within the horizon. Redraws consume the env's
own generator, so ``reset(seed=s)`` stays deterministic.

Rooms are drawn by :func:`infodist.envs.room_chain.draw_room_chain`: minigrid's own draws, in
the same order, leaving the same state, in about half the time; ``minigrid_generator=True``
uses ``MultiRoomEnv._gen_grid`` itself (the reference ``tests/test_room_chain.py`` compares).

Observations come from :mod:`infodist.envs.fast_obs` (byte-identical to minigrid's and faster:
docs/envs.md measures by how much) unless ``fast_obs=False`` asks for minigrid's own ``gen_obs``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from minigrid.core.world_object import Door
from minigrid.envs.multiroom import MultiRoomEnv

from infodist.envs.fast_obs import GridCodes
from infodist.envs.oracle import plan_exists
from infodist.envs.room_chain import draw_room_chain

STEPS_PER_ROOM = 20
GRID_SIZE = 13
MAX_ROOM_SIZE = 7
MAX_LAYOUT_TRIES = 1000


class MultiRoomTask(MultiRoomEnv):
    """``rooms`` chained rooms on a 13x13 grid, horizon ``20 * rooms``, always solvable."""

    #: False for an env that only draws layouts (``infodist.envs.batched.layouts``): reset's
    #: observation is never read there, so ``gen_obs`` skips the encoding and the view
    #: (10-16% of a layout's CPU: ``python -m scripts.bench_layouts``) and returns no image.
    observe: bool = True

    def __init__(
        self,
        rooms: int = 2,
        fast_obs: bool = True,
        minigrid_generator: bool = False,
        **kwargs: Any,
    ) -> None:
        self.fast_obs = fast_obs
        self.minigrid_generator = minigrid_generator
        self._codes: GridCodes | None = None
        self._changed_cell: tuple[int, int] | None = None
        super().__init__(
            minNumRooms=rooms,
            maxNumRooms=rooms,
            maxRoomSize=MAX_ROOM_SIZE,
            width=GRID_SIZE,
            height=GRID_SIZE,
            max_steps=STEPS_PER_ROOM * rooms,
            **kwargs,
        )

    def _gen_grid(self, width: int, height: int) -> None:
        for _ in range(MAX_LAYOUT_TRIES):
            if self.minigrid_generator:
                super()._gen_grid(width, height)
            else:
                draw_room_chain(self, width, height)
            # reset() clears `carrying` only after generation; the oracle must not see last
            # episode's object in the agent's hands.
            self.carrying = None
            if self._decorate() and self._solvable():
                return
        raise RuntimeError(f"{type(self).__name__}: no solvable layout in {MAX_LAYOUT_TRIES} draws")

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, Any]]:
        self._codes = None  # a new layout: re-encode the whole grid on the first observation
        return super().reset(seed=seed, options=options)

    def step(self, action: int) -> tuple[dict[str, Any], float, bool, bool, dict[str, Any]]:
        # Pickup, drop and toggle act on the cell in front; no action changes any other cell.
        self._changed_cell = tuple(self.front_pos)
        return super().step(action)

    def gen_obs(self) -> dict[str, Any]:
        if not self.observe:
            return {"image": None, "direction": self.agent_dir, "mission": self.mission}
        if not self.fast_obs:
            return super().gen_obs()
        if self._codes is None:
            self._codes = GridCodes(self.grid, self.agent_view_size)
        elif self._changed_cell is not None:
            self._codes.refresh(self.grid, *self._changed_cell)
        self._changed_cell = None
        image = self._codes.egocentric(*self.agent_pos, self.agent_dir, self.carrying)
        return {"image": image, "direction": self.agent_dir, "mission": self.mission}

    def full_image(self) -> np.ndarray:
        """The full-grid observation (``FullyObsWrapper``'s image) from the kept encoding."""
        assert self._codes is not None, "full_image() needs fast_obs=True and a reset env"
        return self._codes.full(*self.agent_pos, self.agent_dir)

    def _decorate(self) -> bool:
        """Edit the freshly generated layout; return False to ask for a redraw."""
        return True

    def _solvable(self) -> bool:
        return plan_exists(self, self.max_steps)

    def door(self, room: int) -> Door:
        """The entry door of ``room`` (>= 1), i.e. the exit door of room ``room - 1``."""
        door = self.grid.get(*self.rooms[room].entryDoorPos)
        assert isinstance(door, Door)
        return door
