"""The stage cache key: what must and must not change which cached stage a job reuses."""

from __future__ import annotations

import pytest

from infodist.cache import stage_key
from infodist.config import compose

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


def test_method_settings_are_part_of_the_key():
    assert key("method=infodist") != key("method=infodist", "method.lam=0")


def test_a_results_version_bump_changes_the_key(monkeypatch):
    """Stages cached by code that computed something else are not reused."""
    import infodist.cache as cache

    before = key()
    monkeypatch.setattr(cache, "RESULTS_VERSION", cache.RESULTS_VERSION + 1)
    assert key() != before
