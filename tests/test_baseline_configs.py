"""The baseline method configs: schema, user-facing coefficients, and the source-stage flag."""

from __future__ import annotations

import pytest

from infodist.loop.trainer import Trainer

BASELINES = {
    "distill": ("initial_frames", "phase_frames"),
    "capacity": ("k", "beta", "alpha"),
    "explore": ("max_horizon", "guide", "guide_frames"),
    "dense": ("noise_std",),
    "random": (),
}


@pytest.mark.parametrize("method", sorted(BASELINES))
def test_method_config_schema(make_cfg, method):
    cfg = make_cfg(f"method={method}")
    assert cfg.method.name == method
    assert set(cfg.method) >= {"name", "source_stage", "hooks", "batch_transforms", "loss"}
    assert cfg.method.source_stage is (method != "random")
    for key in BASELINES[method]:
        assert key in cfg.method, f"method.{key} is not a top-level, overridable key"


def test_random_is_plain_ppo(make_cfg, tmp_path):
    """Same seed, same weights as sparse: it differs only by skipping the source stage."""
    models = []
    for method in ("sparse", "random"):
        trainer = Trainer(make_cfg(f"method={method}", run_dir=tmp_path / method))
        summary = trainer.train()
        assert summary["method"] == method
        models.append(trainer.model.state_dict())
    assert all((models[0][k] == models[1][k]).all() for k in models[0])
