"""What each run is, beyond its scores: its configuration (a fingerprint of the config keys
that change its result), its budget, how its transfer started and its end-of-stage rank.

A cell of the report (a method on a target) may pool only runs of one configuration, differing
in nothing but the seed and the replicate: the statistics resample those, nothing else. A run
dir launched by Hydra holds the job's composed config (``.hydra/config.yaml``); a source stage
lives in the stage cache without one, and takes its configuration from the jobs that list it
(``sources.json``). The configuration kept is the job's config less

* the result-neutral keys (``infodist.runs.keys.RESULT_NEUTRAL_KEYS``) and the
  ``ADDED_FIELDS`` at their old-behaviour values (so a run of older code still matches);
* the units the statistics resample: ``seed`` and ``curriculum.replicate``;
* what the curriculum sets for each stage itself (``total_frames``, ``stage``,
  ``init_from``), and, for a transfer, every target's budget but its own (resolved into
  ``curriculum.transfer_budget``); for a source stage, everything only the transfer reads
  (the target env but its observation and backend settings, the curriculum's transfer keys).

Interpolations stay as Hydra wrote them (``${seed}``, ``${gamma}``): a value that follows the
seed (dense's noise seed) must not split one configuration into one per seed. The fingerprint
is the first 12 hex digits of the SHA-256 of that config as sorted JSON.

``annotate`` puts all of it into each run's summary in memory, and
``python -m infodist.runs.export`` writes those summaries: the report reads an exported run
and the run dir it came from alike. Reading ``config.yaml`` needs PyYAML (Hydra's own
dependency), imported only when a raw run dir is read.
"""

from __future__ import annotations

import copy
import hashlib
import json
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from infodist.runs.files import (
    ERANK,
    FEATURE_RANK_NAME,
    HYDRA_CONFIG_PATH,
    OFFPATH_VISITS_BATCH,
    SOURCES_NAME,
    SRANK,
    TRAIN_EPISODES,
    TRAIN_LENGTH,
    read_sources,
)
from infodist.runs.keys import RESULT_NEUTRAL_KEYS, without_added_fields
from infodist.runs.read import Run, find_files, note
from infodist.runs.tables import start_record

#: Bumped when what an exported summary holds changes meaning.
EXPORT_FORMAT = 1
#: Config keys that label a run for the statistics instead of configuring it.
UNIT_KEYS = ("seed", "curriculum.replicate")
#: Keys of a curriculum job that the curriculum overrides for each of its stages.
STAGE_SET_KEYS = ("total_frames", "stage", "init_from")
#: The curriculum keys a source stage reads (the rest are the transfer's).
SOURCE_CURRICULUM_KEYS = ("source", "source_frames", "source_analysis", "analysis_every")
#: The target env settings a source stage inherits (infodist.stages.curriculum.source_config).
SOURCE_ENV_KEYS = ("full_obs", "backend")
#: Derived per-update column: off-path visits per step, running over the stage so far.
VISITS_PER_STEP = "analysis/offpath_visits_per_step_running"


def drop(config: dict[str, Any], dotted: str) -> None:
    head, _, leaf = dotted.partition(".")
    if not leaf:
        config.pop(head, None)
    elif isinstance(config.get(head), dict):
        drop(config[head], leaf)


def transfer_config(job: Mapping[str, Any]) -> dict[str, Any]:
    """The result-changing config of a curriculum job's transfer run (module docstring)."""
    config = without_added_fields(copy.deepcopy(dict(job)))
    for key in (*RESULT_NEUTRAL_KEYS, *UNIT_KEYS, *STAGE_SET_KEYS):
        drop(config, key)
    curriculum = config.get("curriculum")
    if isinstance(curriculum, dict):
        budgets = curriculum.pop("transfer_budgets", None) or {}
        default = curriculum.pop("transfer_frames", None)
        env = (config.get("env") or {}).get("name")
        curriculum["transfer_budget"] = budgets.get(env, default)
    return config


def source_config(job: Mapping[str, Any]) -> dict[str, Any]:
    """The result-changing config of the source stages a curriculum job trains or loads."""
    config = transfer_config(job)
    env = config.get("env") or {}
    config["env"] = {k: env[k] for k in SOURCE_ENV_KEYS if k in env}
    curriculum = config.get("curriculum") or {}
    config["curriculum"] = {k: curriculum[k] for k in SOURCE_CURRICULUM_KEYS if k in curriculum}
    return config


