"""A run's I/O around the loop: the sitting's logger and clocks, the evaluation schedule, the
checkpoint period, the progress bar and the summary record. Nothing here trains."""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from omegaconf import DictConfig
from tensordict import TensorDictBase

from infodist.envs import make_batched_env
from infodist.envs.batched.torchrl_env import random_action_rate as batched_random_action_rate
from infodist.envs.vector_env import make_gym_vector_env, random_action_rate
from infodist.loop.metrics import ExperimentLogger
from infodist.runs.files import SUMMARY_NAME, atomic_write_text


def next_eval_frames(frames: int, every: int) -> int:
    """The frame count of the next periodic evaluation after ``frames``; 0 = none."""
    return (frames // every + 1) * every if every else 0


def checkpoint_due(updates: int, every_updates: int) -> bool:
    return updates % every_updates == 0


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


def raw_env_rate(cfg: DictConfig) -> float | None:
    """Random-action steps/s of a twin of the training vector env (or batched engine): this
    run's ceiling.

    Its own env instance and numpy RNG, so training is unaffected; ``raw_fps_frames=0``
    skips it.
    """
    if not cfg.raw_fps_frames:
        return None
    if cfg.env.get("backend", "gym") == "batched":
        env = make_batched_env(
            cfg.env.name, cfg.num_envs, device=cfg.device, full_obs=cfg.env.full_obs
        )
        try:
            return batched_random_action_rate(env, cfg.raw_fps_frames)
        finally:
            env.close()
    vec = make_gym_vector_env(
        cfg.env.name, cfg.num_envs, cfg.num_workers, cfg.env.full_obs, pipeline=cfg.pipeline
    )
    return random_action_rate(vec, cfg.raw_fps_frames, pipelined=cfg.pipeline)


def finished_summary(run_dir: Path, frames: int, total_frames: int) -> dict[str, Any] | None:
    """The summary of a run that already trained its whole budget, else None."""
    path = run_dir / SUMMARY_NAME
    if frames >= total_frames and path.exists():
        return json.loads(path.read_text())
    return None


@dataclass
class Sitting:
    """One sitting of a run: its logger, minibatch buffer and clocks."""

    logger: ExperimentLogger
    buffer: Any
    raw_fps: float | None
    start_frames: int
    wall_start: float
    next_eval: int
    progress: Any = None
    train_seconds: float = 0.0

    def wall(self) -> float:
        return time.perf_counter() - self.wall_start

    def time_iteration(self, row: dict[str, Any], frames: int, collect_s: float, update_s: float):
        """The iteration's timing columns: collection, update and the sitting's fps."""
        row["time/collect_s"] = collect_s
        row["time/update_s"] = update_s
        self.train_seconds += collect_s + update_s
        row["time/fps"] = (frames - self.start_frames) / self.train_seconds

    def eval_pending(self, frames: int) -> bool:
        """Whether :meth:`eval_due` will say True at ``frames`` (the schedule left as it is)."""
        return bool(self.next_eval) and frames >= self.next_eval

    def eval_due(self, frames: int, every: int) -> bool:
        """True once per evaluation period (and moves the schedule on)."""
        if not self.eval_pending(frames):
            return False
        self.next_eval = next_eval_frames(frames, every)
        return True

    def advance_bar(self, frames: int, row: dict[str, Any]) -> None:
        if self.progress is None:
            return
        self.progress.update(frames - self.progress.n)
        postfix = {"fps": f"{row['time/fps']:.0f}"}
        if "train/success" in row:
            postfix["success"] = f"{row['train/success']:.2f}"
        if "eval/success" in row:
            postfix["eval"] = f"{row['eval/success']:.2f}"
        self.progress.set_postfix(postfix, refresh=False)

    def close(self) -> None:
        if self.progress is not None:
            self.progress.close()
        self.logger.close()


def progress_bar(cfg: DictConfig, frames: int):
    from infodist.loop.progress import make_progress

    return make_progress(
        cfg.progress,
        cfg.total_frames,
        frames,
        f"{cfg.method.name}/{cfg.env.name}/seed{cfg.seed}",
    )


def write_summary(run_dir: Path, summary: dict[str, Any]) -> None:
    """``summary.json``, written last: a run directory with it holds a finished run."""
    atomic_write_text(run_dir / SUMMARY_NAME, json.dumps(summary, indent=2))
