"""The PPO stage end to end: learning, determinism, resume after SIGKILL, checkpoints."""

from __future__ import annotations

import csv
import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from infodist import load_policy
from infodist.errors import CheckpointError
from infodist.loop.checkpoint import load_checkpoint
from infodist.loop.trainer import Trainer
from infodist.runs.files import CHECKPOINT_NAME
from tests.conftest import ONE_ROOM, ROOT, run_module


def read_metrics(run_dir):
    with open(run_dir / "metrics.csv", newline="") as handle:
        return list(csv.DictReader(handle))


def test_ppo_learns_one_room_task(make_cfg, tmp_path):
    """A 1-room task: a random policy rarely succeeds greedily; 12k PPO frames suffice."""
    cfg = make_cfg(*ONE_ROOM)
    untrained = Trainer(cfg).evaluate()
    summary = Trainer(cfg).train()
    assert summary["frames"] == 12288
    assert summary["final_success"] >= 0.6
    assert summary["final_success"] > untrained["success_rate"] + 0.3


def test_same_seed_same_metrics(make_cfg, tmp_path):
    runs = []
    for name in ("a", "b"):
        run_dir = tmp_path / name
        Trainer(make_cfg("total_frames=512", run_dir=run_dir)).train()
        runs.append(
            [
                {k: v for k, v in r.items() if not k.startswith("time/")}
                for r in read_metrics(run_dir)
            ]
        )
    assert len(runs[0]) == 4
    assert runs[0] == runs[1]
    other = tmp_path / "c"
    Trainer(make_cfg("total_frames=512", "seed=1", run_dir=other)).train()
    changed = [
        {k: v for k, v in r.items() if not k.startswith("time/")} for r in read_metrics(other)
    ]
    assert changed != runs[0]


def test_outputs_and_evaluation_round_trip(make_cfg, tmp_path):
    run_dir = tmp_path / "run"
    summary = Trainer(make_cfg("raw_fps_frames=512", run_dir=run_dir)).train()
    written = json.loads((run_dir / "summary.json").read_text())
    assert written == summary
    assert summary["raw_env_fps"] > 0
    assert summary["fps_over_raw"] == pytest.approx(summary["fps"] / summary["raw_env_fps"])
    for key in ("frames", "wall_time_s", "fps", "final_success", "frames_to_threshold"):
        assert key in summary
    header = read_metrics(run_dir)[0].keys()
    for key in (
        "frames",
        "time/wall",
        "time/fps",
        "ppo/loss_objective",
        "ppo/loss_critic",
        "ppo/loss_entropy",
        "ppo/entropy",
        "ppo/kl_approx",
        "ppo/explained_variance",
    ):
        assert key in header

    policy = load_policy(run_dir / CHECKPOINT_NAME)
    obs = np.random.default_rng(0).integers(0, 11, size=(5, 7, 7, 3), dtype=np.uint8)
    actions = policy.act(obs)
    assert actions.shape == (5,) and actions.dtype == np.int64
    assert ((actions >= 0) & (actions < 7)).all()
    assert policy.features(obs).shape == (5, 64)

    result = run_module(
        "infodist.evaluate",
        f"checkpoint={run_dir / CHECKPOINT_NAME}",
        "env=multiroom_n2",
        "episodes=6",
        "seed=3",
    )
    assert result.returncode == 0, result.stderr
    line = json.loads(result.stdout.strip().splitlines()[-1])
    assert set(line) == {"success_rate", "mean_return", "mean_length", "episodes"}
    assert line["episodes"] == 6


@pytest.mark.parametrize(("every", "evaluations"), [(256, 2), (384, 2)])
def test_the_final_evaluation_reuses_the_last_periodic_one(
    make_cfg, tmp_path, monkeypatch, every, evaluations
):
    """A budget the evaluation period divides ends with a periodic evaluation of the final
    policy: the summary takes its numbers instead of playing the same layouts again; other
    budgets evaluate once more at the end. Either way the summary's final numbers are those
    a fresh evaluation of the trained policy gives."""
    calls = []
    evaluate = Trainer.evaluate

    def counted(self):
        calls.append(self.progress.frames)
        return evaluate(self)

    monkeypatch.setattr(Trainer, "evaluate", counted)
    cfg = make_cfg("total_frames=512", f"eval.every_frames={every}", "eval.episodes=6")
    trainer = Trainer(cfg)
    summary = trainer.train()
    assert len(calls) == evaluations and calls[-1] == 512
    fresh = evaluate(trainer)
    assert summary["final_success"] == fresh["success_rate"]
    assert summary["final_return"] == fresh["mean_return"]
    assert summary["final_length"] == fresh["mean_length"]
    last = read_metrics(Path(cfg.run_dir))[-1]
    assert (last["eval/success"] != "") == (every == 256)


def test_evaluate_cli_rejects_missing_and_corrupt_checkpoints(tmp_path):
    missing = run_module("infodist.evaluate", f"checkpoint={tmp_path / 'nope.pt'}")
    assert missing.returncode == 2 and "does not exist" in missing.stderr
    corrupt = tmp_path / "bad.pt"
    corrupt.write_bytes(b"not a checkpoint")
    bad = run_module("infodist.evaluate", f"checkpoint={corrupt}")
    assert bad.returncode == 2 and "corrupt" in bad.stderr
    assert "Traceback" not in bad.stderr + missing.stderr
    with pytest.raises(CheckpointError, match="corrupt"):
        load_checkpoint(corrupt)


