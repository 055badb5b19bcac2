"""The one list of config keys that do not change what a run computes.

Three things must agree on it, and all read it from here: the run directory's name (Hydra's
``override_dirname`` through :func:`run_name`), the stage cache key (``infodist.stages.cache``) and
the resume check (``infodist.loop.trainer``); the report's configuration fingerprint
(``infodist.runs.provenance``) reads it too, to tell which runs may share a cell. A key listed
here may differ between a run and its rerun: the rerun lands in the same directory, reuses the
same cached stage and resumes.
Dependency-free on purpose: the config resolvers import it before anything else.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from typing import Any

from omegaconf import DictConfig, OmegaConf

#: How a run is shown, logged, stored, threaded or collected, never which numbers it makes
#: (collection paths give the same batches up to float rounding in the last bit of
#: log-probs for odd shard sizes, thread counts only reorder float sums, and the compiled
#: engine makes the eager engine's transitions: tests/test_rollout.py, tests/test_run_keys.py,
#: tests/test_batched_env.py).
RESULT_NEUTRAL_KEYS = (
    "logger",
    "progress",
    "run_dir",
    "cache_dir",
    "checkpoint",
    "torch_threads",
    "num_workers",
    "layout_workers",
    "compile_env",
    "pipeline",
    "fast_rollout",
    "raw_fps_frames",
    "eval.num_envs",
    "hydra",
)

#: What a resume may change on top of that: train further, evaluate differently (the summary
#: is recomputed), or be run as part of another curriculum stage.
EXTENDABLE_KEYS = ("total_frames", "eval", "curriculum", "stage")

#: Fields added after runs and stages were stored, each with the value that reproduces the
#: code before it. At that value a field is left out of the comparison, so a stage cached or
#: a checkpoint written before the field existed still matches (a new field would otherwise
#: change every cache key: tests/test_cache.py pins the default key). A field whose default
#: computes something new instead needs ``infodist.stages.cache.RESULTS_VERSION`` bumped.
ADDED_FIELDS: dict[str, Any] = {
    "async_collection": False,
    "device": "cpu",
    "env.backend": "gym",
    "method.proximity_trunk": "separate",
    "method.proximity_hidden": 64,
}

#: Config-group choices already spelled out by the run directory's path.
IN_RUN_PATH = ("method", "env", "seed")

_OVERRIDE = re.compile(r",(?=[+~]*[\w.\-/]+(?:=|,|$))")  # a comma that starts an override


def _bare(key: str) -> str:
    return key.lstrip("+~")


def is_result_neutral(key: str) -> bool:
    """``key`` (a dotted config path, possibly a Hydra ``+``/``~`` override) is listed, or
    lies under a listed key."""
    key = _bare(key)
    return any(key == k or key.startswith(f"{k}.") for k in RESULT_NEUTRAL_KEYS)


def resume_comparable(container: Mapping[str, Any]) -> dict[str, Any]:
    """The top-level entries of a resolved config that must match for a resume.

    ``eval`` is extendable as a whole, so the nested ``eval.num_envs`` needs no special case;
    an ``ADDED_FIELDS`` entry at its old-behaviour value is left out (``without_added_fields``).
    """
    skip = {k for k in RESULT_NEUTRAL_KEYS if "." not in k} | set(EXTENDABLE_KEYS)
    return without_added_fields({k: v for k, v in container.items() if k not in skip})


def without_added_fields(container: Mapping[str, Any]) -> dict[str, Any]:
    """``container`` less each ``ADDED_FIELDS`` entry (top-level, or dotted as ``env.backend``)
    that holds its old-behaviour value: a config written before the field existed and one
    written after, at that value, compare equal."""
    kept = dict(container)
    for path, old in ADDED_FIELDS.items():
        head, _, leaf = path.partition(".")
        if not leaf:
            if kept.get(head, object()) == old:
                del kept[head]
        elif isinstance(kept.get(head), Mapping) and kept[head].get(leaf, object()) == old:
            kept[head] = {k: v for k, v in kept[head].items() if k != leaf}
    return kept


def run_name(override_dirname: str) -> str:
    """Name of the output sub-directory: the command-line overrides that change the result and
    are not already in the path (``method``, ``env``, ``seed``; ``total_frames`` is left out
    so that training further resumes the same directory), or ``default``."""
    kept = []
    for item in _OVERRIDE.split(override_dirname) if override_dirname else []:
        key = _bare(item.split("=", 1)[0])
        if key in IN_RUN_PATH or key == "total_frames" or is_result_neutral(key):
            continue
        kept.append(item)
    return ",".join(kept).replace("/", "_") or "default"


def comparable_config(cfg: DictConfig | dict) -> dict[str, Any]:
    """The part of a config that must match for a resume to continue the same run."""
    container = cfg if isinstance(cfg, dict) else OmegaConf.to_container(cfg, resolve=True)
    return resume_comparable(container)
