"""The stage cache key: what must and must not change which cached stage a job reuses."""

from __future__ import annotations

import pytest
from omegaconf import OmegaConf

from infodist.config import compose
from infodist.loop.checkpoint import comparable_config
from infodist.stages.cache import stage_key

BASE = ("method=sparse", "env=multiroom_n2", "seed=0", "run_dir=/tmp/infodist-key-test")


def key(*overrides: str) -> str:
    return stage_key(compose([*BASE, *overrides]))


@pytest.mark.parametrize(
    "override",
    [
        "seed=1",
        "total_frames=100000",
        "lr=0.0003",
        "num_envs=32",
        "env.full_obs=true",
        "eval.episodes=50",  # best_source ranks seeds by final_success ...
        "eval.success_threshold=0.8",  # ... and frames_to_threshold
        "eval.every_frames=10240",
        "eval.at_start=true",
    ],
)
def test_overrides_that_change_a_result_change_the_key(override):
    assert key(override) != key()


@pytest.mark.parametrize(
    "override",
    [
        "progress=off",
        "logger=tensorboard",
        "run_dir=/elsewhere",
        "cache_dir=/shared/cache",
        "checkpoint.every_updates=7",
        "eval.num_envs=5",  # evaluation results do not depend on how many envs step at once
        "num_workers=2",
        "raw_fps_frames=0",
    ],
)
def test_result_neutral_overrides_keep_the_key(override):
    assert key(override) == key()


def test_the_default_key_is_pinned():
    """Cached stages stay reusable across code changes: this is the key the code of the
    study's stages (150c300) gave. A config field added with a default changes it unless
    listed in ``ADDED_FIELDS``; a change that alters results bumps ``RESULTS_VERSION`` (and
    then this pin)."""
    gym = "env.backend=gym"
    assert key(gym) == "fd40f46fa397f767"
    # Issue 28 made method=infodist's ensemble 2 members: a new result, a new key; the
    # session-6 default's cached stages keep theirs one override away.
    assert key(gym, "method=infodist") == "278fd5417ba0844d"
    assert key(gym, "method=infodist", "method.ensemble_size=5") == "e64a7d9c9b4b67b4"
    # Issue 27 made the batched engine the default backend: other layouts, new keys; the
    # gym backend's stages keep theirs (above) one override away.
    assert key() == "a924efbb5e01df93"
    assert key("method=infodist") == "c2efa9f926342768"


def test_an_added_field_counts_only_away_from_its_old_behaviour():
    """``async_collection`` is left out at false (the code before it) and counts when true,
    in the cache key and in the resume check of a checkpoint written before it existed."""
    assert key("async_collection=true") != key()
    cfg = OmegaConf.to_container(compose(list(BASE)), resolve=True)
    older = {k: v for k, v in cfg.items() if k != "async_collection"}
    assert comparable_config(older) == comparable_config(cfg)
    assert comparable_config(older) != comparable_config({**cfg, "async_collection": True})


def test_method_settings_are_part_of_the_key():
    assert key("method=infodist") != key("method=infodist", "method.lam=0")


def test_a_results_version_bump_changes_the_key(monkeypatch):
    """Stages cached by code that computed something else are not reused."""
    import infodist.stages.cache as cache

    before = key()
    monkeypatch.setattr(cache, "RESULTS_VERSION", cache.RESULTS_VERSION + 1)
    assert key() != before


def test_a_cached_stage_is_reused_only_while_its_checkpoint_holds_it(make_cfg, tmp_path):
    """A finished stage is reused as is; one whose checkpoint is gone or unreadable is
    trained again (the unreadable file kept aside), never reported finished from its summary."""
    from infodist.loop.checkpoint import load_checkpoint
    from infodist.runs.files import CHECKPOINT_NAME, SUMMARY_NAME
    from infodist.stages.cache import cached_stage

    cfg = make_cfg("env=multiroom_n1", f"cache_dir={tmp_path / 'cache'}")
    run_dir = cached_stage(cfg, "teachers")
    summary = (run_dir / SUMMARY_NAME).stat().st_mtime_ns
    assert cached_stage(cfg, "teachers") == run_dir
    assert (run_dir / SUMMARY_NAME).stat().st_mtime_ns == summary  # reused, not retrained

    (run_dir / CHECKPOINT_NAME).write_bytes(b"not a checkpoint")
    assert cached_stage(cfg, "teachers") == run_dir
    assert (run_dir / "checkpoint.pt.corrupt").read_bytes() == b"not a checkpoint"
    assert load_checkpoint(run_dir / CHECKPOINT_NAME)["frames"] >= 256

    (run_dir / CHECKPOINT_NAME).unlink()
    cached_stage(cfg, "teachers")
    assert load_checkpoint(run_dir / CHECKPOINT_NAME)["frames"] >= 256


def test_a_teacher_is_plain_ppo_on_the_run_env_with_its_budget_and_no_analysis(
    make_cfg, tmp_path, monkeypatch
):
    """``cached_teacher``: sparse PPO of the run's env and seed, ``frames`` long, from
    scratch and with every analysis off, so one cached teacher serves every method."""
    from infodist.stages import cache

    seen = {}

    def fake_stage(cfg, kind):
        seen["cfg"], seen["kind"] = cfg, kind
        return tmp_path

    monkeypatch.setattr(cache, "cached_stage", fake_stage)
    cfg = make_cfg(
        "method=infodist_paper",
        "env=multiroom_lava",
        "seed=3",
        "init_from=/some/source.pt",
        "analysis.visitation=true",
        "analysis.feature_rank_every=512",
    )
    assert cache.cached_teacher(cfg, 1234) == tmp_path / "checkpoint.pt"
    teacher = seen["cfg"]
    assert seen["kind"] == "teachers"
    assert (teacher.method.name, teacher.env.name, teacher.seed) == ("sparse", "multiroom_lava", 3)
    assert (teacher.total_frames, teacher.init_from) == (1234, None)
    assert not teacher.analysis.visitation and teacher.analysis.feature_rank_every == 0
