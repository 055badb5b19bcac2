"""Per-update metrics: always ``metrics.csv`` in the run dir, optionally TensorBoard / wandb."""

from __future__ import annotations

import csv
import math
import os
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from infodist.runs.files import METRICS_NAME, atomic_write


def sweep_group() -> str | None:
    """The wandb group of a job: its Hydra sweep's directory name (None outside a sweep), so
    every job of one ``-m`` sweep lands in one group."""
    try:
        from hydra.core.hydra_config import HydraConfig
        from hydra.types import RunMode

        hydra_cfg = HydraConfig.get()
    except (ImportError, ValueError):
        return None
    if hydra_cfg.mode != RunMode.MULTIRUN:
        return None
    return Path(hydra_cfg.sweep.dir).name


class MetricsCSV:
    """Append-only CSV whose columns grow as new metrics appear (rewritten when they do).

    On resume, rows past the checkpoint's update count are dropped so that a run killed
    between two checkpoints does not log the same updates twice.
    """

    def __init__(self, path: Path, resume_updates: int | None = None) -> None:
        self.path = Path(path)
        self.rows: list[dict[str, Any]] = []
        if resume_updates is not None and self.path.exists():
            with open(self.path, newline="") as handle:
                self.rows = [
                    row for row in csv.DictReader(handle) if int(row["update"]) <= resume_updates
                ]
        self.columns: list[str] = list(self.rows[0].keys()) if self.rows else []
        self._rewrite()

    def log(self, row: dict[str, Any]) -> None:
        self.rows.append(row)
        new = [key for key in row if key not in self.columns]
        if new:
            self.columns.extend(new)
            self._rewrite()
            return
        with open(self.path, "a", newline="") as handle:
            csv.DictWriter(handle, fieldnames=self.columns).writerow(row)

    def _rewrite(self) -> None:
        def write(handle) -> None:
            writer = csv.DictWriter(handle, fieldnames=self.columns)
            if self.columns:
                writer.writeheader()
                writer.writerows(self.rows)

        atomic_write(self.path, write)


class ExperimentLogger:
    """Fan-out of one metrics row to the CSV and the configured backends."""

    def __init__(self, cfg: DictConfig, run_dir: Path, resume_updates: int | None) -> None:
        self.csv = MetricsCSV(run_dir / METRICS_NAME, resume_updates)
        self.backend = str(cfg.logger.backend)
        self._tb = None
        self._wandb = None
        if self.backend == "tensorboard":
            from torch.utils.tensorboard import SummaryWriter

            self._tb = SummaryWriter(log_dir=str(run_dir / "tensorboard"))
        elif self.backend == "wandb":
            import wandb

            self._wandb = wandb.init(
                project=cfg.logger.project,
                entity=cfg.logger.entity,
                group=cfg.logger.group or sweep_group(),
                name=f"{cfg.method.name}-{cfg.env.name}-seed{cfg.seed}",
                mode=os.environ.get("WANDB_MODE", cfg.logger.mode),
                dir=str(run_dir),
                config=OmegaConf.to_container(cfg, resolve=True),
                reinit="finish_previous",
            )

    def log(self, row: dict[str, Any]) -> None:
        self.csv.log(row)
        step = int(row["frames"])
        scalars = {
            key: value
            for key, value in row.items()
            if isinstance(value, int | float) and math.isfinite(value)
        }
        if self._tb is not None:
            for key, value in scalars.items():
                self._tb.add_scalar(key, value, step)
        if self._wandb is not None:
            self._wandb.log(scalars, step=step)

    def summary(self, summary: dict[str, Any]) -> None:
        """The run's ``summary.json`` as the wandb run summary (final success, frames to 0.9)."""
        if self._wandb is not None:
            self._wandb.summary.update(
                {k: v for k, v in summary.items() if isinstance(v, int | float | str | bool)}
            )

    def close(self) -> None:
        """Always called (``finally``): a multirun must not inherit an open wandb run."""
        if self._tb is not None:
            self._tb.close()
        if self._wandb is not None:
            import wandb

            wandb.finish()
            self._wandb = None
