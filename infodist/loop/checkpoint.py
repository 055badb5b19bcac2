"""Atomic checkpoints: a crash or SIGKILL mid-write never leaves a torn file behind."""

from __future__ import annotations

import pickle
import random
import zipfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import torch

from infodist.errors import CheckpointError
from infodist.runs.files import atomic_write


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
