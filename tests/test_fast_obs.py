"""The numpy observation encoder must be byte-identical to minigrid's own ``gen_obs``."""

from __future__ import annotations

import numpy as np
import pytest
from minigrid.core.grid import Grid
from minigrid.core.world_object import Ball, Box, Door, Goal, Key, Lava, Wall
from minigrid.minigrid_env import MiniGridEnv

from infodist.envs import ENV_NAMES, make_env
from infodist.envs.fast_obs import GridCodes
from infodist.envs.oracle import shortest_actions

#: Every cell kind and door state (an empty cell first), for cluttered test grids.
CELL_MAKERS = [
    lambda: None,
    Wall,
    lambda: Door("red", is_open=True),
    lambda: Door("blue"),
    lambda: Door("green", is_locked=True),
    lambda: Key("yellow"),
    lambda: Ball("purple"),
    lambda: Box("grey", contains=Key("red")),
    Goal,
    Lava,
]


def assert_same(fast: np.ndarray, slow: np.ndarray, where: str) -> None:
    assert fast.shape == slow.shape and fast.dtype == slow.dtype == np.uint8, where
    assert fast.tobytes() == slow.tobytes(), where
    assert fast.flags.c_contiguous, where


@pytest.mark.parametrize("full_obs", [False, True], ids=["7x7", "full"])
@pytest.mark.parametrize("name", ENV_NAMES)
def test_matches_minigrid_on_random_and_oracle_steps(name: str, full_obs: bool) -> None:
    """Lockstep episodes: random actions (pickups, drops, toggles, lava), then the oracle's plan."""
    rng = np.random.default_rng(0)
    fast = make_env(name, full_obs=full_obs)
    slow = make_env(name, full_obs=full_obs, fast_obs=False)
    assert fast.observation_space == slow.observation_space
    for seed in range(25):
        obs_fast, _ = fast.reset(seed=seed)
        obs_slow, _ = slow.reset(seed=seed)
        assert_same(obs_fast, obs_slow, f"{name} seed {seed} reset")
        random_steps = [int(a) for a in rng.integers(0, 7, size=int(rng.integers(0, 25)))]
        done = False
        for phase, actions in (("random", random_steps), ("oracle", None)):
            for t, action in enumerate(shortest_actions(fast) if actions is None else actions):
                obs_fast, r_fast, term_fast, trunc_fast, _ = fast.step(action)
                obs_slow, r_slow, term_slow, trunc_slow, _ = slow.step(action)
                assert_same(obs_fast, obs_slow, f"{name} seed {seed} {phase} step {t}")
                assert (r_fast, term_fast, trunc_fast) == (r_slow, term_slow, trunc_slow)
                done = term_fast
                if done:
                    break
            if done:
                break


def test_matches_minigrid_on_cluttered_grids() -> None:
    """Random 9x9 grids full of occluders (walls, closed/locked/open doors) and objects, every
    agent cell and direction: stresses the visibility sweep far beyond MultiRoom layouts."""
    rng = np.random.default_rng(0)
    env = make_env("multiroom_n2", fast_obs=False)
    env.reset(seed=0)
    u = env.unwrapped
    makers = [lambda: None, *CELL_MAKERS]  # empty cells twice as likely
    for _ in range(30):
        grid = Grid(9, 9)
        for x in range(9):
            for y in range(9):
                grid.set(x, y, makers[int(rng.integers(len(makers)))]())
        u.grid = grid
        codes = GridCodes(grid, u.agent_view_size)
        for x in range(9):
            for y in range(9):
                u.agent_pos, u.agent_dir = (x, y), int(rng.integers(4))
                u.carrying = [None, Key("blue"), Ball("green")][int(rng.integers(3))]
                expected = MiniGridEnv.gen_obs(u)["image"]
                actual = codes.egocentric(x, y, u.agent_dir, u.carrying)
                assert_same(actual, expected, f"agent at {(x, y)} facing {u.agent_dir}")


def test_encode_grid_is_minigrids_encode_on_non_square_cluttered_grids() -> None:
    """``encode_grid`` (GridCodes' and the layouts' encoder) against ``Grid.encode``: every
    object kind and door state, on grids wider than tall so that [x, y] order matters."""
    from infodist.envs.fast_obs import encode_grid

    rng = np.random.default_rng(1)
    makers = CELL_MAKERS
    for width, height in ((9, 5), (4, 11), (13, 13)):
        grid = Grid(width, height)
        for x in range(width):
            for y in range(height):
                grid.set(x, y, makers[int(rng.integers(len(makers)))]())
        assert np.array_equal(encode_grid(grid), grid.encode())