def test_kill_and_rerun_resumes_from_last_checkpoint(tmp_path):
    """SIGKILL mid-run, rerun the same command: it continues, losing < 1 checkpoint interval."""
    run_dir = tmp_path / "run"
    args = [
        "num_envs=4",
        "num_steps=32",
        "minibatch_size=64",
        "epochs=1",
        "total_frames=12800",
        "eval.every_frames=0",
        "eval.episodes=4",
        "checkpoint.every_updates=5",
        "torch_threads=1",
        "progress=false",
        "raw_fps_frames=0",
        f"hydra.run.dir={run_dir}",
    ]
    cmd = [sys.executable, "-m", "infodist.train", *args]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    ckpt = run_dir / CHECKPOINT_NAME
    deadline = time.time() + 120
    while time.time() < deadline and not (ckpt.exists() and load_checkpoint(ckpt)["updates"] >= 10):
        time.sleep(0.2)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    killed_at = load_checkpoint(ckpt)["updates"]
    assert 10 <= killed_at < 100, "the run finished before it could be killed"
    rows_before = len(read_metrics(run_dir))
    # At most one interval lost: a kill can land after update 5k+5 is logged but before its
    # checkpoint is renamed into place.
    assert rows_before - killed_at <= 5

    result = run_module("infodist.train", *args)
    assert result.returncode == 0, result.stderr
    rows = read_metrics(run_dir)
    assert [int(r["update"]) for r in rows] == list(range(1, 101))
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["resumed"] and summary["frames"] == 12800
    # A finished run is detected: rerunning returns its summary without training.
    again = run_module("infodist.train", *args)
    assert again.returncode == 0 and len(read_metrics(run_dir)) == 100


def test_resume_refuses_a_different_config(make_cfg, tmp_path):
    run_dir = tmp_path / "run"
    Trainer(make_cfg(run_dir=run_dir)).train()
    with pytest.raises(CheckpointError, match="lr"):
        Trainer(make_cfg("lr=0.5", run_dir=run_dir))


def test_resume_from_an_older_checkpoint_format(make_cfg, tmp_path):
    """Checkpoints from before batch-transform state was saved still resume (stateless
    transforms); one that lacks what a resume needs is refused in one sentence."""
    import torch

    run_dir = tmp_path / "run"
    Trainer(make_cfg(run_dir=run_dir)).train()
    path = run_dir / CHECKPOINT_NAME
    state = load_checkpoint(path)
    del state["batch_transforms"]
    torch.save(state, path)
    resumed = Trainer(make_cfg("total_frames=384", run_dir=run_dir))
    assert resumed.resumed and resumed.ctx.frames == 256
    del state["optimizer"]
    torch.save(state, path)
    with pytest.raises(CheckpointError, match="lacks optimizer"):
        Trainer(make_cfg("total_frames=384", run_dir=run_dir))


def test_resume_from_a_checkpoint_of_the_functional_ppo_loss(make_cfg, tmp_path):
    """Checkpoints written while ClipPPOLoss was functionalised name the loss's parameters
    ``actor_network_params.*`` / ``critic_network_params.*``: they resume all the same."""
    import torch

    run_dir = tmp_path / "run"
    Trainer(make_cfg(run_dir=run_dir)).train()
    path = run_dir / CHECKPOINT_NAME
    state = load_checkpoint(path)
    legacy = {
        key.replace("actor_network.", "actor_network_params.", 1).replace(
            "critic_network.", "critic_network_params.", 1
        ): value
        for key, value in state["loss"].items()
    }
    assert any(key.startswith("actor_network_params.") for key in legacy)
    state["loss"] = legacy
    torch.save(state, path)
    resumed = Trainer(make_cfg("total_frames=384", run_dir=run_dir))
    assert resumed.resumed and resumed.ctx.frames == 256


def test_resume_refuses_a_checkpoint_of_other_networks(make_cfg, tmp_path):
    import torch

    run_dir = tmp_path / "run"
    Trainer(make_cfg(run_dir=run_dir)).train()
    path = run_dir / CHECKPOINT_NAME
    state = load_checkpoint(path)
    state["model"] = {key: value[:1] for key, value in state["model"].items()}
    torch.save(state, path)
    with pytest.raises(CheckpointError, match="does not fit this run's networks"):
        Trainer(make_cfg("total_frames=384", run_dir=run_dir))


@pytest.mark.parametrize("logger", ["tensorboard", "wandb"])
def test_optional_logger_backends(make_cfg, tmp_path, monkeypatch, logger):
    monkeypatch.setenv("WANDB_MODE", "disabled")
    run_dir = tmp_path / "run"
    Trainer(make_cfg(f"logger={logger}", run_dir=run_dir)).train()
    assert (run_dir / "metrics.csv").exists()
    if logger == "tensorboard":
        assert list((run_dir / "tensorboard").glob("events.out.tfevents.*"))
    else:
        import wandb

        assert wandb.run is None, "wandb.finish() must close the run (multirun safety)"
