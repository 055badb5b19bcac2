"""The MiniGrid actor-critic of torch-ac / rl-iter, as TorchRL modules.

Conv encoder shared by a policy head and a value head; the value head's 64-d tanh layer
is written to ``critic_features`` because the feature-rank analysis and InFeR read it.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import torch
import torch.nn.functional as F
from tensordict.nn import TensorDictModule, TensorDictModuleBase, TensorDictSequential
from torch import nn
from torchrl.modules import ActorValueOperator, ProbabilisticActor

OBS_KEY = "observation"
EMBED_KEY = "embedding"
LOGITS_KEY = "logits"
FEATURES_KEY = "critic_features"
VALUE_KEY = "state_value"
HIDDEN = 64


def patches_2x2(x: torch.Tensor) -> torch.Tensor:
    """im2col of a 2x2, stride-1 convolution on channels-last maps: [N, H, W, C] ->
    [N, H-1, W-1, 4C], ordered (channel, row offset, column offset) as a ``Conv2d`` weight
    is stored, so ``conv2x2_weight`` is a view, not a copy. One ``index_select`` of each
    map's cells (``gather_2x2``); with a gradient, its backward is ``_Patches``' (the same
    gradient as autograd's of the four slices, cheaper)."""
    return _Patches.apply(x) if x.requires_grad else gather_2x2(x)


def im2col_2x2(x: torch.Tensor) -> torch.Tensor:
    """``patches_2x2`` as four shifted slices stacked: the reference the gather is checked
    against, and whose autograd backward ``_Patches`` computes faster (tests/test_models.py
    compares them)."""
    n, h, w, c = x.shape
    if h == 2 and w == 2:
        # One patch, the whole map: a transpose instead of four slices and a stack.
        return x.permute(0, 3, 1, 2).reshape(n, 1, 1, 4 * c)
    shifted = (x[:, :-1, :-1], x[:, :-1, 1:], x[:, 1:, :-1], x[:, 1:, 1:])
    return torch.stack(shifted, dim=-1).reshape(n, h - 1, w - 1, 4 * c)


@functools.cache
def _patch_cells(h: int, w: int, c: int, device: torch.device) -> torch.Tensor:
    """Which of a flattened [H, W, C] map's cells fill each entry of its 2x2 patches (made
    outside inference mode, so a cached index is an ordinary tensor wherever it is used)."""
    with torch.inference_mode(False):
        cells = torch.arange(h * w * c, device=device).reshape(1, h, w, c)
        return im2col_2x2(cells).reshape(-1)


def gather_2x2(x: torch.Tensor) -> torch.Tensor:
    """``im2col_2x2``'s values, copied by one ``index_select`` instead of four slices and a
    stack: 17 against 51 us for 64 7x7x3 maps, 111 against 320 us for 1,024 3x3x16 maps
    (docs/benchmarks.md, session 27). Only float32 maps take the gather: torch's CPU
    ``index_select`` along a row is vectorised for float32 alone, and for uint8, int32,
    int64 or float64 maps it is 2-4x slower than the four slices (396 against 104 us for
    256 7x7x3 uint8 maps; session 28), so those keep the slices."""
    if x.dtype != torch.float32:
        return im2col_2x2(x)
    n, h, w, c = x.shape
    flat = x.reshape(n, h * w * c)
    picked = flat.index_select(1, _patch_cells(h, w, c, x.device))
    return picked.reshape(n, h - 1, w - 1, 4 * c)


class _Patches(torch.autograd.Function):
    """``im2col_2x2`` with a hand-written backward, the same gradient bit for bit where the
    maps have no other use (as in the encoders), without autograd's waste:

    - several patches: one zeroed map and the four offsets' gradients added into it in the
      order autograd's engine adds the four slices' (the last slice first), where autograd
      zero-fills and copies two map-sized tensors per slice (1.00 against 0.84 ms forward
      and backward for 1,024 3x3 maps, 2.53 against 1.78 for 512 6x6 maps);
    - one patch (a transpose): the gradient transposed back into a contiguous map, where
      autograd hands back a transposed view, which the op before (the encoders' ReLU) then
      steps through ~20x slower (821 against 38 us for 1,024 maps in ``threshold_backward``).

    Figures: docs/benchmarks.md, session 25."""

    generate_vmap_rule = True  # torch ops only: it also runs under torch.func's transforms

    @staticmethod
    def forward(x: torch.Tensor) -> torch.Tensor:
        return gather_2x2(x)

    @staticmethod
    def setup_context(ctx: Any, inputs: tuple[torch.Tensor], output: torch.Tensor) -> None:
        ctx.map_shape = inputs[0].shape

    @staticmethod
    def backward(ctx: Any, grad: torch.Tensor) -> torch.Tensor:
        n, h, w, c = ctx.map_shape
        if h == 2 and w == 2:
            return grad.reshape(n, c, 2, 2).permute(0, 2, 3, 1).contiguous()
        by_offset = grad.reshape(n, h - 1, w - 1, c, 4)
        out = grad.new_zeros(n, h, w, c)
        out[:, 1:, 1:] += by_offset[..., 3]
        out[:, 1:, :-1] += by_offset[..., 2]
        out[:, :-1, 1:] += by_offset[..., 1]
        out[:, :-1, :-1] += by_offset[..., 0]
        return out


def conv2x2_weight(conv: nn.Conv2d) -> torch.Tensor:
    """A 2x2 ``Conv2d`` weight [O, C, 2, 2] as the [O, 4C] matrix for ``patches_2x2``."""
    return conv.weight.reshape(conv.out_channels, -1)


class ConvEncoder(nn.Module):
    """Conv(3,16,2)-ReLU-MaxPool2-Conv(16,32,2)-ReLU-Conv(32,64,2)-ReLU on raw cell values.

    The parameters are torch-ac's ``nn.Conv2d`` layers (``net``; same init and state-dict
    keys), but ``forward`` computes each 2x2 convolution as im2col + one matrix product on
    channels-last maps, and applies the first ReLU after the pooling (max and ReLU commute).
    The same function, faster on these tiny maps than the oneDNN convolutions (measured by
    ``scripts/bench_encoder.py``; docs/benchmarks.md); outputs and gradients equal ``net``'s
    up to float summation order (``tests/test_models.py``).
    """

    def __init__(self, obs_shape: tuple[int, int, int], in_channels: int = 3) -> None:
        super().__init__()
        self.net = nn.Sequential(
            nn.Conv2d(in_channels, 16, 2),
            nn.ReLU(),
            nn.MaxPool2d(2),
            nn.Conv2d(16, 32, 2),
            nn.ReLU(),
            nn.Conv2d(32, 64, 2),
            nn.ReLU(),
            nn.Flatten(),
        )
        with torch.no_grad():
            probe = torch.zeros(1, in_channels, obs_shape[0], obs_shape[1])
            self.out_dim = self.net(probe).shape[-1]

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        # [..., H, W, C] uint8 (or float features); cell values stay unnormalised (torch-ac).
        batch = obs.shape[:-3]
        x = obs.reshape(-1, *obs.shape[-3:])
        conv1 = self.net[0]
        # Cells to float before the patches: the same values, and the gather's fast dtype
        # (58.7 against 512.1 us for 256 uint8 7x7x3 maps; docs/benchmarks.md, session 28).
        h = F.linear(patches_2x2(x.float()), conv2x2_weight(conv1), conv1.bias)
        return self.after_conv1(h).reshape(*batch, self.out_dim)

    def after_conv1(self, h: torch.Tensor) -> torch.Tensor:
        """The rest of the encoder from the first convolution's [N, H-1, W-1, 16] output."""
        conv2, conv3 = self.net[3], self.net[5]
        h = F.relu(F.max_pool2d(h.permute(0, 3, 1, 2), 2)).permute(0, 2, 3, 1)
        h = F.relu(F.linear(patches_2x2(h), conv2x2_weight(conv2), conv2.bias))
        h = F.relu(F.linear(patches_2x2(h), conv2x2_weight(conv3), conv3.bias))
        # Flatten in torch-ac's (channel, row, column) order.
        return h.permute(0, 3, 1, 2).reshape(len(h), self.out_dim)

    def reference_forward(self, obs: torch.Tensor) -> torch.Tensor:
        """The same function through ``nn.Conv2d`` (torch-ac's code path), for tests."""
        batch = obs.shape[:-3]
        x = obs.reshape(-1, *obs.shape[-3:]).permute(0, 3, 1, 2).float()
        return self.net(x).reshape(*batch, self.out_dim)


def mlp_head(in_dim: int, out_dim: int) -> nn.Sequential:
    """Linear-Tanh-Linear, the torch-ac actor/critic head."""
    return nn.Sequential(nn.Linear(in_dim, HIDDEN), nn.Tanh(), nn.Linear(HIDDEN, out_dim))


def make_actor_critic(obs_shape: tuple[int, int, int], num_actions: int) -> ActorValueOperator:
    """Shared encoder + categorical policy + value; ``critic_features`` exposed."""
    encoder = ConvEncoder(obs_shape)
    common = TensorDictModule(encoder, in_keys=[OBS_KEY], out_keys=[EMBED_KEY])
    actor_head = TensorDictModule(
        mlp_head(encoder.out_dim, num_actions), in_keys=[EMBED_KEY], out_keys=[LOGITS_KEY]
    )
    policy = ProbabilisticActor(
        actor_head,
        in_keys=[LOGITS_KEY],
        out_keys=["action"],
        distribution_class=torch.distributions.Categorical,
        return_log_prob=True,
        log_prob_key="action_log_prob",
    )
    critic_mlp = mlp_head(encoder.out_dim, 1)
    value = TensorDictSequential(
        TensorDictModule(critic_mlp[:2], in_keys=[EMBED_KEY], out_keys=[FEATURES_KEY]),
        TensorDictModule(critic_mlp[2:], in_keys=[FEATURES_KEY], out_keys=[VALUE_KEY]),
    )
    return ActorValueOperator(common, policy, value)


def policy_networks(model: ActorValueOperator) -> tuple[nn.Module, nn.Module]:
    """The plain ``nn.Module`` encoder and actor head, for loops that skip TensorDicts."""
    found: dict[str, nn.Module] = {}
    for module in model.modules():
        if isinstance(module, TensorDictModule) and len(module.out_keys) == 1:
            found.setdefault(module.out_keys[0], module.module)
    return found[EMBED_KEY], found[LOGITS_KEY]


def categorical_log_pmf(logits: torch.Tensor, owner: str) -> torch.Tensor:
    """``Categorical(logits=logits).logits`` (the normalised log-probabilities), refusing
    non-finite logits as the distribution's argument validation does; ``owner`` names the
    caller in the error."""
    if not torch.isfinite(logits).all():
        raise ValueError(
            f"{owner}: the policy's logits are not finite (the run diverged); "
            "a Categorical cannot be built from them"
        )
    return logits - logits.logsumexp(dim=-1, keepdim=True)


def network_leaves(model: nn.Module) -> list[TensorDictModule]:
    """The TensorDict modules that wrap plain networks, in module order."""
    return [
        m
        for m in model.modules()
        if type(m) is TensorDictModule and not isinstance(m.module, TensorDictModuleBase)
    ]


@dataclass(frozen=True)
class ActorCriticNetworks:
    """The plain networks of ``make_actor_critic``'s operator, in the order they run."""

    obs_key: Any
    encoder: nn.Module
    actor_head: nn.Module
    critic_features: nn.Module
    critic_value: nn.Module


def actor_critic_networks(
    model: nn.Module, value_key: Any = VALUE_KEY
) -> ActorCriticNetworks | None:
    """The four networks of a ``make_actor_critic``-shaped operator (stacked or not), for
    code that calls them on tensors; None where the model is wired otherwise (callers then
    go through the TensorDict modules)."""
    leaves = network_leaves(model)
    wiring = [(list(m.in_keys), list(m.out_keys)) for m in leaves]
    expected_out = [[EMBED_KEY], [LOGITS_KEY], [FEATURES_KEY], [value_key]]
    if len(leaves) != 4 or [w[1] for w in wiring] != expected_out:
        return None
    if [w[0] for w in wiring[1:]] != [[EMBED_KEY], [EMBED_KEY], [FEATURES_KEY]]:
        return None
    encoder, actor_head, features, value = (m.module for m in leaves)
    return ActorCriticNetworks(wiring[0][0][0], encoder, actor_head, features, value)


def collection_critic(model: nn.Module) -> nn.Module | None:
    """The critic from the shared embedding to ``V(s)`` (features then value), which a
    collection loop runs beside the actor head so that GAE need not run the encoder over
    the batch again (``CollectedBatchGAE``); None where the model is wired otherwise."""
    networks = actor_critic_networks(model)
    if networks is None:
        return None
    return nn.Sequential(networks.critic_features, networks.critic_value)
