"""What identifies a run's configuration, its budget and the derived quantities an export
carries: by hand, and on tiny real curriculum runs as Hydra writes them."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pandas as pd
import pytest

from infodist.runs import provenance
from infodist.runs.checks import RunsRefused
from infodist.runs.provenance import (
    fingerprint,
    rank_record,
    source_config,
    transfer_config,
    visits_per_step,
)
from tests.conftest import TINY, run_module


def job(**changes) -> dict:
    base = {
        "seed": 0,
        "lr": 0.001,
        "total_frames": 2048,
        "cache_dir": "/somewhere",
        "run_dir": "${hydra:runtime.output_dir}",
        "num_workers": 1,
        "stage": "all",
        "eval": {"episodes": 100, "num_envs": 20},
        "method": {"name": "dense", "noise_seed": "${seed}"},
        "env": {"name": "multiroom_lava", "full_obs": False, "backend": "gym"},
        "curriculum": {
            "replicate": 0,
            "source_frames": 200000,
            "transfer_frames": 300000,
            "transfer_budgets": {"multiroom_lava": 300000, "multiroom_key": 400000},
            "transfer_ppo": {"normalize_advantage": True},
        },
    }
    for dotted, value in changes.items():
        node = base
        *parents, leaf = dotted.split("__")
        for key in parents:
            node = node[key]
        node[leaf] = value
    return base


def test_a_configuration_is_everything_but_the_units_and_the_neutral_keys():
    same = fingerprint(transfer_config(job()))
    for neutral in (
        {"seed": 3},  # the units the statistics resample
        {"curriculum__replicate": 2},
        {"cache_dir": "/elsewhere", "num_workers": 4, "eval__num_envs": 5},  # result-neutral
        {"total_frames": 99, "stage": "transfer"},  # the curriculum sets them per stage
        {"curriculum__transfer_budgets": {"multiroom_lava": 300000, "multiroom_key": 1}},
        {"env__backend": "gym"},  # an ADDED_FIELDS entry at its old value...
    ):
        assert fingerprint(transfer_config(job(**neutral))) == same, neutral
    without_backend = job()
    del without_backend["env"]["backend"]  # ...matches a config written before it existed
    assert fingerprint(transfer_config(without_backend)) == same
    for changed in (
        {"curriculum__transfer_ppo": {"normalize_advantage": False}},
        {"curriculum__transfer_budgets": {"multiroom_lava": 100000}},  # its own budget
        {"lr": 0.002},
        {"env__backend": "batched"},
    ):
        assert fingerprint(transfer_config(job(**changed))) != same, changed
    config = transfer_config(job())
    assert config["curriculum"]["transfer_budget"] == 300000
    assert config["method"]["noise_seed"] == "${seed}"  # one configuration for every seed
    assert provenance.budget(config, "transfer") == 300000


def test_a_source_configuration_is_what_the_source_stage_reads():
    same = fingerprint(source_config(job()))
    for transfer_only in (
        {"env__name": "multiroom_key"},
        {"curriculum__transfer_ppo": {"normalize_advantage": False}},
        {"curriculum__transfer_budgets": {"multiroom_lava": 1}},
    ):
        assert fingerprint(source_config(job(**transfer_only))) == same, transfer_only
    assert fingerprint(source_config(job(env__full_obs=True))) != same
    assert fingerprint(source_config(job(curriculum__source_frames=1000))) != same
    assert provenance.budget(source_config(job()), "source") == 200000


def test_visits_per_step_weigh_each_update_by_its_episodes_steps():
    metrics = pd.DataFrame(
        {
            "frames": [1000.0, 2000.0, 3000.0, 4000.0],
            "analysis/offpath_visits": [4.0, None, 1.0, 2.0],  # per episode, batch mean
            "train/episodes": [2, 0, 1, 1],
            "train/length": [20.0, None, 10.0, 40.0],
        }
    )
    running = visits_per_step(metrics)
    # (4 * 2) / (20 * 2) = 0.2; then (8 + 1) / (40 + 10) = 0.18; then (9 + 2) / (50 + 40)
    assert running[0] == pytest.approx(0.2) and math.isnan(running[1])
    assert running[2] == pytest.approx(0.18) and running[3] == pytest.approx(11 / 90)
    assert visits_per_step(metrics.drop(columns=["train/length"])) is None


def test_the_end_of_stage_rank_comes_from_the_final_checkpoints_record(tmp_path):
    metrics = pd.DataFrame({"frames": [0.0, 1024.0], "analysis/erank": [20.0, 18.0]})
    (tmp_path / "feature_rank.json").write_text(
        json.dumps({"frames": 2048, "analysis/erank": 17.5})
    )
    assert rank_record(tmp_path, metrics, 2048) == {
        "frames": 2048,
        "erank": 17.5,
        "srank": None,
        "measured": "end of stage (final checkpoint)",
    }
    stale = rank_record(tmp_path, metrics, 4096)  # trained on after that record: not the end
    assert stale["erank"] == 18.0 and stale["measured"] == "last logged, at 1024 of 4096 frames"


def train(run_dir: Path, cache: Path, *overrides: str) -> None:
    done = run_module(
        "infodist.train",
        "method=sparse",
        "env=multiroom_ball",
        *TINY,
        "curriculum.source_seeds=1",
        "curriculum.source_frames=128",
        "curriculum.transfer_budgets.multiroom_ball=256",
        "curriculum.eval_every=128",
        "curriculum.eval_episodes=4",
        "curriculum.source_analysis=false",
        f"cache_dir={cache}",
        f"hydra.run.dir={run_dir}",
        *overrides,
    )
    assert done.returncode == 0, done.stderr[-2000:]


def test_real_runs_as_hydra_writes_them(tmp_path):
    """Two seeds of one configuration share a fingerprint and a cell; a third run of seed 0
    with the other advantage normalisation is named, and the report refuses the mix."""
    cache, runs = tmp_path / "cache", tmp_path / "runs"
    train(runs / "a" / "seed0", cache)
    train(runs / "a" / "seed1", cache, "seed=1")
    from infodist.report import make_report
    from infodist.runs.export import export

    n_transfer, n_sources, _ = export(runs, tmp_path / "exported")
    assert (n_transfer, n_sources) == (2, 1)
    summaries = [
        json.loads(
            (
                tmp_path
                / "exported"
                / "sparse"
                / "multiroom_ball"
                / "r0"
                / f"seed{s}"
                / "summary.json"
            ).read_text()
        )
        for s in (0, 1)
    ]
    assert summaries[0]["fingerprint"] == summaries[1]["fingerprint"]
    assert (summaries[0]["budget"], summaries[0]["frames"], summaries[0]["replicate"]) == (
        256,
        256,
        0,
    )
    assert summaries[0]["source_run"] == "../../../source/seed0"
    assert summaries[0]["config"]["curriculum"]["transfer_ppo"] == {"normalize_advantage": True}
    source = json.loads(
        (tmp_path / "exported" / "sparse" / "source" / "seed0" / "summary.json").read_text()
    )
    assert source["budget"] == 128 and source["fingerprint"]
    make_report(tmp_path / "exported", tmp_path / "out", n_resamples=20)
    assert (tmp_path / "out" / "results.csv").exists()

    train(runs / "b" / "seed0", cache, "curriculum.transfer_ppo.normalize_advantage=false")
    with pytest.raises(
        RunsRefused, match="differing in curriculum.transfer_ppo.normalize_advantage"
    ):
        make_report(runs, tmp_path / "mixed", n_resamples=20)
