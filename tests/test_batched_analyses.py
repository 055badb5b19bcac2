"""The analyses' episodes on the batched engine are the gym loops' (same layouts, same states)."""

from __future__ import annotations

import numpy as np
import pytest

from infodist.analysis.expert_states import collect_expert_states
from infodist.envs.batched.layouts import SeedListStream, generate_seeds, layout_env

pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.mark.parametrize("env_name, full_obs", [("multiroom_n1", False), ("multiroom_key", False)])
def test_expert_states_are_the_gym_loops(teacher, env_name, full_obs):
    """16 greedy episodes in lockstep whose done envs take the next seeds: many resets (the
    teacher times out on n1's 20-step horizon) in the gym loop's order."""
    common = dict(checkpoint=teacher, env_name=env_name, count=700, seed=2, full_obs=full_obs)
    gym = collect_expert_states(**common)
    batched = collect_expert_states(**common, backend="batched")
    assert batched.shape == gym.shape and batched.dtype == gym.dtype
    assert np.array_equal(gym, batched)
    with pytest.raises(ValueError, match="one of \\('gym', 'batched'\\), got 'jax'"):
        collect_expert_states(**common, backend="jax")


def test_a_seed_list_stream_hands_out_its_seeds_layouts_in_order():
    seeds = [11, 5, 7, 3, 2]
    stream = SeedListStream("multiroom_n2", seeds, chunk=2)
    taken = [stream.take(3), stream.take(2)]
    expected = generate_seeds(layout_env("multiroom_n2"), seeds)
    assert np.array_equal(np.concatenate([t.grid for t in taken]), expected.grid)
    assert np.array_equal(np.concatenate([t.agent for t in taken]), expected.agent)
    with pytest.raises(IndexError, match="all 5 seeds"):
        stream.take(1)
