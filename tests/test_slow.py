"""Long checks (``make test-slow``): the published claims at full default budgets."""

from __future__ import annotations

import pytest

from infodist.config import compose
from infodist.loop.trainer import Trainer
from infodist.stages.cache import prepare


@pytest.mark.slow
def test_default_job_solves_the_two_room_task(tmp_path):
    """``python -m infodist.train``: greedy success >= 0.9 on 200 fresh M1 layouts."""
    cfg = compose([f"run_dir={tmp_path}", "progress=false"])
    summary = Trainer(cfg).train()
    assert summary["final_success"] >= 0.9
    assert summary["frames_to_threshold"] is not None
    assert summary["frames_to_threshold"] <= 133_000, "slower than torch-ac's ~133k frames"


@pytest.mark.slow
@pytest.mark.parametrize("method", ["infodist", "distill", "capacity", "explore"])
def test_every_method_solves_the_two_room_task(tmp_path, method):
    cfg = compose(
        [
            f"method={method}",
            f"run_dir={tmp_path / 'run'}",
            "progress=false",
            f"cache_dir={tmp_path / 'cache'}",
        ]
    )
    assert Trainer(prepare(cfg)).train()["final_success"] >= 0.9
