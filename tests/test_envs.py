"""The MultiRoom curriculum envs: names, configs, spaces, seeding and each variant's object."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml
from minigrid.core.actions import Actions
from minigrid.core.world_object import Ball, Box, Key

from infodist.envs import ENV_NAMES, GYM_IDS, UnknownEnvError, make_env
from infodist.envs.layout import exit_door_front, interior_cells
from infodist.envs.oracle import shortest_actions, shortest_path_cells

CONF_DIR = Path(__file__).resolve().parents[1] / "conf" / "env"
SEEDS = range(50)
ROOMS = {name: 3 if name.startswith("multiroom_n3") else 2 for name in ENV_NAMES}
CONFIG_KEYS = ["name", "gym_id", "rooms", "max_steps", "full_obs", "backend"]
DIR_OF_STEP = {(1, 0): 0, (0, 1): 1, (-1, 0): 2, (0, -1): 3}  # minigrid's agent_dir


def layout(env: gym.Env) -> bytes:
    """Everything a reset draws: the grid encoding and the agent's start."""
    u = env.unwrapped
    return u.grid.encode().tobytes() + bytes([*u.agent_pos, u.agent_dir])


def cells_of(env: gym.Env, obj_type: str) -> list[tuple[int, int]]:
    u = env.unwrapped
    return [
        (i % u.width, i // u.width)
        for i, o in enumerate(u.grid.grid)
        if o is not None and o.type == obj_type
    ]


def test_names_ids_and_registration() -> None:
    assert len(ENV_NAMES) == 7 and ENV_NAMES[0] == "multiroom_n2"
    assert set(GYM_IDS) == {*ENV_NAMES, "multiroom_n1"}  # + the 1-room sanity task
    assert GYM_IDS["multiroom_n2"] == "InfODist-MultiRoom-N2-v0"
    assert GYM_IDS["multiroom_lava"] == "InfODist-MultiRoom-Lava-v0"
    for gym_id in GYM_IDS.values():
        assert gym_id in gym.registry


@pytest.mark.parametrize("name", ENV_NAMES)
def test_hydra_config_matches_registry(name: str) -> None:
    path = CONF_DIR / f"{name}.yaml"
    text = path.read_text()
    assert text.startswith("# ")
    cfg = yaml.safe_load(text)
    assert list(cfg) == CONFIG_KEYS
    env = make_env(name)
    assert cfg["name"] == name and cfg["gym_id"] == GYM_IDS[name]
    env.reset(seed=0)
    assert cfg["rooms"] == ROOMS[name] == len(env.unwrapped.rooms)
    assert cfg["max_steps"] == env.unwrapped.max_steps == 20 * cfg["rooms"]
    assert cfg["full_obs"] is False


def test_unknown_name_lists_valid_names() -> None:
    with pytest.raises(UnknownEnvError) as info:
        make_env("foo")
    message = str(info.value)
    assert message.startswith("unknown env 'foo'; valid names: multiroom_n2, multiroom_n3, ")
    assert all(name in message for name in ENV_NAMES)
    assert "multiroom_n1" in message.split("(or")[0]  # the sanity task is valid too
    assert isinstance(info.value, ValueError)


def test_make_env_accepts_gym_id() -> None:
    env = make_env(GYM_IDS["multiroom_key"])
    env.reset(seed=3)
    assert type(env.unwrapped).__name__ == "KeyMultiRoom"


@pytest.mark.parametrize("name", ENV_NAMES)
@pytest.mark.parametrize("full_obs", [False, True])
def test_spaces(name: str, full_obs: bool) -> None:
    env = make_env(name, full_obs=full_obs)
    shape = (13, 13, 3) if full_obs else (7, 7, 3)
    assert env.observation_space == gym.spaces.Box(0, 255, shape, np.uint8)
    assert env.action_space == gym.spaces.Discrete(7)
    obs, _ = env.reset(seed=0)
    env.action_space.seed(0)
    for _ in range(5):
        assert isinstance(obs, np.ndarray) and obs.dtype == np.uint8 and obs.shape == shape
        assert env.observation_space.contains(obs)
        obs, *_ = env.step(env.action_space.sample())


@pytest.mark.parametrize("name", ENV_NAMES)
def test_horizon_is_20_steps_per_room(name: str) -> None:
    env = make_env(name)
    env.reset(seed=0)
    assert len(env.unwrapped.rooms) == ROOMS[name]
    assert env.unwrapped.max_steps == 20 * ROOMS[name]
    truncated = False
    for step in range(1, env.unwrapped.max_steps + 1):
        _, _, terminated, truncated, _ = env.step(Actions.left)  # spinning never ends early
        assert not terminated and truncated == (step == env.unwrapped.max_steps)


@pytest.mark.parametrize("name", ENV_NAMES)
def test_seeding(name: str) -> None:
    env, other = make_env(name), make_env(name)
    layouts = []
    for seed in SEEDS:
        env.reset(seed=seed)
        other.reset(seed=seed)
        assert layout(env) == layout(other)
        layouts.append(layout(env))
    assert len(set(layouts)) == len(layouts)


@pytest.mark.parametrize("name", ["multiroom_lava", "multiroom_n3_lava"])
def test_lava_tiles(name: str) -> None:
    env = make_env(name)
    for seed in SEEDS:
        env.reset(seed=seed)
        u = env.unwrapped
        lava = set(cells_of(env, "lava"))
        assert lava
        assert tuple(u.agent_pos) not in lava and tuple(u.goal_pos) not in lava
        rooms_interior = {c for room in u.rooms for c in interior_cells(room)}
        assert lava <= rooms_interior


def test_n3_lava_is_off_the_shortest_path() -> None:
    """Off-path lava leaves the optimum of the plain N3 layout drawn from the same seed."""
    lava_env, plain = make_env("multiroom_n3_lava"), make_env("multiroom_n3")
    for seed in SEEDS:
        lava_env.reset(seed=seed)
        plain.reset(seed=seed)
        assert not set(cells_of(lava_env, "lava")) & set(shortest_path_cells(plain))
        assert len(shortest_actions(lava_env)) == len(shortest_actions(plain))


@pytest.mark.parametrize("name", ["multiroom_key", "multiroom_box"])
def test_locked_door_and_its_key_in_room_0(name: str) -> None:
    env = make_env(name)
    for seed in SEEDS:
        env.reset(seed=seed)
        u = env.unwrapped
        door = u.door(1)
        assert door.is_locked and not door.is_open
        holder_type = "key" if name == "multiroom_key" else "box"
        (cell,) = cells_of(env, holder_type)
        assert cell in interior_cells(u.rooms[0])
        holder = u.grid.get(*cell)
        key = holder if holder_type == "key" else holder.contains
        assert isinstance(key, Key) and key.color == door.color
        assert not cells_of(env, "key" if holder_type == "box" else "box")


def _face_exit_door(env: gym.Env) -> bool:
    """Teleport the agent in front of room 0's exit door, facing it; False if the cell is taken."""
    u = env.unwrapped
    front = exit_door_front(u.rooms[0])
    if u.grid.get(*front) is not None:
        return False
    (door_x, door_y), (x, y) = u.rooms[0].exitDoorPos, front
    u.agent_pos = front
    u.agent_dir = DIR_OF_STEP[(door_x - x, door_y - y)]
    return True


@pytest.mark.parametrize("name", ["multiroom_key", "multiroom_box"])
def test_locked_door_needs_its_key(name: str) -> None:
    env = make_env(name)
    checked = 0
    for seed in SEEDS:
        env.reset(seed=seed)
        u = env.unwrapped
        if not _face_exit_door(env):
            continue
        front = tuple(u.agent_pos)
        door = u.door(1)
        if name == "multiroom_box":  # carrying the box itself is not carrying the key
            u.carrying = Box("red", contains=Key(door.color))
        for action in (Actions.forward, Actions.toggle, Actions.forward):
            env.step(action)
            assert tuple(u.agent_pos) == front and door.is_locked and not door.is_open
        u.carrying = Key(door.color)
        env.step(Actions.toggle)
        assert door.is_open and not door.is_locked
        env.step(Actions.forward)
        assert tuple(u.agent_pos) == u.rooms[0].exitDoorPos
        checked += 1
    assert checked >= 25


def test_ball_blocks_the_doorway() -> None:
    env = make_env("multiroom_ball")
    for seed in SEEDS:
        env.reset(seed=seed)
        u = env.unwrapped
        front = exit_door_front(u.rooms[0])
        assert isinstance(u.grid.get(*front), Ball)
        assert cells_of(env, "ball") == [front]
        assert tuple(u.agent_pos) != front and tuple(u.agent_pos) in interior_cells(u.rooms[0])


def test_one_definition_of_the_action_count_and_the_source_env():
    """``NUM_ACTIONS`` lives in ``infodist.envs`` (the state graph's count is derived from it);
    the report's source env is the curriculum's default source."""
    import re

    from infodist import envs
    from infodist.config import CurriculumConfig
    from infodist.envs import state_graph, vector_env
    from infodist.runs import files, read
    from tests.conftest import ROOT

    defined = [
        path.relative_to(ROOT).as_posix()
        for path in (ROOT / "infodist").rglob("*.py")
        if re.search(r"^NUM_ACTIONS\s*=", path.read_text(), re.M)
    ]
    assert defined == ["infodist/envs/__init__.py"]
    assert vector_env.NUM_ACTIONS == envs.NUM_ACTIONS == state_graph.NUM_ACTIONS_MODELLED + 1
    assert CurriculumConfig().source == files.SOURCE_ENV == read.SOURCE_ENV
