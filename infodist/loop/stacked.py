"""K copies of one network as one module: parameters stacked on a leading dim of size K,
each layer's K matrix products batched (what a stacked population trains)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch
import torch.nn.functional as F
from torch import nn

from infodist.loop.models import ConvEncoder, make_actor_critic, network_leaves, patches_2x2


class Stacked(nn.Module):
    """K copies of one network, parameters stacked on a leading dim of size K (the same
    names as the network's own, so ``copy_into`` maps them back); ``forward(x)`` maps
    ``x[k]`` through copy ``k`` with batched matrix products. Hand-written per layer type:
    ``torch.vmap`` of ``functional_call`` costs more per call than it saves
    (docs/benchmarks.md)."""

    def __init__(self, modules: Sequence[nn.Module]) -> None:
        super().__init__()
        modules = list(modules)
        if any(True for module in modules for _ in module.buffers()):
            raise ValueError("a stacked network holds parameters only; these have buffers")
        self.names = [name for name, _ in modules[0].named_parameters()]
        self.stacked = nn.ParameterList(
            nn.Parameter(torch.stack([m.get_parameter(n).detach() for m in modules]))
            for n in self.names
        )
        self._keys = {name: str(i) for i, name in enumerate(self.names)}  # ParameterList's

    def param(self, name: str) -> torch.Tensor:
        # Two dict lookups into the modules' own registries (always current): a forward asks
        # for ~14 parameters, and ``ParameterList.__getitem__``'s index round trip through
        # ``Module.__getattr__`` costs ~3 us each, ~5% of a population's collection step.
        return self._modules["stacked"]._parameters[self._keys[name]]

    @torch.no_grad()
    def copy_into(self, k: int, module: nn.Module) -> None:
        """Write copy ``k``'s parameters into ``module`` (a run's own network)."""
        for name, stacked in zip(self.names, self.stacked, strict=True):
            module.get_parameter(name).copy_(stacked[k])


def stacked_linear(x: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor) -> torch.Tensor:
    """Per-copy ``F.linear``: x [K, ..., in], weight [K, out, in], bias [K, out]."""
    k, inner = x.shape[0], x.shape[1:-1]
    flat = x.reshape(k, -1, x.shape[-1])
    out = torch.baddbmm(bias.unsqueeze(1), flat, weight.transpose(1, 2))
    return out.reshape(k, *inner, weight.shape[1])


class StackedMLP(Stacked):
    """A stacked ``nn.Sequential`` of ``Linear`` layers and ``Tanh`` / ``ReLU``."""

    ACTIVATIONS = {nn.Tanh: torch.tanh, nn.ReLU: torch.relu}

    def __init__(self, modules: Sequence[nn.Sequential]) -> None:
        super().__init__(modules)
        self.layers: list[tuple[str, Any]] = []
        for name, layer in modules[0].named_children():
            if isinstance(layer, nn.Linear):
                self.layers.append(("linear", name))
            elif type(layer) in self.ACTIVATIONS:
                self.layers.append(("activation", self.ACTIVATIONS[type(layer)]))
            else:
                raise ValueError(f"cannot stack a {type(layer).__name__} layer")

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        for kind, what in self.layers:
            if kind == "linear":
                x = stacked_linear(x, self.param(f"{what}.weight"), self.param(f"{what}.bias"))
            else:
                x = what(x)
        return x


class StackedEncoder(Stacked):
    """A stacked ``ConvEncoder``: its im2col forward with each matrix product batched."""

    def __init__(self, modules: Sequence[ConvEncoder]) -> None:
        super().__init__(modules)
        self.out_dim = modules[0].out_dim

    def _conv(self, h: torch.Tensor, index: int, k: int) -> torch.Tensor:
        """2x2 convolution ``net[index]`` of each copy on [K * N, H, W, C] maps."""
        weight = self.param(f"net.{index}.weight")
        patches = patches_2x2(h)
        n, rows, cols, _ = patches.shape
        out = stacked_linear(
            patches.reshape(k, -1, patches.shape[-1]),
            weight.reshape(k, weight.shape[1], -1),
            self.param(f"net.{index}.bias"),
        )
        return out.reshape(n, rows, cols, weight.shape[1])

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        k, batch = obs.shape[0], obs.shape[1:-3]
        x = obs.reshape(-1, *obs.shape[-3:]).float()
        h = self._conv(x, 0, k)
        h = F.relu(F.max_pool2d(h.permute(0, 3, 1, 2), 2)).permute(0, 2, 3, 1)
        h = F.relu(self._conv(h, 3, k))
        h = F.relu(self._conv(h, 5, k))
        return h.permute(0, 3, 1, 2).reshape(k, *batch, self.out_dim)


def stack_networks(modules: Sequence[nn.Module]) -> Stacked:
    """The stacked form of the runs' copies of one network of the actor-critic."""
    if isinstance(modules[0], ConvEncoder):
        return StackedEncoder(modules)
    if isinstance(modules[0], nn.Sequential):
        return StackedMLP(modules)
    raise ValueError(f"cannot stack a {type(modules[0]).__name__} network")


def stack_actor_critic(models: Sequence[nn.Module], obs_shape, num_actions: int):
    """An actor-critic of the same TensorDict structure whose networks are ``Stacked``
    of the runs' networks: a TensorDict with batch ``[K, ...]`` runs run k on row k."""
    population = make_actor_critic(obs_shape, num_actions)
    per_run = [network_leaves(m) for m in models]
    for i, leaf in enumerate(network_leaves(population)):
        leaf.module = stack_networks([leaves[i].module for leaves in per_run])
    return population


def clip_grad_norm_per_run(params: Sequence[torch.Tensor], max_norm: float) -> torch.Tensor:
    """``torch.nn.utils.clip_grad_norm_`` applied to each run's slice of stacked gradients:
    returns the K total norms before clipping, as torch returns the one."""
    grads = [p.grad for p in params if p.grad is not None]
    norms = torch.stack([g.flatten(1).norm(dim=1) for g in grads], dim=1).norm(dim=1)
    coef = (max_norm / (norms + 1e-6)).clamp(max=1.0)
    for g in grads:
        g.mul_(coef.view(-1, *([1] * (g.dim() - 1))))
    return norms
