"""One PPO training stage: collect, transform, GAE, update, log, checkpoint, evaluate.

Reads top to bottom like TorchRL's ``sota-implementations/ppo``. Method-specific behaviour
enters only through the objects ``make_method`` builds from ``cfg.method``.
"""

from __future__ import annotations

import functools
import json
import logging
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDictBase
from torchrl.collectors import Collector
from torchrl.envs import Compose, Transform, TransformedEnv

from infodist.config import ppo_config, validate
from infodist.envs.vector_env import (
    FULL_GRID_KEY,
    NUM_ACTIONS,
    MiniGridVecEnv,
    make_gym_vector_env,
    random_action_rate,
)
from infodist.errors import CheckpointError
from infodist.loop.async_rollout import AsyncRollout, check_async
from infodist.loop.checkpoint import (
    atomic_torch_save,
    load_checkpoint,
    rng_state,
    set_rng_state,
)
from infodist.loop.evaluation import evaluate_greedy
from infodist.loop.hooks import TRAIN_MASK_KEY, TrainContext, TrainingHook
from infodist.loop.metrics import ExperimentLogger
from infodist.loop.models import make_actor_critic
from infodist.loop.policy import GreedyPolicy
from infodist.loop.ppo import make_gae, make_minibatch_buffer, ppo_update
from infodist.loop.rollout import FastRollout, PipelinedRollout
from infodist.runs.files import CHECKPOINT_NAME, SUMMARY_NAME, atomic_write_text
from infodist.runs.keys import resume_comparable

#: What a checkpoint must hold to resume a run (``batch_transforms`` may be absent: older
#: checkpoints, stateless transforms).
RESUME_STATE_KEYS = ("model", "loss", "optimizer", "hooks", "frames", "updates", "rng")
logging.getLogger("torchrl").setLevel(logging.WARNING)


@dataclass
class Method:
    """What a method adds to plain PPO, instantiated from ``cfg.method``."""

    hooks: list[TrainingHook] = field(default_factory=list)
    batch_transforms: list[Transform] = field(default_factory=list)


def make_hooks(entries, cfg: DictConfig) -> list[TrainingHook]:
    """Instantiate hook entries: one whose ``enabled`` is false or 0 is skipped; one marked
    ``_partial_: true`` is then called with the run's config (a hook that reads its whole
    method node, e.g. ``InfODistHook.from_config``)."""
    hooks = []
    for entry in entries or []:
        entry = OmegaConf.to_container(entry, resolve=True)
        if not entry.pop("enabled", True):
            continue
        hook = instantiate(OmegaConf.create(entry))
        hooks.append(hook(cfg) if isinstance(hook, functools.partial) else hook)
    return hooks


def make_method(cfg: DictConfig) -> Method:
    """The method's hooks, then the configured analyses' (``conf/analysis/``)."""
    hooks = make_hooks(cfg.method.get("hooks"), cfg) + make_hooks(cfg.analysis.get("hooks"), cfg)
    transforms = [instantiate(t) for t in cfg.method.get("batch_transforms", [])]
    for hook in hooks:
        transforms.extend(hook.batch_transforms())
    return Method(hooks=hooks, batch_transforms=transforms)


def make_loss(cfg: DictConfig, model):
    """``cfg.method.loss`` is a factory ``(model, ppo_cfg) -> LossModule``; PPO by default."""
    factory = instantiate(cfg.method.loss, _partial_=True)
    return factory(model=model, ppo=ppo_config(cfg))


def optimizer_groups(loss_module) -> list[dict[str, Any]]:
    """A loss with several networks names its groups (``param_groups()``), each clipped on
    its own by ``ppo_update``; otherwise all its parameters form one group."""
    if hasattr(loss_module, "param_groups"):
        return loss_module.param_groups()
    return [{"params": list(loss_module.parameters())}]


def set_torch_threads(requested: int) -> int:
    threads = requested or min(2, os.cpu_count() or 1)
    torch.set_num_threads(threads)
    return threads


def seed_everything(seed: int) -> None:
    import random

    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def comparable_config(cfg: DictConfig | dict) -> dict[str, Any]:
    """The part of a config that must match for a resume to continue the same run."""
    container = cfg if isinstance(cfg, dict) else OmegaConf.to_container(cfg, resolve=True)
    return resume_comparable(container)


