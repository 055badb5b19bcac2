"""TensorClipPPOLoss: ClipPPOLoss's forward on plain tensors, bit for bit ClipPPOLoss."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.modules import ProbabilisticActor
from torchrl.objectives import ClipPPOLoss

from infodist.loop.models import actor_critic_networks, make_actor_critic
from infodist.loop.ppo import PPOConfig, loss_total, make_ppo_loss
from infodist.loop.stacked import stack_actor_critic
from infodist.loop.tensor_loss import TensorClipPPOLoss
from tests.conftest import ppo_minibatch


def spread_minibatch(n: int = 96, seed: int = 0) -> TensorDict:
    """A minibatch whose stored log-probs put ratios on both sides of the clip range and
    whose stored values are clipped: every branch of the objective is taken."""
    batch = ppo_minibatch(n, seed)
    g = torch.Generator().manual_seed(seed + 1)
    batch["action_log_prob"] = -1.95 + 0.6 * torch.randn(n, generator=g)
    return batch


def assert_same_as_clip_ppo(loss: ClipPPOLoss, batch: TensorDict) -> None:
    """Every output entry and every parameter gradient equals ClipPPOLoss's forward's."""
    assert loss.tensor_path(batch)
    ours, theirs = loss(batch), ClipPPOLoss.forward(loss, batch)
    assert list(ours.keys()) == list(theirs.keys())
    for key in theirs.keys():  # noqa: SIM118 (iterating a TensorDict yields rows)
        assert torch.equal(ours[key], theirs[key]), key
    params = list(loss.parameters())
    grads_ours = torch.autograd.grad(loss_total(ours).sum(), params, allow_unused=True)
    grads_theirs = torch.autograd.grad(loss_total(theirs).sum(), params, allow_unused=True)
    for a, b in zip(grads_ours, grads_theirs, strict=True):
        assert (a is None) == (b is None)
        assert a is None or torch.equal(a, b)


def test_branches_are_taken_by_the_test_batch():
    torch.manual_seed(0)
    loss = make_ppo_loss(make_actor_critic((7, 7, 3), 7), PPOConfig())
    out = loss(spread_minibatch())
    assert 0 < float(out["clip_fraction"]) < 1
    assert 0 < float(out["value_clip_fraction"]) < 1


@pytest.mark.parametrize(
    "settings",
    [
        {},
        {"clip_value_loss": False},
        {"entropy_coef": 0.0},
        {"normalize_advantage": True},
        {"clip_epsilon": 0.1, "value_coef": 0.25},
    ],
    ids=["default", "no-value-clip", "no-entropy", "normalized-advantage", "other-coefficients"],
)
def test_tensor_forward_is_clip_ppo_loss_bit_for_bit(settings):
    torch.manual_seed(0)
    loss = make_ppo_loss(make_actor_critic((7, 7, 3), 7), PPOConfig(**settings))
    assert isinstance(loss, TensorClipPPOLoss)
    assert_same_as_clip_ppo(loss, spread_minibatch())


@pytest.mark.parametrize("normalize", [False, True], ids=["raw-advantage", "per-run-normalized"])
def test_a_stacked_population_loss_is_clip_ppo_loss_bit_for_bit(normalize):
    """The population's ``[K, B]`` minibatch with ``reduction="none"`` (and the transfer
    stage's advantage standardisation within each run)."""
    torch.manual_seed(0)
    models = [make_actor_critic((7, 7, 3), 7) for _ in range(3)]
    population = stack_actor_critic(models, (7, 7, 3), 7)
    loss = make_ppo_loss(
        population,
        PPOConfig(normalize_advantage=normalize),
        reduction="none",
        normalize_advantage_exclude_dims=(0,),
    )
    batch = torch.stack([spread_minibatch(40, seed) for seed in range(3)])
    assert_same_as_clip_ppo(loss, batch)
    assert loss(batch)["loss_objective"].shape == (3, 40)


