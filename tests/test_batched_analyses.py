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


@pytest.mark.parametrize(
    "env_name, full_obs, layout",
    [("multiroom_key", False, 0), ("multiroom_box", True, 1), ("multiroom_n3_lava", False, 2)],
)
def test_state_graph_views_rendered_a_scene_at_once_are_the_simulators(
    env_name, full_obs, layout, monkeypatch
):
    """Every state's view and full grid from the batched gather equal the simulator's own
    observation put into that state pose by pose (``gen_obs``, byte-identical to minigrid's:
    tests/test_fast_obs.py)."""
    from infodist.analysis.layouts import layout_seeds
    from infodist.envs import make_env
    from infodist.envs import state_graph as sg

    env = make_env(env_name, full_obs=full_obs)
    env.reset(seed=layout_seeds(0, 3)[layout])
    assert sg._Renderer(env, sg._build_problem(env)).view_kind == ("full" if full_obs else "view")
    graph = sg.build_state_graph(env)
    monkeypatch.setattr(sg._Renderer, "view_kind", property(lambda self: None))
    reference = sg.build_state_graph(env)  # rendered pose by pose by the simulator
    assert len({key[-2:] for key in graph.keys}) > 3  # door states and objects: many scenes
    assert np.array_equal(graph.obs, reference.obs)
    assert np.array_equal(graph.full_obs, reference.full_obs)
    assert np.array_equal(graph.next_state, reference.next_state)
