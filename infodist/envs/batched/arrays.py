"""The array operations the engine is written in, for numpy and for torch.

The engine's transition and view are ~70 operations on ``[N]``-sized arrays. On a CPU at a
training's N (16-64 envs) each costs its dispatch, not its arithmetic, and numpy dispatches
cheaper than torch (``python -m scripts.bench_batched --array-backends numpy,torch``;
docs/benchmarks.md has the figures), so on the CPU the engine keeps its state in numpy
arrays; on any other device, or compiled with ``torch.compile``, in torch tensors. The code
is written once, against an :class:`ArrayOps`: the same operations in both, with the same
results (integers, and float64 rewards cast to float32 alike), so the engine's transitions
do not depend on the backend (``tests/test_batched_env.py`` runs both). What leaves the
engine is always a torch tensor (numpy's shares its memory: no copy).
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np
import torch

Array = Any  # np.ndarray or torch.Tensor, as the engine's ArrayOps says

#: The engine's array backends: ``auto`` is numpy on the CPU (uncompiled), else torch.
ARRAY_BACKENDS = ("auto", "numpy", "torch")


class ArrayOps(Protocol):
    """What the engine needs of an array library, spelled alike for numpy and torch."""

    name: str

    def where(self, cond: Array, a: Any, b: Any) -> Array: ...
    def stack(self, arrays: list[Array], axis: int) -> Array: ...
    def rows(self, table: Array, index: Array) -> Array: ...
    def put_rows(self, table: Array, index: Array, values: Array) -> None: ...
    def take(self, table: Array, index: Array) -> Array: ...
    def copy(self, x: Array) -> Array: ...
    def int64(self, x: Array) -> Array: ...
    def uint8(self, x: Array) -> Array: ...
    def float32(self, x: Array) -> Array: ...
    def float64(self, x: Array) -> Array: ...
    def swap12(self, x: Array) -> Array: ...
    def zeros(self, shape: tuple[int, ...], dtype: str) -> Array: ...
    def full(self, shape: tuple[int, ...], value: int, dtype: str) -> Array: ...
    def arange(self, n: int) -> Array: ...
    def constant(self, values: Any, dtype: str) -> Array: ...
    def from_host(self, x: np.ndarray) -> Array: ...
    def index(self, x: torch.Tensor | np.ndarray) -> Array: ...
    def nonzero(self, mask: Array) -> Array: ...
    def minimum(self, a: Array, b: Array) -> Array: ...
    def maximum(self, a: Array, b: Array) -> Array: ...
    def from_torch(self, x: torch.Tensor) -> Array: ...
    def to_torch(self, x: Array) -> torch.Tensor: ...


class NumpyOps:
    """:class:`ArrayOps` on numpy arrays (host memory)."""

    name = "numpy"
    where = staticmethod(np.where)

    def stack(self, arrays: list[np.ndarray], axis: int) -> np.ndarray:
        return np.stack(arrays, axis)

    def rows(self, table: np.ndarray, index: np.ndarray) -> np.ndarray:
        return table.take(index, axis=0)  # a few times cheaper than table[index]

    def put_rows(self, table: np.ndarray, index: np.ndarray, values: np.ndarray) -> None:
        table[index] = values

    def take(self, table: np.ndarray, index: np.ndarray) -> np.ndarray:
        return table.take(index)

    def copy(self, x: np.ndarray) -> np.ndarray:
        return x.copy()

    def int64(self, x: np.ndarray) -> np.ndarray:
        return x.astype(np.int64)

    def uint8(self, x: np.ndarray) -> np.ndarray:
        return x.astype(np.uint8)

    def float32(self, x: np.ndarray) -> np.ndarray:
        return x.astype(np.float32)

    def float64(self, x: np.ndarray) -> np.ndarray:
        return x.astype(np.float64)

    def swap12(self, x: np.ndarray) -> np.ndarray:
        return x.swapaxes(1, 2)

    def zeros(self, shape: tuple[int, ...], dtype: str) -> np.ndarray:
        return np.zeros(shape, dtype=dtype)

    def full(self, shape: tuple[int, ...], value: int, dtype: str) -> np.ndarray:
        return np.full(shape, value, dtype=dtype)

    def arange(self, n: int) -> np.ndarray:
        return np.arange(n, dtype=np.int64)

    def constant(self, values: Any, dtype: str) -> np.ndarray:
        return np.asarray(values, dtype=dtype)

    def from_host(self, x: np.ndarray) -> np.ndarray:
        return x

    def index(self, x: torch.Tensor | np.ndarray) -> np.ndarray:
        if isinstance(x, torch.Tensor):
            return x.cpu().numpy().astype(np.int64, copy=False)
        return np.asarray(x, dtype=np.int64)

    def nonzero(self, mask: np.ndarray) -> np.ndarray:
        return np.flatnonzero(mask)

    minimum = staticmethod(np.minimum)
    maximum = staticmethod(np.maximum)

    def from_torch(self, x: torch.Tensor) -> np.ndarray:
        return x.cpu().numpy()

    def to_torch(self, x: np.ndarray) -> torch.Tensor:
        return torch.from_numpy(x)


_TORCH_DTYPES = {
    "bool": torch.bool,
    "uint8": torch.uint8,
    "int64": torch.int64,
    "float32": torch.float32,
    "float64": torch.float64,
}


class TorchOps:
    """:class:`ArrayOps` on torch tensors on ``device``."""

    name = "torch"
    where = staticmethod(torch.where)

    def __init__(self, device: torch.device) -> None:
        self.device = device

    def stack(self, arrays: list[torch.Tensor], axis: int) -> torch.Tensor:
        return torch.stack(arrays, axis)

    def rows(self, table: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
        return table.index_select(0, index)

    def put_rows(self, table: torch.Tensor, index: torch.Tensor, values: torch.Tensor) -> None:
        table.index_copy_(0, index, values)

    def take(self, table: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
        return table.take(index)

    def copy(self, x: torch.Tensor) -> torch.Tensor:
        return x.clone()

    def int64(self, x: torch.Tensor) -> torch.Tensor:
        return x.long()

    def uint8(self, x: torch.Tensor) -> torch.Tensor:
        return x.to(torch.uint8)

    def float32(self, x: torch.Tensor) -> torch.Tensor:
        return x.float()

    def float64(self, x: torch.Tensor) -> torch.Tensor:
        return x.double()

    def swap12(self, x: torch.Tensor) -> torch.Tensor:
        return x.transpose(1, 2)

    def zeros(self, shape: tuple[int, ...], dtype: str) -> torch.Tensor:
        return torch.zeros(shape, dtype=_TORCH_DTYPES[dtype], device=self.device)

    def full(self, shape: tuple[int, ...], value: int, dtype: str) -> torch.Tensor:
        return torch.full(shape, value, dtype=_TORCH_DTYPES[dtype], device=self.device)

    def arange(self, n: int) -> torch.Tensor:
        return torch.arange(n, device=self.device)

    def constant(self, values: Any, dtype: str) -> torch.Tensor:
        return torch.as_tensor(np.asarray(values), dtype=_TORCH_DTYPES[dtype], device=self.device)

    def from_host(self, x: np.ndarray) -> torch.Tensor:
        return torch.from_numpy(x).to(self.device)

    def index(self, x: torch.Tensor | np.ndarray) -> torch.Tensor:
        return torch.as_tensor(x, device=self.device).long()

    def nonzero(self, mask: torch.Tensor) -> torch.Tensor:
        return mask.nonzero().view(-1)

    minimum = staticmethod(torch.minimum)
    maximum = staticmethod(torch.maximum)

    def from_torch(self, x: torch.Tensor) -> torch.Tensor:
        return x.to(self.device)

    def to_torch(self, x: torch.Tensor) -> torch.Tensor:
        return x


def array_ops(backend: str, device: torch.device, compiled: bool = False) -> ArrayOps:
    """The engine's :class:`ArrayOps` for ``backend`` (one of ``ARRAY_BACKENDS``) on
    ``device``: ``auto`` is numpy on the CPU unless the step is compiled (torch.compile
    traces torch), torch elsewhere."""
    if backend not in ARRAY_BACKENDS:
        raise ValueError(f"array backend {backend!r}: expected one of {ARRAY_BACKENDS}")
    if backend == "auto":
        backend = "numpy" if device.type == "cpu" and not compiled else "torch"
    if backend == "numpy":
        if device.type != "cpu":
            raise ValueError(f"array backend 'numpy' holds the envs on the CPU, not on {device}")
        if compiled:
            raise ValueError("a compiled engine step (compile_step) needs array backend 'torch'")
        return NumpyOps()
    return TorchOps(device)
