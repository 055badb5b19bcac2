"""The exact oracle: its plans replay in the simulator and are optimal (speed: bench_oracle)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from minigrid.core.world_object import Wall

from infodist.envs import ENV_NAMES, make_env
from infodist.envs.layout import interior_cells
from infodist.envs.oracle import (
    NoPlanError,
    _build_problem,
    _relaxed_start_route,
    _route_cost,
    first_room_cells,
    plan_exists,
    shortest_actions,
    shortest_path_cells,
)

SEEDS = range(50)
FORWARD = 2


def replay(name: str, seed: int, actions: list[int]) -> tuple[float, bool, int]:
    """Play ``actions`` in a fresh env reset with ``seed``; (last reward, terminated, steps)."""
    env = make_env(name)
    env.reset(seed=seed)
    for step, action in enumerate(actions, 1):
        _, reward, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            return float(reward), terminated, step
    return 0.0, False, len(actions)


@pytest.mark.parametrize("name", ENV_NAMES)
def test_plan_reaches_goal_within_horizon(name: str) -> None:
    env = make_env(name)
    for seed in SEEDS:
        env.reset(seed=seed)
        plan = shortest_actions(env)
        horizon = env.unwrapped.max_steps
        reward, terminated, steps = replay(name, seed, plan)
        assert terminated and steps == len(plan) <= horizon
        assert reward == pytest.approx(1 - 0.9 * len(plan) / horizon)


@pytest.mark.parametrize("name", ENV_NAMES)
def test_plan_does_not_touch_the_env(name: str) -> None:
    env = make_env(name)
    env.reset(seed=1)
    u = env.unwrapped
    before = (u.grid.encode().tobytes(), tuple(u.agent_pos), u.agent_dir, u.carrying, u.step_count)
    shortest_actions(env)
    shortest_path_cells(env)
    assert before == (
        u.grid.encode().tobytes(),
        tuple(u.agent_pos),
        u.agent_dir,
        u.carrying,
        u.step_count,
    )


@pytest.mark.parametrize("name", ENV_NAMES)
def test_plan_from_mid_episode(name: str) -> None:
    """Random actions first (carrying, dropping, opened doors), then the plan still finishes."""
    rng = np.random.default_rng(0)
    env = make_env(name)
    for seed in range(20):
        env.reset(seed=seed)
        for _ in range(int(rng.integers(1, 15))):
            _, _, terminated, _, _ = env.step(int(rng.integers(7)))
            if terminated:
                break
        if terminated:
            continue
        for action in shortest_actions(env):
            _, _, terminated, _, _ = env.step(action)
        assert terminated and env.unwrapped.grid.get(*env.unwrapped.agent_pos).type == "goal"


def simulator_bfs_length(env: gym.Env, limit: int) -> int | None:
    """Length of the shortest successful action sequence (<= limit) by breadth-first search
    through the real ``step``, restoring snapshots of the mutable state; None if none."""
    u = env.unwrapped
    doors = [o for o in u.grid.grid if o is not None and o.type == "door"]

    def snapshot() -> tuple:
        return (
            tuple(u.agent_pos),
            u.agent_dir,
            u.carrying,
            list(u.grid.grid),
            tuple((d.is_open, d.is_locked) for d in doors),
        )

    def restore(snap: tuple) -> None:
        u.agent_pos, u.agent_dir, u.carrying, cells, door_states = snap
        u.grid.grid = list(cells)
        for door, (is_open, is_locked) in zip(doors, door_states, strict=True):
            door.is_open, door.is_locked = is_open, is_locked
        u.step_count = 0

    def key(snap: tuple) -> tuple:
        pos, direction, carrying, cells, door_states = snap
        return pos, direction, id(carrying), tuple(map(id, cells)), door_states

    start = snapshot()
    u.gen_obs = lambda: None  # observations are irrelevant here and dominate step time
    try:
        seen, layer = {key(start)}, [start]
        for depth in range(1, limit + 1):
            next_layer = []
            for snap in layer:
                for action in range(6):  # "done" is a no-op
                    restore(snap)
                    _, reward, terminated, _, _ = u.step(action)
                    if terminated and reward > 0:
                        return depth
                    new = snapshot()
                    if not terminated and key(new) not in seen:
                        seen.add(key(new))
                        next_layer.append(new)
            layer = next_layer
        return None
    finally:
        del u.gen_obs
        restore(start)


@pytest.mark.parametrize("name", ENV_NAMES)
def test_plan_is_as_short_as_simulator_bfs(name: str) -> None:
    """Optimal from fresh layouts and from states after random actions (objects carried,
    dropped elsewhere, doors opened)."""
    rng = np.random.default_rng(1)
    env = make_env(name)
    for seed in range(10):
        env.reset(seed=seed)
        for _ in range(int(rng.integers(0, 8)) if seed % 2 else 0):
            _, _, terminated, _, _ = env.step(int(rng.integers(6)))
            if terminated:
                env.reset(seed=seed)
                break
        plan = shortest_actions(env)
        assert simulator_bfs_length(env, len(plan)) == len(plan)


@pytest.mark.parametrize("name", ENV_NAMES)
def test_shortest_path_cells(name: str) -> None:
    env = make_env(name)
    for seed in range(20):
        env.reset(seed=seed)
        u = env.unwrapped
        cells = shortest_path_cells(env)
        assert cells[0] == tuple(u.agent_pos) and cells[-1] == tuple(u.goal_pos)
        pairs = zip(cells, cells[1:], strict=False)
        steps = [abs(a[0] - b[0]) + abs(a[1] - b[1]) for a, b in pairs]
        assert steps == [1] * (len(cells) - 1)
        assert len(cells) - 1 == shortest_actions(env).count(FORWARD)
        assert u.rooms[0].exitDoorPos in cells


@pytest.mark.parametrize("name", ENV_NAMES)
def test_first_room_cells(name: str) -> None:
    env = make_env(name)
    env.reset(seed=2)
    u = env.unwrapped
    (left, top), (width, height) = u.rooms[0].top, u.rooms[0].size
    cells = first_room_cells(env)
    assert len(cells) == (width - 2) * (height - 2) == len(set(cells))
    assert tuple(u.agent_pos) in cells
    assert all(left < x < left + width - 1 and top < y < top + height - 1 for x, y in cells)
    assert cells == interior_cells(u.rooms[0])


def test_no_plan_without_the_key() -> None:
    env = make_env("multiroom_key")
    env.reset(seed=0)
    u = env.unwrapped
    (key_cell,) = [i for i, o in enumerate(u.grid.grid) if o is not None and o.type == "key"]
    u.grid.grid[key_cell] = None
    with pytest.raises(NoPlanError):
        shortest_actions(env)


def test_plan_respects_max_steps() -> None:
    env = make_env("multiroom_n2")
    env.reset(seed=0)
    length = len(shortest_actions(env))
    assert len(shortest_actions(env, max_steps=length)) == length
    with pytest.raises(NoPlanError, match=f"within {length - 1} steps"):
        shortest_actions(env, max_steps=length - 1)


@pytest.mark.parametrize("name", ENV_NAMES)
def test_plan_exists_is_the_search_within_a_bound(name: str) -> None:
    """The layouts' solvability check: its shortcuts (bounds from a route of cells) decide
    exactly as the search does, on either side of the optimum and far above it."""
    env = make_env(name)
    for seed in SEEDS:
        env.reset(seed=seed)
        length = len(shortest_actions(env))
        for max_steps in (length - 2, length - 1, length, length + 1, length + 4, 3 * length):
            assert plan_exists(env, max_steps) == (max_steps >= length), (seed, max_steps)


def test_plan_exists_without_a_route_to_the_goal() -> None:
    env = make_env("multiroom_n2")
    env.reset(seed=0)
    u = env.unwrapped
    for room in u.rooms[1:]:
        u.grid.set(*room.entryDoorPos, Wall())
    assert not plan_exists(env, 1000)
    with pytest.raises(NoPlanError):
        shortest_actions(env)


@pytest.mark.parametrize("name", ["multiroom_n2", "multiroom_n3", "multiroom_lava"])
def test_the_route_of_cells_brackets_the_optimum(name: str) -> None:
    """The two bounds themselves: the route's cell count is at most the optimum, and walking
    it (turns and door toggles counted) is at least the optimum; with one door opened, the
    walk is one toggle cheaper where the route passes that door."""
    env = make_env(name)
    for seed in SEEDS:
        env.reset(seed=seed)
        length = len(shortest_actions(env))
        problem = _build_problem(env)
        route = _relaxed_start_route(problem)
        assert route is not None and route[0] == problem.start[0] and route[-1] == problem.goal
        assert len(route) - 1 <= length <= _route_cost(problem, route)
        door = env.unwrapped.grid.get(*env.unwrapped.rooms[1].entryDoorPos)
        door.is_open = True
        opened = _build_problem(env)
        assert _route_cost(opened, route) == _route_cost(problem, route) - 1
