"""The PPO objective: the shared-encoder loss equals ClipPPOLoss with a full critic."""

from __future__ import annotations

import torch
from tensordict import TensorDict
from torchrl.objectives import ClipPPOLoss

from infodist.models import make_actor_critic
from infodist.ppo import PPOConfig, loss_total, make_ppo_loss
from tests.conftest import ppo_minibatch


def minibatch() -> TensorDict:
    return ppo_minibatch(64)


def test_shared_encoder_loss_matches_two_pass_loss():
    torch.manual_seed(0)
    model = make_actor_critic((7, 7, 3), 7)
    cfg = PPOConfig()
    fast = make_ppo_loss(model, cfg)
    reference = ClipPPOLoss(
        actor_network=model.get_policy_operator(),
        critic_network=model.get_value_operator(),
        clip_epsilon=cfg.clip_epsilon,
        entropy_coeff=cfg.entropy_coef,
        critic_coeff=cfg.value_coef,
        loss_critic_type="l2",
        clip_value=cfg.clip_value_loss,
    )
    reference.set_keys(sample_log_prob="action_log_prob")
    out_fast, out_ref = fast(minibatch()), reference(minibatch())
    for key in out_ref.keys():  # noqa: SIM118 (iterating a TensorDict yields rows)
        torch.testing.assert_close(out_fast[key], out_ref[key])
    params = list(model.parameters())
    grads_fast = torch.autograd.grad(loss_total(out_fast), params)
    grads_ref = torch.autograd.grad(loss_total(out_ref), params)
    for a, b in zip(grads_fast, grads_ref, strict=True):
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-7)


def test_loss_total_sums_only_loss_terms():
    out = TensorDict(
        {"loss_a": torch.tensor(1.0), "loss_b": torch.tensor(2.0), "entropy": torch.tensor(5.0)}, []
    )
    assert float(loss_total(out)) == 3.0


def test_foreach_adam_is_the_per_tensor_adam_bit_for_bit():
    """The trainer's and the proximity ensemble's ``foreach=True`` changes no number."""
    params = {}
    for foreach in (False, True):
        torch.manual_seed(0)
        model = make_actor_critic((7, 7, 3), 7)
        optimizer = torch.optim.Adam(model.parameters(), lr=1e-3, eps=1e-8, foreach=foreach)
        for step in range(5):
            torch.manual_seed(step)
            for p in model.parameters():
                p.grad = torch.randn_like(p)
            optimizer.step()
        params[foreach] = [p.detach().clone() for p in model.parameters()]
    for a, b in zip(params[False], params[True], strict=True):
        assert torch.equal(a, b)
