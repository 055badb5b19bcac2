"""CollectedBatchGAE: TorchRL's vmapped GAE from one plain critic pass over the states that
need it (the same values, up to the float rounding of matrix products of another row count)."""

from __future__ import annotations

import pytest
import torch
from torchrl.objectives.value import GAE

from infodist.loop.advantage import CollectedBatchGAE, continues
from infodist.loop.models import VALUE_KEY, make_actor_critic
from infodist.loop.ppo import PPOConfig, make_gae
from infodist.loop.stacked import stack_actor_critic
from tests.conftest import collected_batch, reference_gae

ENDS = {(0, 4): "terminated", (1, 5): "truncated", (2, 2): "truncated", (2, 8): "terminated"}
OUTPUTS = ("advantage", "value_target", VALUE_KEY, ("next", VALUE_KEY))


def continuous_batch(envs: int = 3, steps: int = 12, ends=None, seed: int = 1):
    """A batch as a collector writes it: ``s'_t = s_{t+1}`` unless the episode ended at t."""
    batch, *_ = collected_batch(envs, steps, ENDS if ends is None else ends, seed=seed)
    done = batch.get(("next", "done")).squeeze(-1)
    after = batch.get(("next", "observation"))
    keep = ~done[:, :-1]
    after[:, :-1][keep] = batch.get("observation")[:, 1:][keep]
    return batch


def torchrl_gae(model, cfg: PPOConfig) -> GAE:
    """TorchRL's own estimator with the critic inside (vmapped over s and s')."""
    return GAE(
        gamma=cfg.gamma,
        lmbda=cfg.gae_lambda,
        value_network=model.get_value_operator(),
        average_gae=False,
        shifted=False,
    )


def assert_textbook_gae(batch, value: torch.Tensor, next_value: torch.Tensor) -> None:
    """The batch's advantages and value targets are the recursion's (gamma 0.9, lambda 0.8)
    on these ``V(s_t)`` and ``V(s'_t)`` ([envs, steps])."""
    advantage, target = reference_gae(
        value,
        next_value,
        batch.get(("next", "reward")).squeeze(-1),
        batch.get(("next", "done")).squeeze(-1),
        batch.get(("next", "terminated")).squeeze(-1),
        0.9,
        0.8,
    )
    torch.testing.assert_close(batch.get("advantage").squeeze(-1), advantage)
    torch.testing.assert_close(batch.get("value_target").squeeze(-1), target)


class CountingCritic(torch.nn.Module):
    """The model's value operator, recording how many states each call evaluates."""

    def __init__(self, critic) -> None:
        super().__init__()
        self.critic, self.in_keys, self.rows = critic, critic.in_keys, []

    def forward(self, td):
        self.rows.append(td.numel())
        return self.critic(td)


@pytest.mark.parametrize("make_batch", [continuous_batch, lambda: collected_batch(3, 12, ENDS)[0]])
def test_values_and_advantages_equal_torchrls_vmapped_gae(make_batch):
    torch.manual_seed(0)
    model, cfg = make_actor_critic((7, 7, 3), 7), PPOConfig(gamma=0.9, gae_lambda=0.8)
    ours = make_batch()
    theirs = ours.clone()
    with torch.no_grad():
        make_gae(model, cfg)(ours)
        torchrl_gae(model, cfg)(theirs)
    for key in OUTPUTS:
        torch.testing.assert_close(ours.get(key), theirs.get(key), msg=str(key))


def test_a_collected_batch_evaluates_only_the_next_states_that_are_not_the_following_ones():
    torch.manual_seed(0)
    model = make_actor_critic((7, 7, 3), 7)
    critic = CountingCritic(model.get_value_operator())
    gae = CollectedBatchGAE(critic, gamma=0.9, lmbda=0.8)
    batch = continuous_batch()
    with torch.no_grad():
        gae(batch)
    # one call: the 36 states and s' at the 4 episode ends and the 3 envs' last steps
    assert critic.rows == [36 + 4 + 3]
    value_of = model.get_value_operator()
    with torch.no_grad():
        value = value_of(batch.select("observation").clone()).get(VALUE_KEY)[..., 0]
        next_value = value_of(batch.get("next").select("observation").clone()).get(VALUE_KEY)
    assert_textbook_gae(batch, value, next_value[..., 0])


