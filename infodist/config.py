"""The typed top-level config and its range checks.

Hydra checks types against this schema (``lr=abc`` fails naming the key and the type it
needs); ``validate`` checks ranges, so a bad value fails before any work starts.
"""

from __future__ import annotations

import os
import shutil
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING, DictConfig

from infodist.devices import check_device
from infodist.errors import ConfigError
from infodist.loop.ppo_config import PPOConfig
from infodist.runs.files import SOURCE_ENV


@dataclass
class EvalConfig:
    """Greedy evaluation on fresh layouts (seeds never used for training)."""

    episodes: int = 200  # layouts in the final evaluation and in each periodic one
    every_frames: int = 20_480  # periodic greedy evaluation; 0 disables it
    num_envs: int = 20  # envs stepped in lockstep while evaluating
    success_threshold: float = 0.9  # summary reports the first frame count reaching it
    at_start: bool = False  # also evaluate before the first update (transfer runs do)


@dataclass
class AnalysisConfig:
    """The paper's Figure 5 measurements, logged to metrics.csv while training."""

    visitation: bool = False  # count visits to a random off-path cell of room 0 per episode
    feature_rank_every: int = 0  # frames between feature-rank measurements; 0 = off
    feature_rank_states: int = 1024  # fixed expert states the rank is measured on
    expert_env: str = "multiroom_n2"  # the vanilla-RL expert (sparse PPO) providing them
    expert_frames: int = 200_000
    expert_seed: int = 0  # one expert for every method and seed: same inputs for all
    expert_checkpoint: str | None = (
        None  # filled by the stage layer (infodist.stages.cache.prepare)
    )
    hooks: list[Any] = field(default_factory=list)  # conf/analysis/: what measures the flags


@dataclass
class CurriculumConfig:
    """Source stage on ``source`` for ``source_seeds`` seeds, best seed -> plain PPO.

    A job composes its values from the config group ``conf/curriculum/`` (default ``study``:
    the measured protocol; ``curriculum=paper``: the full-scale budgets). The scalar defaults
    here are the protocol's too (a test pins them to study.yaml); the dicts start empty, so a
    group that sets ``transfer_budgets: {}`` really has none.
    """

    source: str = SOURCE_ENV
    source_seeds: int = 3
    # Replicate r draws its source seeds r*source_seeds .. (r+1)*source_seeds - 1 (teachers and
    # guides are seeded by their source seed): independent best-of-n selections of one method
    replicate: int = 0
    source_frames: int = 200_000  # budget of each source run (a method's source_frames wins)
    # env.backend of the source stages (and their teachers); null = the job's env.backend.
    # The source analyses and JSRL's roll-in run only on the gym envs, so a study that
    # transfers on the batched engine keeps its sources on gym (results/study2/PLAN.md)
    source_backend: str | None = None
    transfer_frames: int = 300_000  # budget of the transfer run on a target not in the next
    # per-target budgets that replace transfer_frames, e.g. {multiroom_key: 1000000}
    transfer_budgets: dict[str, int] = field(default_factory=dict)
    eval_every: int = 25_000  # greedy evaluation period during transfer
    eval_episodes: int = 100  # fresh layouts per evaluation during transfer
    # PPO hyper-parameters of the transfer stage that differ from the source's; empty = the
    # same plain PPO as the source stage
    transfer_ppo: dict[str, Any] = field(default_factory=dict)
    source_analysis: bool = True  # log feature rank and visitation in source stages
    analysis_every: int = 20_480  # feature-rank period in source stages


@dataclass
class CheckpointConfig:
    # atomic checkpoint period in PPO updates (also written at the end); its cost with
    # InfODist's buffers: docs/benchmarks.md
    every_updates: int = 50


