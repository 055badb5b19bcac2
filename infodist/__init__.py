"""InfODist: curriculum learning in MiniGrid with online distillation of informative rewards."""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from infodist.loop.policy import GreedyPolicy

__version__ = "0.1.0"


def load_policy(path) -> GreedyPolicy:
    """Load a checkpoint (or a run dir) as a greedy policy: ``act(obs)``, ``features(obs)``."""
    from infodist.loop.policy import load_policy as _load

    return _load(path)


__all__ = ["load_policy", "__version__"]
