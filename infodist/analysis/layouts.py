"""Fresh layouts for the reward analyses, from a seed stream no training or evaluation uses."""

from __future__ import annotations

import numpy as np

from infodist.envs import make_env
from infodist.envs.state_graph import StateGraph, build_state_graph

#: Offsets of the analysis layout streams from the run's seed (training uses ``seed``,
#: evaluation 7_919, demonstrations 4_243). ``TEST`` scores a proximity, ``TRAIN`` is only
#: for the ceiling regressions, so the two never share a layout.
TEST_STREAM, TRAIN_STREAM = 31_337, 27_449


def layout_seeds(seed: int, count: int, stream: int = TEST_STREAM) -> list[int]:
    rng = np.random.SeedSequence([int(seed), stream])
    return [int(s) for s in rng.generate_state(count, dtype=np.uint32)]


def state_graphs(
    env_name: str, count: int, seed: int = 0, stream: int = TEST_STREAM
) -> list[StateGraph]:
    """The state graphs of ``count`` layouts of ``env_name`` (both observation kinds kept)."""
    env = make_env(env_name)
    graphs = []
    for layout in layout_seeds(seed, count, stream):
        env.reset(seed=layout)
        graphs.append(build_state_graph(env))
    env.close()
    return graphs