@dataclass
class TrainConfig(PPOConfig):
    """Everything ``python -m infodist.train`` reads; PPO fields are inherited flat."""

    seed: int = 0  # seeds torch, numpy and every env's first layout
    total_frames: int = 200_000  # env frames of this stage (summed over envs)
    num_envs: int = 16  # envs stepped in lockstep per collection step
    num_steps: int = 128  # rollout length per env per PPO iteration
    num_workers: int = 1  # env worker processes (1 = step envs in the training process)
    # Pipelined collection: the envs step in num_workers processes, 2 shards each, and the
    # training process computes one shard's actions while another steps. Same batches;
    # when it pays: docs/benchmarks.md.
    pipeline: bool = False
    # intra-op threads; 0 = one per core. 1 by default: more threads slow a job down badly
    # when another job shares the cores, as in sweeps (docs/benchmarks.md)
    torch_threads: int = 1
    fast_rollout: bool = True  # numpy collection loop; False = TorchRL's Collector (same data)
    # Collect the next batch in a worker process while PPO updates on this one, with the
    # policy one update old: changes the algorithm, so off (infodist/loop/async_rollout.py)
    async_collection: bool = False
    # env.backend=batched: processes generating the run's layouts ahead of time (the same
    # layouts, off the stepping core; a gym reset costs ~1 ms, a tenth of an iteration).
    # auto: 1 where a core is free beside torch_threads, the job is not one of a launcher's
    # parallel jobs, and the run is long enough to repay the worker's start (>= 50k frames);
    # else 0 (infodist.loop.build.layout_workers)
    layout_workers: Any = "auto"
    # env.backend=batched: run the engine's transition as one torch.compile'd graph (on CPU
    # needs a C++ compiler; the first step compiles, ~10-20 s, cached on disk for later
    # runs). The same transitions (tests/test_batched_env.py); pays on long runs
    # (docs/benchmarks.md). Population runs share their leader's.
    compile_env: bool = False
    # torch device of the whole loop: policy, PPO and, with env.backend=batched, the envs
    # (cpu, cuda, cuda:1, mps, ...); the gym backend's envs stay on the CPU
    device: str = "cpu"
    # auto: a tqdm bar on a terminal, plain lines (no \r) otherwise; bar | lines | off
    progress: str = "auto"
    raw_fps_frames: int = 16_384  # random-action frames timed first (summary: fps_over_raw)
    run_dir: str = "."  # filled in by Hydra with the job's output directory
    cache_dir: str = "cache"  # finished teachers / source stages shared between jobs
    init_from: str | None = None  # checkpoint whose model weights initialise this stage
    stage: str = (
        "all"  # source | transfer | all (for a target env; see infodist/stages/curriculum.py)
    )
    eval: EvalConfig = field(default_factory=EvalConfig)
    checkpoint: CheckpointConfig = field(default_factory=CheckpointConfig)
    analysis: AnalysisConfig = field(default_factory=AnalysisConfig)
    curriculum: CurriculumConfig = field(default_factory=CurriculumConfig)
    method: Any = MISSING
    env: Any = MISSING
    logger: Any = MISSING


STAGES = ("source", "transfer", "all")


def register_schema() -> None:
    ConfigStore.instance().store(name="base_schema", node=TrainConfig)


def ppo_config(cfg: DictConfig) -> PPOConfig:
    """The PPO hyper-parameters of a composed config."""
    return PPOConfig(**{f.name: cfg[f.name] for f in fields(PPOConfig)})


def _require(ok: bool, key: str, value: Any, allowed: str) -> None:
    if not ok:
        raise ConfigError(f"invalid value {key}={value!r}: {key} must be {allowed}")


#: ``progress`` values, and the booleans older command lines pass (true = auto, false = off).
PROGRESS_MODES = ("auto", "bar", "lines", "off")
_PROGRESS_ALIASES = {"true": "auto", "false": "off"}


def progress_mode(value: object) -> str:
    mode = _PROGRESS_ALIASES.get(str(value).lower(), str(value).lower())
    if mode not in PROGRESS_MODES:
        raise ConfigError(
            f"invalid value progress={value!r}: progress must be one of "
            f"{', '.join(PROGRESS_MODES)} (or true/false)"
        )
    return mode


#: ``env.backend`` values: gymnasium envs stepped one by one, or the batched tensor engine.
ENV_BACKENDS = ("gym", "batched")


def cpp_compiler() -> str | None:
    """The C++ compiler torch.compile's CPU backend would find, if any."""
    names = [os.environ.get("CXX", ""), "g++", "c++", "clang++"]
    return next((path for name in names if name and (path := shutil.which(name))), None)


def check_method_source_frames(value: Any) -> None:
    """A method's own source budget (``method.source_frames``, e.g. sparse_matched's) is
    null (the curriculum's) or a positive integer; the method node is untyped (``Any``), so
    Hydra lets ``abc`` or ``1.5`` through and this is the only check."""
    ok = value is None or (isinstance(value, int) and not isinstance(value, bool) and value > 0)
    _require(
        ok,
        "method.source_frames",
        value,
        "a positive integer (env frames of the method's source stage; null: "
        "curriculum.source_frames)",
    )


