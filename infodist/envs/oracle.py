"""Exact expert for the MultiRoom suite: shortest action sequences by search over simulator states.

The search runs over an abstraction of the real MiniGrid state that loses nothing that matters
for these tasks: agent cell and direction, door states, and the location of every movable
object (key, ball, box; a box's contents stay hidden until it is toggled). Transitions mirror
``MiniGridEnv.step`` rule for rule, so a plan found here replays exactly in the simulator.
A* with an admissible, consistent heuristic (the distance to the goal with all doors open and no
objects, lava avoided) returns the same optimum as breadth-first search, in a fraction of the time.
"""

from __future__ import annotations

import heapq
from collections import deque
from dataclasses import dataclass
from typing import Any

from minigrid.core.actions import Actions
from minigrid.core.world_object import WorldObj

from infodist.envs.layout import interior_cells

__all__ = [
    "NoPlanError",
    "first_room_cells",
    "off_path_cells",
    "plan_exists",
    "shortest_actions",
    "shortest_path_cells",
]

# Static cell kinds; movable objects live in the state, not in these.
FREE, FLOOR, WALL, LAVA, GOAL, DOOR = range(6)
_STATIC_KINDS = {"wall": WALL, "lava": LAVA, "goal": GOAL, "floor": FLOOR}
_MOVABLE = ("key", "ball", "box")
# Object locations other than a flat cell index.
CARRIED, HIDDEN = -1, -2
# Door states, as in minigrid's encoding.
OPEN, CLOSED, LOCKED = 0, 1, 2

LEFT, RIGHT, FORWARD = int(Actions.left), int(Actions.right), int(Actions.forward)
PICKUP, DROP, TOGGLE = int(Actions.pickup), int(Actions.drop), int(Actions.toggle)

# A search state: (agent cell, direction, door states, object locations).
State = tuple[int, int, tuple[int, ...], tuple[int, ...]]
_GOAL_REACHED = (-1, -1, (), ())
_UNREACHABLE = 1 << 30


class NoPlanError(RuntimeError):
    """Raised when the goal cannot be reached from the current state (within the step bound)."""


@dataclass
class _Problem:
    """The layout of one env, flattened to cell indices ``y * width + x``."""

    width: int
    kinds: list[int]
    door_of: dict[int, int]  # cell -> door index
    door_colors: list[str]
    obj_types: list[str]
    obj_colors: list[str]
    contents: list[int]  # object index -> index of the object inside it, or -1
    start: State
    goal: int
    deltas: tuple[int, int, int, int]  # flat-index steps of directions 0..3 (right, down, ...)


def _build_problem(env: Any) -> _Problem:
    u = env.unwrapped
    width, height = u.width, u.height
    kinds = [FREE] * (width * height)
    door_of: dict[int, int] = {}
    door_colors: list[str] = []
    door_states: list[int] = []
    obj_types: list[str] = []
    obj_colors: list[str] = []
    contents: list[int] = []
    locs: list[int] = []
    goal = -1

    def add_object(obj: WorldObj, loc: int) -> None:
        index = len(obj_types)
        obj_types.append(obj.type)
        obj_colors.append(obj.color)
        contents.append(-1)
        locs.append(loc)
        if obj.contains is not None:
            contents[index] = len(obj_types)
            add_object(obj.contains, HIDDEN)

    for cell, obj in enumerate(u.grid.grid):
        if obj is None:
            continue
        if obj.type == "door":
            kinds[cell] = DOOR
            door_of[cell] = len(door_colors)
            door_colors.append(obj.color)
            door_states.append(OPEN if obj.is_open else LOCKED if obj.is_locked else CLOSED)
        elif obj.type in _MOVABLE:
            add_object(obj, cell)
        elif obj.type in _STATIC_KINDS:
            kinds[cell] = _STATIC_KINDS[obj.type]
            if obj.type == "goal":
                goal = cell
        else:
            raise ValueError(f"oracle does not model MiniGrid object type {obj.type!r}")
    if u.carrying is not None:
        add_object(u.carrying, CARRIED)
    if goal < 0:
        raise NoPlanError("the grid has no goal")
    x, y = u.agent_pos
    start = (int(y) * width + int(x), int(u.agent_dir), tuple(door_states), tuple(locs))
    deltas = (1, width, -1, -width)
    return _Problem(
        width, kinds, door_of, door_colors, obj_types, obj_colors, contents, start, goal, deltas
    )


