"""InfODist (paper section 3.2): train a fresh agent on a learned informative reward.

The reward is the progress ``f(s') - f(s) - lambda * U(s')`` of a goal-proximity ensemble
(``infodist.methods.infodist.ensemble``) fitted to a teacher's successful episodes, and kept
up to date online on the student's own states: successful ones regress to
``delta ** (T - (t + 1))``, failed ones to 0 (the paper's loss with student successes added,
goal_prox's ``--pf-with-success``).
The schedule is goal_prox's: pre-train on the expert data, then before each PPO update one
proximity epoch on fresh samples, then recompute the batch's rewards with the refitted ensemble.

:class:`InfODistHook` is the TorchRL-facing adapter: it hands the loop the reward transforms,
feeds the student's finished episodes to a :class:`ProximityTrainer` (``trainer``, which owns
the optimiser, the buffers and the training rounds) and logs. The loop sees only
``TrainingHook`` calls and the batch transforms this hook hands out.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch
from omegaconf import DictConfig
from tensordict import TensorDict, TensorDictBase
from torchrl.envs import Transform

from infodist.envs.vector_env import FULL_GRID_KEY
from infodist.errors import ConfigError
from infodist.loop.checkpoint import rng_state, set_rng_state
from infodist.loop.hooks import TrainContext, TrainingHook
from infodist.loop.models import OBS_KEY
from infodist.methods.infodist.checkpoint import (
    hook_state,
    load_hook_state,
    new_ensemble,
    observation_shape,
)
from infodist.methods.infodist.demonstrations import (
    OracleDemonstrator,
    TeacherDemonstrator,
    collect_demonstrations,
    demonstrations_path,
    load_or_collect,
)
from infodist.methods.infodist.ensemble import ProximityEnsemble
from infodist.methods.infodist.episodes import EpisodeSplitter
from infodist.methods.infodist.settings import InfODistSettings
from infodist.methods.infodist.trainer import ProximityTrainer
from infodist.transforms.informative_reward import (
    ENV_REWARD_KEY,
    PROXIMITY_KEY,
    UNCERTAINTY_KEY,
    ProximityReward,
    UncertaintyPenalty,
)
from infodist.transforms.return_normalization import ReturnNormalization

#: Offset of the pre-training seed from ``cfg.seed`` (the student's streams stay untouched;
#: the ensemble's own is ``checkpoint.ENSEMBLE_SEED``).
PRETRAIN_SEED = 2_000_003


class InfODistHook(TrainingHook):
    """The reward transforms, the demonstrations and the online schedule around a
    :class:`ProximityTrainer` (the ensemble, its optimiser and the student's buffers)."""

    def __init__(
        self,
        settings: InfODistSettings,
        env_name: str,
        full_obs: bool = False,
        seed: int = 0,
        gamma: float = 0.99,
        quality_every_frames: int = 20_480,
        demos_dir: str | Path | None = None,
        backend: str = "gym",
        device: torch.device | str = "cpu",
    ) -> None:
        s = settings
        if s.student_labels == "graph" and not s.full_grid(full_obs):
            raise ConfigError(
                "method.student_labels=graph identifies states by their observation, which "
                "needs the full grid: add method.proximity_obs=full (or use method=infodist_full)"
            )
        self.settings = s
        self.env_name, self.full_obs, self.seed = env_name, full_obs, int(seed)
        # The proximity sees the policy's observation, or the full grid beside a 7x7 view.
        self.full_grid = s.full_grid(full_obs)
        self.obs_key = FULL_GRID_KEY if self.full_grid and not full_obs else OBS_KEY
        # Where oracle demonstrations are cached (a stage-layer path, handed in).
        self.demos_dir = None if demos_dir is None else Path(demos_dir)
        # The env backend the demonstrations are played on (the same dataset either way).
        self.backend, self.device = backend, device
        obs_shape = observation_shape(env_name, self.full_grid)
        self.trainer = ProximityTrainer(s, new_ensemble(s, obs_shape, self.seed), obs_shape)
        self.splitter = EpisodeSplitter(self.obs_key)
        self.normalizer = ReturnNormalization(gamma) if s.reward_norm else None
        self.pretrain_loss: float | None = None
        self._restored = False
        # Reward quality on fixed fresh layouts (infodist.analysis.reward_probe), every
        # ``quality_every_frames`` and before the first update; 0 layouts turns it off.
        self.quality_every_frames = int(quality_every_frames)
        self.next_quality_frames = 0
        self._probe = None

    @classmethod
    def from_config(cls, cfg: DictConfig) -> InfODistHook:
        """The hook of a composed run config: ``cfg.method`` holds the settings; the env,
        seed, discount and evaluation period come from the run, the oracle demonstrations'
        directory from the stage layer's ``cache_dir``."""
        return cls(
            InfODistSettings.from_method(cfg.method),
            env_name=cfg.env.name,
            full_obs=cfg.env.full_obs,
            seed=cfg.seed,
            gamma=cfg.gamma,
            quality_every_frames=cfg.eval.every_frames,
            demos_dir=Path(cfg.cache_dir) / "demos",
            backend=cfg.env.get("backend", "gym"),
            device=cfg.device,
        )

    @property
    def ensemble(self) -> ProximityEnsemble:
        """The proximity ensemble the reward transforms score with (the trainer's)."""
        return self.trainer.ensemble

    # -- TrainingHook ---------------------------------------------------------------------
    def batch_transforms(self) -> list[Transform]:
        """Progress reward, then uncertainty penalty, then (optionally) return normalisation."""
        transforms: list[Transform] = [
            ProximityReward(
                self.ensemble,
                goal_proximity=self.settings.goal_proximity,
                observation_key=self.obs_key,
                discount=self.settings.shaping_discount,
            ),
            UncertaintyPenalty(self.ensemble, lam=self.settings.lam, observation_key=self.obs_key),
        ]
        if self.normalizer is not None:
            transforms.append(self.normalizer)
        return transforms

    def env_observations(self) -> tuple[str, ...]:
        return (FULL_GRID_KEY,) if self.obs_key == FULL_GRID_KEY else ()

    def setup(self, ctx: TrainContext) -> None:
        """Teacher -> demonstrations -> pre-trained ensemble (skipped when resumed).

        Training a teacher re-seeds the global RNGs, so they are saved and restored: the
        student's streams do not depend on whether the teacher was cached.
        """
        saved = rng_state()
        try:
            self.trainer.set_demonstrations(self._load_demonstrations())
            if not self._restored:
                torch.manual_seed(self.seed + PRETRAIN_SEED)
                self.pretrain_loss = self.trainer.pretrain()
        finally:
            set_rng_state(saved)
        self.splitter.reset()

    def on_collected(self, batch: TensorDictBase, ctx: TrainContext) -> dict[str, float]:
        self.add_episodes(batch)
        successes, failures = self.trainer.student_counts()
        metrics: dict[str, float] = {
            "proximity/success_buffer": successes,
            "proximity/failure_buffer": failures,
        }
        if self.pretrain_loss is not None:
            metrics["proximity/pretrain_loss"] = self.pretrain_loss
            self.pretrain_loss = None
        if failures >= self.settings.min_failures:
            metrics.update(self.trainer.update_proximity())
        return metrics

    def before_update(self, batch: TensorDictBase, ctx: TrainContext) -> dict[str, float]:
        """The informative reward the PPO update is about to train on (and, every
        ``quality_every_frames``, how informative it is: ``analysis/reward_*``)."""
        nxt = batch.get("next")
        metrics = {"infodist/reward": float(nxt.get("reward").mean())}
        if self.settings.quality_layouts and ctx.frames >= self.next_quality_frames:
            every = self.quality_every_frames
            self.next_quality_frames = (ctx.frames // every + 1) * every if every else 1 << 62
            metrics.update(self.reward_quality(ctx))
        for key, name in (
            (ENV_REWARD_KEY, "env_reward"),
            (PROXIMITY_KEY, "proximity"),
            (UNCERTAINTY_KEY, "uncertainty"),
        ):
            value = nxt.get(key, None)
            if value is not None:
                metrics[f"infodist/{name}"] = float(value.mean())
        return metrics

    def reward_quality(self, ctx: TrainContext) -> dict[str, float]:
        """The probe's logged metrics for the current ensemble and student policy."""
        from infodist.analysis.reward_probe import LOGGED, RewardQualityProbe

        if self._probe is None:
            self._probe = RewardQualityProbe(
                self.env_name,
                self.settings.quality_layouts,
                self.seed,
                proximity_full_grid=self.full_grid,
                policy_full_grid=self.full_obs,
                episodes=self.settings.quality_episodes,
            )
        result = self._probe.measure(
            self.ensemble,
            self.settings.lam,
            self.settings.goal_proximity,
            ctx.model,
            self.settings.shaping_discount,
        )
        return {f"analysis/reward_{key}": result[key] for key in LOGGED if key in result}

    def state_dict(self) -> dict[str, Any]:
        return hook_state(self.trainer, self.next_quality_frames, self.normalizer)

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.next_quality_frames = load_hook_state(state, self.trainer, self.normalizer)
        self._restored = True

    def add_episodes(self, batch: TensorDictBase) -> None:
        """The student episodes that finished in ``batch``, to the trainer's buffers."""
        for episode in self.splitter.split(batch):
            self.trainer.add_episode(episode)

    # -- expert data --------------------------------------------------------------------------
    def _teacher_checkpoint(self) -> Path:
        if not self.settings.teacher:
            raise ConfigError(
                "method.teacher is unset: pass method.teacher=PATH to a checkpoint.pt, or let "
                "the stage layer train and cache one (infodist.stages.cache.prepare, which "
                "python -m infodist.train runs; method.needs.teacher)"
            )
        return Path(self.settings.teacher)

    def _load_demonstrations(self) -> TensorDict:
        """Cached next to the teacher checkpoint (or in ``demos_dir`` for the oracle)."""
        if self.settings.demonstrator == "oracle":
            if self.demos_dir is None:
                raise ConfigError(
                    "oracle demonstrations need a directory to be cached in: pass demos_dir "
                    "(InfODistHook.from_config passes cache_dir/demos)"
                )
            directory = self.demos_dir
            source = OracleDemonstrator()
        else:
            checkpoint = self._teacher_checkpoint()
            directory = checkpoint.parent
            source = TeacherDemonstrator(checkpoint, self.settings.demo_actions, seed=self.seed)
        path = demonstrations_path(
            directory,
            self.env_name,
            self.settings.demonstrator,
            self.settings.demo_actions,
            self.settings.demo_count,
            self.seed,
            states="full" if self.full_grid else "view",
        )
        return load_or_collect(
            path,
            lambda: collect_demonstrations(
                source,
                self.env_name,
                self.settings.demo_count,
                self.seed,
                self.full_obs,
                self.settings.demo_max_episodes,
                record_full_grid=self.full_grid and not self.full_obs,
                backend=self.backend,
                device=self.device,
            ),
            state_shape=self.ensemble.obs_shape,
        )
