"""The goal-proximity ensemble of InfODist (Lee et al. 2021, as used in the paper's section 3.2).

K independent networks regress the temporal proximity of a state to the goal; their clipped mean
is the proximity ``f`` whose differences are the informative reward, and their standard deviation
is the uncertainty ``U`` the reward is penalised with. Architecture and optimiser follow
clvrai/goal_prox_il (``prox_func.py``): the policy's conv encoder, then Linear-64-Tanh,
Linear-64-Tanh, Linear-1 per member, Adam with lr 1e-3, plain MSE on every member.

The members' inputs are ``inputs``, their regression targets ``targets``, their losses
``losses``; ``trainer`` fits them. The ensemble is the ``ProximityModel`` the reward
transforms (``infodist.transforms.informative_reward``) and the reward probe take.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from infodist.loop.models import HIDDEN, ConvEncoder, conv2x2_weight, patches_2x2
from infodist.methods.infodist.inputs import ProximityInput
from infodist.methods.infodist.kernels import onehot_conv2x2

#: Observations at least this wide (the full grid) run the ensemble as one stacked network.
STACKED_MIN_SIZE = 8

#: States per chunk when scoring without gradients (``ProximityEnsemble.forward``).
SCORING_CHUNK = 128

#: How the members share their conv encoder (``method.proximity_trunk``): ``separate``
#: K independent networks (the paper's, goal_prox_il's); ``shared`` one encoder with K heads,
#: as bootstrapped DQN gets its ensemble (Osband et al. 2016): the heads' initialisations and
#: bootstrapped targets keep them apart, at about a third of the arithmetic on the full grid.
TRUNKS = ("separate", "shared")

#: Head shapes (``method.proximity_head``): ``paper`` is Linear-64-Tanh, Linear-64-Tanh,
#: Linear-1 (the paper's, as goal_prox_il's ensemble); ``goal_prox`` adds goal_prox's
#: Linear-64-ReLU in front (its prox net, conv then Linear-64-ReLU then the two tanh layers).
HEADS = ("paper", "goal_prox")


def proximity_head(width: int, hidden: int = HIDDEN, head: str = "paper") -> nn.Sequential:
    """A member's head on ``width`` features: see :data:`HEADS`."""
    if head not in HEADS:
        raise ValueError(f"proximity head must be one of {', '.join(HEADS)}, got {head!r}")
    layers: list[nn.Module] = []
    if head == "goal_prox":
        layers += [nn.Linear(width, hidden), nn.ReLU()]
        width = hidden
    layers += [nn.Linear(width, hidden), nn.Tanh(), nn.Linear(hidden, hidden), nn.Tanh()]
    return nn.Sequential(*layers, nn.Linear(hidden, 1))


class ProximityNet(nn.Module):
    """One ensemble member: an input encoding, the policy's conv encoder and a tanh MLP head."""

    def __init__(
        self,
        obs_shape: tuple[int, int, int],
        hidden: int = HIDDEN,
        input_kind: str = "raw",
        head: str = "paper",
        door_state: bool = True,
    ) -> None:
        super().__init__()
        if head not in HEADS:
            raise ValueError(f"proximity head must be one of {', '.join(HEADS)}, got {head!r}")
        self.input = ProximityInput(obs_shape, input_kind, door_state)
        self.encoder = ConvEncoder(self.input.shape, in_channels=self.input.shape[-1])
        self.head = proximity_head(self.encoder.out_dim, hidden, head)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """[..., H, W, C] uint8 observations -> [...] raw (unclipped) proximities."""
        if self.input.kind == "raw":
            return self.head(self.encoder(self.input(obs))).squeeze(-1)
        batch = obs.shape[:-3]
        conv1 = self.encoder.net[0]
        h = onehot_conv2x2(self.input.codes(obs), conv1.weight, conv1.bias)
        embedding = self.encoder.after_conv1(h)
        return self.head(embedding.reshape(*batch, self.encoder.out_dim)).squeeze(-1)

    def reference_forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Input encoding, then the encoder's im2col path throughout, for tests."""
        return self.head(self.encoder(self.input(obs))).squeeze(-1)