def check_resumable(saved: dict, cfg: DictConfig, path: Path) -> None:
    old, new = comparable_config(saved), comparable_config(cfg)
    if old != new:
        diff = sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))
        raise CheckpointError(
            f"run dir {str(path.parent)!r} holds a run with a different config (keys differ: "
            f"{', '.join(diff)}); rerun with the same config to resume it, or choose another "
            "run dir with hydra.run.dir=..."
        )


def batch_metrics(batch: TensorDictBase) -> dict[str, float]:
    """Training-episode statistics of the episodes that ended inside this batch."""
    done = batch.get(("next", "done")).squeeze(-1)
    if not done.any():
        return {"train/episodes": 0}
    nxt = batch.get("next")
    return {
        "train/episodes": int(done.sum()),
        "train/success": float(nxt.get("success").squeeze(-1)[done].float().mean()),
        "train/return": float(nxt.get("episode_return").squeeze(-1)[done].mean()),
        "train/length": float(nxt.get("episode_length").squeeze(-1)[done].float().mean()),
    }


def trainable_frames(batch: TensorDictBase) -> TensorDictBase:
    if TRAIN_MASK_KEY in batch:
        return batch[batch.get(TRAIN_MASK_KEY)]
    return batch


@dataclass
class Session:
    """One sitting of a run's training loop: what ``train`` opens, updates and closes."""

    logger: ExperimentLogger
    buffer: Any
    raw_fps: float | None
    start_frames: int
    wall_start: float
    next_eval: int
    progress: Any = None
    train_seconds: float = 0.0

    def close(self) -> None:
        if self.progress is not None:
            self.progress.close()
        self.logger.close()