def validate(cfg: DictConfig) -> None:
    """Range checks that the type schema cannot express."""
    progress_mode(cfg.progress)
    backend = cfg.env.get("backend", "gym")
    _require(backend in ENV_BACKENDS, "env.backend", backend, f"one of {', '.join(ENV_BACKENDS)}")
    check_device(cfg.device)
    if backend == "gym" and cfg.device != "cpu":
        raise ConfigError(
            f"device={cfg.device} needs env.backend=batched: the gym backend's envs step numpy "
            "arrays on the CPU"
        )
    if backend == "batched" and (cfg.num_workers > 1 or cfg.pipeline):
        raise ConfigError(
            f"num_workers={cfg.num_workers}, pipeline={cfg.pipeline} apply to env.backend=gym: "
            "the batched engine steps every env in the training process"
        )
    compile_env = bool(cfg.get("compile_env", False))
    if compile_env and backend != "batched":
        raise ConfigError(
            "compile_env=true compiles the batched engine's step, and this run has "
            f"env.backend={backend}; use env.backend=batched or compile_env=false"
        )
    if compile_env and str(cfg.device).startswith("cpu") and cpp_compiler() is None:
        raise ConfigError(
            "compile_env=true on the CPU needs a C++ compiler for torch.compile (none of "
            "$CXX, g++, c++, clang++ is on PATH); install one or use compile_env=false"
        )
    workers = cfg.get("layout_workers", "auto")
    _require(
        workers == "auto" or (isinstance(workers, int) and workers >= 0),
        "layout_workers",
        workers,
        "auto or an integer >= 0",
    )
    positive_ints = ("total_frames", "num_envs", "num_steps", "num_workers", "epochs")
    for key in positive_ints:
        _require(cfg[key] > 0, key, cfg[key], "a positive integer")
    _require(cfg.minibatch_size > 0, "minibatch_size", cfg.minibatch_size, "a positive integer")
    _require(cfg.torch_threads >= 0, "torch_threads", cfg.torch_threads, ">= 0 (0 = auto)")
    _require(cfg.lr > 0, "lr", cfg.lr, "a positive float")
    _require(cfg.adam_eps > 0, "adam_eps", cfg.adam_eps, "a positive float")
    for key in ("gamma", "gae_lambda"):
        _require(0 <= cfg[key] <= 1, key, cfg[key], "in [0, 1]")
    _require(0 < cfg.clip_epsilon < 1, "clip_epsilon", cfg.clip_epsilon, "in (0, 1)")
    for key in ("entropy_coef", "value_coef"):
        _require(cfg[key] >= 0, key, cfg[key], ">= 0")
    _require(cfg.max_grad_norm > 0, "max_grad_norm", cfg.max_grad_norm, "a positive float")
    shards = cfg.num_workers * (2 if cfg.pipeline else 1)
    _require(
        shards <= cfg.num_envs,
        "num_workers",
        cfg.num_workers,
        f"at most num_envs={cfg.num_envs}" + (" / 2 with pipeline=true" if cfg.pipeline else ""),
    )
    _require(cfg.eval.episodes > 0, "eval.episodes", cfg.eval.episodes, "a positive integer")
    _require(cfg.eval.every_frames >= 0, "eval.every_frames", cfg.eval.every_frames, ">= 0")
    _require(
        cfg.checkpoint.every_updates > 0,
        "checkpoint.every_updates",
        cfg.checkpoint.every_updates,
        "a positive integer",
    )
    _require(cfg.stage in STAGES, "stage", cfg.stage, f"one of {', '.join(STAGES)}")
    _require(
        cfg.curriculum.source_seeds > 0,
        "curriculum.source_seeds",
        cfg.curriculum.source_seeds,
        "a positive integer",
    )
    _require(
        cfg.curriculum.get("replicate", 0) >= 0,
        "curriculum.replicate",
        cfg.curriculum.get("replicate", 0),
        "an integer >= 0",
    )
    for key in ("source_frames", "transfer_frames"):
        _require(
            cfg.curriculum[key] > 0, f"curriculum.{key}", cfg.curriculum[key], "a positive integer"
        )
    source_backend = cfg.curriculum.get("source_backend")
    _require(
        source_backend is None or source_backend in ENV_BACKENDS,
        "curriculum.source_backend",
        source_backend,
        f"null (the job's env.backend) or one of {', '.join(ENV_BACKENDS)}",
    )
    check_method_source_frames(cfg.method.get("source_frames"))
    _require(
        cfg.analysis.feature_rank_every >= 0,
        "analysis.feature_rank_every",
        cfg.analysis.feature_rank_every,
        ">= 0 (0 = off)",
    )


CONF_DIR = Path(__file__).resolve().parent.parent / "conf"


def compose(overrides: list[str] | tuple[str, ...] = ()) -> DictConfig:
    """Compose ``conf/config.yaml`` with overrides outside a Hydra job (tests, notebooks).

    ``run_dir`` resolves through Hydra's runtime, so pass ``run_dir=PATH`` to resolve it.
    """
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    register_schema()
    if GlobalHydra.instance().is_initialized():
        GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return hydra_compose(config_name="config", overrides=list(overrides))
