"""A run's checkpoint: its schema (what a run saves and restores), the one reader every command
uses, the metadata record beside it, and the atomic write (a crash or SIGKILL mid-write
never leaves a torn file behind).

``checkpoint.pt`` holds the networks, optimiser, hook and transform states, counters, RNG
streams and the resolved config; ``checkpoint.json`` beside it holds method, env, seed,
frames, updates and the checkpoint's size, so the stage cache can tell a finished stage
without loading tens of MB (a record that no longer matches the file's size is ignored).
"""

from __future__ import annotations

import json
import pickle
import random
import zipfile
from collections import OrderedDict
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf

from infodist.errors import CheckpointError
from infodist.loop.hooks import RunProgress
from infodist.runs.files import (
    CHECKPOINT_META_NAME,
    atomic_write,
    atomic_write_text,
    read_meta,  # noqa: F401 (its home before it needed no torch)
)
from infodist.runs.keys import comparable_config


class RunParts(Protocol):
    """What a run checkpoint saves and restores (``infodist.loop.build.Components``)."""

    cfg: DictConfig
    obs_shape: tuple[int, ...]
    model: torch.nn.Module
    loss_module: torch.nn.Module
    optimizer: torch.optim.Optimizer
    method: Any  # hooks and batch_transforms, each with state_dict / load_state_dict