def _relaxed_distances(problem: _Problem) -> list[int]:
    """Steps to the goal from each (cell, dir), indexed ``cell * 4 + dir``, with every door open
    and no objects; lava is impassable. A lower bound on the true cost, hence the A* heuristic."""
    kinds, deltas, goal = problem.kinds, problem.deltas, problem.goal
    dist = [_UNREACHABLE] * (len(kinds) * 4)
    queue: deque[int] = deque()
    for d in range(4):
        cell = goal - deltas[d]
        if 0 <= cell < len(kinds) and kinds[cell] in (FREE, FLOOR, DOOR):
            dist[cell * 4 + d] = 1
            queue.append(cell * 4 + d)
    while queue:
        node = queue.popleft()
        cell, d = divmod(node, 4)
        nd = dist[node] + 1
        back = cell - deltas[d]
        preds = [cell * 4 + (d + 1) % 4, cell * 4 + (d + 3) % 4]
        if 0 <= back < len(kinds) and kinds[back] in (FREE, FLOOR, DOOR):
            preds.append(back * 4 + d)
        for pred in preds:
            if dist[pred] > nd:
                dist[pred] = nd
                queue.append(pred)
    return dist


def _relaxed_start_route(problem: _Problem) -> list[int] | None:
    """A shortest route of cells from the start to the goal, ignoring directions, with every
    door passable and no objects (lava impassable): breadth-first from the start's cell,
    stopping at the goal. ``None`` where the goal cannot be reached."""
    kinds, deltas, goal = problem.kinds, problem.deltas, problem.goal
    size = len(kinds)
    start = problem.start[0]
    parent = {start: start}
    queue: deque[int] = deque([start])
    while queue:
        cell = queue.popleft()
        for delta in deltas:
            nxt = cell + delta
            if nxt in parent or not 0 <= nxt < size:
                continue
            if nxt == goal:
                route = [goal, cell]
                while route[-1] != start:
                    route.append(parent[route[-1]])
                route.reverse()
                return route
            if kinds[nxt] in (FREE, FLOOR, DOOR):
                parent[nxt] = cell
                queue.append(nxt)
    return None


def _route_cost(problem: _Problem, route: list[int]) -> int:
    """The steps of walking ``route`` from the start's direction: one per cell entered, one per
    quarter turn (the cheaper way round), and one toggle per closed door on the way."""
    deltas, doors = problem.deltas, problem.start[2]
    cost, facing = 0, problem.start[1]
    for here, nxt in zip(route, route[1:], strict=False):
        heading = deltas.index(nxt - here)
        turn = (heading - facing) % 4
        cost += min(turn, 4 - turn) + 1
        facing = heading
        door = problem.door_of.get(nxt, -1)
        if door >= 0 and doors[door] == CLOSED:
            cost += 1
    return cost


def _successors(problem: _Problem, state: State) -> list[tuple[int, State]]:
    """The transitions of ``MiniGridEnv.step`` that change the state (no-ops are dropped)."""
    cell, d, doors, locs = state
    front = cell + problem.deltas[d]
    out: list[tuple[int, State]] = [
        (LEFT, (cell, (d + 3) % 4, doors, locs)),
        (RIGHT, (cell, (d + 1) % 4, doors, locs)),
    ]
    kind = problem.kinds[front]
    obj_in_front = locs.index(front) if front in locs else -1
    carried = locs.index(CARRIED) if CARRIED in locs else -1
    door = problem.door_of.get(front, -1)

    if obj_in_front < 0:
        if kind == GOAL:
            out.append((FORWARD, _GOAL_REACHED))
        elif kind in (FREE, FLOOR) or (kind == DOOR and doors[door] == OPEN):
            out.append((FORWARD, (front, d, doors, locs)))
    if obj_in_front >= 0 and carried < 0:
        out.append((PICKUP, (cell, d, doors, _moved(locs, obj_in_front, CARRIED))))
    if carried >= 0 and obj_in_front < 0 and kind == FREE:
        out.append((DROP, (cell, d, doors, _moved(locs, carried, front))))
    if door >= 0:
        state_now = doors[door]
        if state_now == LOCKED:
            has_key = (
                carried >= 0
                and problem.obj_types[carried] == "key"
                and problem.obj_colors[carried] == problem.door_colors[door]
            )
            new_door = OPEN if has_key else LOCKED
        else:
            new_door = CLOSED if state_now == OPEN else OPEN
        if new_door != state_now:
            new_doors = doors[:door] + (new_door,) + doors[door + 1 :]
            out.append((TOGGLE, (cell, d, new_doors, locs)))
    elif obj_in_front >= 0 and problem.obj_types[obj_in_front] == "box":
        new_locs = _moved(locs, obj_in_front, HIDDEN)
        inside = problem.contents[obj_in_front]
        if inside >= 0:
            new_locs = _moved(new_locs, inside, front)
        out.append((TOGGLE, (cell, d, doors, new_locs)))
    return out


