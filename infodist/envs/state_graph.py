"""Every state of one layout, its exact distance to the goal, and its observation.

The reward-quality analysis (``infodist.analysis.reward_quality``) needs, for a fresh layout,
all states the agent can reach within the horizon, the exact number of actions ``d(s)`` from each
to the goal, every transition between them, and the observation the agent (or a proximity net)
would see in each. The oracle's abstract state (agent cell and direction, door states, object
locations) and its transition rules (``infodist.envs.oracle``) give the first three exactly; the
observations are rendered by putting the simulator into each abstract state and asking it for
its observation, so they are exactly what training sees.
"""

from __future__ import annotations

import functools
from collections import deque
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from minigrid.core.world_object import WorldObj
from minigrid.wrappers import ImgObsWrapper

from infodist.envs import NUM_ACTIONS
from infodist.envs.batched.arrays import NumpyOps
from infodist.envs.batched.observe import ViewTables, egocentric, full_grid
from infodist.envs.fast_obs import FullGridObs, GridCodes
from infodist.envs.oracle import (
    _GOAL_REACHED,
    CARRIED,
    LAVA,
    LOCKED,
    OPEN,
    _build_problem,
    _Problem,
    _successors,
)

__all__ = ["StateGraph", "build_state_graph", "NUM_ACTIONS_MODELLED"]

#: The actions whose moves the graph stores (``next_state`` columns): the first six of the
#: ``NUM_ACTIONS`` MiniGrid actions, left .. toggle. The last, ``done``, never changes the
#: state, so it has no column (a per-action array over all actions appends "stay" for it).
NUM_ACTIONS_MODELLED = NUM_ACTIONS - 1
#: Distance of states from which the goal cannot be reached (lava deaths).
UNREACHABLE = np.iinfo(np.int32).max
#: Room labels of :attr:`StateGraph.room`.
FIRST_ROOM, DOORWAY, LATER_ROOMS = 0, 1, 2
ROOM_NAMES = ("first_room", "doorway", "later_rooms")

_NUMPY = NumpyOps()  # the views are computed on the host, as numpy arrays


@dataclass
class StateGraph:
    """The reachable states of one layout (index 0 is the start state).

    ``obs[i]`` is state i's observation as ``env`` shows it (7x7 view or full grid) and
    ``full_obs[i]`` the full 13x13 grid (``FullyObsWrapper``'s image); ``dist[i]`` its exact
    distance to the goal
    (``UNREACHABLE`` for a lava death); ``depth[i]`` the fewest actions from the start;
    ``terminal[i]`` marks goal and lava states (no successors); ``success[i]`` the goal ones.
    ``next_state[i, a]`` is the state action ``a`` leads to (``i`` itself for a no-op).
    ``room[i]`` is ``FIRST_ROOM``, ``DOORWAY`` or ``LATER_ROOMS`` by the agent's cell.
    ``route_doors[i]`` holds when the doors are as on the way from the start to the goal:
    every door behind the agent open, every door ahead as generated (closed or locked), the
    next one possibly open while the agent stands in front of it. The other states (a door
    closed again behind the agent, or opened and walked away from) lie on no shortest path.
    """

    obs: np.ndarray
    full_obs: np.ndarray
    dist: np.ndarray
    depth: np.ndarray
    terminal: np.ndarray
    success: np.ndarray
    next_state: np.ndarray
    room: np.ndarray
    route_doors: np.ndarray
    keys: list[Any]

    def __len__(self) -> int:
        return len(self.dist)

    def index(self) -> dict[Any, int]:
        return {key: i for i, key in enumerate(self.keys)}


def _movable_objects(env: gym.Env) -> list[WorldObj]:
    """The movable objects in the order ``_build_problem`` numbers them (contents follow)."""
    u = env.unwrapped
    objects: list[WorldObj] = []

    def add(obj: WorldObj) -> None:
        objects.append(obj)
        if obj.contains is not None:
            add(obj.contains)

    for obj in u.grid.grid:
        if obj is not None and obj.type in ("key", "ball", "box"):
            add(obj)
    if u.carrying is not None:
        add(u.carrying)
    return objects


