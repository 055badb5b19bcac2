"""Demonstrations played on the batched engine are the gym path's, episode for episode."""

from __future__ import annotations

import pytest
import torch

from infodist.envs import make_env
from infodist.errors import InfodistError
from infodist.methods.infodist import demonstrations
from infodist.methods.infodist.demonstrations import (
    OracleDemonstrator,
    TeacherDemonstrator,
    collect_demonstrations,
    demo_layout_seeds,
    play_batched,
    play_episode,
)

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def assert_same_dataset(a, b) -> None:
    assert set(a.keys()) == set(b.keys())
    for key in a.keys():  # noqa: SIM118 - a TensorDict iterates its rows, not keys
        assert torch.equal(a.get(key), b.get(key)), key


@pytest.mark.parametrize(
    "env_name, full_obs, full_grid",
    [
        ("multiroom_n2", False, False),
        ("multiroom_key", False, True),  # keys and locked doors, full grids beside the view
        ("multiroom_box", True, False),  # opening boxes, the full view as the observation
    ],
)
def test_oracle_demonstrations_are_the_gym_paths(env_name, full_obs, full_grid, monkeypatch):
    # chunks of 16 layouts: the kept episodes cannot depend on how the seeds are chunked
    monkeypatch.setattr(demonstrations, "BATCH_EPISODES", 16)
    common = dict(full_obs=full_obs, record_full_grid=full_grid)
    gym = collect_demonstrations(OracleDemonstrator(), env_name, 40, seed=3, **common)
    batched = collect_demonstrations(
        OracleDemonstrator(), env_name, 40, seed=3, backend="batched", **common
    )
    assert batched.get("episode").unique().numel() == 40
    assert_same_dataset(gym, batched)


def test_a_greedy_teachers_episodes_are_the_gym_paths(teacher):
    """Per layout, the batched play gives the gym episode's states (terminal included) and
    its outcome, for a barely trained teacher whose greedy episodes all time out."""
    seeds = demo_layout_seeds(5, 48)
    demonstrator = TeacherDemonstrator(teacher, "greedy")
    played = play_batched(demonstrator, "multiroom_n1", seeds, full_grid=True)
    env = make_env("multiroom_n1")
    outcomes = []
    for seed, (states, success) in zip(seeds, played, strict=True):
        expected, expected_success = play_episode(env, seed, demonstrator, full_grid=True)
        assert success == expected_success
        assert states.shape == (len(expected), *expected[0].shape)
        assert (states == torch.as_tensor(expected).numpy()).all()
        outcomes.append(success)
    env.close()
    # time-outs: episodes of different lengths ended on the step limit (the oracle's test
    # above covers successful ones; a trained teacher's 2,000 are in docs/benchmarks.md)
    assert not any(outcomes)


def test_a_sampling_teacher_is_played_on_gym(teacher):
    """A sampling teacher's draws follow episode order, which a batch cannot replay: the
    batched backend gives the gym path's dataset (the same generator draws)."""

    def collect(backend: str):
        sampler = TeacherDemonstrator(teacher, "sample", seed=0)
        return collect_demonstrations(
            sampler, "multiroom_n1", 2, 0, max_episodes=200, backend=backend
        )

    gym, batched = collect("gym"), collect("batched")
    assert_same_dataset(gym, batched)
    with pytest.raises(InfodistError, match="gym"):
        TeacherDemonstrator(teacher, "sample").act_batch(torch.zeros(1, 7, 7, 3), 0, [None])


def test_a_bad_backend_is_named():
    with pytest.raises(InfodistError, match=r"one of \('gym', 'batched'\), got 'jax'"):
        collect_demonstrations(OracleDemonstrator(), "multiroom_n2", 1, 0, backend="jax")


@pytest.mark.parametrize("backend", ["batched", "gym"])
def test_a_run_plays_its_demonstrations_on_its_env_backend(backend):
    from infodist.config import compose
    from infodist.methods.infodist.hook import InfODistHook

    hook = InfODistHook.from_config(compose(["method=infodist", f"env.backend={backend}"]))
    assert (hook.backend, str(hook.device)) == (backend, "cpu")
