"""Greedy evaluation: argmax actions, fixed fresh layouts independent of the env count, and
``frames_to_threshold`` as the first evaluation at the threshold."""

from __future__ import annotations

import csv

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from infodist.envs import make_env
from infodist.loop.evaluation import episode_seeds, evaluate_greedy
from infodist.loop.models import OBS_KEY, make_actor_critic
from infodist.loop.policy import GreedyPolicy
from infodist.loop.trainer import Trainer


def observation_policy(obs: np.ndarray) -> np.ndarray:
    """A deterministic policy that depends on what it sees (so layouts matter)."""
    flat = obs.reshape(len(obs), -1).astype(np.int64)
    return (flat * np.arange(flat.shape[1])).sum(1) % 3


def test_greedy_policy_takes_the_argmax_of_the_logits():
    torch.manual_seed(0)
    model = make_actor_critic((7, 7, 3), 7)
    obs = np.random.default_rng(0).integers(0, 11, (64, 7, 7, 3), dtype=np.uint8)
    with torch.no_grad():
        out = model.get_policy_operator()(TensorDict({OBS_KEY: torch.as_tensor(obs)}, [64]))
    logits = out.get("logits")
    actions = GreedyPolicy(model).act(obs)
    np.testing.assert_array_equal(actions, logits.argmax(-1).numpy())
    # Not a sample: the same observations give the same actions every time.
    np.testing.assert_array_equal(actions, GreedyPolicy(model).act(obs))
    assert len(set(actions.tolist())) > 1, "the probe needs a policy that is not constant"


def test_greedy_actions_are_the_policy_operators_deterministic_actions():
    """The plain-network path gives the actions the TensorDict policy gives under
    ``ExplorationType.DETERMINISTIC`` (its Categorical's mode), near-ties included."""
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    torch.manual_seed(0)
    model = make_actor_critic((7, 7, 3), 7)
    with torch.no_grad():  # near-equal logits: rounded probabilities tie, the mode decides
        last = model.get_policy_operator().module[1].module[-1]
        last.weight.mul_(1e-5)
        last.bias.zero_()
    obs = torch.randint(0, 11, (512, 7, 7, 3), dtype=torch.uint8)
    with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
        out = model.get_policy_operator()(TensorDict({OBS_KEY: obs}, [512]))
    expected = out.get("action")
    assert (out.get("logits").argmax(-1) != expected).any(), "the probe needs ties"
    policy = GreedyPolicy(model)
    assert policy._networks is not None
    assert torch.equal(policy.act_tensor(obs), expected)
    np.testing.assert_array_equal(policy.act(obs.numpy()), expected.numpy())


@pytest.mark.parametrize("num_envs", [1, 3, 7])
def test_results_do_not_depend_on_the_number_of_envs(num_envs):
    reference = evaluate_greedy(observation_policy, "multiroom_n1", 12, seed=5, num_envs=12)
    assert evaluate_greedy(observation_policy, "multiroom_n1", 12, 5, num_envs=num_envs) == (
        reference
    )


def test_episodes_use_distinct_fresh_layouts():
    seeds = episode_seeds(0, 200)
    assert len(set(seeds)) == 200
    assert seeds[:50] == episode_seeds(0, 50), "episode k's layout does not depend on N"
    assert not set(seeds) & set(episode_seeds(1, 200)), "other seeds evaluate other layouts"
    env = make_env("multiroom_n2")
    starts = {env.reset(seed=s)[0].tobytes() for s in seeds[:20]}
    env.close()
    assert len(starts) >= 15, "the evaluation layouts should differ from each other"


def test_success_counts_only_goal_terminations():
    # Turning in place never reaches the goal: every episode times out with success 0.
    result = evaluate_greedy(lambda obs: np.zeros(len(obs), dtype=np.int64), "multiroom_n1", 5, 0)
    assert result["success_rate"] == 0.0 and result["mean_return"] == 0.0
    env = make_env("multiroom_n1")
    horizon = env.unwrapped.max_steps
    env.close()
    assert result["mean_length"] == horizon


def test_frames_to_threshold_is_the_first_evaluation_at_the_threshold(make_cfg, tmp_path):
    overrides = (
        "env=multiroom_n1",
        "num_envs=8",
        "num_steps=64",
        "minibatch_size=128",
        "epochs=4",
        "total_frames=6144",
        "eval.every_frames=1024",
        "eval.episodes=20",
    )
    first = Trainer(make_cfg(*overrides, run_dir=tmp_path / "a")).train()
    with open(tmp_path / "a" / "metrics.csv", newline="") as handle:
        evals = [
            (int(r["frames"]), float(r["eval/success"]))
            for r in csv.DictReader(handle)
            if r["eval/success"]
        ]
    evals.append((first["frames"], first["final_success"]))
    successes = sorted({s for _, s in evals})
    assert len(successes) >= 3, f"the run should pass through several success levels: {evals}"
    threshold = successes[-2]  # reached, but not at the first evaluation
    expected = next(frames for frames, success in evals if success >= threshold)
    summary = Trainer(
        make_cfg(*overrides, f"eval.success_threshold={threshold}", run_dir=tmp_path / "b")
    ).train()
    assert summary["frames_to_threshold"] == expected
    never = Trainer(
        make_cfg(*overrides, "eval.success_threshold=1.01", run_dir=tmp_path / "c")
    ).train()
    assert never["frames_to_threshold"] is None