@pytest.mark.parametrize("normalize", [False, True], ids=["raw-advantage", "per-run-normalized"])
def test_a_population_loss_logs_each_runs_own_diagnostics(normalize):
    """``run_dims=1``: every diagnostic is a ``[K]`` vector whose entry k is what run k's
    solo loss logs on run k's rows, while the losses stay ClipPPOLoss's (those of every
    run's solo loss, row by row)."""
    torch.manual_seed(0)
    models = [make_actor_critic((7, 7, 3), 7) for _ in range(3)]
    ppo = PPOConfig(normalize_advantage=normalize)
    stacked = make_ppo_loss(
        stack_actor_critic(models, (7, 7, 3), 7),
        ppo,
        reduction="none",
        normalize_advantage_exclude_dims=(0,),
        run_dims=1,
    )
    rows = [spread_minibatch(40, seed) for seed in range(3)]
    ours = stacked(torch.stack(rows))
    solos = [
        make_ppo_loss(model, ppo, reduction="none")(row)
        for model, row in zip(models, rows, strict=True)
    ]
    diagnostics = [key for key in solos[0].keys() if not key.startswith("loss_")]  # noqa: SIM118
    assert {"kl_approx", "clip_fraction", "explained_variance", "ESS", "entropy"} <= set(
        diagnostics
    )
    assert list(ours.keys()) == list(solos[0].keys())
    for key in diagnostics:
        assert ours[key].shape == (3,), key
        expected = torch.stack([solo[key].reshape(()) for solo in solos])
        torch.testing.assert_close(ours[key], expected, rtol=1e-6, atol=1e-7, msg=key)
    for key in ("loss_objective", "loss_critic", "loss_entropy"):
        expected = torch.stack([solo[key] for solo in solos])
        torch.testing.assert_close(ours[key], expected, rtol=1e-5, atol=1e-7, msg=key)


def test_run_dims_other_than_one_run_or_a_population_are_refused():
    with pytest.raises(ValueError, match="run_dims=2"):
        make_ppo_loss(make_actor_critic((7, 7, 3), 7), PPOConfig(), run_dims=2)


def test_the_state_dict_is_clip_ppo_losss():
    """Checkpoints and optimiser groups see the parameters once, under ClipPPOLoss's names."""
    torch.manual_seed(0)
    model = make_actor_critic((7, 7, 3), 7)
    ours = make_ppo_loss(model, PPOConfig())
    plain = ClipPPOLoss(
        model.get_policy_operator(), model.get_value_head(), clip_value=True, functional=False
    )
    assert list(ours.state_dict()) == list(plain.state_dict())
    assert [id(p) for p in ours.parameters()] == [id(p) for p in model.parameters()]


def test_losses_configured_beyond_the_tensor_path_run_clip_ppo_losss_forward():
    torch.manual_seed(0)
    model = make_actor_critic((7, 7, 3), 7)
    loss = make_ppo_loss(model, PPOConfig())
    no_advantage = spread_minibatch().exclude("advantage")
    assert not loss.tensor_path(no_advantage)
    functional = TensorClipPPOLoss(
        model.get_policy_operator(),
        model.get_value_head(),
        networks=actor_critic_networks(model, "state_value"),
    )
    assert functional.functional and not functional.tensor_path(spread_minibatch())
    functional.set_keys(sample_log_prob="action_log_prob")
    ours, theirs = (
        functional(spread_minibatch()),
        ClipPPOLoss.forward(functional, spread_minibatch()),
    )
    assert torch.equal(ours["loss_objective"], theirs["loss_objective"])


def test_a_model_wired_otherwise_has_no_tensor_path():
    actor = ProbabilisticActor(
        TensorDictModule(nn.Linear(4, 3), ["observation"], ["logits"]),
        in_keys=["logits"],
        distribution_class=torch.distributions.Categorical,
        return_log_prob=True,
    )
    critic = TensorDictModule(nn.Linear(4, 1), ["observation"], ["state_value"])
    assert actor_critic_networks(nn.ModuleList([actor, critic]), "state_value") is None


def test_non_finite_logits_are_refused_in_one_line():
    torch.manual_seed(0)
    model = make_actor_critic((7, 7, 3), 7)
    loss = make_ppo_loss(model, PPOConfig())
    with torch.no_grad():
        next(model.parameters()).fill_(float("nan"))
    with pytest.raises(ValueError, match="logits are not finite"):
        loss(spread_minibatch())


def test_an_advantage_without_its_trailing_dim_is_refused():
    torch.manual_seed(0)
    loss = make_ppo_loss(make_actor_critic((7, 7, 3), 7), PPOConfig())
    batch = spread_minibatch()
    batch["advantage"] = batch["advantage"].squeeze(-1)
    with pytest.raises(ValueError, match="advantage of shape"):
        loss(batch)
