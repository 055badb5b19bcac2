"""The goal-proximity ensemble of InfODist (Lee et al. 2021, as used in the paper's section 3.2).

K independent networks regress the temporal proximity of a state to the goal; their clipped mean
is the proximity ``f`` whose differences are the informative reward, and their standard deviation
is the uncertainty ``U`` the reward is penalised with. Architecture and optimiser follow
clvrai/goal_prox_il (``prox_func.py``): the policy's conv encoder, then Linear-64-Tanh,
Linear-64-Tanh, Linear-1 per member, Adam with lr 1e-3, plain MSE on every member.
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F

from infodist.models import HIDDEN, ConvEncoder


def proximity_targets(length: int, delta: float) -> torch.Tensor:
    r"""Regression targets of the ``length`` states ``s_0 .. s_{T-1}`` of a successful trajectory.

    The paper's proximity (its section 3.2, after Lee et al. 2021) decays exponentially with
    the temporal distance to the goal:

    .. math:: f_\phi(s_t) \approx \delta^{(T - t)}, \quad \delta \in (0, 1),

    counted here over a trajectory that *includes* the goal state as its last element, so with
    0-based ``t`` the target is ``delta ** (T - (t + 1))``: the goal state gets 1, the state one
    step before it ``delta``, the first state ``delta ** (T - 1)`` (goal_prox's
    ``exp_discounted``). States of failed trajectories get 0 instead (see ``failure_targets``).
    """
    if length < 1:
        raise ValueError(f"a trajectory has at least one state, got length={length}")
    if not 0.0 < delta < 1.0:
        raise ValueError(f"delta must lie in (0, 1), got {delta}")
    steps_to_goal = torch.arange(length - 1, -1, -1, dtype=torch.float32)
    return torch.full((length,), float(delta)).pow(steps_to_goal)


def failure_targets(length: int) -> torch.Tensor:
    """States of a trajectory that did not reach the goal are regressed to proximity 0."""
    return torch.zeros(length)


class ProximityNet(nn.Module):
    """One ensemble member: the policy's conv encoder and a two-hidden-layer tanh head."""

    def __init__(self, obs_shape: tuple[int, int, int], hidden: int = HIDDEN) -> None:
        super().__init__()
        self.encoder = ConvEncoder(obs_shape)
        self.head = nn.Sequential(
            nn.Linear(self.encoder.out_dim, hidden),
            nn.Tanh(),
            nn.Linear(hidden, hidden),
            nn.Tanh(),
            nn.Linear(hidden, 1),
        )

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """[..., H, W, C] uint8 observations -> [...] raw (unclipped) proximities."""
        return self.head(self.encoder(obs)).squeeze(-1)


class ProximityEnsemble(nn.Module):
    """K independently initialised ``ProximityNet``; ``f`` = clipped mean, ``U`` = std."""

    def __init__(self, obs_shape: tuple[int, int, int], size: int = 5) -> None:
        super().__init__()
        if size < 1:
            raise ValueError(f"an ensemble needs at least one member, got size={size}")
        self.obs_shape = tuple(obs_shape)
        self.members = nn.ModuleList(ProximityNet(self.obs_shape) for _ in range(size))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """[..., H, W, C] -> [K, ...]: every member's raw prediction."""
        return torch.stack([member(obs) for member in self.members])

    @staticmethod
    def proximity_of(predictions: torch.Tensor) -> torch.Tensor:
        """``f``: the members' mean clipped to [0, 1] (goal_prox's ``pf_clip``)."""
        return predictions.mean(0).clamp(0.0, 1.0)

    @staticmethod
    def uncertainty_of(predictions: torch.Tensor) -> torch.Tensor:
        """``U``: the members' standard deviation (torch's default, unbiased, as goal_prox)."""
        if predictions.shape[0] < 2:
            return torch.zeros_like(predictions[0])
        return predictions.std(0)

    @torch.no_grad()
    def proximity(self, obs: torch.Tensor) -> torch.Tensor:
        return self.proximity_of(self(obs))

    @torch.no_grad()
    def uncertainty(self, obs: torch.Tensor) -> torch.Tensor:
        return self.uncertainty_of(self(obs))


def ensemble_mse(
    ensemble: ProximityEnsemble, obs: torch.Tensor, targets: torch.Tensor
) -> torch.Tensor:
    """Plain MSE of every member against the same targets, averaged over members and states."""
    return members_mse(ensemble(obs), targets)


def members_mse(predictions: torch.Tensor, targets: torch.Tensor) -> torch.Tensor:
    """MSE of [K, N] member predictions against [N] targets shared by every member."""
    return F.mse_loss(predictions, targets.expand_as(predictions))


def paired_mse(
    ensemble: ProximityEnsemble,
    first: tuple[torch.Tensor, torch.Tensor],
    second: tuple[torch.Tensor, torch.Tensor],
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``ensemble_mse`` of two (states, targets) sets from one forward pass over both, and
    that pass's detached [K, len(first) + len(second)] predictions."""
    predictions = ensemble(torch.cat([first[0], second[0]]))
    split = len(first[0])
    return (
        members_mse(predictions[:, :split], first[1]),
        members_mse(predictions[:, split:], second[1]),
        predictions.detach(),
    )


def make_proximity_optimizer(ensemble: ProximityEnsemble, lr: float = 1e-3) -> torch.optim.Adam:
    # foreach: the same update bit for bit as the per-tensor loop, in far fewer kernels for
    # the ensemble's K x 10 parameter tensors.
    return torch.optim.Adam(ensemble.parameters(), lr=lr, foreach=True)
