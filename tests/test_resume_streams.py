"""What a resume continues, stream by stream, and what the stage layer hands on.

A run interrupted after update k and resumed draws, from update k + 1 on, exactly the torch
stream an uninterrupted run draws (action noise and minibatch order: both consume torch's
generator by shape only, whatever the observations), and the numpy and Python streams. The
env layouts cannot continue: gym envs are not checkpointed, so a resume opens fresh envs on
a fixed layout stream of (seed, updates), never the first sitting's layouts again.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from infodist.envs.vector_env import MiniGridVecEnv
from infodist.loop.build import env_seed
from infodist.loop.checkpoint import load_checkpoint, read_meta
from infodist.loop.trainer import Trainer
from infodist.runs.files import CHECKPOINT_META_NAME, CHECKPOINT_NAME, SUMMARY_NAME
from infodist.stages import cache
from infodist.stages.curriculum import best_source

pytestmark = pytest.mark.usefixtures("one_torch_thread")

RUN = ("env=multiroom_n1", "checkpoint.every_updates=1")


def record_streams(monkeypatch) -> list[dict]:
    """Every ``Trainer.iteration`` call's update number and global RNG states on entry (after
    the batch's collection drew its action noise), and the batch's first observations."""
    seen: list[dict] = []
    original = Trainer.iteration

    def recording(self, batch, buffer):
        seen.append(
            {
                "update": self.progress.updates + 1,
                "torch": torch.get_rng_state().clone(),
                "numpy": np.random.get_state()[1].copy(),
                "obs": batch["observation"][:, 0].clone(),
            }
        )
        row = original(self, batch, buffer)
        seen[-1]["torch_after"] = torch.get_rng_state().clone()
        return row

    monkeypatch.setattr(Trainer, "iteration", recording)
    return seen


def test_a_resumed_run_continues_the_uninterrupted_runs_torch_and_numpy_streams(
    make_cfg, tmp_path, monkeypatch
):
    seen = record_streams(monkeypatch)
    Trainer(make_cfg(*RUN, "total_frames=512", run_dir=tmp_path / "whole")).train()
    whole = {s["update"]: s for s in seen}
    seen.clear()
    Trainer(make_cfg(*RUN, "total_frames=256", run_dir=tmp_path / "split")).train()
    resumed = Trainer(make_cfg(*RUN, "total_frames=512", run_dir=tmp_path / "split"))
    assert resumed.resumed and resumed.progress.updates == 2
    resumed.train()
    split = {s["update"]: s for s in seen}
    assert sorted(split) == sorted(whole) == [1, 2, 3, 4]
    for update in (3, 4):  # the resumed sitting
        # the action noise of the update's batch was drawn from the same stream position...
        assert torch.equal(split[update]["torch"], whole[update]["torch"]), update
        # ...and so were its minibatch permutations
        assert torch.equal(split[update]["torch_after"], whole[update]["torch_after"]), update
        np.testing.assert_array_equal(split[update]["numpy"], whole[update]["numpy"])
    # the first sitting is the uninterrupted run itself
    for update in (1, 2):
        assert torch.equal(split[update]["obs"], whole[update]["obs"])


def test_a_resume_draws_the_fixed_layout_stream_of_seed_and_updates(
    make_cfg, tmp_path, monkeypatch
):
    """Not the first sitting's layouts replayed: the envs reopen on ``env_seed(seed, k)``,
    the same for every resume of one checkpoint."""
    seen = record_streams(monkeypatch)
    Trainer(make_cfg(*RUN, "seed=3", "total_frames=256", run_dir=tmp_path / "a")).train()
    first_layouts = seen[0]["obs"]
    seen.clear()
    Trainer(make_cfg(*RUN, "seed=3", "total_frames=384", run_dir=tmp_path / "a")).train()
    resumed_layouts = seen[0]["obs"]
    expected = MiniGridVecEnv("multiroom_n1", 4, seed=env_seed(3, 2)).reset_arrays()
    assert torch.equal(resumed_layouts, torch.from_numpy(expected["observation"]))
    assert env_seed(3, 2) != 3 and env_seed(3, 0) == 3
    assert not torch.equal(resumed_layouts, first_layouts)


def test_the_checkpoint_record_describes_its_checkpoint(make_cfg, tmp_path):
    run_dir = tmp_path / "run"
    Trainer(make_cfg("seed=2", run_dir=run_dir)).train()
    meta = read_meta(run_dir / CHECKPOINT_NAME)
    state = load_checkpoint(run_dir / CHECKPOINT_NAME)
    assert meta["frames"] == state["frames"] == 256 and meta["updates"] == state["updates"]
    assert (meta["method"], meta["env"], meta["seed"]) == ("sparse", "multiroom_n2", 2)
    # a record that no longer describes the file (replaced, truncated) is not trusted
    (run_dir / CHECKPOINT_NAME).write_bytes(b"x" * 10)
    assert read_meta(run_dir / CHECKPOINT_NAME) is None
    (run_dir / CHECKPOINT_META_NAME).write_text("{not json")
    assert read_meta(run_dir / CHECKPOINT_NAME) is None


def test_the_stage_cache_tells_a_finished_stage_from_the_record_alone(
    make_cfg, tmp_path, monkeypatch
):
    cfg = make_cfg("env=multiroom_n1", f"cache_dir={tmp_path / 'cache'}")
    run_dir = cache.cached_stage(cfg, "teachers")

    def no_load(path):
        raise AssertionError(f"loaded {path}")

    monkeypatch.setattr("infodist.loop.checkpoint.load_checkpoint", no_load)  # the cache's
    assert cache.finished_stage(run_dir, cfg)
    longer = make_cfg("env=multiroom_n1", "total_frames=512")
    assert not cache.finished_stage(run_dir, longer)  # the record's frames fall short
    assert not (run_dir / SUMMARY_NAME).exists()  # and the summary is dropped


def test_a_stage_cached_before_the_record_existed_is_read_from_its_checkpoint(make_cfg, tmp_path):
    cfg = make_cfg("env=multiroom_n1", f"cache_dir={tmp_path / 'cache'}")
    run_dir = cache.cached_stage(cfg, "teachers")
    (run_dir / CHECKPOINT_META_NAME).unlink()
    assert cache.finished_stage(run_dir, cfg)
    other_seed = make_cfg("env=multiroom_n1", "seed=5")
    assert not cache.finished_stage(run_dir, other_seed)


def test_the_chosen_source_breaks_ties_by_frames_then_lowest_seed():
    """Success first; equal success -> fewest frames to the threshold (never reaching it
    counts as the most); equal both -> the lowest seed, whatever the list's order."""
    tied = [
        {"seed": 2, "final_success": 0.97, "frames_to_threshold": 80_000},
        {"seed": 1, "final_success": 0.97, "frames_to_threshold": 80_000},
        {"seed": 0, "final_success": 0.97, "frames_to_threshold": None},
    ]
    assert best_source(tied)["seed"] == 1
    assert best_source(list(reversed(tied)))["seed"] == 1
    never = [
        {"seed": 1, "final_success": 0.5, "frames_to_threshold": None},
        {"seed": 0, "final_success": 0.5, "frames_to_threshold": None},
    ]
    assert best_source(never)["seed"] == 0
    better = [*tied, {"seed": 3, "final_success": 0.98, "frames_to_threshold": None}]
    assert best_source(better)["seed"] == 3