class _Renderer:
    """Puts the simulator into an abstract state and returns its observation."""

    def __init__(self, env: gym.Env, problem: _Problem) -> None:
        self.env, self.problem = env, problem
        self.u = env.unwrapped
        self.objects = _movable_objects(env)
        self.doors = {cell: self.u.grid.grid[cell] for cell in problem.door_of}
        self.object_cells = {id(obj): None for obj in self.objects}
        self._scene: tuple[Any, Any] | None = None

    def set_scene(self, doors: tuple, locs: tuple) -> None:
        """Put the doors and movable objects as ``doors`` and ``locs`` say."""
        if self._scene == (doors, locs):
            return
        u, width = self.u, self.problem.width
        for door_cell, door in self.doors.items():
            state = doors[self.problem.door_of[door_cell]]
            door.is_open, door.is_locked = state == OPEN, state == LOCKED
        grid = u.grid.grid
        for i, obj in enumerate(grid):
            if obj is not None and obj.type in ("key", "ball", "box"):
                grid[i] = None
        u.carrying = None
        for obj, loc in zip(self.objects, locs, strict=True):
            if loc >= 0:
                grid[loc] = obj
                obj.cur_pos = (loc % width, loc // width)
            elif loc == CARRIED:
                u.carrying = obj
                obj.cur_pos = (-1, -1)
        if hasattr(u, "_codes"):
            u._codes = None  # the kept encoding no longer matches the grid
        self._scene = (doors, locs)

    def observe(
        self, cell: int, direction: int, doors: tuple, locs: tuple
    ) -> tuple[np.ndarray, np.ndarray]:
        """(the env's observation, the full grid) of one abstract state."""
        u, width = self.u, self.problem.width
        self.set_scene(doors, locs)
        u.agent_pos = (cell % width, cell // width)
        u.agent_dir = direction
        obs = np.array(self.env.observation(u.gen_obs()), dtype=np.uint8)
        return obs, np.array(u.full_image(), dtype=np.uint8)

    def observe_scene(
        self, cells: np.ndarray, directions: np.ndarray, doors: tuple, locs: tuple
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`observe` of every agent pose ``(cells[i], directions[i])`` in one scene at
        once: the scene's grid encoded once (``GridCodes``, what ``gen_obs`` keeps) and every
        view gathered by the batched engine's ``egocentric`` (byte-identical to minigrid's:
        tests/test_batched_env.py), where the env shows a project view (``make_env``'s
        ``ImgObsWrapper`` or ``FullGridObs`` over a ``fast_obs`` env); else pose by pose."""
        if self.view_kind is None:
            pairs = [
                self.observe(c, d, doors, locs) for c, d in zip(cells, directions, strict=True)
            ]
            return np.stack([o for o, _ in pairs]), np.stack([f for _, f in pairs])
        self.set_scene(doors, locs)
        u, width = self.u, self.problem.width
        codes = GridCodes(u.grid, u.agent_view_size)
        xs, ys = cells % width, cells // width
        # one grid per pose, as a broadcast view: full_grid copies it into dense memory
        scene = np.broadcast_to(codes.inner, (len(cells), *codes.inner.shape))
        full = full_grid(_NUMPY, scene, xs, ys, directions)
        if self.view_kind == "full":
            return full, full  # the caller copies each row out
        stride = codes.codes.shape[1]
        flat = np.concatenate([codes.codes.reshape(-1, 3), np.zeros((1, 3), np.uint8)])
        pad = u.agent_view_size - 1
        index = (xs + pad) * stride + ys + pad
        held = np.zeros(3, np.uint8) if u.carrying is None else np.array(u.carrying.encode())
        carrying = np.repeat(held[None].astype(np.uint8), len(cells), 0)
        tables = _view_tables(u.agent_view_size, stride)
        views = egocentric(_NUMPY, flat, index, directions, carrying, tables)
        return views, full

    @property
    def view_kind(self) -> str | None:
        """``view`` / ``full``: the env shows the project's egocentric view or full grid
        (computed from ``GridCodes``); None: anything else (rendered pose by pose)."""
        if not getattr(self.u, "fast_obs", False):
            return None
        if isinstance(self.env, FullGridObs):
            return "full"
        return "view" if _plain_image_env(self.env) else None


def _plain_image_env(env: gym.Env) -> bool:
    """``make_env``'s 7x7 env: ``ImgObsWrapper`` over gym's own bookkeeping wrappers only."""
    if not isinstance(env, ImgObsWrapper):
        return False
    inner = env.env
    while isinstance(inner, gym.Wrapper):
        if isinstance(inner, gym.ObservationWrapper):
            return False
        inner = inner.env
    return True


@functools.lru_cache(maxsize=8)
def _view_tables(view: int, stride: int) -> ViewTables:
    return ViewTables(view, stride, _NUMPY)


def _forward_cell(problem: _Problem, cell: int, direction: int) -> int:
    return cell + problem.deltas[direction]


def build_state_graph(env: gym.Env, max_states: int = 200_000) -> StateGraph:
    """Enumerate the states reachable from ``env``'s current state (``env`` is left in it).

    Transitions into the goal or into lava end in their own terminal states, rendered with the
    agent standing on that cell (as the simulator shows them). Raises ``ValueError`` if the
    layout has more than ``max_states`` states (object variants can).
    """
    problem = _build_problem(env)
    renderer = _Renderer(env, problem)
    start = problem.start
    keys: list[Any] = [start]
    index = {start: 0}
    edges: list[list[int]] = []
    depth = [0]
    terminal_flags: list[tuple[bool, bool]] = [(False, False)]
    queue = deque([0])
    while queue:
        i = queue.popleft()
        state = keys[i]
        row = [i] * NUM_ACTIONS_MODELLED
        if terminal_flags[i][0]:
            edges.append(row)
            continue
        cell, direction, doors, locs = state
        for action, nxt in _successors(problem, state):
            if nxt == _GOAL_REACHED:
                nxt = ("goal", _forward_cell(problem, cell, direction), direction, doors, locs)
                flags = (True, True)
            else:
                flags = (False, False)
            j = index.get(nxt)
            if j is None:
                j = len(keys)
                if j >= max_states:
                    raise ValueError(
                        f"layout has more than max_states={max_states} reachable states"
                    )
                index[nxt] = j
                keys.append(nxt)
                depth.append(depth[i] + 1)
                terminal_flags.append(flags)
                queue.append(j)
            row[action] = j
        edges.append(row)
    # The oracle treats lava as a wall; in the simulator stepping on it ends the episode.
    for i, state in enumerate(list(keys)):
        if terminal_flags[i][0]:
            continue
        cell, direction, doors, locs = state
        front = _forward_cell(problem, cell, direction)
        if problem.kinds[front] == LAVA and front not in locs:
            nxt = ("lava", front, direction, doors, locs)
            j = index.get(nxt)
            if j is None:
                j = len(keys)
                index[nxt] = j
                keys.append(nxt)
                depth.append(depth[i] + 1)
                terminal_flags.append((True, False))
                edges.append([j] * NUM_ACTIONS_MODELLED)
            edges[i][2] = j  # forward
    next_state = np.asarray(edges, dtype=np.int64)
    # ... rendering below moves the simulator around; it ends where it started.
    terminal = np.array([t for t, _ in terminal_flags])
    success = np.array([s for _, s in terminal_flags])
    dist = _distances(next_state, terminal, success)
    room, route = [], []
    geometry = _room_geometry(env, problem)
    room_of = geometry[0]
    obs, full = _render_by_scene(renderer, [_abstract(key) for key in keys])
    for key in keys:
        cell, direction, doors, locs = _abstract(key)
        if cell in problem.door_of:
            room.append(DOORWAY)
        elif room_of.get(cell) == 0:
            room.append(FIRST_ROOM)
        else:
            room.append(LATER_ROOMS)
        route.append(_on_route_doors(cell, doors, geometry, problem.start[2]))
    renderer.observe(*start)
    return StateGraph(
        obs=obs,
        full_obs=full,
        dist=dist,
        depth=np.asarray(depth, dtype=np.int64),
        terminal=terminal,
        success=success,
        next_state=next_state,
        room=np.asarray(room, dtype=np.int64),
        route_doors=np.asarray(route, dtype=bool),
        keys=keys,
    )


def _abstract(key: Any) -> tuple:
    """``(cell, direction, doors, locs)`` of a graph key (terminal keys carry a tag first)."""
    return key[1:] if isinstance(key[0], str) else key


def _render_by_scene(renderer: _Renderer, states: list[tuple]) -> tuple[np.ndarray, np.ndarray]:
    """Every state's (observation, full grid), rendered grouped by scene (door states and
    object locations): the simulator re-encodes its grid once per scene instead of once per
    change of scene in BFS order (7 of 8 parts of a key layout's graph time), and an
    observation depends on its state only, so the arrays are the same."""
    by_scene: dict[tuple, list[int]] = {}
    for i, (_, _, doors, locs) in enumerate(states):
        by_scene.setdefault((doors, locs), []).append(i)
    obs: list[np.ndarray | None] = [None] * len(states)
    full: list[np.ndarray | None] = [None] * len(states)
    for (doors, locs), members in by_scene.items():
        cells = np.array([states[i][0] for i in members], dtype=np.int64)
        directions = np.array([states[i][1] for i in members], dtype=np.int64)
        views, grids = renderer.observe_scene(cells, directions, doors, locs)
        for row, i in enumerate(members):
            obs[i], full[i] = views[row], grids[row]
    return np.stack(obs), np.stack(full)


def _room_geometry(env: gym.Env, problem: _Problem) -> tuple[dict[int, int], list[int], list[int]]:
    """(cell -> room index for interior cells and entry doors; door indices in room order,
    ``door_order[j]`` being the problem's index of room ``j + 1``'s entry door; and
    ``fronts[j]``, the cell of room ``j`` in front of that door)."""
    from infodist.envs.layout import exit_door_front, interior_cells

    room_of: dict[int, int] = {}
    door_order: list[int] = []
    fronts: list[int] = []
    rooms = env.unwrapped.rooms
    for r, room in enumerate(rooms):
        for x, y in interior_cells(room):
            room_of[y * problem.width + x] = r
        if r:
            x, y = map(int, room.entryDoorPos)
            cell = y * problem.width + x
            room_of[cell] = r
            door_order.append(problem.door_of[cell])
            fx, fy = exit_door_front(rooms[r - 1])
            fronts.append(fy * problem.width + fx)
    return room_of, door_order, fronts


def _on_route_doors(
    cell: int,
    doors: tuple,
    geometry: tuple[dict[int, int], list[int], list[int]],
    start: tuple,
) -> bool:
    """Doors behind the agent (entry doors of rooms 1..r) open, those ahead as at the start,
    except the next one, which may stand open while the agent is in front of it."""
    room_of, door_order, fronts = geometry
    r = room_of.get(cell, 0)
    for j, door in enumerate(door_order):
        if j + 1 <= r:
            ok = doors[door] == OPEN
        else:
            ok = doors[door] == start[door] or (
                j == r and cell == fronts[j] and doors[door] == OPEN
            )
        if not ok:
            return False
    return True


def _distances(next_state: np.ndarray, terminal: np.ndarray, success: np.ndarray) -> np.ndarray:
    """Exact steps to the goal by breadth-first search on the reversed graph."""
    n = len(terminal)
    parents: list[list[int]] = [[] for _ in range(n)]
    for i in range(n):
        if terminal[i]:
            continue
        for j in set(next_state[i].tolist()):
            if j != i:
                parents[j].append(i)
    dist = np.full(n, UNREACHABLE, dtype=np.int64)
    queue = deque(np.flatnonzero(success).tolist())
    dist[list(queue)] = 0
    while queue:
        j = queue.popleft()
        for i in parents[j]:
            if dist[i] == UNREACHABLE:
                dist[i] = dist[j] + 1
                queue.append(i)
    return dist
