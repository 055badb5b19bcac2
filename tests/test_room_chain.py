"""``draw_room_chain`` is minigrid's ``MultiRoomEnv._gen_grid``: for the same seed every task
(the project's decorations and solvability redraws included) reaches the same state with it as
with minigrid's own generator: the grid, box contents, rooms, agent, goal, their types and the
generator's state, on fresh seeds and on resets that go on with the generator."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from infodist.envs.batched.layouts import encode_layout, layout_seed
from infodist.envs.registry import SPECS, resolve

TASKS = tuple(SPECS)


def task_env(name: str, minigrid_generator: bool) -> gym.Env:
    env = gym.make(resolve(name).gym_id, minigrid_generator=minigrid_generator).unwrapped
    env.observe = False  # the view is the layout's function (tests/test_batched_env.py)
    return env


def state(env: gym.Env) -> tuple:
    grid, contents, agent = encode_layout(env)
    rooms = [
        (r.top, r.size, r.entryDoorPos, r.exitDoorPos, {type(v) for v in (*r.top, *r.size)})
        for r in env.rooms
    ]
    positions = (*env.agent_pos, env.agent_dir, *env.goal_pos)
    return (
        grid.tobytes(),
        contents.tobytes(),
        agent.tolist(),
        rooms,
        positions,
        {type(v) for v in positions},
        env.mission,
        env.np_random.bit_generator.state,
    )


def check_same_states(name: str, seed: int, count: int) -> None:
    ours, minigrids = task_env(name, False), task_env(name, True)
    for k in range(count):
        s = layout_seed(seed, k)
        ours.reset(seed=s)
        minigrids.reset(seed=s)
        assert state(ours) == state(minigrids), f"{name} seed {s}"
        if k % 8 == 0:  # a reset without a seed goes on with the generator's state
            ours.reset()
            minigrids.reset()
            assert state(ours) == state(minigrids), f"{name} after seed {s}"


@pytest.mark.parametrize("name", TASKS)
def test_rooms_are_minigrids(name: str) -> None:
    check_same_states(name, seed=0, count=600)


@pytest.mark.slow
@pytest.mark.parametrize("name", TASKS)
def test_rooms_are_minigrids_10k_seeds(name: str) -> None:
    check_same_states(name, seed=1, count=10_000)


def test_positions_are_numpy_ints_as_minigrids() -> None:
    env = task_env("multiroom_n2", False)
    env.reset(seed=3)
    assert all(type(v) is np.int64 for v in (*env.agent_pos, env.agent_dir, *env.goal_pos))
    assert env.rooms[0].exitDoorPos is env.rooms[1].entryDoorPos
    assert env.rooms[-1].exitDoorPos is None
