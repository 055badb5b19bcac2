"""One PPO training stage: collect -> hooks -> batch transforms -> GAE -> update -> log,
evaluate, checkpoint; resumable, writing ``metrics.csv``, ``checkpoint.pt``, ``summary.json``.

The parts come from ``infodist.loop.build``; checkpoints from ``infodist.loop.checkpoint``;
the sitting's logger, schedule and summary from ``infodist.loop.run_io``. ``Trainer.train``
is the loop, top to bottom; ``iteration`` is one PPO iteration on a collected batch, the
step the population trainer and the timing scripts call instead of copying it. Method-
specific behaviour enters only through the hooks, transforms and loss ``make_components``
builds from ``cfg.method``.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import torch
from omegaconf import DictConfig
from tensordict import TensorDictBase

from infodist.loop.allocator import keep_freed_memory
from infodist.loop.build import Components, make_collector, make_components
from infodist.loop.checkpoint import restore_run, run_state, save_run
from infodist.loop.evaluation import evaluate_greedy, evaluate_greedy_batched_runs
from infodist.loop.hooks import TRAIN_MASK_KEY, RunProgress, TrainContext
from infodist.loop.metrics import ExperimentLogger
from infodist.loop.models import OBS_KEY, VALUE_KEY
from infodist.loop.policy import GreedyPolicy
from infodist.loop.ppo import EpochMinibatches, ppo_update
from infodist.loop.run_io import (
    Sitting,
    batch_metrics,
    checkpoint_due,
    finished_summary,
    next_eval_frames,
    progress_bar,
    raw_env_rate,
    write_summary,
)
from infodist.runs.files import CHECKPOINT_NAME

logging.getLogger("torchrl").setLevel(logging.WARNING)


def trainable_frames(batch: TensorDictBase) -> TensorDictBase:
    """The frames PPO trains on: all, or those a hook's ``train_mask`` keeps."""
    if TRAIN_MASK_KEY in batch:
        return batch[batch.get(TRAIN_MASK_KEY)]
    return batch


def evaluate_on_engine(trainers: Sequence[Trainer]) -> list[dict[str, float]]:
    """:meth:`Trainer.evaluate` of runs on the batched engine, all in one engine (a
    population's runs share the task, the episode count and the device): each run's
    greedy policy on its own evaluation layouts, scoring what it scores alone."""
    cfg = trainers[0].cfg
    acts = [GreedyPolicy(trainer.model).act_tensor for trainer in trainers]
    for trainer in trainers:
        trainer.model.eval()
    try:
        return evaluate_greedy_batched_runs(
            acts,
            cfg.env.name,
            cfg.eval.episodes,
            [int(trainer.cfg.seed) for trainer in trainers],
            cfg.env.full_obs,
            cfg.device,
        )
    finally:
        for trainer in trainers:
            trainer.model.train()


