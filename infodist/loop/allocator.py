"""Keep freed memory in the process instead of handing it back to the OS at every free.

A PPO minibatch of this project's networks allocates and frees a handful of 1-3 MB
activations (the first convolution's output, its max-pool gradient). Glibc serves blocks
that large with fresh ``mmap`` pages, or trims them off the heap's top when freed, so every
minibatch page-faults them in again: ~6-7k page faults per 4-run population update.
``mallopt`` with a fixed mmap threshold (32 MiB, glibc's largest) and a 256 MiB trim
threshold keeps them on the heap: ~200 faults per update and a faster update
(docs/benchmarks.md, session 20). It changes where memory comes from, never a computed
number. Linux with glibc only; ``INFODIST_KEEP_FREED_MEMORY=0`` leaves the allocator alone.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import sys

#: glibc's ``mallopt`` parameters (malloc.h)
M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3
MMAP_THRESHOLD = 32 * 1024 * 1024  # DEFAULT_MMAP_THRESHOLD_MAX on 64-bit: the largest allowed
TRIM_THRESHOLD = 256 * 1024 * 1024
OPT_OUT = "INFODIST_KEEP_FREED_MEMORY"

_applied: bool | None = None


def keep_freed_memory() -> bool:
    """Set the thresholds once per process; True where they are in effect."""
    global _applied
    if _applied is None:
        _applied = _set_thresholds()
    return _applied


def _set_thresholds() -> bool:
    if os.environ.get(OPT_OUT, "1") == "0" or not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):  # not glibc (musl has no mallopt of these)
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    return bool(mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and bool(
        mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD)
    )
