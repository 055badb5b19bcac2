"""The stage layer: a content-addressed cache of finished training stages, shared between
jobs, and the hand-over of what a method or analysis declares it needs.

A stage is identified by the parts of its config that change its result; concurrent jobs
(a Hydra sweep over six targets) take a file lock, so each source run or teacher is
trained once, and a job killed mid-stage leaves a resumable checkpoint for the next one.

``prepare(cfg)`` produces a config's declared artefacts *before* its ``Trainer`` exists (a
method's ``needs:`` block, e.g. InfODist's teacher or JSRL's guide, and the feature-rank
expert) and fills their paths into the config, so no method or analysis builds a trainer
or reaches into the cache, and no ``Trainer`` is built inside another's construction.
Torch (the trainer, the checkpoint loader) is imported only where a stage is trained or a
checkpoint read whole: the population launcher plans a sweep of cached or stage-free jobs
without it, while its workers import it (``infodist.launcher``).
"""

from __future__ import annotations

import copy
import hashlib
import json
from pathlib import Path

from filelock import FileLock
from omegaconf import DictConfig, OmegaConf

from infodist.config import CONF_DIR
from infodist.errors import CheckpointError, ConfigError
from infodist.runs.files import CHECKPOINT_NAME, SUMMARY_NAME, read_meta
from infodist.runs.keys import comparable_config

#: The ``stage`` a cached run's summary.json reports (infodist.report reads it).
STAGE_OF_KIND = {"sources": "source", "teachers": "teacher"}


#: Evaluation settings a stage's summary depends on: ``final_success`` (episodes) and
#: ``frames_to_threshold`` (threshold, period, whether frame 0 is evaluated), by which the
#: curriculum ranks source seeds. A resume may change them; a cached stage may not.
SUMMARY_EVAL_KEYS = ("episodes", "success_threshold", "every_frames", "at_start")


#: Bumped whenever a code change alters what a stage computes from the same config, so that
#: stages cached by older code are retrained rather than silently reused.
#: 2: GAE bootstraps on ``V(s')`` at every step (infodist.loop.ppo.make_gae, shifted=False).
RESULTS_VERSION = 2