def fingerprint(config: Mapping[str, Any]) -> str:
    blob = json.dumps(config, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:12]


def read_job_config(job_dir: Path) -> dict[str, Any] | None:
    """The job's composed config as Hydra saved it, or None (not launched by Hydra)."""
    path = job_dir / HYDRA_CONFIG_PATH
    if not path.exists():
        return None
    import yaml

    loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)  # the C one when built: 700 runs
    try:
        loaded = yaml.load(path.read_text(), Loader=loader)  # noqa: S506 (a safe loader)
    except (OSError, yaml.YAMLError) as err:
        note(f"unreadable {path} ({err}): its run has no configuration")
        return None
    return loaded if isinstance(loaded, dict) else None


def budget(config: Mapping[str, Any] | None, stage: str) -> int | None:
    """The frames the run was configured to train: its target's budget, or the source's."""
    curriculum = (config or {}).get("curriculum") or {}
    value = curriculum.get("transfer_budget" if stage == "transfer" else "source_frames")
    return None if value is None else int(value)


def flatten(config: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """``{"a": {"b": 1}}`` -> ``{"a.b": 1}`` (lists kept whole): to name differing keys."""
    flat: dict[str, Any] = {}
    for key, value in config.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping) and value:
            flat.update(flatten(value, f"{name}."))
        else:
            flat[name] = value
    return flat


def differing_keys(configs: Sequence[Mapping[str, Any] | None]) -> list[str]:
    """The dotted keys whose values are not the same in all ``configs``."""
    flats = [flatten(c or {}) for c in configs]
    keys = set().union(*flats)
    missing = object()
    return sorted(
        k for k in keys if len({json.dumps(f.get(k, missing), default=str) for f in flats}) > 1
    )


# -- the derived quantities a compact export must carry -----------------------------------
def visits_per_step(metrics: pd.DataFrame) -> pd.Series | None:
    """Off-path visits per step of training, running over the stage (NaN on rows without
    finished episodes), from the per-update logs of the same episodes: their mean visits, mean
    length and count. Per step, not per episode: an episode's visits grow with its length."""
    needed = (OFFPATH_VISITS_BATCH, TRAIN_EPISODES, TRAIN_LENGTH)
    if any(column not in metrics for column in needed) or metrics.empty:
        return None
    frame = metrics.sort_values("frames", kind="stable") if "frames" in metrics else metrics
    logged = frame[OFFPATH_VISITS_BATCH].notna() & (frame[TRAIN_EPISODES].fillna(0) > 0)
    episodes = frame[TRAIN_EPISODES].where(logged, 0.0)
    visits = (frame[OFFPATH_VISITS_BATCH].where(logged, 0.0) * episodes).cumsum()
    steps = (frame[TRAIN_LENGTH].where(logged, 0.0) * episodes).cumsum()
    running = (visits / steps.where(steps > 0)).where(logged)
    return running.reindex(metrics.index)


def rank_record(run_dir: Path, metrics: pd.DataFrame, frames: int | None) -> dict[str, Any] | None:
    """The feature rank at the end of a source stage: the final checkpoint's record
    (``feature_rank.json`` at the summary's frames), else the last logged one, marked so."""
    path = run_dir / FEATURE_RANK_NAME
    try:
        record = json.loads(path.read_text()) if path.exists() else None
    except (OSError, json.JSONDecodeError):
        record = None
    if record is not None and frames is not None and int(record.get("frames", -1)) == frames:
        return {
            "frames": frames,
            "erank": record.get(ERANK),
            "srank": record.get(SRANK),
            "measured": "end of stage (final checkpoint)",
        }
    if ERANK not in metrics or "frames" not in metrics:
        return None
    rows = metrics[["frames", ERANK, *([SRANK] if SRANK in metrics else [])]].dropna(subset=[ERANK])
    if rows.empty:
        return None
    last = rows.sort_values("frames", kind="stable").iloc[-1]
    return {
        "frames": int(last["frames"]),
        "erank": float(last[ERANK]),
        "srank": float(last[SRANK]) if SRANK in last and not np.isnan(last[SRANK]) else None,
        "measured": f"last logged, at {int(last['frames'])} of {frames} frames",
    }


