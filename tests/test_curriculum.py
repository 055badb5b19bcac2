"""Source cache, best-seed choice, weight transfer, stage selection, Hydra sweeps."""

from __future__ import annotations

import csv
import json

import pytest
from omegaconf import OmegaConf

from infodist.config import compose
from infodist.errors import InfodistError
from infodist.loop.checkpoint import load_checkpoint
from infodist.loop.evaluation import evaluate_greedy
from infodist.loop.policy import load_policy
from infodist.loop.trainer import Trainer
from infodist.runs.files import CHECKPOINT_NAME, read_summary
from infodist.stages.cache import cached_stage
from infodist.stages.curriculum import (
    best_source,
    run_curriculum,
    source_config,
    transfer_config,
)
from tests.conftest import run_module

CURRICULUM = (
    "curriculum.source_seeds=2",
    "curriculum.source_frames=256",
    "curriculum.transfer_frames=256",
    "curriculum.transfer_budgets.multiroom_ball=256",
    "curriculum.eval_every=128",
    "curriculum.source_analysis=false",
)


def test_source_cache_hit_and_miss(make_cfg, tmp_path):
    cfg = make_cfg(f"cache_dir={tmp_path / 'cache'}")
    first = cached_stage(cfg, "sources")
    stamp = (first / "summary.json").stat().st_mtime_ns
    again = cached_stage(make_cfg(f"cache_dir={tmp_path / 'cache'}"), "sources")
    assert again == first
    assert (first / "summary.json").stat().st_mtime_ns == stamp, "a cache hit must not retrain"
    changed = cached_stage(make_cfg(f"cache_dir={tmp_path / 'cache'}", "lr=3e-4"), "sources")
    assert changed != first
    logging_only = cached_stage(
        make_cfg(f"cache_dir={tmp_path / 'cache'}", "logger=tensorboard"), "sources"
    )
    assert logging_only == first, "logging does not change what a stage computes"


def test_best_source_prefers_success_then_speed():
    runs = [
        {"seed": 0, "final_success": 0.95, "frames_to_threshold": 90_000},
        {"seed": 1, "final_success": 0.97, "frames_to_threshold": 120_000},
        {"seed": 2, "final_success": 0.97, "frames_to_threshold": 100_000},
        {"seed": 3, "final_success": 0.97, "frames_to_threshold": None},
    ]
    assert best_source(runs)["seed"] == 2


def test_transfer_starts_from_the_best_source_policy(make_cfg, tmp_path):
    cache = tmp_path / "cache"
    cfg = make_cfg("env=multiroom_ball", f"cache_dir={cache}", *CURRICULUM)
    summary = run_curriculum(cfg)
    assert summary["stage"] == "transfer" and summary["source_seed"] in (0, 1)
    sources = json.loads((tmp_path / "run" / "sources.json").read_text())
    assert len(sources["all"]) == 2
    with open(tmp_path / "run" / "metrics.csv", newline="") as handle:
        first = next(csv.DictReader(handle))
    assert first["update"] == "0" and first["frames"] == "0"
    policy = load_policy(summary["source_run"])
    direct = evaluate_greedy(policy.act, "multiroom_ball", cfg.eval.episodes, cfg.seed)
    assert float(first["eval/success"]) == direct["success_rate"]
    assert float(first["eval/length"]) == direct["mean_length"]
    # The source stage ran on the source env with the curriculum's seeds and budget.
    source_cfg = OmegaConf.create(
        json.loads(json.dumps(OmegaConf.to_container(source_config(cfg, 1))))
    )
    assert source_cfg.env.name == "multiroom_n2" and source_cfg.seed == 1


def test_a_replicate_selects_from_its_own_source_seeds(make_cfg, tmp_path):
    """Replicate r of a best-of-2 selection trains and ranks seeds 2r and 2r + 1 only."""
    cfg = make_cfg(
        "env=multiroom_ball",
        f"cache_dir={tmp_path / 'cache'}",
        *CURRICULUM,
        "curriculum.replicate=1",
    )
    summary = run_curriculum(cfg)
    sources = json.loads((tmp_path / "run" / "sources.json").read_text())
    assert [s["seed"] for s in sources["all"]] == [2, 3]
    assert summary["replicate"] == 1 and summary["source_seeds"] == [2, 3]
    assert summary["source_seed"] in (2, 3)