def atomic_torch_save(obj: Any, path: Path) -> None:
    """``torch.save`` through the run directory's one atomic write."""
    atomic_write(path, lambda handle: torch.save(obj, handle), binary=True)


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    """Load a checkpoint or raise a one-line ``CheckpointError`` saying what is wrong."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(
            f"checkpoint {str(path)!r} does not exist; pass the path of a 'checkpoint.pt' "
            "written by `python -m infodist.train` (it lies in the run directory)"
        )
    try:
        state = torch.load(path, map_location="cpu", weights_only=False)
    except (RuntimeError, EOFError, pickle.UnpicklingError, zipfile.BadZipFile, ValueError) as exc:
        raise CheckpointError(
            f"checkpoint {str(path)!r} is corrupt or not a torch file ({exc.__class__.__name__}); "
            "delete it to retrain, or pass another checkpoint"
        ) from None
    if not isinstance(state, dict) or "model" not in state or "config" not in state:
        raise CheckpointError(
            f"checkpoint {str(path)!r} is not an infodist checkpoint (expected keys 'model' and "
            "'config')"
        )
    return state


def rng_state() -> dict[str, Any]:
    """Every RNG the training loop draws from, so a resumed run continues the same streams."""
    return {
        "torch": torch.get_rng_state(),
        "numpy": np.random.get_state(),
        "python": random.getstate(),
    }


def set_rng_state(state: dict[str, Any]) -> None:
    torch.set_rng_state(state["torch"])
    np.random.set_state(state["numpy"])
    random.setstate(state["python"])


@contextmanager
def preserved_rng() -> Iterator[None]:
    """Work inside leaves every global RNG (and torch's thread count) as it found them, so
    a run is the same whether a cached artefact (teacher, expert states) existed or not."""
    state, threads = rng_state(), torch.get_num_threads()
    try:
        yield
    finally:
        set_rng_state(state)
        torch.set_num_threads(threads)


# -- the run checkpoint's schema ------------------------------------------------------------
#: What a checkpoint must hold to resume a run (``batch_transforms`` may be absent: older
#: checkpoints, stateless transforms).
RESUME_STATE_KEYS = ("model", "loss", "optimizer", "hooks", "frames", "updates", "rng")


def check_resumable(saved: dict, cfg: DictConfig, path: Path) -> None:
    old, new = comparable_config(saved), comparable_config(cfg)
    if old != new:
        diff = sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))
        raise CheckpointError(
            f"run dir {str(path.parent)!r} holds a run with a different config (keys differ: "
            f"{', '.join(diff)}); rerun with the same config to resume it, or choose another "
            "run dir with hydra.run.dir=..."
        )


def run_state(parts: RunParts, progress: RunProgress, frames_to_threshold: int | None):
    """The checkpoint of a run: every network, optimiser and hook state, counters, RNG."""
    return {
        "model": parts.model.state_dict(),
        "loss": parts.loss_module.state_dict(),
        "optimizer": parts.optimizer.state_dict(),
        "hooks": [hook.state_dict() for hook in parts.method.hooks],
        "batch_transforms": [t.state_dict() for t in parts.method.batch_transforms],
        "frames": progress.frames,
        "updates": progress.updates,
        "frames_to_threshold": frames_to_threshold,
        "rng": rng_state(),
        "obs_shape": list(parts.obs_shape),
        "config": OmegaConf.to_container(parts.cfg, resolve=True),
    }


def save_run(path: Path, state: dict[str, Any]) -> None:
    """The checkpoint, then its metadata record beside it (both atomic)."""
    atomic_torch_save(state, path)
    cfg = state["config"]
    meta = {
        "method": cfg["method"]["name"],
        "env": cfg["env"]["name"],
        "seed": cfg["seed"],
        "frames": state["frames"],
        "updates": state["updates"],
        "bytes": path.stat().st_size,
    }
    atomic_write_text(path.with_name(CHECKPOINT_META_NAME), json.dumps(meta, indent=2))


#: Loss-state key parts of checkpoints written while ``make_ppo_loss`` was functional.
LEGACY_LOSS_KEY_PARTS = {
    "actor_network_params": "actor_network",
    "critic_network_params": "critic_network",
}


def loss_state(saved: dict[str, Any]) -> dict[str, Any]:
    """A loss module's saved state under today's keys: checkpoints written before the PPO
    loss called its networks unfunctionalised (``make_ppo_loss``) name the same parameters
    ``actor_network_params.*`` and ``critic_network_params.*``."""
    return OrderedDict(
        (".".join(LEGACY_LOSS_KEY_PARTS.get(part, part) for part in key.split(".")), value)
        for key, value in saved.items()
    )


def restore_run(parts: RunParts, progress: RunProgress, path: Path) -> tuple[bool, int | None]:
    """Load the checkpoint at ``path`` into a run's parts and progress, if there is one;
    returns (resumed, frames_to_threshold). Restores the RNG streams last."""
    if not path.exists():
        return False, None
    state = load_checkpoint(path)
    check_resumable(state["config"], parts.cfg, path)
    hooks, transforms = parts.method.hooks, parts.method.batch_transforms
    # Checkpoints from before batch-transform state was saved resume stateless transforms.
    transform_states = state.get("batch_transforms")
    if transform_states is None and not any(t.state_dict() for t in transforms):
        transform_states = [{} for _ in transforms]
    missing = [key for key in RESUME_STATE_KEYS if key not in state]
    if transform_states is None:
        missing.append("batch_transforms")
    if missing:
        raise CheckpointError(
            f"checkpoint {str(path)!r} lacks {', '.join(missing)} (written by an older "
            "infodist?), so this run cannot resume from it; delete the run directory to "
            "retrain, or pass another run_dir"
        )
    try:
        parts.model.load_state_dict(state["model"])
        parts.loss_module.load_state_dict(loss_state(state["loss"]))
        parts.optimizer.load_state_dict(state["optimizer"])
        for hook, hook_state in zip(hooks, state["hooks"], strict=True):
            hook.load_state_dict(hook_state)
        for transform, transform_state in zip(transforms, transform_states, strict=True):
            transform.load_state_dict(transform_state)
    except (RuntimeError, ValueError, KeyError) as exc:
        raise CheckpointError(
            f"checkpoint {str(path)!r} does not fit this run's networks or method state "
            f"({exc.__class__.__name__}: {str(exc).splitlines()[0][:200]}); delete the run "
            "directory to retrain, or pass another run_dir"
        ) from None
    progress.frames, progress.updates = state["frames"], state["updates"]
    set_rng_state(state["rng"])
    return True, state.get("frames_to_threshold")
