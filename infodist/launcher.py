"""``hydra/launcher=population``: a sweep's plain-PPO runs trained as stacked populations.

Every job of the sweep is first *planned* in its own Hydra job dir, as ``BasicLauncher``
would run it (``infodist.stages.curriculum.plan_job``: the source stages, trained or found
in the cache, and the transfer's config). Then consecutive jobs whose runs can share every
op (plain PPO, same task, budget, schedule and hyper-parameters, same progress) form
populations of up to ``size`` runs, trained by ``infodist.loop.population`` in ``n_jobs``
worker processes; any other run trains alone in a worker. Results land in the jobs' own
run dirs, resuming works per run, and a sweep can switch launchers between sittings.

This process never imports torch for a sweep whose jobs need no stage trained: it composes
and plans while the workers' fork server imports torch on another core, and asks a worker
whether each run can join a population (the answer is read off loss factories and hooks,
which import torch). A job whose planning trains a stage (a source, a teacher) imports torch
here when it does.

    python -m infodist.train -m +sweep=study hydra/launcher=population \\
        hydra.launcher.size=8 hydra.launcher.n_jobs=2
"""

from __future__ import annotations

import json
import logging
import sys
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hydra.core.utils import (
    JobReturn,
    JobStatus,
    configure_log,
    filter_overrides,
    run_job,
    setup_globals,
)
from hydra.plugins.launcher import Launcher
from hydra.types import HydraContext, TaskFunction
from omegaconf import DictConfig, OmegaConf, open_dict

from infodist.errors import ConfigError, InfodistError
from infodist.runs.files import CHECKPOINT_NAME, SUMMARY_NAME, read_meta
from infodist.worker_server import start_worker_server

log = logging.getLogger(__name__)

#: Keys in which the runs of one population may differ.
PER_RUN_KEYS = ("seed", "run_dir", "init_from")


def plan_task(cfg: DictConfig) -> Any:
    """The launcher's task: plan the job (resolved in its job context), train nothing yet."""
    from infodist.stages.curriculum import plan_job

    try:
        job = plan_job(cfg)
    except InfodistError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return None
    if job.cfg is not None:
        OmegaConf.resolve(job.cfg)
    return job


def population_key(cfg: DictConfig) -> str:
    """Runs with equal keys can train in lockstep: everything but ``PER_RUN_KEYS`` agrees."""
    container = OmegaConf.to_container(cfg, resolve=True)
    for key in PER_RUN_KEYS:
        container.pop(key, None)
    return json.dumps(container, sort_keys=True, default=str)


def progress(cfg: DictConfig) -> int | None:
    """The update a run's checkpoint is at (0 for a fresh run); None if it is finished.
    Read from the checkpoint's record, or (older runs) the checkpoint itself."""
    run_dir = Path(cfg.run_dir)
    checkpoint = run_dir / CHECKPOINT_NAME
    if not checkpoint.exists():
        return 0
    state = read_meta(checkpoint)
    if state is None:
        from infodist.loop.checkpoint import load_checkpoint

        state = load_checkpoint(checkpoint)
    if state.get("frames", 0) >= cfg.total_frames and (run_dir / SUMMARY_NAME).exists():
        return None
    return int(state.get("updates", 0))


@dataclass
class Planned:
    index: int
    cfg: DictConfig
    summary_extra: dict[str, Any] | None


def spread(groups: list[list[Planned]], workers: int) -> list[list[Planned]]:
    """Split the largest populations in two until every worker has a group (or no group
    has two runs left): a sweep of 8 seeds on 2 workers trains as 2 populations of 4, not
    one of 8 beside an idle core. Each run is the same in any population (to float
    rounding), so splitting changes nothing but the wall clock."""
    groups = [list(g) for g in groups]
    while len(groups) < workers:
        largest = max(range(len(groups)), key=lambda i: len(groups[i]), default=None)
        if largest is None or len(groups[largest]) < 2:
            break
        group = groups.pop(largest)
        half = (len(group) + 1) // 2
        groups[largest:largest] = [group[:half], group[half:]]
    return groups


def not_poolable(cfg: DictConfig) -> str | None:
    """``infodist.loop.population.not_poolable``, imported when asked: it imports the loss
    factories and hooks whose ``poolable`` flags it reads, and they import torch."""
    from infodist.loop.population import not_poolable as reason

    return reason(cfg)


def poolability(cfgs: Sequence[DictConfig]) -> list[str | None]:
    """(In a worker process, which has torch imported.) :func:`not_poolable` of each."""
    return [not_poolable(cfg) for cfg in cfgs]


