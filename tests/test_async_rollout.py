"""Async collection (opt-in): batches from a worker, each by the policy one update old."""

from __future__ import annotations

import csv

import pytest
import torch

from infodist.envs.vector_env import NUM_ACTIONS, MiniGridVecEnv
from infodist.errors import ConfigError
from infodist.loop.async_rollout import AsyncRollout, load_policy_weights, policy_weights
from infodist.loop.models import make_actor_critic
from infodist.loop.rollout import FastRollout
from infodist.loop.trainer import Trainer
from tests.conftest import ONE_ROOM

ENV = {"env_name": "multiroom_n2", "num_envs": 4, "full_obs": False, "seed": 3, "full_grid": False}
STEPS = 16
WORKER_SEED = 11
GYM = "env.backend=gym"  # async collection runs the gym envs in a worker


def perturb(model, scale: float) -> None:
    """A stand-in for an update: every policy parameter moves."""
    with torch.no_grad():
        for p in model.parameters():
            p.add_(scale * torch.randn_like(p))


def reference_batches(weights: list[dict], obs_shape) -> list:
    """What a synchronous loop collects with ``weights[k]`` for batch k, on the worker's
    env seed and torch stream."""
    torch.manual_seed(WORKER_SEED)
    env = MiniGridVecEnv(**ENV)
    model = make_actor_critic(obs_shape, NUM_ACTIONS)
    rollout = FastRollout(env, model, ENV["num_envs"] * STEPS, total_frames=0)
    out = []
    for w in weights:
        load_policy_weights(model, w)
        out.append(rollout.rollout())
    env.close()
    return out


def test_each_batch_is_collected_by_the_weights_one_update_old():
    torch.set_num_threads(1)
    obs_shape = (7, 7, 3)
    torch.manual_seed(0)
    model = make_actor_critic(obs_shape, NUM_ACTIONS)
    frames = ENV["num_envs"] * STEPS
    rollout = AsyncRollout(ENV, model, obs_shape, frames, 3 * frames, WORKER_SEED)
    batches, weights = [], []
    try:
        for batch in rollout:
            batches.append(batch)
            weights.append(policy_weights(model))  # what the learner updates from
            perturb(model, 0.5)  # "the update"
    finally:
        rollout.shutdown()
    assert not rollout.process.is_alive()
    # batch 0 and batch 1 by the starting weights, batch 2 by the weights after one update
    expected = reference_batches([weights[0], weights[0], weights[1]], obs_shape)
    assert len(batches) == 3
    for got, want in zip(batches, expected, strict=True):
        assert got.batch_size == want.batch_size == torch.Size([ENV["num_envs"], STEPS])
        for key in ("action", "action_log_prob", "observation", ("next", "reward")):
            torch.testing.assert_close(got[key], want[key], rtol=0, atol=0)
    # and batch 2 is not what the starting weights would have collected
    stale = reference_batches([weights[0]] * 3, obs_shape)[2]
    assert not torch.equal(batches[2]["action_log_prob"], stale["action_log_prob"])


def test_a_worker_failure_is_raised_with_its_traceback():
    model = make_actor_critic((7, 7, 3), NUM_ACTIONS)
    with pytest.raises(RuntimeError, match="worker failed"):
        AsyncRollout({**ENV, "env_name": "no_such_env"}, model, (7, 7, 3), 64, 64, 0)


def test_hooks_acting_inside_the_env_refuse_async_collection(make_cfg):
    cfg = make_cfg(GYM, "analysis.visitation=true", "async_collection=true", "total_frames=256")
    with pytest.raises(ConfigError, match="cannot run method=sparse: VisitationHook acts inside"):
        Trainer(cfg).train()


def rows(run_dir) -> list[dict]:
    with open(run_dir / "metrics.csv", newline="") as handle:
        return [
            {k: v for k, v in r.items() if not k.startswith("time/")}
            for r in csv.DictReader(handle)
        ]


@pytest.mark.slow  # ~15-25 s: make test-slow (the 10-minute budget of make test)
def test_async_training_learns_a_one_room_task_and_is_deterministic(make_cfg, tmp_path):
    """Same seed, same numbers; and the lagged policy still learns the 1-room task."""
    first = Trainer(
        make_cfg(GYM, *ONE_ROOM, "async_collection=true", run_dir=tmp_path / "a")
    ).train()
    assert first["final_success"] >= 0.6
    short = (GYM, *ONE_ROOM[:-2], "total_frames=1536", "eval.episodes=20", "async_collection=true")
    Trainer(make_cfg(*short, run_dir=tmp_path / "b")).train()
    Trainer(make_cfg(*short, run_dir=tmp_path / "c")).train()
    assert rows(tmp_path / "b") == rows(tmp_path / "c")
    sync = tmp_path / "d"
    Trainer(make_cfg(*short[:-1], run_dir=sync)).train()
    assert rows(sync) != rows(tmp_path / "b")  # a different algorithm, other numbers


def test_async_runs_do_not_join_populations(make_cfg):
    from infodist.loop.population import not_poolable

    assert not_poolable(make_cfg()) is None
    assert "async_collection=true" in not_poolable(make_cfg("async_collection=true"))
