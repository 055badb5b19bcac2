"""The paper's experiment: source stage of a method, best seed, transfer with plain PPO.

``python -m infodist.train method=M env=E``:
- E is the source env (``curriculum.source``): one run of M, in the job dir.
- E is a target: M's source stage on the source env for ``curriculum.source_seeds`` seeds
  (replicate ``curriculum.replicate`` = r: seeds r*n .. r*n + n - 1)
  (cached and shared between jobs), the best seed (highest greedy source success, then
  fewest frames to the threshold) is loaded into plain PPO on E for
  ``curriculum.transfer_frames``, with greedy evaluation every ``curriculum.eval_every``.
  ``method.source_stage: false`` (random) trains E from scratch. ``stage=source`` or
  ``stage=transfer`` runs one half.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from infodist.errors import InfodistError
from infodist.runs.files import CHECKPOINT_NAME, SOURCES_NAME, SUMMARY_NAME, atomic_write_text
from infodist.stages.cache import CONF_DIR, cached_stage, prepare, stage_dir, with_method


def source_frames(cfg: DictConfig) -> int:
    """The source stage's budget: the method's own ``source_frames`` when it sets one (a
    baseline given another method's total env frames: sparse_matched), else the
    curriculum's."""
    own = cfg.method.get("source_frames")
    return int(cfg.curriculum.source_frames if own is None else own)


def source_backend(cfg: DictConfig) -> str:
    """``curriculum.source_backend``, or the job's own ``env.backend`` when it is null."""
    chosen = cfg.curriculum.get("source_backend")
    return str(chosen) if chosen is not None else cfg.env.get("backend", "gym")


def source_config(cfg: DictConfig, seed: int) -> DictConfig:
    """Method M on the source env with ``seed``: the cacheable source stage."""
    env = OmegaConf.load(CONF_DIR / "env" / f"{cfg.curriculum.source}.yaml")
    env.full_obs = cfg.env.full_obs
    env.backend = source_backend(cfg)
    source = OmegaConf.merge(cfg, {"seed": seed, "total_frames": source_frames(cfg)})
    OmegaConf.update(source, "env", env, merge=False)
    if cfg.curriculum.source_analysis:
        OmegaConf.update(source, "analysis.visitation", True)
        OmegaConf.update(source, "analysis.feature_rank_every", cfg.curriculum.analysis_every)
    return source


def best_source(summaries: list[dict[str, Any]]) -> dict[str, Any]:
    """Highest greedy success, then fewest frames to the threshold, then lowest seed."""

    def rank(summary: dict[str, Any]) -> tuple[float, float, int]:
        frames = summary.get("frames_to_threshold")
        return (-summary["final_success"], math.inf if frames is None else frames, summary["seed"])

    return min(summaries, key=rank)


def source_seeds(cfg: DictConfig) -> list[int]:
    """The seeds of the job's source selection: replicate r holds seeds r*n .. r*n + n - 1."""
    n, replicate = int(cfg.curriculum.source_seeds), int(cfg.curriculum.get("replicate", 0))
    return list(range(replicate * n, (replicate + 1) * n))


def run_sources(cfg: DictConfig, train: bool) -> list[dict[str, Any]]:
    """Summaries (with ``run_dir``) of every source seed; trains missing ones if ``train``."""
    summaries = []
    for seed in source_seeds(cfg):
        stage_cfg = source_config(cfg, seed)
        run_dir = cached_stage(stage_cfg, "sources") if train else stage_dir(stage_cfg, "sources")
        path = run_dir / SUMMARY_NAME
        if not path.exists():
            raise InfodistError(
                f"stage=transfer needs the source stage of method={cfg.method.name} seed={seed} "
                f"on {cfg.curriculum.source}, which is not in the cache ({run_dir}); run "
                "stage=source (or stage=all) first"
            )
        summaries.append({**json.loads(path.read_text()), "run_dir": str(run_dir.resolve())})
    return summaries


def transfer_config(cfg: DictConfig, init_from: str | None) -> DictConfig:
    """Plain PPO on the target env, initialised from the chosen source weights."""
    budgets = cfg.curriculum.transfer_budgets
    return with_method(
        cfg,
        "sparse",
        **cfg.curriculum.transfer_ppo,
        total_frames=budgets.get(cfg.env.name, cfg.curriculum.transfer_frames),
        init_from=init_from,
        eval={
            "every_frames": cfg.curriculum.eval_every,
            "episodes": cfg.curriculum.eval_episodes,
            "at_start": True,
        },
        analysis={"visitation": False, "feature_rank_every": 0},
    )


@dataclass
class Job:
    """What one job trains: a prepared config and the labels its summary gets (a
    ``Trainer``'s arguments), or, for a job that only makes its sources, its result."""

    cfg: DictConfig | None
    summary_extra: dict[str, Any] | None = None
    result: dict[str, Any] | None = None


def plan_job(cfg: DictConfig) -> Job:
    """Everything a job does before its one training run: the source stages (cached; trained
    here when ``stage`` allows), the best source, the transfer's config. The population
    launcher plans every job of a sweep this way, then trains the runs together."""
    if cfg.env.name == cfg.curriculum.source:
        return Job(prepare(cfg))
    run_dir = Path(cfg.run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    source: dict[str, Any] | None = None
    if cfg.method.source_stage:
        sources = run_sources(cfg, train=cfg.stage in ("source", "all"))
        source = best_source(sources)
        atomic_write_text(
            run_dir / SOURCES_NAME, json.dumps({"best": source, "all": sources}, indent=2)
        )
    if cfg.stage == "source":
        return Job(
            None, result={"stage": "source", "method": cfg.method.name, "best_source": source}
        )
    extra = {
        "method": cfg.method.name,
        "stage": "transfer",
        "source_env": cfg.curriculum.source if source else None,
        "source_run": source["run_dir"] if source else None,
        "source_seed": source["seed"] if source else None,
        "source_success": source["final_success"] if source else None,
        "replicate": int(cfg.curriculum.get("replicate", 0)),
        "source_seeds": source_seeds(cfg) if source else None,
    }
    init_from = str(Path(source["run_dir"]) / CHECKPOINT_NAME) if source else None
    return Job(prepare(transfer_config(cfg, init_from)), summary_extra=extra)


def run_curriculum(cfg: DictConfig) -> dict[str, Any]:
    from infodist.loop.trainer import Trainer  # here: planning (plan_job) needs no torch

    job = plan_job(cfg)
    if job.cfg is None:
        return job.result or {}
    return Trainer(job.cfg, summary_extra=job.summary_extra).train()