# -- annotate runs ---------------------------------------------------------------------------
def source_job_configs(root: Path, transfer: Iterable[Run]) -> dict[Path, list[dict[str, Any]]]:
    """Source run dir -> the source configs of every job under ``root`` that lists it
    (``sources.json``) or loaded it (``source_run``)."""
    jobs: dict[Path, set[Path]] = {}
    for path in find_files(root, SOURCES_NAME):
        try:
            listed = read_sources(path.parent).get("all", [])
            dirs = {Path(e["run_dir"]).resolve() for e in listed if e.get("run_dir")}
        except (OSError, json.JSONDecodeError, AttributeError, TypeError):
            continue
        jobs.setdefault(path.parent.resolve(), set()).update(dirs)
    for run in transfer:
        if run.summary.get("source_run"):
            jobs.setdefault(run.path, set()).add((run.path / run.summary["source_run"]).resolve())
    found: dict[Path, list[dict[str, Any]]] = {}
    for job_dir, dirs in sorted(jobs.items()):
        job = read_job_config(job_dir)
        if job is None:
            continue
        for source_dir in dirs:
            found.setdefault(source_dir, []).append(source_config(job))
    return found


def described(run: Run, config: dict[str, Any] | None, **extra: Any) -> Run:
    """``run`` with its configuration, budget and ``extra`` in its summary."""
    summary = {
        **run.summary,
        "replicate": run.replicate if run.stage == "transfer" else run.summary.get("replicate"),
        "budget": budget(config, run.stage),
        "fingerprint": None if config is None else fingerprint(config),
        "config": config,
        **extra,
    }
    return Run(run.path, summary, run.metrics)


def annotate(runs: Sequence[Run], root: Path) -> list[Run]:
    """Every run with what the report needs beyond its files' scores (module docstring).

    An exported run (``export_format`` in its summary) already holds it all. Off-path visits
    per step are added as a metrics column (``VISITS_PER_STEP``) to every run logging them.
    """
    raw = [r for r in runs if "export_format" not in r.summary]
    sources_of = source_job_configs(root, [r for r in raw if r.stage == "transfer"])
    annotated = []
    for run in runs:
        if "export_format" not in run.summary:
            run = annotate_raw(run, sources_of)
        per_step = visits_per_step(run.metrics)
        if per_step is not None:
            run = Run(run.path, run.summary, run.metrics.assign(**{VISITS_PER_STEP: per_step}))
        annotated.append(run)
    return annotated


def annotate_raw(run: Run, sources_of: Mapping[Path, list[dict[str, Any]]]) -> Run:
    frames = run.summary.get("frames")
    frames = None if frames is None else int(frames)
    if run.stage == "transfer":
        job = read_job_config(run.path)
        config = None if job is None else transfer_config(job)
        return described(run, config, start=start_record(run))
    configs = {fingerprint(c): c for c in sources_of.get(run.path, [])}
    if len(configs) > 1:
        note(
            f"{run.path}: listed by jobs of {len(configs)} source configurations (keys "
            f"{', '.join(differing_keys(list(configs.values())))}); the first is used"
        )
    config = configs[min(configs)] if configs else None
    return described(run, config, feature_rank_end=rank_record(run.path, run.metrics, frames))


def note_unconfigured(runs: Sequence[Run]) -> None:
    """Say which runs carry no configuration: their budget and configuration are unknown."""
    unknown = [r for r in runs if r.summary.get("fingerprint") is None]
    if unknown:
        note(
            f"{len(unknown)} runs carry no configuration ({HYDRA_CONFIG_PATH} or a job listing "
            "them): their budget is taken as the frames they trained, and they count as one "
            "configuration"
        )


def note_rank_records(sources: Sequence[Run]) -> None:
    """Say which source stages' final rank is not the end of their stage (trained before the
    final checkpoint recorded it): the last logged value stands in, frames named."""
    stale = [
        r
        for r in sources
        if (r.summary.get("feature_rank_end") or {}).get("measured", "").startswith("last logged")
    ]
    if stale:
        example = stale[0].summary["feature_rank_end"]["measured"]
        note(
            f"{len(stale)} source stages have no end-of-stage rank record ({FEATURE_RANK_NAME}): "
            f"their final rank is the last logged one (e.g. {example})"
        )


__all__ = [
    "EXPORT_FORMAT",
    "VISITS_PER_STEP",
    "annotate",
    "budget",
    "differing_keys",
    "fingerprint",
    "source_config",
    "transfer_config",
]