class _Scoring(nn.Module):
    """What both ensembles share: ``forward`` over any batch shape, and without gradients
    each distinct state scored once (``distinct_states``), in chunks of ``SCORING_CHUNK``.

    Subclasses give ``input`` (the members' ``ProximityInput``) and ``run`` ([N, H, W, C] ->
    [K, N] raw predictions)."""

    #: Score each distinct state of a no-grad batch once and copy its predictions to its
    #: repeats. A state is its encoder input (the one-hot kinds' cell codes, the raw kind's
    #: door-masked cells), so two observations the members cannot tell apart are one state.
    #: MiniGrid batches repeat states (how often: ``scripts/distinct_states.py``,
    #: results/infodist_reward/levers.md). The same values up to float summation order
    #: (bit-identical on the CPU: tests/test_proximity_levers.py).
    distinct_states: bool = True

    input: ProximityInput

    def __init__(self, obs_shape: tuple[int, int, int], size: int) -> None:
        super().__init__()
        if size < 1:
            raise ValueError(f"an ensemble needs at least one member, got size={size}")
        self.obs_shape = tuple(obs_shape)

    def run(self, obs: torch.Tensor) -> torch.Tensor:
        raise NotImplementedError

    def state_codes(self, obs: torch.Tensor) -> torch.Tensor:
        """[N, H, W, C] -> [N, D] small integers, equal rows iff the members' inputs are."""
        if self.input.kind == "raw":
            return self.input(obs).reshape(len(obs), -1)
        return self.input.codes(obs).reshape(len(obs), -1).to(torch.int16)  # codes < 265

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """[..., H, W, C] -> [K, ...]: every member's raw prediction.

        Without gradients, each distinct state once (``distinct_states``) and large batches
        in chunks of ``SCORING_CHUNK`` states: the same values, but each chunk's feature maps
        stay in cache instead of being fresh pages (measured: docs/benchmarks.md).
        """
        batch = obs.shape[:-3]
        flat = obs.reshape(-1, *obs.shape[-3:])
        if torch.is_grad_enabled():
            return self.run(flat).reshape(-1, *batch)
        inverse = None
        if self.distinct_states and len(flat) > 1:
            first, inverse = distinct_rows(self.state_codes(flat))
            if len(first) < len(flat):
                flat = flat[first]
            else:
                inverse = None
        if len(flat) <= SCORING_CHUNK:
            out = self.run(flat)
        else:
            out = torch.cat([self.run(chunk) for chunk in flat.split(SCORING_CHUNK)], dim=1)
        if inverse is not None:
            out = out[:, inverse]
        return out.reshape(-1, *batch)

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


