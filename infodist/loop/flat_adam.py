"""Adam whose step runs once over each parameter group's flat buffer.

On the CPU, torch's foreach Adam loops over a group's tensors in C++, about ten kernels a
tensor: the default actor-critic's 14 tensors cost ~700 us a step, the same arithmetic on one
buffer ~250 us (docs/benchmarks.md, session 28), ~4% of a default training. The arithmetic is
elementwise, so stepping one buffer is torch's own Adam on the same values, and the result is
the per-tensor optimiser's bit for bit (tests/test_flat_adam.py).

Each parameter's view starts where its own allocation would (a 64-byte boundary on the CPU):
MKL's matrix products round differently on operands at other offsets, so packed views (no
gaps) changed a default training's losses in the last bits from its 289th Adam step on.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import torch

#: Adam options under which a group is stepped by torch's Adam, tensor by tensor.
_PER_TENSOR_OPTIONS = ("amsgrad", "differentiable", "fused", "capturable")
#: Where each parameter's view starts in the flat buffer, by device type: on the boundary
#: torch's allocator gives every tensor it allocates (c10's 64 bytes on the CPU; the CUDA
#: caching allocator's 512-byte blocks elsewhere).
ALIGN_BYTES = {"cpu": 64}
OTHER_DEVICES_ALIGN_BYTES = 512


def align_bytes(device: torch.device) -> int:
    """The boundary a parameter's view starts on for tensors on ``device``."""
    return ALIGN_BYTES.get(device.type, OTHER_DEVICES_ALIGN_BYTES)


@dataclass
class _FlatGroup:
    """One parameter group's buffers and the views ``FlatAdam.state`` holds of them."""

    group: dict[str, Any]  # the param group this was built for (identity checked)
    layout: _Layout  # where each parameter lies in the buffers
    param: torch.nn.Parameter  # the flat buffer every parameter of the group is a view of
    inner: torch.optim.Adam  # torch's Adam over ``param`` alone
    exp_avg: list[torch.Tensor]  # per-parameter views of the flat moments (after a step)
    exp_avg_sq: list[torch.Tensor]
    steps: torch.Tensor | None = None  # one step counter per parameter, [len(params)]
    step_views: list[torch.Tensor] | None = None


class FlatAdam(torch.optim.Adam):
    """``torch.optim.Adam`` (the same constructor, param groups, ``state`` and state dict
    layout) whose step, for each group it can, concatenates the gradients once and updates
    one flat buffer that the group's parameters and moments are views of.

    ``self.state`` stays the truth. Each step first checks that a group's parameters and
    per-parameter moments are still views of its buffers, and rebuilds the buffers from them
    where something else wrote them: a loaded state dict, a cleared state (ITER), a
    population writing a run's moments, a parameter's ``data`` reassigned. Each parameter
    keeps its own step counter (a view of one per-group vector), so a checkpoint loads into
    torch's Adam as it is. A group it cannot flatten is stepped by torch's Adam exactly as
    before: a gradient missing this step, parameters of mixed dtype or device, sparse,
    complex or non-contiguous ones, one of ``_PER_TENSOR_OPTIONS`` set, or moments missing
    for some parameters or at different steps.
    """

    def __init__(self, params: Iterable[Any], **options: Any) -> None:
        super().__init__(params, **options)
        self._flat: list[_FlatGroup | None] = []

    @torch.no_grad()
    def step(self, closure: Callable[[], Any] | None = None) -> Any:
        loss = None
        if closure is not None:
            with torch.enable_grad():
                loss = closure()
        if not hasattr(self, "_flat"):  # unpickled: __setstate__ keeps torch's fields only
            self._flat = []
        per_tensor = [
            index for index in range(len(self.param_groups)) if not self._step_flat(index)
        ]
        if per_tensor:
            self._step_per_tensor(per_tensor)
        return loss

    # -- one group on its flat buffer ------------------------------------------------------
    def _step_flat(self, index: int) -> bool:
        """Step group ``index`` on its flat buffer; False where torch's Adam must step it."""
        group = self.param_groups[index]
        params = group["params"]
        if not params or any(group.get(option) for option in _PER_TENSOR_OPTIONS):
            return False
        grads = [p.grad for p in params]
        if any(g is None or g.is_sparse for g in grads):
            return False
        flat = self._flat_group(index, group)
        if flat is None or not self._moments_ready(flat, params):
            return False
        flat.param.grad = flat.layout.flatten(grads)
        inner_group = flat.inner.param_groups[0]
        for key, value in group.items():
            if key != "params":
                inner_group[key] = value
        flat.inner.step()
        flat.param.grad = None
        assert flat.steps is not None
        flat.steps += 1
        return True

    def _flat_group(self, index: int, group: dict[str, Any]) -> _FlatGroup | None:
        """The group's buffers, (re)built where its parameters are no longer their views;
        None where its parameters cannot share one buffer."""
        while len(self._flat) <= index:
            self._flat.append(None)
        flat = self._flat[index]
        params = group["params"]
        if flat is not None and flat.group is group and flat.layout.holds(params, flat.param):
            return flat
        if not _flattenable(params):
            return None
        layout = _Layout(params)
        buffer = layout.flatten([p.detach() for p in params])
        for p, view in zip(params, layout.views(buffer), strict=True):
            p.data = view
        param = torch.nn.Parameter(buffer)
        inner = torch.optim.Adam([param], **self.defaults)  # the group's options: each step
        flat = _FlatGroup(group, layout, param, inner, [], [])
        self._flat[index] = flat
        return flat

    def _moments_ready(self, flat: _FlatGroup, params: list[torch.Tensor]) -> bool:
        """Whether ``self.state`` holds the group's moments as views of its buffers, after
        creating them (no state yet) or rebuilding them from ``self.state``."""
        states = [self.state.get(p) for p in params]
        if flat.step_views is not None and all(
            s is not None
            and s.get("step") is step
            and s.get("exp_avg") is avg
            and s.get("exp_avg_sq") is sq
            for s, step, avg, sq in zip(
                states, flat.step_views, flat.exp_avg, flat.exp_avg_sq, strict=True
            )
        ):
            return True
        buffer = flat.param.detach()
        scalar = torch.float64 if torch.get_default_dtype() == torch.float64 else torch.float32
        if all(not s for s in states):  # fresh, as torch's Adam initialises a parameter
            avg, sq = torch.zeros_like(buffer), torch.zeros_like(buffer)
            steps = torch.zeros(len(params), dtype=scalar)
        elif all(_adam_state(s, p) for s, p in zip(states, params, strict=True)):
            counts = {float(s["step"]) for s in states}  # type: ignore[index]
            if len(counts) != 1:
                return False
            avg = flat.layout.flatten([s["exp_avg"] for s in states])  # type: ignore[index]
            sq = flat.layout.flatten([s["exp_avg_sq"] for s in states])  # type: ignore[index]
            steps = torch.full((len(params),), counts.pop(), dtype=scalar)
        else:
            return False
        flat.exp_avg, flat.exp_avg_sq = flat.layout.views(avg), flat.layout.views(sq)
        flat.steps, flat.step_views = steps, list(steps.unbind())
        for p, step, a, s in zip(
            params, flat.step_views, flat.exp_avg, flat.exp_avg_sq, strict=True
        ):
            self.state[p] = {"step": step, "exp_avg": a, "exp_avg_sq": s}
        flat.inner.state[flat.param] = {"step": steps[0].clone(), "exp_avg": avg, "exp_avg_sq": sq}
        return True

    # -- groups torch's Adam steps ---------------------------------------------------------
    def _step_per_tensor(self, indices: list[int]) -> None:
        """torch's Adam step over the groups at ``indices`` alone; their flat buffers are
        rebuilt from ``self.state`` afterwards (its step counters may now differ per
        parameter)."""
        every = self.param_groups
        try:
            self.param_groups = [every[index] for index in indices]
            super().step()
        finally:
            self.param_groups = every
        for index in indices:
            flat = self._flat[index] if index < len(self._flat) else None
            if flat is not None:
                flat.step_views = None  # the next flat step reads the moments again


