"""scripts/episode_ends.py: the lava cheap test classes each episode by how it ended."""

from __future__ import annotations

from minigrid.core.world_object import Goal, Lava

from infodist.envs import make_env
from infodist.envs.oracle import FORWARD
from scripts.episode_ends import end_of


def _step_onto(obj) -> tuple:
    env = make_env("multiroom_lava")
    env.reset(seed=0)
    base = env.unwrapped
    base.grid.set(*base.front_pos, obj)
    _, reward, terminated, _, _ = env.step(FORWARD)
    return env, terminated, reward


def test_stepping_onto_lava_is_a_lava_death_and_onto_the_goal_a_success():
    env, terminated, reward = _step_onto(Lava())
    assert terminated and end_of(env, terminated, reward) == "lava"
    env, terminated, reward = _step_onto(Goal())
    assert terminated and end_of(env, terminated, reward) == "success"
    assert end_of(env, False, 0.0) == "timeout"  # truncated at the horizon
