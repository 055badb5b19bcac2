"""Rank of a feature matrix: how many directions the penultimate layer really uses.

Effective rank (Roy & Vetterli 2007), the paper's Figure 5b measure, and srank (Kumar et
al. 2020) for comparison, both from the singular values of an N x d feature matrix.
"""

from __future__ import annotations

import numpy as np
import torch


def singular_values(features: np.ndarray | torch.Tensor) -> np.ndarray:
    """Singular values of ``features`` (N x d, N >= d), in decreasing order."""
    matrix = torch.as_tensor(np.asarray(features), dtype=torch.float64)
    return torch.linalg.svdvals(matrix).numpy()


def effective_rank(features: np.ndarray | torch.Tensor) -> float:
    """``erank = exp(-sum_i p_i log p_i)`` with ``p = s / sum(s)`` (0 log 0 = 0); in [1, d]."""
    s = singular_values(features)
    total = s.sum()
    if total <= 0:
        return 1.0
    p = s[s > 0] / total
    return float(np.exp(-(p * np.log(p)).sum()))


def srank(features: np.ndarray | torch.Tensor, delta: float = 0.01) -> int:
    """``srank_delta = min{k : sum_{i<=k} s_i / sum s >= 1 - delta}``."""
    s = singular_values(features)
    total = s.sum()
    if total <= 0:
        return 0
    cumulative = np.cumsum(s) / total
    return int(np.searchsorted(cumulative, 1.0 - delta - 1e-12) + 1)