def test_a_negative_replicate_is_refused(make_cfg):
    from infodist.config import validate
    from infodist.errors import ConfigError

    with pytest.raises(ConfigError, match="curriculum.replicate=-1"):
        validate(make_cfg("curriculum.replicate=-1"))


def test_stage_transfer_needs_cached_sources(make_cfg, tmp_path):
    cfg = make_cfg("env=multiroom_ball", "stage=transfer", f"cache_dir={tmp_path}", *CURRICULUM)
    with pytest.raises(InfodistError, match="stage=source"):
        run_curriculum(cfg)


def test_random_method_trains_the_target_from_scratch(make_cfg, tmp_path):
    from infodist.config import CONF_DIR

    if not (CONF_DIR / "method" / "random.yaml").exists():
        pytest.skip("method=random is not configured yet")
    cfg = make_cfg("method=random", "env=multiroom_ball", f"cache_dir={tmp_path}", *CURRICULUM)
    summary = run_curriculum(cfg)
    assert summary["source_run"] is None and summary["method"] == "random"
    assert not (tmp_path / "sources").exists()


def test_multirun_sweep_of_two_tiny_jobs(tmp_path):
    result = run_module(
        "infodist.train",
        "-m",
        "seed=0,1",
        "num_envs=4",
        "num_steps=32",
        "minibatch_size=64",
        "epochs=1",
        "total_frames=128",
        "eval.episodes=2",
        "eval.every_frames=0",
        "progress=false",
        f"hydra.sweep.dir={tmp_path}",
    )
    assert result.returncode == 0, result.stderr[-2000:]
    summaries = sorted(tmp_path.glob("**/summary.json"))
    assert len(summaries) == 2
    assert {json.loads(p.read_text())["seed"] for p in summaries} == {0, 1}
    assert all("sparse/multiroom_n2" in str(p) for p in summaries)


def test_transfer_budgets_and_ppo_overrides(make_cfg):
    from infodist.stages.curriculum import transfer_config

    cfg = make_cfg(
        "env=multiroom_key",
        "curriculum.transfer_budgets.multiroom_key=4096",
        "init_from=null",
    )
    transfer = transfer_config(cfg, "/some/checkpoint.pt")
    assert transfer.total_frames == 4096
    assert transfer.normalize_advantage and not cfg.normalize_advantage
    assert transfer.method.name == "sparse" and transfer.init_from == "/some/checkpoint.pt"
    assert transfer.eval.at_start
    # a target without a per-target budget takes transfer_frames; a transfer_ppo entry can
    # be switched back to the source's setting
    other = transfer_config(
        make_cfg(
            "env=multiroom_n1",
            "curriculum.transfer_frames=999",
            "curriculum.transfer_ppo.normalize_advantage=false",
        ),
        None,
    )
    assert other.total_frames == 999 and not other.normalize_advantage


def test_transfer_initial_weights_are_the_best_sources_checkpoint(make_cfg, tmp_path, monkeypatch):
    """Three sources with known summaries (the best in the middle, so neither "first" nor
    "last" passes): the transfer model starts from exactly that checkpoint's weights."""
    import torch

    import infodist.stages.curriculum as curriculum

    runs = []
    for seed in range(3):
        run_dir = tmp_path / f"source{seed}"
        Trainer(make_cfg(f"seed={seed}", run_dir=run_dir)).train()
        runs.append(run_dir)
    fake = [
        {"seed": 0, "final_success": 0.90, "frames_to_threshold": None},
        {"seed": 1, "final_success": 0.97, "frames_to_threshold": 60_000},
        {"seed": 2, "final_success": 0.97, "frames_to_threshold": 80_000},
    ]
    for summary, run_dir in zip(fake, runs, strict=True):
        summary["run_dir"] = str(run_dir)
    monkeypatch.setattr(curriculum, "run_sources", lambda cfg, train: fake)
    initial = {}

    class Recording(Trainer):
        def __init__(self, cfg, **kwargs):
            super().__init__(cfg, **kwargs)
            initial.update({k: v.clone() for k, v in self.model.state_dict().items()})

    monkeypatch.setattr("infodist.loop.trainer.Trainer", Recording)  # run_curriculum's
    cfg = make_cfg("env=multiroom_ball", f"cache_dir={tmp_path / 'cache'}", *CURRICULUM)
    summary = run_curriculum(cfg)
    assert summary["source_seed"] == 1 and summary["source_run"] == str(runs[1])
    expected = load_checkpoint(runs[1] / CHECKPOINT_NAME)["model"]
    assert initial.keys() == expected.keys()
    for key, value in expected.items():
        torch.testing.assert_close(initial[key], value, rtol=0, atol=0, msg=key)
    other = load_checkpoint(runs[2] / CHECKPOINT_NAME)["model"]
    assert any(not torch.equal(other[k], expected[k]) for k in expected), "sources must differ"
    recorded = json.loads((tmp_path / "run" / "sources.json").read_text())
    assert recorded["best"]["seed"] == 1 and len(recorded["all"]) == 3