class Trainer:
    """A resumable PPO stage writing ``metrics.csv``, ``checkpoint.pt``, ``summary.json``."""

    def __init__(self, cfg: DictConfig, summary_extra: dict[str, Any] | None = None) -> None:
        setup_start = time.perf_counter()
        validate(cfg)
        self.cfg = cfg
        self.summary_extra = summary_extra or {}
        self.run_dir = Path(cfg.run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.ckpt_path = self.run_dir / CHECKPOINT_NAME
        self.ppo = ppo_config(cfg)
        self.threads = set_torch_threads(cfg.torch_threads)
        seed_everything(cfg.seed)

        probe = MiniGridVecEnv(cfg.env.name, 1, full_obs=cfg.env.full_obs)
        self.obs_shape = tuple(probe.observation_spec["observation"].shape[1:])
        probe.close()
        self.model = make_actor_critic(self.obs_shape, NUM_ACTIONS)
        if cfg.get("init_from"):
            self.model.load_state_dict(load_checkpoint(cfg.init_from)["model"])
        self.method = make_method(cfg)
        self.loss_module = make_loss(cfg, self.model)
        # foreach: bit for bit the per-tensor Adam (tests/test_ppo.py), in fewer kernels.
        self.optimizer = torch.optim.Adam(
            optimizer_groups(self.loss_module), lr=self.ppo.lr, eps=self.ppo.adam_eps, foreach=True
        )
        self.gae = make_gae(self.model, self.ppo)
        self.ctx = TrainContext(cfg, self.model, self.loss_module, self.optimizer, self.run_dir)
        self.frames_to_threshold: int | None = None
        self.resumed = self._maybe_resume()
        for hook in self.method.hooks:
            hook.setup(self.ctx)
        #: Method set-up (a teacher, demonstrations, pre-training) is not in fps or wall time.
        self.setup_seconds = time.perf_counter() - setup_start

    # -- checkpoints ------------------------------------------------------------------------
    def _maybe_resume(self) -> bool:
        if not self.ckpt_path.exists():
            return False
        state = load_checkpoint(self.ckpt_path)
        check_resumable(state["config"], self.cfg, self.ckpt_path)
        transforms = self.method.batch_transforms
        # Checkpoints from before batch-transform state was saved resume stateless transforms.
        transform_states = state.get("batch_transforms")
        if transform_states is None and not any(t.state_dict() for t in transforms):
            transform_states = [{} for _ in transforms]
        missing = [key for key in RESUME_STATE_KEYS if key not in state]
        if transform_states is None:
            missing.append("batch_transforms")
        if missing:
            raise CheckpointError(
                f"checkpoint {str(self.ckpt_path)!r} lacks {', '.join(missing)} (written by an "
                "older infodist?), so this run cannot resume from it; delete the run directory "
                "to retrain, or pass another run_dir"
            )
        try:
            self.model.load_state_dict(state["model"])
            self.loss_module.load_state_dict(state["loss"])
            self.optimizer.load_state_dict(state["optimizer"])
            for hook, hook_state in zip(self.method.hooks, state["hooks"], strict=True):
                hook.load_state_dict(hook_state)
            for transform, transform_state in zip(transforms, transform_states, strict=True):
                transform.load_state_dict(transform_state)
        except (RuntimeError, ValueError, KeyError) as exc:
            raise CheckpointError(
                f"checkpoint {str(self.ckpt_path)!r} does not fit this run's networks or method "
                f"state ({exc.__class__.__name__}: {str(exc).splitlines()[0][:200]}); delete the "
                "run directory to retrain, or pass another run_dir"
            ) from None
        self.ctx.frames, self.ctx.updates = state["frames"], state["updates"]
        self.frames_to_threshold = state.get("frames_to_threshold")
        set_rng_state(state["rng"])
        return True

    def save_checkpoint(self) -> None:
        atomic_torch_save(
            {
                "model": self.model.state_dict(),
                "loss": self.loss_module.state_dict(),
                "optimizer": self.optimizer.state_dict(),
                "hooks": [hook.state_dict() for hook in self.method.hooks],
                "batch_transforms": [t.state_dict() for t in self.method.batch_transforms],
                "frames": self.ctx.frames,
                "updates": self.ctx.updates,
                "frames_to_threshold": self.frames_to_threshold,
                "rng": rng_state(),
                "obs_shape": list(self.obs_shape),
                "config": OmegaConf.to_container(self.cfg, resolve=True),
            },
            self.ckpt_path,
        )

    # -- evaluation -------------------------------------------------------------------------
    def evaluate(self) -> dict[str, float]:
        """Greedy success on fresh layouts (the evaluation seed stream of ``cfg.seed``)."""
        self.model.eval()
        result = evaluate_greedy(
            GreedyPolicy(self.model).act,
            self.cfg.env.name,
            self.cfg.eval.episodes,
            self.cfg.seed,
            self.cfg.env.full_obs,
            self.cfg.eval.num_envs,
        )
        self.model.train()
        return result

    def _record_eval(self, row: dict[str, Any]) -> None:
        result = self.evaluate()
        row["eval/success"] = result["success_rate"]
        row["eval/return"] = result["mean_return"]
        row["eval/length"] = result["mean_length"]
        if self.frames_to_threshold is None and (
            result["success_rate"] >= self.cfg.eval.success_threshold
        ):
            self.frames_to_threshold = self.ctx.frames

    def raw_env_rate(self) -> float | None:
        """Random-action steps/s of a twin of the training vector env: this run's ceiling.

        Its own env instance and numpy RNG, so training is unaffected; ``raw_fps_frames=0``
        skips it.
        """
        frames = self.cfg.raw_fps_frames
        if not frames:
            return None
        cfg = self.cfg
        vec = make_gym_vector_env(
            cfg.env.name, cfg.num_envs, cfg.num_workers, cfg.env.full_obs, pipeline=cfg.pipeline
        )
        return random_action_rate(vec, frames, pipelined=cfg.pipeline)

    # -- the loop ---------------------------------------------------------------------------
    def _env_seed(self) -> int:
        """First-run layouts come from ``cfg.seed``; a resume draws a fresh, fixed stream."""
        if self.ctx.updates == 0:
            return int(self.cfg.seed)
        return self._sitting_seed()

    def _worker_seed(self) -> int:
        """The async collection worker's action-sampling stream (its own, per sitting)."""
        return self._sitting_seed(1)

    def _sitting_seed(self, *stream: int) -> int:
        """A fixed seed of (``cfg.seed``, updates so far, ``stream``): one per sitting."""
        seq = np.random.SeedSequence([int(self.cfg.seed), self.ctx.updates, *stream])
        return int(seq.generate_state(1, dtype=np.uint32)[0])

    def make_collector(self) -> Collector | FastRollout | AsyncRollout:
        """TorchRL's Collector, or the equivalent fast loop when no hook changes collection."""
        cfg = self.cfg
        frames_per_batch = cfg.num_envs * cfg.num_steps
        remaining = cfg.total_frames - self.ctx.frames
        total = -(-remaining // frames_per_batch) * frames_per_batch
        hooks = self.method.hooks
        full_grid = FULL_GRID_KEY in {k for h in hooks for k in h.env_observations()}
        if cfg.async_collection:
            check_async(cfg, hooks)
            options = {
                "env_name": cfg.env.name,
                "num_envs": cfg.num_envs,
                "full_obs": cfg.env.full_obs,
                "seed": self._env_seed(),
                "full_grid": full_grid,
            }
            return AsyncRollout(
                options, self.model, self.obs_shape, frames_per_batch, total, self._worker_seed()
            )
        env = MiniGridVecEnv(
            cfg.env.name,
            cfg.num_envs,
            cfg.num_workers,
            cfg.env.full_obs,
            seed=self._env_seed(),
            pipeline=cfg.pipeline,
            full_grid=full_grid,
            wrappers=[w for hook in hooks for w in hook.env_wrappers()],
            info_keys=[k for hook in hooks for k in hook.env_info_keys()],
        )
        env_transforms = [t for hook in hooks for t in hook.env_transforms()]
        policy = self.model.get_policy_operator()
        if cfg.fast_rollout and not env_transforms:
            rollout = PipelinedRollout if cfg.pipeline else FastRollout
            return rollout(env, self.model, frames_per_batch, total)
        if env_transforms:
            env = TransformedEnv(env, Compose(*env_transforms))
        return Collector(
            env,
            policy,
            frames_per_batch=frames_per_batch,
            total_frames=total,
            auto_register_policy_transforms=False,
        )

    def finished_summary(self) -> dict[str, Any] | None:
        """The summary of a run that already trained its whole budget, else None."""
        summary_path = self.run_dir / SUMMARY_NAME
        if self.ctx.frames >= self.cfg.total_frames and summary_path.exists():
            return json.loads(summary_path.read_text())
        return None

    def start_session(self, raw_fps: float | None = None, progress: bool = True) -> Session:
        """Open this sitting's logger and minibatch buffer (and the start-of-training
        evaluation of a fresh run); ``raw_fps`` given skips measuring it again."""
        cfg = self.cfg
        session = Session(
            logger=ExperimentLogger(cfg, self.run_dir, self.ctx.updates if self.resumed else None),
            buffer=make_minibatch_buffer(cfg.num_envs * cfg.num_steps, self.ppo.minibatch_size),
            raw_fps=raw_fps if raw_fps is not None else self.raw_env_rate(),
            start_frames=self.ctx.frames,
            wall_start=time.perf_counter(),
            next_eval=self._next_eval_frames(),
            progress=self._progress_bar() if progress else None,
        )
        if cfg.eval.at_start and self.ctx.updates == 0:
            row = {"update": 0, "frames": 0}
            self._record_eval(row)
            session.logger.log({**row, "time/wall": time.perf_counter() - session.wall_start})
        return session

    def end_iteration(
        self, session: Session, row: dict[str, Any], collect_s: float, update_s: float
    ) -> None:
        """Timing, the periodic evaluation, the metrics row and the periodic checkpoint."""
        row["time/collect_s"] = collect_s
        row["time/update_s"] = update_s
        session.train_seconds += collect_s + update_s
        row["time/fps"] = (self.ctx.frames - session.start_frames) / session.train_seconds
        if session.next_eval and self.ctx.frames >= session.next_eval:
            self._record_eval(row)
            session.next_eval = self._next_eval_frames()
        row["time/wall"] = time.perf_counter() - session.wall_start
        session.logger.log(row)
        if self.ctx.updates % self.cfg.checkpoint.every_updates == 0:
            self.save_checkpoint()
        self._advance_progress(session.progress, row)

    def finish(self, session: Session) -> dict[str, Any]:
        """Final evaluation, last checkpoint, then ``summary.json`` (written last)."""
        cfg = self.cfg
        final = self.evaluate()
        if self.frames_to_threshold is None and (
            final["success_rate"] >= cfg.eval.success_threshold
        ):
            self.frames_to_threshold = self.ctx.frames
        self.save_checkpoint()
        trained = self.ctx.frames - session.start_frames
        fps = trained / session.train_seconds if session.train_seconds else None
        raw_fps = session.raw_fps
        summary = {
            "method": cfg.method.name,
            "env": cfg.env.name,
            "seed": int(cfg.seed),
            "stage": "single",
            "frames": self.ctx.frames,
            "updates": self.ctx.updates,
            "wall_time_s": time.perf_counter() - session.wall_start,
            "train_time_s": session.train_seconds,
            "setup_time_s": self.setup_seconds,
            "raw_env_fps": raw_fps,
            "fps_over_raw": (fps / raw_fps) if fps and raw_fps else None,
            "fps": fps,
            "final_success": final["success_rate"],
            "final_return": final["mean_return"],
            "final_length": final["mean_length"],
            "eval_episodes": final["episodes"],
            "frames_to_threshold": self.frames_to_threshold,
            "success_threshold": cfg.eval.success_threshold,
            "resumed": self.resumed,
            "torch_threads": self.threads,
            **self.summary_extra,
        }
        atomic_write_text(self.run_dir / SUMMARY_NAME, json.dumps(summary, indent=2))
        session.logger.summary(summary)
        return summary

    def train(self) -> dict[str, Any]:
        finished = self.finished_summary()
        if finished is not None:
            return finished
        session = self.start_session()
        collector = None
        try:
            if self.ctx.frames < self.cfg.total_frames:
                collector = self.make_collector()
                tick = time.perf_counter()
                for batch in collector:
                    collected = time.perf_counter()
                    row = self._iteration(batch, session.buffer)
                    done = time.perf_counter()
                    self.end_iteration(session, row, collected - tick, done - collected)
                    tick = time.perf_counter()
            return self.finish(session)
        finally:
            if collector is not None:
                collector.shutdown()
            session.close()

    def _iteration(self, batch: TensorDictBase, buffer) -> dict[str, Any]:
        """One PPO iteration on a collected batch: hooks, transforms, GAE, PPO epochs."""
        row: dict[str, Any] = {}
        for hook in self.method.hooks:
            row.update(hook.on_collected(batch, self.ctx))
        for transform in self.method.batch_transforms:
            batch = transform(batch)
        with torch.no_grad():
            self.gae(batch)
        for hook in self.method.hooks:
            row.update(hook.before_update(batch, self.ctx))
        row.update(
            ppo_update(trainable_frames(batch), self.loss_module, self.optimizer, buffer, self.ppo)
        )
        self.ctx.frames += batch.numel()
        self.ctx.updates += 1
        for hook in self.method.hooks:
            row.update(hook.after_update(batch, self.ctx))
        row.update(batch_metrics(batch))
        return {"update": self.ctx.updates, "frames": self.ctx.frames, **row}

    def _next_eval_frames(self) -> int:
        every = self.cfg.eval.every_frames
        return (self.ctx.frames // every + 1) * every if every else 0

    def _progress_bar(self):
        from infodist.loop.progress import make_progress

        return make_progress(
            self.cfg.progress,
            self.cfg.total_frames,
            self.ctx.frames,
            f"{self.cfg.method.name}/{self.cfg.env.name}/seed{self.cfg.seed}",
        )

    def _advance_progress(self, progress, row: dict[str, Any]) -> None:
        if progress is None:
            return
        progress.update(self.ctx.frames - progress.n)
        postfix = {"fps": f"{row['time/fps']:.0f}"}
        if "train/success" in row:
            postfix["success"] = f"{row['train/success']:.2f}"
        if "eval/success" in row:
            postfix["eval"] = f"{row['eval/success']:.2f}"
        progress.set_postfix(postfix, refresh=False)