def _flattenable(params: list[torch.Tensor]) -> bool:
    """Whether a group's parameters can be views of one flat buffer."""
    first = params[0]
    return all(
        p.dtype == first.dtype
        and p.device == first.device
        and p.layout == torch.strided
        and p.is_floating_point()
        and p.is_contiguous()
        for p in params
    )


def _adam_state(state: dict[str, Any] | None, param: torch.Tensor) -> bool:
    """Whether ``state`` is Adam's plain state for ``param`` (step and two moments)."""
    return (
        state is not None
        and set(state) == {"step", "exp_avg", "exp_avg_sq"}
        and all(
            state[key].shape == param.shape
            and state[key].dtype == param.dtype
            and state[key].device == param.device
            for key in ("exp_avg", "exp_avg_sq")
        )
    )


class _Layout:
    """Where a group's parameters lie in its flat buffers: in order, each from a multiple of
    ``align_bytes``, zeros between them (Adam leaves zeros with zero gradients zero)."""

    def __init__(self, params: list[torch.Tensor]) -> None:
        first = params[0]
        step = max(1, align_bytes(first.device) // first.element_size())
        self.shapes = [p.shape for p in params]
        self.starts: list[int] = []
        at = 0
        for p in params:
            self.starts.append(at)
            at += -(-p.numel() // step) * step
        self.size = at
        # zero gaps, so that one cat lays a list of tensors out in this order
        ends = [start + p.numel() for start, p in zip(self.starts, params, strict=True)]
        gaps = [nxt - end for end, nxt in zip(ends, [*self.starts[1:], at], strict=True)]
        self._gaps = [first.new_zeros(gap) if gap else None for gap in gaps]

    def flatten(self, tensors: list[torch.Tensor]) -> torch.Tensor:
        """``tensors`` (shaped as the parameters) laid out in one new buffer: one ``cat``."""
        parts: list[torch.Tensor] = []
        for tensor, gap in zip(tensors, self._gaps, strict=True):
            parts.append(tensor.reshape(-1))
            if gap is not None:
                parts.append(gap)
        return torch.cat(parts)

    def holds(self, params: list[torch.Tensor], buffer: torch.Tensor) -> bool:
        """Whether ``params`` are still this layout's views of ``buffer`` (nothing has
        reassigned their ``data``)."""
        base, size = buffer.data_ptr(), buffer.element_size()
        return len(params) == len(self.starts) and all(
            p.data_ptr() == base + start * size
            for p, start in zip(params, self.starts, strict=True)
        )

    def views(self, buffer: torch.Tensor) -> list[torch.Tensor]:
        """Each parameter's view of ``buffer``."""
        return [
            buffer[start : start + shape.numel()].view(shape)
            for start, shape in zip(self.starts, self.shapes, strict=True)
        ]