@pytest.mark.parametrize("analysis", [True, False])
def test_a_source_stage_is_the_method_on_the_source_env_with_the_curriculum_analyses(
    make_cfg, analysis
):
    """The source stage keeps the target's observation kind, trains for the curriculum's
    source budget and logs the Fig. 5 analyses only when ``curriculum.source_analysis``."""
    cfg = make_cfg(
        "method=explore",
        "env=multiroom_key",
        "env.full_obs=true",
        "curriculum.source_frames=4096",
        "curriculum.analysis_every=1024",
        f"curriculum.source_analysis={str(analysis).lower()}",
    )
    source = source_config(cfg, 2)
    assert (source.env.name, source.env.full_obs) == ("multiroom_n2", True)
    assert (source.seed, source.total_frames, source.method.name) == (2, 4096, "explore")
    assert source.analysis.visitation is analysis
    assert source.analysis.feature_rank_every == (1024 if analysis else 0)


def test_a_methods_own_source_budget_replaces_the_curriculums(make_cfg, tmp_path):
    """sparse_matched's source stage trains method.source_frames (InfODist's total env
    frames), every other method curriculum.source_frames: 512 against 256 here, trained."""
    cache = f"cache_dir={tmp_path / 'cache'}"
    plain = make_cfg("method=sparse", "env=multiroom_key", cache, *CURRICULUM)
    matched = make_cfg(
        "method=sparse_matched", "env=multiroom_key", cache, *CURRICULUM, "method.source_frames=512"
    )
    assert source_config(plain, 0).total_frames == 256
    stage = source_config(matched, 0)
    assert (stage.total_frames, stage.method.name, stage.env.name) == (
        512,
        "sparse_matched",
        "multiroom_n2",
    )
    assert read_summary(cached_stage(stage, "sources"))["frames"] == 512
    assert transfer_config(matched, None).total_frames == transfer_config(plain, None).total_frames


def test_sparse_matched_defaults_to_infodists_total_env_frames():
    """Student + teacher (both rounded up to whole 2,048-frame batches) + ~25k demonstration
    frames (scripts/demo_frames.py: 24,985 and 25,860 on seeds 0 and 1), whole batches."""
    batch = 2048

    def trained(frames: int) -> int:
        return -(-frames // batch) * batch

    infodist = compose(["method=infodist", "env=multiroom_key", "run_dir=/tmp/unused"])
    matched = compose(["method=sparse_matched", "env=multiroom_key", "run_dir=/tmp/unused"])
    spent = (
        trained(source_config(infodist, 0).total_frames)
        + trained(infodist.method.teacher_frames)
        + 25_000
    )
    budget = source_config(matched, 0).total_frames
    assert budget % batch == 0 and abs(budget - spent) <= 0.005 * spent
    assert matched.method.loss == compose(["method=sparse", "run_dir=/tmp/u"]).method.loss


def test_sources_may_train_on_another_backend_than_the_transfer(make_cfg):
    """curriculum.source_backend=gym keeps the source stages on gym while the transfer runs
    on the batched engine; null (the default, and study2's) follows the job."""
    split = make_cfg("env=multiroom_key", "env.backend=batched", "curriculum.source_backend=gym")
    assert source_config(split, 0).env.backend == "gym"
    assert transfer_config(split, None).env.backend == "batched"
    same = make_cfg("env=multiroom_key", "env.backend=batched")
    assert source_config(same, 0).env.backend == "batched"
