"""The allocator setting a training process applies (infodist.loop.allocator)."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

# In a fresh interpreter: page faults per minibatch step (forward, backward) of a stacked
# population of 4 encoders on 256 observations each, after the setting or not. The step's
# 1-3 MB activations and gradients are what glibc hands back and faults in again by default.
FAULTS = """
import resource
import torch
from infodist.loop.allocator import keep_freed_memory
from infodist.loop.models import ConvEncoder
from infodist.loop.stacked import stack_networks
applied = keep_freed_memory()
torch.manual_seed(0)
encoder = stack_networks([ConvEncoder((7, 7, 3)) for _ in range(4)])
obs = torch.randint(0, 6, (4, 256, 7, 7, 3), dtype=torch.uint8)
def step():
    encoder(obs).square().mean().backward()
for _ in range(10):
    step()
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(50):
    step()
print(applied, (resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before) // 50)
"""


def faults(keep: bool) -> tuple[str, int]:
    env = {**os.environ, "INFODIST_KEEP_FREED_MEMORY": "1" if keep else "0"}
    out = subprocess.run(
        [sys.executable, "-c", FAULTS], env=env, capture_output=True, text=True, check=True
    )
    applied, count = out.stdout.split()
    return applied, int(count)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt")
def test_freed_blocks_are_reused_instead_of_faulted_in_again():
    applied, kept = faults(keep=True)
    assert applied == "True"
    # glibc's default sometimes happens to reuse the blocks too (its mmap threshold adapts):
    # 2 of 30 fresh interpreters faulted 0 and 27 times a step since patches_2x2's own
    # backward (none of 30 before), so the default's count is its highest of three.
    readings = [faults(keep=False) for _ in range(3)]
    assert all(opted_out == "False" for opted_out, _ in readings)
    default = max(count for _, count in readings)
    # Measured (50 steps after 10 of warm-up): 150-320 faults a step by default, 0-2 kept.
    # Kept steps fault now and then (a one-off 30-360 page spike), and more often on a busy
    # machine, so the test compares the two settings rather than bounding the kept count.
    assert default > 5 * max(kept, 10), (kept, default)


def test_the_setting_is_applied_once_per_process(monkeypatch):
    from infodist.loop import allocator

    calls = []
    monkeypatch.setattr(allocator, "_applied", None)
    monkeypatch.setattr(allocator, "_set_thresholds", lambda: calls.append(1) or True)
    assert allocator.keep_freed_memory() and allocator.keep_freed_memory()
    assert calls == [1]
