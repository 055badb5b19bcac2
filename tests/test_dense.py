"""Dense: seeded zero-mean Gaussian reward noise of the configured std, applied before GAE."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict

from infodist.loop.hooks import TrainingHook
from infodist.loop.trainer import Trainer
from infodist.transforms.dense_noise import REWARD_KEY, GaussianRewardNoise
from tests.conftest import train_then_resume


def zero_rewards(n: int = 4, steps: int = 32) -> TensorDict:
    return TensorDict({"next": {"reward": torch.zeros(n, steps, 1)}}, [n, steps])


def test_same_seed_same_noise_and_global_rng_untouched():
    before = torch.get_rng_state()
    a = GaussianRewardNoise(0.1, seed=3)(zero_rewards()).get(REWARD_KEY)
    b = GaussianRewardNoise(0.1, seed=3)(zero_rewards()).get(REWARD_KEY)
    c = GaussianRewardNoise(0.1, seed=4)(zero_rewards()).get(REWARD_KEY)
    assert torch.equal(a, b) and not torch.equal(a, c)
    assert torch.equal(torch.get_rng_state(), before)


def test_noise_has_the_configured_std_and_zero_mean():
    noise = GaussianRewardNoise(0.25, seed=0)(zero_rewards(100, 1000)).get(REWARD_KEY)
    assert abs(float(noise.std()) - 0.25) < 0.25 * 0.01
    assert abs(float(noise.mean())) < 0.005
    assert torch.equal(
        GaussianRewardNoise(0.0)(zero_rewards()).get(REWARD_KEY), torch.zeros(4, 32, 1)
    )


def test_noise_is_added_to_the_sparse_reward():
    td = zero_rewards()
    td.get(REWARD_KEY)[1, 5] = 0.8
    noisy = GaussianRewardNoise(0.1, seed=1)(td.clone()).get(REWARD_KEY)
    noise = GaussianRewardNoise(0.1, seed=1)(zero_rewards()).get(REWARD_KEY)
    torch.testing.assert_close(noisy, td.get(REWARD_KEY) + noise)


def test_state_dict_continues_the_noise_stream():
    first = GaussianRewardNoise(0.1, seed=0)
    first(zero_rewards())
    second = GaussianRewardNoise(0.1, seed=99)
    second.load_state_dict(first.state_dict())
    assert torch.equal(
        first(zero_rewards()).get(REWARD_KEY), second(zero_rewards()).get(REWARD_KEY)
    )


class RewardProbe(TrainingHook):
    def __init__(self):
        self.rewards = []

    def before_update(self, batch, ctx):  # after the batch transforms
        self.rewards.append(batch.get(REWARD_KEY).clone())
        return {}


def test_trains_on_the_noisy_reward(make_cfg):
    trainer = Trainer(make_cfg("method=dense", "method.noise_std=0.3", "seed=5"))
    assert trainer.method.batch_transforms[0].std == 0.3
    probe = RewardProbe()
    trainer.method.hooks.append(probe)
    trainer.train()
    rewards = torch.cat(probe.rewards)
    assert (rewards != 0).all(), "the reward is not dense"
    replay = GaussianRewardNoise(0.3, seed=5)
    expected = torch.cat([replay(zero_rewards()).get(REWARD_KEY) for _ in probe.rewards])
    sparse = rewards - expected
    assert ((sparse.abs() < 1e-6) | (sparse > 0)).all(), "noise is not the seed's stream"


def test_runs_end_to_end_and_resumes(make_cfg, tmp_path):
    run_dir = tmp_path / "run"
    train_then_resume(make_cfg, run_dir, "method=dense")


def test_noise_is_std_times_the_seeded_generators_standard_normals():
    td = zero_rewards()
    td.get(REWARD_KEY)[0, 3] = 1.0
    noisy = GaussianRewardNoise(0.3, seed=7)(td.clone()).get(REWARD_KEY)
    draws = torch.randn(noisy.shape, generator=torch.Generator().manual_seed(7))
    torch.testing.assert_close(noisy, td.get(REWARD_KEY) + 0.3 * draws)
    with pytest.raises(ValueError, match="std=-0.1"):
        GaussianRewardNoise(-0.1)