def test_a_next_state_that_is_not_the_following_one_sends_every_next_state_to_the_critic():
    """A batch whose s'_t differs from s_{t+1} without an episode end (a rewritten
    observation) is not read as collected: V(s'_t) comes from the critic at every step."""
    torch.manual_seed(0)
    model, cfg = make_actor_critic((7, 7, 3), 7), PPOConfig(gamma=0.9, gae_lambda=0.8)
    batch = continuous_batch()
    batch.get(("next", "observation"))[1, 7] += 1  # step 7 of env 1 did not end
    ends = batch.get(("next", "done")).squeeze(-1).clone()
    ends[:, -1] = True
    assert not continues(batch, ends, ["observation"])
    critic = CountingCritic(model.get_value_operator())
    theirs = batch.clone()
    with torch.no_grad():
        CollectedBatchGAE(critic, gamma=0.9, lmbda=0.8)(batch)
        torchrl_gae(model, cfg)(theirs)
    assert critic.rows == [36 + 36]
    for key in OUTPUTS:
        torch.testing.assert_close(batch.get(key), theirs.get(key), msg=str(key))


def test_a_stacked_population_batch_keeps_each_runs_critic():
    """[K, envs, steps] with a stacked critic: each run's values are its own network's."""
    torch.manual_seed(0)
    cfg = PPOConfig(gamma=0.9, gae_lambda=0.8)
    models = [make_actor_critic((7, 7, 3), 7) for _ in range(2)]
    stacked = stack_actor_critic(models, (7, 7, 3), 7)
    runs = [
        continuous_batch(ends={(0, 3): "terminated"}, seed=1),
        continuous_batch(ends={(2, 6): "truncated", (1, 1): "terminated"}, seed=2),
    ]
    batch = torch.stack([r.clone() for r in runs])
    with torch.no_grad():
        make_gae(stacked, cfg, run_dims=1)(batch)
        for k, (model, run) in enumerate(zip(models, runs, strict=True)):
            torchrl_gae(model, cfg)(run)
            for key in OUTPUTS:
                torch.testing.assert_close(batch[k].get(key), run.get(key), msg=str(key))


def test_collected_values_leave_the_critic_only_the_episode_ends():
    """A batch carrying V(s_t) from its collection (``Rollout``'s values): GAE takes them as
    they are and runs the critic on the ends' s'_t alone. Marked values (the critic's + 1)
    show they are the ones GAE used."""
    torch.manual_seed(0)
    model = make_actor_critic((7, 7, 3), 7)
    critic = CountingCritic(model.get_value_operator())
    batch = continuous_batch()
    value_of = model.get_value_operator()
    with torch.no_grad():
        marked = value_of(batch.select("observation").clone()).get(VALUE_KEY) + 1.0
        batch.set(VALUE_KEY, marked.clone())
        next_value = value_of(batch.get("next").select("observation").clone()).get(VALUE_KEY)
        CollectedBatchGAE(critic, gamma=0.9, lmbda=0.8)(batch)
    assert critic.rows == [4 + 3]  # s' at the 4 episode ends and the 3 envs' last steps
    assert torch.equal(batch.get(VALUE_KEY), marked)
    # V(s'_t): the collected V(s_{t+1}) inside episodes, the critic's at the ends
    ends = batch.get(("next", "done")).squeeze(-1).clone()
    ends[:, -1] = True
    expected_next = marked.roll(-1, dims=1)
    expected_next[ends] = next_value[ends]
    torch.testing.assert_close(batch.get(("next", VALUE_KEY)), expected_next, rtol=0, atol=1e-6)
    assert_textbook_gae(batch, marked[..., 0], expected_next[..., 0])


def test_collected_values_are_ignored_where_a_next_state_was_rewritten():
    torch.manual_seed(0)
    model, cfg = make_actor_critic((7, 7, 3), 7), PPOConfig(gamma=0.9, gae_lambda=0.8)
    batch = continuous_batch()
    batch.get(("next", "observation"))[1, 7] += 1
    batch.set(VALUE_KEY, torch.full((3, 12, 1), 5.0))  # stale: not the critic's
    theirs = batch.exclude(VALUE_KEY).clone()
    with torch.no_grad():
        make_gae(model, cfg)(batch)
        torchrl_gae(model, cfg)(theirs)
    for key in OUTPUTS:
        torch.testing.assert_close(batch.get(key), theirs.get(key), msg=str(key))