class Trainer:
    """A resumable PPO stage (module docstring)."""

    def __init__(self, cfg: DictConfig, summary_extra: dict[str, Any] | None = None) -> None:
        setup_start = time.perf_counter()
        self.parts: Components = make_components(cfg)
        self.cfg = cfg
        self.summary_extra = summary_extra or {}
        self.run_dir = Path(cfg.run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.ckpt_path = self.run_dir / CHECKPOINT_NAME
        self.progress = RunProgress()
        p = self.parts
        self.ctx = TrainContext(p.model, p.loss_module, p.optimizer, self.run_dir, self.progress)
        self.resumed, self.frames_to_threshold = restore_run(p, self.progress, self.ckpt_path)
        #: (frames, result) of this sitting's latest evaluation: the final evaluation reuses
        #: it when no update came after it (the policy and the layouts are the same).
        self._latest_evaluation: tuple[int, dict[str, float]] | None = None
        for hook in self.method.hooks:
            hook.setup(self.ctx.for_hook(hook))
        #: Method set-up (a teacher, demonstrations, pre-training) is not in fps or wall time.
        self.setup_seconds = time.perf_counter() - setup_start

    # The parts, by the names hooks, tests and scripts use.
    model = property(lambda self: self.parts.model)
    method = property(lambda self: self.parts.method)
    loss_module = property(lambda self: self.parts.loss_module)
    optimizer = property(lambda self: self.parts.optimizer)
    gae = property(lambda self: self.parts.gae)
    ppo = property(lambda self: self.parts.ppo)
    obs_shape = property(lambda self: self.parts.obs_shape)
    threads = property(lambda self: self.parts.threads)

    # -- the loop ---------------------------------------------------------------------------
    def train(self) -> dict[str, Any]:
        """Train what is left of the budget, then the final evaluation and the summary."""
        finished = finished_summary(self.run_dir, self.progress.frames, self.cfg.total_frames)
        if finished is not None:
            return finished
        keep_freed_memory()
        sitting = self.open_sitting()
        collector = None
        try:
            if self.progress.frames < self.cfg.total_frames:
                collector = self.make_collector()
                tick = time.perf_counter()
                for batch in collector:
                    collected = time.perf_counter()
                    row = self.iteration(batch, sitting.buffer)
                    updated = time.perf_counter()
                    self.end_iteration(sitting, row, collected - tick, updated - collected)
                    tick = time.perf_counter()
            return self.finish(sitting)
        finally:
            if collector is not None:
                collector.shutdown()
            sitting.close()

    def iteration(self, batch: TensorDictBase, buffer) -> dict[str, Any]:
        """One PPO iteration on a collected batch: hooks, transforms, GAE, PPO epochs."""
        hooks = [(hook, self.ctx.for_hook(hook)) for hook in self.method.hooks]
        row: dict[str, Any] = {}
        collected_obs = batch.get(OBS_KEY, None)
        for hook, ctx in hooks:
            row.update(hook.on_collected(batch, ctx))
        for transform in self.method.batch_transforms:
            batch = transform(batch)
        if batch.get(OBS_KEY, None) is not collected_obs:
            # the collected V(s_t) are of the observations a hook or transform replaced
            batch = batch.exclude(VALUE_KEY)
        with torch.no_grad():
            self.gae(batch)
        for hook, ctx in hooks:
            row.update(hook.before_update(batch, ctx))
        row.update(
            ppo_update(trainable_frames(batch), self.loss_module, self.optimizer, buffer, self.ppo)
        )
        self.progress.advance(batch.numel())
        for hook, ctx in hooks:
            row.update(hook.after_update(batch, ctx))
        row.update(batch_metrics(batch))
        return {"update": self.progress.updates, "frames": self.progress.frames, **row}

    def end_iteration(
        self,
        sitting: Sitting,
        row: dict[str, Any],
        collect_s: float,
        update_s: float,
        evaluation: dict[str, float] | None = None,
    ) -> None:
        """Timing, the periodic evaluation, the metrics row and the periodic checkpoint;
        ``evaluation``: this iteration's evaluation where the caller has played it already
        (a population evaluates all its runs at once), used if one is due."""
        frames = self.progress.frames
        sitting.time_iteration(row, frames, collect_s, update_s)
        if sitting.eval_due(frames, self.cfg.eval.every_frames):
            row.update(self.evaluation_row(evaluation))
        row["time/wall"] = sitting.wall()
        sitting.logger.log(row)
        if checkpoint_due(self.progress.updates, self.cfg.checkpoint.every_updates):
            self.save_checkpoint()
        sitting.advance_bar(frames, row)

    # -- sittings ---------------------------------------------------------------------------
    def open_sitting(self, raw_fps: float | None = None, progress: bool = True) -> Sitting:
        """This sitting's logger, minibatch buffer and clocks, and the start-of-training
        evaluation of a fresh run; ``raw_fps`` given skips measuring it again."""
        cfg, frames, updates = self.cfg, self.progress.frames, self.progress.updates
        sitting = Sitting(
            logger=ExperimentLogger(cfg, self.run_dir, updates if self.resumed else None),
            buffer=EpochMinibatches(self.ppo.minibatch_size),
            raw_fps=raw_fps if raw_fps is not None else raw_env_rate(cfg),
            start_frames=frames,
            wall_start=time.perf_counter(),
            next_eval=next_eval_frames(frames, cfg.eval.every_frames),
            progress=progress_bar(cfg, frames) if progress else None,
        )
        if cfg.eval.at_start and updates == 0:
            row = {"update": 0, "frames": 0, **self.evaluation_row()}
            sitting.logger.log({**row, "time/wall": sitting.wall()})
        return sitting

    def make_collector(self):
        return make_collector(self.parts, self.progress.frames, self.progress.updates)

    def finish(self, sitting: Sitting) -> dict[str, Any]:
        """Final evaluation, last checkpoint, then ``summary.json`` (written last)."""
        cfg = self.cfg
        final = self.final_evaluation()
        self._note_threshold(final["success_rate"])
        self.save_checkpoint()
        fps = (
            (self.progress.frames - sitting.start_frames) / sitting.train_seconds
            if sitting.train_seconds
            else None
        )
        raw_fps = sitting.raw_fps
        summary = {
            "method": cfg.method.name,
            "env": cfg.env.name,
            "seed": int(cfg.seed),
            "stage": "single",
            "frames": self.progress.frames,
            "updates": self.progress.updates,
            "wall_time_s": sitting.wall(),
            "train_time_s": sitting.train_seconds,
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
        write_summary(self.run_dir, summary)
        sitting.logger.summary(summary)
        return summary

    # -- evaluation and checkpoints ---------------------------------------------------------
    def evaluate(self) -> dict[str, float]:
        """Greedy success on fresh layouts (the evaluation seed stream of ``cfg.seed``)."""
        cfg = self.cfg
        if cfg.env.get("backend", "gym") == "batched":
            return evaluate_on_engine([self])[0]
        self.model.eval()
        result = evaluate_greedy(
            GreedyPolicy(self.model).act,
            cfg.env.name,
            cfg.eval.episodes,
            cfg.seed,
            cfg.env.full_obs,
            cfg.eval.num_envs,
        )
        self.model.train()
        return result

    def final_evaluation(self) -> dict[str, float]:
        """The evaluation of the trained policy: the periodic one of this last update when
        there was one (a budget the evaluation period divides: the default's), since the
        same greedy policy on the same layouts scores the same; otherwise a fresh one."""
        latest = self._latest_evaluation
        if latest is not None and latest[0] == self.progress.frames:
            return latest[1]
        return self.evaluate()

    def evaluation_row(self, result: dict[str, float] | None = None) -> dict[str, float]:
        """A greedy evaluation (``result``, or one played now) as metrics columns; notes the
        first frame reaching 0.9."""
        result = result if result is not None else self.evaluate()
        self._latest_evaluation = (self.progress.frames, result)
        self._note_threshold(result["success_rate"])
        return {
            "eval/success": result["success_rate"],
            "eval/return": result["mean_return"],
            "eval/length": result["mean_length"],
        }

    def _note_threshold(self, success: float) -> None:
        if self.frames_to_threshold is None and success >= self.cfg.eval.success_threshold:
            self.frames_to_threshold = self.progress.frames

    def save_checkpoint(self) -> None:
        save_run(self.ckpt_path, run_state(self.parts, self.progress, self.frames_to_threshold))
