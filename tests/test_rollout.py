"""The fast collection loop gives exactly the Collector's batch for the same seed."""

from __future__ import annotations

import pytest
import torch

from infodist.rollout import sample_categorical
from infodist.trainer import Trainer


def collect(make_cfg, fast: bool, batches: int = 3):
    cfg = make_cfg(
        f"fast_rollout={str(fast).lower()}", "num_envs=6", "num_steps=40", "total_frames=720"
    )
    trainer = Trainer(cfg)
    collector = trainer.make_collector()
    out = []
    for i, batch in enumerate(collector):
        out.append(batch)
        if i + 1 == batches:
            break
    collector.shutdown()
    return out, type(collector).__name__


@pytest.mark.parametrize("shape", [(16, 7), (3, 5, 7), (1, 2)])
def test_sample_categorical_draws_what_categorical_draws(shape):
    """Same RNG stream, same actions and log-probs as ``Categorical.sample``/``log_prob``."""
    logits = torch.randn(*shape) * 3
    for seed in range(20):
        torch.manual_seed(seed)
        dist = torch.distributions.Categorical(logits=logits)
        expected = dist.sample()
        expected_log_prob = dist.log_prob(expected)
        torch.manual_seed(seed)
        action, log_prob = sample_categorical(logits)
        assert torch.equal(action, expected)
        assert torch.equal(log_prob, expected_log_prob)


@pytest.mark.parametrize("env", ["multiroom_n1", "multiroom_lava"])
def test_fast_and_plain_paths_give_the_same_batches(make_cfg, env):
    fast, fast_kind = collect(lambda *o: make_cfg(*o, f"env={env}"), True)
    plain, plain_kind = collect(lambda *o: make_cfg(*o, f"env={env}"), False)
    assert (fast_kind, plain_kind) == ("FastRollout", "Collector")
    dones = 0
    for a, b in zip(fast, plain, strict=True):
        keys = set(a.keys(include_nested=True, leaves_only=True))
        assert keys <= set(b.keys(include_nested=True, leaves_only=True))
        for key in keys:
            torch.testing.assert_close(a.get(key), b.get(key), rtol=0, atol=0, msg=str(key))
        dones += int(a.get(("next", "done")).sum())
    assert dones > 0, "the batches must cover episode ends and resets"


def test_fast_path_keeps_the_learning_curve(make_cfg, tmp_path):
    """Speed work must not change learning: identical metrics with either collection path."""
    rows = []
    for fast in (True, False):
        run_dir = tmp_path / f"fast-{fast}"
        cfg = make_cfg(f"fast_rollout={str(fast).lower()}", "total_frames=512", run_dir=run_dir)
        Trainer(cfg).train()
        text = (run_dir / "metrics.csv").read_text().splitlines()
        header = text[0].split(",")
        keep = [i for i, name in enumerate(header) if not name.startswith("time/")]
        rows.append([[line.split(",")[i] for i in keep] for line in text])
    assert len(rows[0]) == 5
    assert rows[0] == rows[1]