def distinct_rows(rows: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """[N, D] -> (first index of each distinct row, [N] index of each row's distinct row).

    Rows compared as bytes (numpy's unique over a void view: ~5x faster than
    ``torch.unique(dim=0)`` on a 2,112 x 169 batch); off the CPU by ``torch.unique``."""
    if rows.device.type != "cpu":
        _, inverse = torch.unique(rows, dim=0, return_inverse=True)
        count = int(inverse.max()) + 1
        first = torch.full((count,), len(rows), dtype=torch.long, device=rows.device)
        positions = torch.arange(len(rows), device=rows.device)
        return first.scatter_reduce_(0, inverse, positions, reduce="amin"), inverse
    array = np.ascontiguousarray(rows.numpy())
    keys = array.view(np.dtype((np.void, array.shape[1] * array.itemsize))).ravel()
    _, first, inverse = np.unique(keys, return_index=True, return_inverse=True)
    return torch.from_numpy(first), torch.from_numpy(inverse.reshape(-1))


def _stacked_heads(heads: nn.ModuleList, features: torch.Tensor) -> torch.Tensor:
    """K heads at once on [N, F] features they share -> [K, N]: the first layer one wide
    product of the heads' concatenated weights, the rest batched matrix products."""
    k = len(heads)
    h = features
    for i, layer in enumerate(heads[0]):
        if isinstance(layer, nn.Linear):
            weight = torch.stack([head[i].weight for head in heads])
            bias = torch.stack([head[i].bias for head in heads])
            if h.dim() == 2:
                out = weight.shape[1]
                h = F.linear(h, weight.reshape(k * out, -1), bias.reshape(-1))
                h = h.reshape(len(h), k, out).transpose(0, 1)
            else:
                h = torch.baddbmm(bias.unsqueeze(1), h, weight.transpose(1, 2))
        else:
            h = layer(h)
    return h.squeeze(-1)


class ProximityEnsemble(_Scoring):
    """K independently initialised ``ProximityNet``; ``f`` = clipped mean, ``U`` = std."""

    def __init__(
        self,
        obs_shape: tuple[int, int, int],
        size: int = 5,
        input_kind: str = "raw",
        head: str = "paper",
        hidden: int = HIDDEN,
        door_state: bool = True,
    ) -> None:
        super().__init__(obs_shape, size)
        self.members = nn.ModuleList(
            ProximityNet(self.obs_shape, hidden, input_kind, head, door_state) for _ in range(size)
        )

    @property
    def input(self) -> ProximityInput:
        return self.members[0].input

    def run(self, obs: torch.Tensor) -> torch.Tensor:
        """[N, H, W, C] -> [K, N]. On the full grid the members run as one network
        (``stacked_forward``), on the 7x7 view as a loop (faster there)."""
        return self.stacked_forward(obs) if self.stacked else self.looped_forward(obs)

    @property
    def size(self) -> int:
        """K, the number of members."""
        return len(self.members)

    @property
    def stacked(self) -> bool:
        return self.obs_shape[0] >= STACKED_MIN_SIZE and len(self.members) > 1

    def looped_forward(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.stack([member(obs) for member in self.members])

    def stacked_forward(self, obs: torch.Tensor) -> torch.Tensor:
        """All members at once, from weights concatenated out of the members' own parameters
        (so state dicts, optimisers and gradients are the members'): the first convolution
        of all members as one (an embedding-bag lookup for one-hot inputs,
        ``onehot_conv2x2``), the next two as batched matrix products per member on im2col
        patches, the heads likewise. The same function as ``looped_forward`` up to float
        summation order (tests/test_reward_quality.py)."""
        members, k = self.members, len(self.members)
        first = members[0]
        batch = obs.shape[:-3]
        conv1, conv2, conv3 = ([m.encoder.net[i] for m in members] for i in (0, 3, 5))
        weight1 = torch.cat([conv.weight for conv in conv1])
        bias1 = torch.cat([conv.bias for conv in conv1])
        if first.input.kind == "raw":
            x = first.input(obs.reshape(-1, *obs.shape[-3:]))
            h = F.linear(patches_2x2(x.float()), weight1.reshape(len(weight1), -1), bias1)
        else:
            h = onehot_conv2x2(first.input.codes(obs), weight1, bias1)
        n = h.shape[0]
        # max and ReLU commute: pool first, on the channels-last maps.
        h = F.relu(F.max_pool2d(h.permute(0, 3, 1, 2), 2)).permute(0, 2, 3, 1)
        for layer in (conv2, conv3):
            patches = patches_2x2(h.reshape(-1, *h.shape[-3:]))  # [N or K*N, h, w, ...]
            rows, cols = patches.shape[1:3]
            if patches.shape[0] == n:  # channels of all members side by side: split them
                patches = patches.reshape(n * rows * cols, k, -1).transpose(0, 1)
            weight = torch.stack([conv2x2_weight(conv) for conv in layer]).transpose(1, 2)
            bias = torch.stack([conv.bias for conv in layer]).unsqueeze(1)
            h = F.relu(torch.baddbmm(bias, patches.reshape(k, n * rows * cols, -1), weight))
            h = h.reshape(k * n, rows, cols, -1)
        # [K, N, rows * cols * channels]; torch-ac flattens (channel, row, column), so the
        # first head layer's columns are permuted to match instead of the features.
        channels = h.shape[-1]
        h = h.reshape(k, n, -1)
        for i, layer in enumerate(first.head):
            if isinstance(layer, nn.Linear):
                weight = torch.stack([m.head[i].weight for m in members])
                if i == 0:
                    weight = weight.reshape(k, weight.shape[1], channels, rows * cols)
                    weight = weight.transpose(2, 3).reshape(k, weight.shape[1], -1)
                bias = torch.stack([m.head[i].bias for m in members])
                h = torch.baddbmm(bias.unsqueeze(1), h, weight.transpose(1, 2))
            else:
                h = layer(h)
        return h.squeeze(-1).reshape(k, *batch)


class SharedTrunkEnsemble(_Scoring):
    """One ``ProximityInput`` and conv encoder shared by K tanh heads (``proximity_trunk=
    shared``; bootstrapped DQN's ensemble, Osband et al. 2016): ``f`` = the heads' clipped
    mean, ``U`` = their std, as ``ProximityEnsemble``. The encoder learns from every head's
    loss (their mean); the heads differ by their initialisation and, with the bootstrapped
    loss, by their own targets. Parameters are drawn in the order input, encoder, heads."""

    def __init__(
        self,
        obs_shape: tuple[int, int, int],
        size: int = 5,
        input_kind: str = "raw",
        head: str = "paper",
        hidden: int = HIDDEN,
        door_state: bool = True,
    ) -> None:
        super().__init__(obs_shape, size)
        trunk = ProximityNet(self.obs_shape, hidden, input_kind, head, door_state)
        self.input, self.encoder = trunk.input, trunk.encoder
        width = self.encoder.out_dim
        self.heads = nn.ModuleList(
            [trunk.head] + [proximity_head(width, hidden, head) for _ in range(size - 1)]
        )

    @property
    def size(self) -> int:
        """K, the number of heads."""
        return len(self.heads)

    def features(self, obs: torch.Tensor) -> torch.Tensor:
        """[N, H, W, C] -> [N, out_dim]: the shared encoder's features (torch-ac's order)."""
        if self.input.kind == "raw":
            return self.encoder(self.input(obs))
        conv1 = self.encoder.net[0]
        h = onehot_conv2x2(self.input.codes(obs), conv1.weight, conv1.bias)
        return self.encoder.after_conv1(h).reshape(len(obs), self.encoder.out_dim)

    def run(self, obs: torch.Tensor) -> torch.Tensor:
        return _stacked_heads(self.heads, self.features(obs))

    def reference_forward(self, obs: torch.Tensor) -> torch.Tensor:
        """[N, H, W, C] -> [K, N] through each head in turn on the im2col encoder, for tests."""
        features = self.encoder(self.input(obs))
        return torch.stack([head(features).squeeze(-1) for head in self.heads])
