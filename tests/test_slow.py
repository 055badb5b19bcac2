"""Long checks (``make test-slow``): the published claims at full default budgets."""

from __future__ import annotations

import pytest

from infodist.config import compose
from infodist.loop.trainer import Trainer
from infodist.stages.cache import prepare


@pytest.mark.slow
def test_default_job_solves_the_two_room_task(tmp_path):
    """``python -m infodist.train``: greedy success >= 0.9 on 200 fresh M1 layouts."""
    cfg = compose([f"run_dir={tmp_path}", "progress=false"])
    summary = Trainer(cfg).train()
    assert summary["final_success"] >= 0.9
    assert summary["frames_to_threshold"] is not None
    assert summary["frames_to_threshold"] <= 133_000, "slower than torch-ac's ~133k frames"


@pytest.mark.slow
@pytest.mark.parametrize("method", ["infodist", "distill", "capacity", "explore"])
def test_every_method_solves_the_two_room_task(tmp_path, method):
    cfg = compose(
        [
            f"method={method}",
            f"run_dir={tmp_path / 'run'}",
            "progress=false",
            f"cache_dir={tmp_path / 'cache'}",
        ]
    )
    assert Trainer(prepare(cfg)).train()["final_success"] >= 0.9


def bench_table(tmp_path, *args: str) -> str:
    """``make bench``'s table for ``args`` (one repeat of each row)."""
    from tests.conftest import run_module

    out = tmp_path / "bench.md"
    done = run_module("scripts.bench", *args, "--repeats", "1", "--out", str(out), timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    return out.read_text()


@pytest.mark.slow
def test_make_bench_runs_on_the_default_backend(tmp_path):
    """``make bench``'s rows all compose and run (its rows name the backend each needs):
    a tiny run of every row but the peer, the scaling table and the sweep."""
    table = bench_table(
        tmp_path, "--no-scaling", "--no-sweep", "--no-peer", "--frames", "2048", "--warmup", "2048"
    )
    for row in ("(the default: batched engine)", "env.backend=gym`", "async_collection=true"):
        assert row in table, row


@pytest.mark.slow
def test_make_bench_times_a_whole_sweep_against_plain_minigrid(tmp_path):
    """The whole-sweep row runs the user's 8-seed population sweep command and sets its
    trained frames per wall second against plain minigrid on the same cores."""
    table = bench_table(
        tmp_path, "--only", "whole", "--sweep-frames", "512", "--frames", "2048", "--warmup", "1024"
    )
    assert "| sweep: plain-minigrid" in table
    assert "| sweep: a whole 8-seed sweep (`hydra/launcher=population`), wall clock |" in table
    assert "x plain minigrid's random-action rate on the same cores" in table


@pytest.mark.slow
def test_the_oracle_bench_times_every_task_against_its_budget(capsys):
    """``scripts.bench_oracle`` (the oracle's timing goal, kept out of the fast tests)."""
    from infodist.envs import ENV_NAMES
    from scripts.bench_oracle import main

    assert main(["--layouts", "3", "--repeats", "1"]) == 0
    table = capsys.readouterr().out
    for task in ENV_NAMES:
        assert f"| {task} |" in table
