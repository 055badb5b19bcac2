"""Cutting collected [envs, steps] batches into finished episodes (InfODist's labels)."""

from __future__ import annotations

import torch
from tensordict import TensorDict

from infodist.methods.infodist.episodes import EpisodeSplitter


def batch(obs, next_obs, done, success, terminated=None) -> TensorDict:
    """obs / next_obs: [envs, steps] ints standing for observations (shape [..., 1, 1, 1])."""
    as_obs = lambda x: torch.tensor(x, dtype=torch.uint8)[..., None, None, None]  # noqa: E731
    flags = lambda x: torch.tensor(x, dtype=torch.bool)[..., None]  # noqa: E731
    nxt = {"observation": as_obs(next_obs), "done": flags(done), "success": flags(success)}
    if terminated is not None:
        nxt["terminated"] = flags(terminated)
    shape = list(torch.tensor(obs).shape)
    return TensorDict({"observation": as_obs(obs), "next": nxt}, shape)


def states(episode) -> list[int]:
    return episode.states.ravel().tolist()


def test_episodes_end_with_their_terminal_observation_and_carry_over_batches():
    splitter = EpisodeSplitter()
    # env 0: an episode 1,2 -> goal 9 ends at step 1; the next starts at 3 and runs on.
    # env 1: nothing ends in this batch.
    first = batch(
        obs=[[1, 2, 3], [5, 6, 7]],
        next_obs=[[2, 9, 4], [6, 7, 8]],
        done=[[0, 1, 0], [0, 0, 0]],
        success=[[0, 1, 0], [0, 0, 0]],
        terminated=[[0, 1, 0], [0, 0, 0]],
    )
    (episode,) = splitter.split(first)
    assert states(episode) == [1, 2, 9] and episode.success and episode.terminated
    # env 0's episode 3,4 ends by time-out; env 1's straddles both batches, then ends in lava.
    second = batch(
        obs=[[4, 10, 11], [8, 12, 13]],
        next_obs=[[20, 11, 12], [12, 13, 30]],
        done=[[1, 0, 0], [0, 0, 1]],
        success=[[0, 0, 0], [0, 0, 0]],
        terminated=[[0, 0, 0], [0, 0, 1]],
    )
    timeout, lava = splitter.split(second)
    assert states(timeout) == [3, 4, 20] and not timeout.success and not timeout.terminated
    assert states(lava) == [5, 6, 7, 8, 12, 13, 30] and not lava.success and lava.terminated


def test_two_episodes_in_one_row_and_reset_forgets_unfinished_ones():
    splitter = EpisodeSplitter()
    row = batch(
        obs=[[1, 2, 3, 4]], next_obs=[[2, 9, 4, 9]], done=[[0, 1, 0, 1]], success=[[0, 1, 0, 1]]
    )
    a, b = splitter.split(row)
    assert states(a) == [1, 2, 9] and states(b) == [3, 4, 9]
    assert a.terminated and b.terminated, "without a terminated key, success implies it"
    splitter.split(batch(obs=[[5, 6]], next_obs=[[6, 7]], done=[[0, 0]], success=[[0, 0]]))
    splitter.reset()
    (c,) = splitter.split(batch(obs=[[8]], next_obs=[[9]], done=[[1]], success=[[1]]))
    assert states(c) == [8, 9], "a reset collector starts every env afresh"


def test_other_observation_keys_are_split_the_same_way():
    td = batch(obs=[[1, 2]], next_obs=[[2, 9]], done=[[0, 1]], success=[[0, 1]])
    td.set("full_grid", td.get("observation") + 100)
    td.set(("next", "full_grid"), td.get(("next", "observation")) + 100)
    (episode,) = EpisodeSplitter("full_grid").split(td)
    assert states(episode) == [101, 102, 109]