def _moved(locs: tuple[int, ...], index: int, loc: int) -> tuple[int, ...]:
    return locs[:index] + (loc,) + locs[index + 1 :]


def _search(problem: _Problem, max_steps: int | None) -> list[tuple[int, State]]:
    """A* from the start; returns [(action, state after it), ...] ending on the goal."""
    dist = _relaxed_distances(problem)
    bound = _UNREACHABLE if max_steps is None else max_steps
    start = problem.start

    def heuristic(state: State) -> int:
        return 0 if state is _GOAL_REACHED else dist[state[0] * 4 + state[1]]

    # Ties on f go to the deeper node; the counter keeps the order deterministic.
    frontier: list[tuple[int, int, int, State]] = [(heuristic(start), 0, 0, start)]
    best = {start: 0}
    parent: dict[State, tuple[State, int]] = {}
    pushed = 0
    while frontier:
        _, neg_g, _, state = heapq.heappop(frontier)
        g = -neg_g
        if state == _GOAL_REACHED:
            return _unwind(parent, start)
        if g > best[state]:
            continue
        for action, nxt in _successors(problem, state):
            f = g + 1 + heuristic(nxt)
            if f > bound or best.get(nxt, _UNREACHABLE) <= g + 1:
                continue
            best[nxt] = g + 1
            parent[nxt] = (state, action)
            pushed += 1
            heapq.heappush(frontier, (f, -(g + 1), pushed, nxt))
    limit = "" if max_steps is None else f" within {max_steps} steps"
    raise NoPlanError(f"the goal cannot be reached{limit}")


def _unwind(parent: dict[State, tuple[State, int]], start: State) -> list[tuple[int, State]]:
    steps: list[tuple[int, State]] = []
    state = _GOAL_REACHED
    while state != start:
        prev, action = parent[state]
        steps.append((action, state))
        state = prev
    steps.reverse()
    return steps


def shortest_actions(env: Any, max_steps: int | None = None) -> list[int]:
    """A shortest action sequence from ``env``'s current state to the goal (env is not modified).

    ``env`` may be wrapped. With ``max_steps``, raises :class:`NoPlanError` unless a plan of at
    most that many steps exists (the search prunes beyond it, so this is also the cheap check).
    """
    return [action for action, _ in _search(_build_problem(env), max_steps)]


def plan_exists(env: Any, max_steps: int) -> bool:
    """Whether a plan of at most ``max_steps`` steps exists: exactly when
    ``shortest_actions(env, max_steps)`` returns one, and cheaper (a layout's solvability
    check is a third of its generation).

    Where the layout holds no movable object and no locked door (M1, n3, the lava tasks), two
    bounds from one breadth-first search over cells settle most layouts without the search
    over states. Every plan enters at least as many cells as a shortest route of cells to the
    goal (doors passable, lava avoided), so a route longer than ``max_steps`` means no plan;
    and walking that route (turning where it turns, opening each closed door on it) is a plan,
    so its cost within ``max_steps`` proves one. Otherwise the A* search decides.
    """
    try:
        problem = _build_problem(env)
    except NoPlanError:
        return False
    if not problem.obj_types and LOCKED not in problem.start[2]:
        route = _relaxed_start_route(problem)
        if route is None or len(route) - 1 > max_steps:
            return False
        if _route_cost(problem, route) <= max_steps:
            return True
    try:
        _search(problem, max_steps)
    except NoPlanError:
        return False
    return True


def shortest_path_cells(env: Any) -> list[tuple[int, int]]:
    """The (x, y) cells the agent occupies along :func:`shortest_actions`'s plan, start and goal
    included, without repeats of consecutive cells."""
    problem = _build_problem(env)
    flat = [problem.start[0]]
    for _, state in _search(problem, None):
        cell = problem.goal if state == _GOAL_REACHED else state[0]
        if cell != flat[-1]:
            flat.append(cell)
    return [(cell % problem.width, cell // problem.width) for cell in flat]


def first_room_cells(env: Any) -> list[tuple[int, int]]:
    """The interior (x, y) cells of room 0, the agent's start room, in row-major order."""
    return interior_cells(env.unwrapped.rooms[0])


def off_path_cells(env: Any) -> list[tuple[int, int]]:
    """Free cells of room 0 that the oracle's shortest path never enters: where an agent that
    wanders off-task goes (the paper's Figure 5a counts visits to one of them)."""
    on_path = set(shortest_path_cells(env))
    grid = env.unwrapped.grid
    return [c for c in first_room_cells(env) if c not in on_path and grid.get(*c) is None]
