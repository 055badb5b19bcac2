"""wandb as its users expect: offline by default, config logged, a run dir per job."""

from __future__ import annotations

import json

from tests.conftest import TINY, run_module


def test_offline_wandb_run_writes_its_files_in_the_run_dir(tmp_path):
    run_dir = tmp_path / "run"
    done = run_module(
        "infodist.train",
        *TINY,
        "eval.every_frames=128",
        f"run_dir={run_dir}",
        "logger=wandb",
        timeout=300,
        env={"WANDB_MODE": "offline", "WANDB_SILENT": "true"},
    )
    assert done.returncode == 0, done.stderr[-2000:]
    runs = list((run_dir / "wandb").glob("offline-run-*"))
    assert len(runs) == 1, list((run_dir / "wandb").glob("*"))
    records = next(runs[0].glob("run-*.wandb")).read_bytes()  # what `wandb sync` uploads
    for logged in (b"total_frames", b"multiroom_n2", b"train/success", b"eval/success"):
        assert logged in records, logged  # the resolved config and both namespaces
    assert b"final_success" in records  # summary.json as the run summary
    # the CSV stays the source of truth beside it
    assert (run_dir / "metrics.csv").exists()
    assert json.loads((run_dir / "summary.json").read_text())["frames"] == 256
