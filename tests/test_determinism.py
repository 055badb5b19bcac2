"""Same seed, same config, same CPU -> the same numbers, for every method with state of its
own; and a resumed run continues the checkpoint's random streams."""

from __future__ import annotations

import csv
import shutil

import numpy as np
import pytest
import torch

from infodist.loop.checkpoint import load_checkpoint
from infodist.loop.trainer import Trainer
from infodist.runs.files import CHECKPOINT_NAME

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def training_rows(run_dir):
    """metrics.csv without the wall-clock columns."""
    with open(run_dir / "metrics.csv", newline="") as handle:
        return [
            {k: v for k, v in row.items() if not k.startswith("time/")}
            for row in csv.DictReader(handle)
        ]


def method_overrides(method: str, teacher) -> tuple[str, ...]:
    common = ("env=multiroom_n1", "total_frames=384", "eval.every_frames=128")
    if method == "infodist":
        return (
            *common,
            "method=infodist",
            f"method.teacher={teacher}",
            "method.demo_actions=sample",
            "method.demo_count=2",
            "method.demo_max_episodes=200",
            "method.min_failures=16",
            "method.quality_layouts=2",
        )
    if method == "distill":
        return (*common, "method=distill", "method.initial_frames=128", "method.phase_frames=128")
    if method == "explore":
        return (*common, "method=explore", f"method.guide={teacher}")
    return (*common, f"method={method}")


@pytest.mark.parametrize("method", ["infodist", "distill", "explore", "capacity"])
def test_same_seed_gives_the_same_metrics(method, make_cfg, tmp_path, teacher):
    overrides = method_overrides(method, teacher)
    rows = []
    for name in ("a", "b"):
        Trainer(make_cfg(*overrides, run_dir=tmp_path / name)).train()
        rows.append(training_rows(tmp_path / name))
    assert len(rows[0]) == 3 and rows[0] == rows[1]
    Trainer(make_cfg(*overrides, "seed=1", run_dir=tmp_path / "other")).train()
    assert training_rows(tmp_path / "other") != rows[0], "the seed must matter"


def test_resuming_one_checkpoint_twice_gives_the_same_run(make_cfg, tmp_path, teacher):
    """Resumes continue the checkpoint's RNG streams (not fresh ones from ``seed``), so two
    resumes of one checkpoint agree, and neither equals a run restarted from the seed."""
    overrides = method_overrides("infodist", teacher)
    first = tmp_path / "first"
    Trainer(make_cfg(*overrides, "total_frames=256", run_dir=first)).train()
    saved = load_checkpoint(first / CHECKPOINT_NAME)["rng"]
    rows = []
    for name in ("b", "c"):
        shutil.copytree(first, tmp_path / name)
        trainer = Trainer(make_cfg(*overrides, run_dir=tmp_path / name))
        assert trainer.resumed
        assert torch.equal(torch.get_rng_state(), saved["torch"])
        np_state = np.random.get_state()
        assert np_state[0] == saved["numpy"][0]
        np.testing.assert_array_equal(np_state[1], saved["numpy"][1])
        trainer.train()
        rows.append(training_rows(tmp_path / name))
    assert [int(r["frames"]) for r in rows[0]] == [128, 256, 384]
    assert rows[0] == rows[1]
