"""goal_prox's reward normalisation: rewards divided by a running std of per-env discounted
returns that restart after each episode; the same numbers on a batch or step by step."""

from __future__ import annotations

import torch
from tensordict import TensorDict
from torchrl.envs.transforms.rnd import RunningMeanStd

from infodist.transforms.return_normalization import ReturnNormalization

GAMMA = 0.9


def rewards_and_dones():
    g = torch.Generator().manual_seed(0)
    reward = torch.randn(3, 6, 1, generator=g)
    done = torch.zeros(3, 6, 1, dtype=torch.bool)
    done[0, 2] = done[1, 4] = done[2, 0] = True
    return reward, done


def reference(reward: torch.Tensor, done: torch.Tensor, epsilon: float = 1e-8) -> torch.Tensor:
    """The recursion written out: G <- gamma G + r; stats see G; r / sqrt(var + eps); G reset."""
    stats = RunningMeanStd(shape=())
    returns = torch.zeros(reward.shape[0], 1)
    out = torch.empty_like(reward)
    for t in range(reward.shape[1]):
        returns = GAMMA * returns + reward[:, t]
        stats.update(returns)
        out[:, t] = reward[:, t] / torch.sqrt(stats.var + epsilon)
        returns = torch.where(done[:, t], torch.zeros_like(returns), returns)
    return out


def test_batch_path_equals_the_recursion():
    reward, done = rewards_and_dones()
    td = TensorDict({"next": {"reward": reward.clone(), "done": done}}, [3, 6])
    out = ReturnNormalization(GAMMA)(td).get(("next", "reward"))
    torch.testing.assert_close(out, reference(reward, done))
    assert torch.equal(torch.sign(out), torch.sign(reward)), "the mean is not subtracted"


def test_env_step_path_equals_the_batch_path():
    reward, done = rewards_and_dones()
    stepwise = ReturnNormalization(GAMMA)
    steps = []
    for t in range(reward.shape[1]):
        nxt = TensorDict({"reward": reward[:, t].clone(), "done": done[:, t]}, [3])
        steps.append(stepwise._step(TensorDict({}, [3]), nxt).get("reward"))
    torch.testing.assert_close(torch.stack(steps, 1), reference(reward, done))
    # the per-env returns after the last step: env 0 and 1 restarted, env 2 ran on
    expected = torch.zeros(3, 1)
    for env, start in ((0, 3), (1, 5), (2, 1)):
        for t in range(start, 6):
            expected[env] = GAMMA * expected[env] + reward[env, t]
    torch.testing.assert_close(stepwise.returns, expected)


def test_state_round_trip_continues_the_same_numbers():
    reward, done = rewards_and_dones()
    first = ReturnNormalization(GAMMA)
    td = TensorDict({"next": {"reward": reward[:, :3].clone(), "done": done[:, :3]}}, [3, 3])
    first(td)
    second = ReturnNormalization(GAMMA)
    second.load_state_dict(first.state_dict())
    later = TensorDict({"next": {"reward": reward[:, 3:].clone(), "done": done[:, 3:]}}, [3, 3])
    a = first(later.clone()).get(("next", "reward"))
    b = second(later.clone()).get(("next", "reward"))
    assert torch.equal(a, b)
    torch.testing.assert_close(a, reference(reward, done)[:, 3:])
