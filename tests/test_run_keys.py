"""One list of result-neutral keys: the run dir's name, the stage cache key and the resume check
agree on it (infodist/runs/keys.py)."""

from __future__ import annotations

import csv
import json

import pytest

from infodist.config import compose
from infodist.loop.checkpoint import comparable_config
from infodist.runs.keys import RESULT_NEUTRAL_KEYS, is_result_neutral, run_name
from infodist.stages.cache import stage_key
from tests.conftest import TINY, run_module

#: The tiny job, as a user would type it (torch_threads left at its default: it is varied).
CLI = tuple(o for o in TINY if not o.startswith("torch_threads"))

#: One changed value for every result-neutral key a user may pass on the command line.
NEUTRAL_OVERRIDES = (
    "torch_threads=2",
    "progress=off",
    "logger=tensorboard",
    "checkpoint.every_updates=7",
    "num_workers=2",
    "pipeline=true",
    "fast_rollout=false",
    "raw_fps_frames=100",
    "eval.num_envs=3",
    "compile_env=true",
    "layout_workers=2",
)


def test_run_name_keeps_only_what_changes_the_result():
    assert run_name("") == "default"
    assert run_name("env=multiroom_key,method=infodist,seed=2,total_frames=9") == "default"
    assert run_name("lr=0.0003,torch_threads=2") == "lr=0.0003"
    assert run_name("checkpoint.every_updates=3,method.lam=0,num_workers=2") == "method.lam=0"
    assert run_name("eval.episodes=50,eval.num_envs=5") == "eval.episodes=50"
    assert run_name("+analysis.visitation=true,~logger") == "+analysis.visitation=true"
    assert run_name("method.teacher=/a/b.pt") == "method.teacher=_a_b.pt"
    assert run_name("lr=0.0003,method.lam=0,progress=off") == "lr=0.0003,method.lam=0"
    assert run_name("seed=1,progress=off") == "default"


def test_every_listed_key_is_neutral_and_nothing_else():
    for key in RESULT_NEUTRAL_KEYS:
        assert is_result_neutral(key) and is_result_neutral(f"{key}.sub")
    for key in ("lr", "env.full_obs", "method.lam", "eval.episodes", "seed", "loggers"):
        assert not is_result_neutral(key), key


@pytest.mark.parametrize("override", NEUTRAL_OVERRIDES)
def test_neutral_keys_change_neither_cache_key_nor_resume_check(override):
    base = compose(["method=sparse", "run_dir=/tmp/x"])
    changed = compose(["method=sparse", "run_dir=/tmp/x", override])
    assert stage_key(changed) == stage_key(base)
    assert comparable_config(changed) == comparable_config(base)


def test_rerun_with_each_neutral_key_changed_finds_the_finished_run(tmp_path):
    """Train once; rerunning with any result-neutral key changed lands in the same run dir
    and reports it finished (nothing retrained, no second directory)."""
    first = run_module("infodist.train", *CLI, cwd=tmp_path)
    assert first.returncode == 0, first.stderr
    (run_dir,) = [p.parent for p in (tmp_path / "runs").rglob("summary.json")]
    assert run_dir.relative_to(tmp_path).parts[:3] == ("runs", "sparse", "multiroom_n2")
    assert "progress" not in run_dir.parent.name and "raw_fps" not in run_dir.parent.name
    summary = json.loads((run_dir / "summary.json").read_text())
    # All at once, in one process start (each costs ~10 s of imports): any of them leaking
    # into the run name or the resume check would land elsewhere or retrain.
    neutral = ("torch_threads=2", "checkpoint.every_updates=7", "eval.num_envs=3")
    again = run_module("infodist.train", *CLI, *neutral, cwd=tmp_path)
    assert again.returncode == 0, again.stderr
    assert [p.parent for p in (tmp_path / "runs").rglob("summary.json")] == [run_dir]
    assert json.loads((run_dir / "summary.json").read_text()) == summary
    # Training further with a neutral key changed resumes the same run.
    longer = run_module("infodist.train", *CLI, "total_frames=384", "torch_threads=2", cwd=tmp_path)
    assert longer.returncode == 0, longer.stderr
    with open(run_dir / "metrics.csv", newline="") as handle:
        assert [row["frames"] for row in csv.DictReader(handle)] == ["128", "256", "384"]
    assert json.loads((run_dir / "summary.json").read_text())["resumed"] is True