def group_runs(
    planned: Sequence[Planned],
    size: int,
    workers: int = 1,
    ask: Callable[[list[DictConfig]], Sequence[str | None]] = poolability,
) -> list[list[Planned]]:
    """Consecutive runs (the sweep's order) that can share every op, ``size`` at most per
    group, spread over ``workers``; finished runs are left out, runs that cannot be pooled
    are groups of one. ``ask`` maps the unfinished runs' configs to their
    :func:`not_poolable` reasons (default: here; the launcher asks a worker)."""
    pending = [(run, at) for run in planned if (at := progress(run.cfg)) is not None]
    reasons = ask([run.cfg for run, _ in pending]) if pending else []
    groups: list[list[Planned]] = []
    last_key = None
    for (run, at), reason in zip(pending, reasons, strict=True):
        key = None if reason else (population_key(run.cfg), at)
        if key is not None and key == last_key and len(groups[-1]) < size:
            groups[-1].append(run)
        else:
            groups.append([run])
        last_key = key
    return spread(groups, workers)


def train_group(cfgs: Sequence[DictConfig], extras: Sequence[dict | None]) -> list[dict]:
    """(In a worker process.) One population, or one solo run."""
    from infodist.loop.population import PopulationTrainer
    from infodist.loop.trainer import Trainer

    if len(cfgs) > 1:
        try:
            return PopulationTrainer(cfgs, extras).train()
        except ConfigError as exc:
            print(f"[population] training alone: {exc}", flush=True)
    return [
        Trainer(cfg, summary_extra=extra).train() for cfg, extra in zip(cfgs, extras, strict=True)
    ]


class PopulationLauncher(Launcher):
    def __init__(self, size: int = 8, n_jobs: int = 2) -> None:
        if int(size) < 1 or int(n_jobs) < 1:
            raise ConfigError(f"hydra.launcher.size={size} and n_jobs={n_jobs} must both be >= 1")
        self.size, self.n_jobs = int(size), int(n_jobs)
        self.config: DictConfig | None = None
        self.hydra_context: HydraContext | None = None

    def setup(
        self, *, hydra_context: HydraContext, task_function: TaskFunction, config: DictConfig
    ) -> None:
        self.config, self.hydra_context = config, hydra_context

    def launch(
        self, job_overrides: Sequence[Sequence[str]], initial_job_idx: int
    ) -> Sequence[JobReturn]:
        from infodist.train import summary_line

        assert self.config is not None and self.hydra_context is not None
        setup_globals()
        configure_log(self.config.hydra.hydra_logging, self.config.hydra.verbose)
        # the workers' fork server (started already by `python -m infodist.train` for a
        # population sweep): its imports overlap the planning below
        context = start_worker_server()
        Path(str(self.config.hydra.sweep.dir)).mkdir(parents=True, exist_ok=True)
        returns, planned = [], []
        for i, overrides in enumerate(job_overrides):
            idx = initial_job_idx + i
            log.info(f"\t#{idx} : {' '.join(filter_overrides(overrides))}")
            sweep_config = self.hydra_context.config_loader.load_sweep_config(
                self.config, list(overrides)
            )
            with open_dict(sweep_config):
                sweep_config.hydra.job.id = idx
                sweep_config.hydra.job.num = idx
            ret = run_job(
                hydra_context=self.hydra_context,
                task_function=plan_task,
                config=sweep_config,
                job_dir_key="hydra.sweep.dir",
                job_subdir_key="hydra.sweep.subdir",
            )
            returns.append(ret)
            job = ret._return_value if ret.status == JobStatus.COMPLETED else None
            if job is not None and job.cfg is not None:
                planned.append(Planned(i, job.cfg, job.summary_extra))
            elif job is not None:
                ret.return_value = job.result
        configure_log(self.config.hydra.hydra_logging, self.config.hydra.verbose)
        with ProcessPoolExecutor(self.n_jobs, mp_context=context) as pool:
            # Whether a run can join a population is read off its loss factory and hooks,
            # which import torch: a worker (forked ready from the server) reads them, so
            # this process plans a sweep without importing torch, while the server does.
            def ask(cfgs: list[DictConfig]) -> list[str | None]:
                return pool.submit(poolability, cfgs).result()

            groups = group_runs(planned, self.size, self.n_jobs, ask)
            grouped = {run.index for group in groups for run in group}
            log.info(
                f"{len(grouped)} runs to train or resume ({len(planned) - len(grouped)} "
                f"finished already): {len(groups)} groups "
                f"(sizes {[len(g) for g in groups]}) on {self.n_jobs} workers"
            )
            for run in planned:
                if run.index not in grouped:  # finished earlier: report it as a solo job would
                    summary = json.loads((Path(run.cfg.run_dir) / SUMMARY_NAME).read_text())
                    returns[run.index].return_value = summary.get("final_success")
                    print(summary_line(summary), flush=True)
            futures = {
                pool.submit(
                    train_group, [r.cfg for r in group], [r.summary_extra for r in group]
                ): group
                for group in groups
            }
            for future in as_completed(futures):
                for run, summary in zip(futures[future], future.result(), strict=True):
                    returns[run.index].return_value = summary.get("final_success")
                    print(summary_line(summary), flush=True)
        return returns
