"""The run-directory contract: the files a run writes, the metric keys others read, and the one
atomic write every writer uses (a crash or kill leaves the old file or the new one, never half
of either). Dependency-free, so the report can read runs anywhere they were copied to.
"""

from __future__ import annotations

import csv
import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

CHECKPOINT_NAME = "checkpoint.pt"  # model, optimiser, method state, RNG, counters
CHECKPOINT_META_NAME = "checkpoint.json"  # beside it: method, env, seed, frames, its size
METRICS_NAME = "metrics.csv"  # one row per PPO update
SUMMARY_NAME = "summary.json"  # written last: a run with it is finished
SOURCES_NAME = "sources.json"  # a transfer job's source seeds and the one it chose
#: The feature rank of the model each checkpoint holds, beside it (FeatureRankHook): the one
#: written with the last checkpoint is the rank at the end of the stage.
FEATURE_RANK_NAME = "feature_rank.json"
#: Hydra's record of a job's composed config (interpolations as written), in the job's dir.
HYDRA_CONFIG_PATH = ".hydra/config.yaml"
#: A run exported by ``python -m infodist.runs.export``: the evaluation rows of metrics.csv.
EVALUATION_NAME = "evaluation.csv"

#: The curriculum's source task (M1): the default of ``infodist.config.CurriculumConfig.source``
#: and, for the report, the env on which a plain single run counts as a source run (Fig. 5).
SOURCE_ENV = "multiroom_n2"

#: Metric keys (metrics.csv columns) read outside the code that logs them.
EVAL_SUCCESS = "eval/success"
EVAL_RETURN = "eval/return"
EVAL_LENGTH = "eval/length"
OFFPATH_VISITS = "analysis/offpath_visits_running"
OFFPATH_VISITS_BATCH = "analysis/offpath_visits"  # mean over the episodes ending in the batch
TRAIN_EPISODES = "train/episodes"  # episodes ending in the batch (the same ones)
TRAIN_LENGTH = "train/length"  # their mean length
ERANK = "analysis/erank"
SRANK = "analysis/srank"


def atomic_write(path: str | Path, write: Callable[[IO[Any]], None], binary: bool = False) -> None:
    """``write(handle)`` into a temp file beside ``path``, fsync, then rename over ``path``.

    The temp name carries the pid, so two processes racing on one path cannot clobber each
    other's half-written file; the rename is atomic on POSIX and Windows.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    with open(tmp, "wb" if binary else "w", **({} if binary else {"newline": ""})) as handle:
        write(handle)
        handle.flush()
        os.fsync(handle.fileno())
    os.replace(tmp, path)


def atomic_write_text(path: str | Path, text: str) -> None:
    atomic_write(path, lambda handle: handle.write(text))


def read_summary(run_dir: str | Path) -> dict[str, Any]:
    """A run's ``summary.json`` (``OSError`` / ``json.JSONDecodeError`` as reading it raises)."""
    return json.loads((Path(run_dir) / SUMMARY_NAME).read_text())


def read_metrics_rows(run_dir: str | Path) -> list[dict[str, str]]:
    """A run's ``metrics.csv`` as written: one dict of strings per row (an empty cell is "").
    ``infodist.runs.read.read_metrics`` gives the numbers as a data frame instead."""
    with open(Path(run_dir) / METRICS_NAME, newline="") as handle:
        return list(csv.DictReader(handle))


def read_sources(run_dir: str | Path) -> dict[str, Any]:
    """A transfer job's ``sources.json``: ``{"all": [{"run_dir": ...}, ...], "best": ...}``."""
    return json.loads((Path(run_dir) / SOURCES_NAME).read_text())


def read_meta(path: str | Path) -> dict[str, Any] | None:
    """The metadata record of the checkpoint at ``path`` (method, env, seed, frames,
    updates), without loading it; None when there is none or it no longer describes the
    file beside it (a checkpoint written by older code, replaced, or truncated)."""
    path = Path(path)
    meta_path = path.with_name(CHECKPOINT_META_NAME)
    try:
        meta = json.loads(meta_path.read_text())
        if path.stat().st_size != meta["bytes"]:
            return None
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return meta
