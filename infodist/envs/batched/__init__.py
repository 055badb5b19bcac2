"""Batched MiniGrid: every env of a run stepped at once with tensor ops, on any torch device.

``layouts`` (the gym envs draw them), ``engine`` (state and ``step``), ``observe`` (view and
full grid), ``torchrl_env`` (the TorchRL ``EnvBase`` and the numpy array API), ``render``
(minigrid's frames of the engine's state).
"""

from infodist.envs.batched.engine import BatchedEngine, StepResult
from infodist.envs.batched.layouts import Layouts, LayoutStream, PartitionedStream, layout_seed
from infodist.envs.batched.torchrl_env import OFFPATH_VISITS_KEY

__all__ = [
    "BatchedEngine",
    "OFFPATH_VISITS_KEY",
    "LayoutStream",
    "Layouts",
    "PartitionedStream",
    "StepResult",
    "layout_seed",
]
