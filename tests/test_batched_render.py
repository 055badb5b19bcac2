"""The batched engine's frames are minigrid's: the same pixels as ``env.render()``, step by
step, and the same GIF frames from ``infodist.episode_gifs`` (``python -m infodist.visualize``) on
either backend."""

from __future__ import annotations

import numpy as np
import pytest

from infodist import episode_gifs
from infodist.envs.batched.render import EngineEpisodes
from infodist.envs.oracle import shortest_actions
from infodist.loop.evaluation import episode_seeds
from tests.conftest import fake_infodist_checkpoint, run_module

FAST_TASKS = ("multiroom_key", "multiroom_box", "multiroom_lava")
ALL_TASKS = (*FAST_TASKS, "multiroom_n2", "multiroom_n3", "multiroom_ball", "multiroom_n3_lava")
pytestmark = pytest.mark.usefixtures("one_torch_thread")


def lockstep_frames(name: str, seeds: list[int], policy: str, seed: int = 0) -> int:
    """Play ``seeds``' layouts on both backends with the same actions (the oracle's plan, or
    uniform random ones) and compare observation, reward, flags and frame at every step;
    returns the number of frames compared."""
    rng = np.random.default_rng(seed)
    gym_env = episode_gifs.GymEpisodes(name, seeds)
    engine = EngineEpisodes(name, seeds)
    compared = 0
    for layout in seeds:
        obs, twin_obs = gym_env.reset(), engine.reset()
        plan = shortest_actions(gym_env.env) if policy == "oracle" else []
        assert np.array_equal(obs, twin_obs), f"{name} layout {layout}: first observation"
        assert np.array_equal(gym_env.render(), engine.render()), f"{name} {layout}: step 0"
        assert np.array_equal(gym_env.full_image(), engine.full_image())
        for step in range(1, gym_env.max_steps + 1):
            action = plan[step - 1] if plan else int(rng.integers(7))
            out, twin = gym_env.step(action), engine.step(action)
            where = f"{name} layout {layout} step {step} action {action}"
            assert np.array_equal(out[0], twin[0]), f"{where}: observation"
            assert out[1:] == twin[1:], f"{where}: reward, terminated, truncated"
            assert np.array_equal(gym_env.render(), engine.render()), f"{where}: frame"
            compared += 1
            if out[2] or out[3]:
                break
        if policy == "oracle":
            assert out[2] and out[1] > 0, f"{name} layout {layout}: the oracle's plan succeeds"
    gym_env.close()
    engine.close()
    return compared


@pytest.mark.parametrize("name", FAST_TASKS)
def test_engine_frames_are_minigrids_render_under_the_oracle_and_random_actions(name):
    """Doors opened, keys and boxes picked up, the goal reached, lava walked into: the
    engine's frame of each state is gym's ``render()``, pixel for pixel."""
    seeds = episode_seeds(3, 3)
    assert lockstep_frames(name, seeds, "oracle") >= 3
    assert lockstep_frames(name, seeds, "random", seed=1) >= 3 * 10


@pytest.mark.slow
@pytest.mark.parametrize("name", ALL_TASKS)
def test_engine_frames_are_minigrids_render_on_every_task(name):
    seeds = episode_seeds(11, 20)
    lockstep_frames(name, seeds, "oracle")
    lockstep_frames(name, seeds, "random", seed=2)


@pytest.mark.parametrize("proximity_obs", ["policy", "full"])
def test_visualize_draws_the_same_gif_frames_on_both_backends(tmp_path, proximity_obs):
    """Sampled actions and the proximity overlay (on the view, or on the full grid): the
    batched engine's GIF is the gym env's, frame for frame."""
    ckpt = fake_infodist_checkpoint(tmp_path / "checkpoint.pt", proximity_obs=proximity_obs)
    options = {"episodes": 2, "seed": 5, "sample": True, "proximity": True}
    frames = {
        backend: episode_gifs.gif_frames(str(ckpt), "multiroom_key", backend=backend, **options)
        for backend in ("gym", "batched")
    }
    assert len(frames["batched"]) == len(frames["gym"]) > 2 * 3
    for k, (a, b) in enumerate(zip(frames["gym"], frames["batched"], strict=True)):
        assert np.array_equal(np.asarray(a), np.asarray(b)), f"frame {k}"


def test_visualize_refuses_an_unknown_backend_in_one_line(tmp_path):
    ckpt = fake_infodist_checkpoint(tmp_path / "checkpoint.pt")
    done = run_module("infodist.visualize", f"checkpoint={ckpt}", "out=x.gif", "backend=cuda")
    assert done.returncode == 2, done.stderr
    assert "backend must be one of gym, batched" in done.stderr
    assert "Traceback" not in done.stderr