def stage_key(cfg: DictConfig) -> str:
    """Stable hash of everything that changes a stage's result (not logging or I/O paths)."""
    payload = comparable_config(cfg)
    payload["results_version"] = RESULTS_VERSION
    payload["total_frames"] = int(cfg.total_frames)
    payload["eval"] = {key: cfg.eval[key] for key in SUMMARY_EVAL_KEYS}
    blob = json.dumps(payload, sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def stage_dir(cfg: DictConfig, kind: str) -> Path:
    return (
        Path(cfg.cache_dir)
        / kind
        / f"{cfg.method.name}-{cfg.env.name}-seed{cfg.seed}-{stage_key(cfg)}"
    )


def finished_stage(run_dir: Path, cfg: DictConfig) -> bool:
    """``run_dir`` holds this stage, finished: its summary, and a readable checkpoint of the
    same method, env and seed trained for ``cfg.total_frames``. A summary without such a
    checkpoint (deleted, corrupt, another run's copied in) is dropped, so the stage is trained
    (or resumed) again. The rest of the config is the directory's name (``stage_key``).
    The checkpoint's metadata record answers without loading it; a checkpoint written
    before the record existed (or one the record no longer describes) is loaded."""
    summary = run_dir / SUMMARY_NAME
    if not summary.exists():
        return False
    checkpoint = run_dir / CHECKPOINT_NAME
    described = read_meta(checkpoint)
    if described is None:
        described = checkpoint_description(checkpoint)
    if described is not None:
        same = (described["method"], described["env"], described["seed"]) == (
            cfg.method.name,
            cfg.env.name,
            cfg.seed,
        )
        if same and int(described.get("frames", 0)) >= int(cfg.total_frames):
            return True
    summary.unlink()
    return False


def checkpoint_description(checkpoint: Path) -> dict | None:
    """Method, env, seed and frames of a checkpoint, read by loading it (None: unreadable,
    and an unreadable file is kept aside, never resumed from)."""
    from infodist.loop.checkpoint import load_checkpoint

    try:
        state = load_checkpoint(checkpoint)
    except CheckpointError:
        if checkpoint.exists():
            checkpoint.replace(checkpoint.with_suffix(".pt.corrupt"))
        return None
    saved = state["config"]
    return {
        "method": saved["method"]["name"],
        "env": saved["env"]["name"],
        "seed": saved["seed"],
        "frames": state.get("frames", 0),
    }


def cached_stage(cfg: DictConfig, kind: str) -> Path:
    """Run (or resume, or reuse) the stage ``cfg`` describes; returns its run directory.

    Training a stage in-process reseeds and draws from the global RNGs; they are restored
    afterwards, so a caller's run is the same whether the stage was cached or trained.
    """
    run_dir = stage_dir(cfg, kind)
    run_dir.mkdir(parents=True, exist_ok=True)
    with FileLock(str(run_dir / ".lock")):
        if not finished_stage(run_dir, cfg):
            from infodist.loop.checkpoint import preserved_rng
            from infodist.loop.trainer import Trainer

            stage_cfg = OmegaConf.merge(cfg, {"run_dir": str(run_dir), "progress": False})
            with preserved_rng():
                extra = {"stage": STAGE_OF_KIND.get(kind, kind)}
                Trainer(prepare(stage_cfg), summary_extra=extra).train()
    return run_dir


def prepare(cfg: DictConfig) -> DictConfig:
    """``cfg`` with every artefact it declares produced (cached) and its path filled in.

    A method's ``needs`` block names, per artefact, the frames to train it for, the method
    key its checkpoint path goes to when that key is null (``into``) and the method settings
    under which it is not needed (``unless``); ``analysis.feature_rank_every`` needs the
    vanilla-RL expert (``analysis.expert_checkpoint``). The global RNG streams are restored
    after each production, so a run is the same whether its artefacts were cached.
    """
    cfg = copy.deepcopy(cfg)
    for name, need in (cfg.method.get("needs") or {}).items():
        if name != "teacher":
            raise ConfigError(
                f"method {cfg.method.name!r} needs {name!r}, which the stage layer cannot "
                "produce (it makes: teacher)"
            )
        unless = need.get("unless") or {}
        if any(cfg.method.get(key) == value for key, value in unless.items()):
            continue
        if cfg.method.get(need.into) is None:
            path = cached_teacher(cfg, int(need.frames))
            OmegaConf.update(cfg, f"method.{need.into}", str(path))
    if cfg.analysis.feature_rank_every and not cfg.analysis.get("expert_checkpoint"):
        from infodist.loop.checkpoint import preserved_rng

        with preserved_rng():
            expert = cached_stage(expert_config(cfg), "teachers")
        OmegaConf.update(cfg, "analysis.expert_checkpoint", str(expert / CHECKPOINT_NAME))
    return cfg


def expert_config(cfg: DictConfig) -> DictConfig:
    """The vanilla-RL expert's stage: sparse PPO on ``analysis.expert_env``, analysis off."""
    env = OmegaConf.load(CONF_DIR / "env" / f"{cfg.analysis.expert_env}.yaml")
    env.full_obs = cfg.env.full_obs
    env.backend = cfg.env.get("backend", "gym")
    expert = with_method(
        cfg,
        "sparse",
        seed=int(cfg.analysis.expert_seed),
        total_frames=int(cfg.analysis.expert_frames),
        init_from=None,
        analysis={"visitation": False, "feature_rank_every": 0, "expert_checkpoint": None},
    )
    OmegaConf.update(expert, "env", env, merge=False)
    return expert


def with_method(cfg: DictConfig, method: str, **overrides) -> DictConfig:
    """``cfg`` with its method group swapped for ``conf/method/<method>.yaml``."""
    method_cfg = OmegaConf.load(CONF_DIR / "method" / f"{method}.yaml")
    merged = OmegaConf.merge(cfg, overrides)
    OmegaConf.update(merged, "method", method_cfg, merge=False)
    return merged


def cached_teacher(cfg: DictConfig, frames: int) -> Path:
    """Checkpoint of a plain-PPO ("sparse") agent on ``cfg.env`` trained for ``frames``."""
    # Analysis off and no init: the teacher of seed s is one cached run for every method
    # (and, for seed 0, the same run as the feature-rank expert).
    teacher_cfg = with_method(
        cfg,
        "sparse",
        total_frames=int(frames),
        init_from=None,
        analysis={"visitation": False, "feature_rank_every": 0, "expert_checkpoint": None},
    )
    return cached_stage(teacher_cfg, "teachers") / CHECKPOINT_NAME
