"""The PPO objective: the shared-encoder loss equals ClipPPOLoss with a full critic."""

from __future__ import annotations

import math

import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torchrl.objectives import ClipPPOLoss

from infodist.loop.models import make_actor_critic
from infodist.loop.ppo import PPOConfig, loss_total, make_gae, make_ppo_loss, minibatch_frames
from tests.conftest import collected_batch, critic_values, ppo_minibatch, reference_gae


def minibatch() -> TensorDict:
    return ppo_minibatch(64)


def torchrl_loss(model, critic, cfg: PPOConfig) -> ClipPPOLoss:
    """TorchRL's ClipPPOLoss at its defaults (functional) with torch-ac's settings."""
    loss = ClipPPOLoss(
        actor_network=model.get_policy_operator(),
        critic_network=critic,
        clip_epsilon=cfg.clip_epsilon,
        entropy_coeff=cfg.entropy_coef,
        critic_coeff=cfg.value_coef,
        loss_critic_type="l2",
        clip_value=cfg.clip_value_loss,
    )
    loss.set_keys(sample_log_prob="action_log_prob")
    return loss


def test_shared_encoder_loss_matches_two_pass_loss():
    torch.manual_seed(0)
    model = make_actor_critic((7, 7, 3), 7)
    cfg = PPOConfig()
    fast = make_ppo_loss(model, cfg)
    reference = torchrl_loss(model, model.get_value_operator(), cfg)
    out_fast, out_ref = fast(minibatch()), reference(minibatch())
    for key in out_ref.keys():  # noqa: SIM118 (iterating a TensorDict yields rows)
        torch.testing.assert_close(out_fast[key], out_ref[key])
    params = list(model.parameters())
    grads_fast = torch.autograd.grad(loss_total(out_fast), params)
    grads_ref = torch.autograd.grad(loss_total(out_ref), params)
    for a, b in zip(grads_fast, grads_ref, strict=True):
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-7)


def test_the_unfunctionalised_loss_is_torchrls_default_loss_bit_for_bit():
    """``make_ppo_loss`` calls the networks as they are (``functional=False``): the same
    losses and gradients as TorchRL's default, which swaps a parameter copy in per call."""
    torch.manual_seed(0)
    model = make_actor_critic((7, 7, 3), 7)
    cfg = PPOConfig()
    ours = make_ppo_loss(model, cfg)
    assert not ours.functional
    default = torchrl_loss(model, model.get_value_head(), cfg)
    assert default.functional
    out_ours, out_default = ours(minibatch()), default(minibatch())
    for key in out_default.keys():  # noqa: SIM118 (iterating a TensorDict yields rows)
        assert torch.equal(out_ours[key], out_default[key]), key
    params = list(model.parameters())
    assert [id(p) for p in ours.parameters()] == [id(p) for p in params]
    grads_ours = torch.autograd.grad(loss_total(out_ours), params)
    grads_default = torch.autograd.grad(loss_total(out_default), params)
    for a, b in zip(grads_ours, grads_default, strict=True):
        assert torch.equal(a, b)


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


class IdentityCritic:
    """``V(s) = s``: a value network whose every value can be read off the batch."""

    def get_value_operator(self):
        return TensorDictModule(
            lambda x: x.clone(), in_keys=["observation"], out_keys=["state_value"]
        )


def test_gae_bootstraps_every_step_on_its_own_next_state():
    """One env, 6 steps, an episode cut by time-out after step 2 (bootstrap on the time-out's
    own last state, 50, then a fresh episode), gamma = lambda = 1, no reward: the advantage is
    the value of the state each episode's trace ends on minus V(s). TorchRL 0.15's
    ``shifted=True`` GAE ends the second episode on V(s_5) = 5 instead of V(s'_5) = 100."""
    obs = torch.arange(6.0).reshape(1, 6, 1)
    next_obs = torch.cat([obs[:, 1:], torch.tensor([[[100.0]]])], 1)
    next_obs[0, 2] = 50.0
    done = torch.zeros(1, 6, 1, dtype=torch.bool)
    done[0, 2] = True
    batch = TensorDict(
        {
            "observation": obs,
            "next": {
                "observation": next_obs,
                "reward": torch.zeros(1, 6, 1),
                "done": done,
                "terminated": torch.zeros_like(done),
            },
        },
        [1, 6],
    )
    make_gae(IdentityCritic(), PPOConfig(gamma=1.0, gae_lambda=1.0))(batch)
    expected = [50.0 - 0, 50 - 1, 50 - 2, 100 - 3, 100 - 4, 100 - 5]
    assert batch.get("advantage").ravel().tolist() == expected


def test_gae_equals_the_textbook_recursion_on_a_collected_batch():
    torch.manual_seed(0)
    model = make_actor_critic((7, 7, 3), 7)
    ends = {(0, 4): "terminated", (1, 5): "truncated", (2, 2): "truncated", (2, 8): "terminated"}
    batch, obs, next_obs, reward, done, terminated = collected_batch(3, 12, ends)
    with torch.no_grad():
        make_gae(model, PPOConfig(gamma=0.9, gae_lambda=0.8))(batch)
    advantage, target = reference_gae(
        critic_values(model, obs),
        critic_values(model, next_obs),
        reward,
        done,
        terminated,
        0.9,
        0.8,
    )
    torch.testing.assert_close(batch.get("advantage").squeeze(-1), advantage)
    torch.testing.assert_close(batch.get("value_target").squeeze(-1), target)


def test_epoch_minibatches_are_torchrls_sampler_without_replacement_draw_for_draw():
    """The same minibatches as the replay buffer this loop used (and the same draws from
    torch's RNG, so the runs after it are the same), and every frame once per epoch."""
    from torchrl.data import LazyTensorStorage, SamplerWithoutReplacement, TensorDictReplayBuffer

    from infodist.loop.ppo import EpochMinibatches

    frames, size, epochs = 100, 32, 3  # minibatches 32, 32, 32, 4
    batch = TensorDict({"frame": torch.arange(frames)}, [frames])
    buffer = TensorDictReplayBuffer(
        storage=LazyTensorStorage(frames),
        sampler=SamplerWithoutReplacement(drop_last=False),
        batch_size=size,
    )
    ours = EpochMinibatches(size)

    def torchrl_update():
        buffer.empty()
        buffer.extend(batch)
        return buffer.sample

    def our_update():
        ours.load(batch)
        return ours.sample

    def draws(start_update):
        """Two updates of ``epochs`` epochs each, and the RNG state after them."""
        torch.manual_seed(0)
        rows = []
        for _update in range(2):
            sample = start_update()
            rows += [sample().get("frame").tolist() for _ in range(epochs * 4)]
        return rows, torch.rand(3)

    rows, after = draws(our_update)
    reference_rows, reference_after = draws(torchrl_update)
    assert rows == reference_rows
    assert torch.equal(after, reference_after)
    assert [len(r) for r in rows[:4]] == [32, 32, 32, 4]
    for epoch in range(2 * epochs):
        assert sorted(sum(rows[4 * epoch : 4 * epoch + 4], [])) == list(range(frames))


def test_minibatches_leave_out_next_unless_the_loss_reads_it():
    """GAE has used the ``next`` entries before the update: minibatches do not carry them,
    except for a loss that declares it reads them."""
    batch = ppo_minibatch(8)
    batch["next"] = TensorDict({"observation": batch["observation"].clone()}, [8])
    batch["embedding"] = torch.zeros(8, 64)

    class Loss(torch.nn.Module):
        pass

    loss = Loss()
    assert set(minibatch_frames(batch, loss).keys()) == set(batch.keys()) - {"next", "embedding"}
    loss.reads_next = True
    assert "next" in minibatch_frames(batch, loss).keys()  # noqa: SIM118


def test_the_update_reads_its_metrics_once_and_sums_them_as_python_floats(monkeypatch):
    """``ppo_update`` sums the logged entries on the device: one read per entry per update
    (a read per minibatch is a host sync each on a GPU), and the same means, bit for bit,
    as summing ``float(value)`` minibatch by minibatch."""
    from infodist.loop.build import make_optimizer
    from infodist.loop.ppo import EpochMinibatches, ppo_update

    cfg = PPOConfig(epochs=2, minibatch_size=16)

    def update(reference: bool) -> tuple[dict[str, float], int]:
        torch.manual_seed(0)
        loss = make_ppo_loss(make_actor_critic((7, 7, 3), 7), cfg)
        optimizer, buffer, batch = make_optimizer(loss, cfg), EpochMinibatches(16), minibatch()
        if reference:  # the per-minibatch float() sums this replaced
            buffer.load(minibatch_frames(batch, loss))
            sums: dict[str, float] = {}
            for _ in range(cfg.epochs * 4):
                losses = loss(buffer.sample())
                optimizer.zero_grad(set_to_none=True)
                loss_total(losses).backward()
                norm = torch.nn.utils.clip_grad_norm_(list(loss.parameters()), cfg.max_grad_norm)
                optimizer.step()
                for key, value in [*losses.items(), ("grad_norm", norm)]:
                    if value.numel() == 1:
                        sums[f"ppo/{key}"] = sums.get(f"ppo/{key}", 0.0) + float(value)
            return {key: value / (cfg.epochs * 4) for key, value in sums.items()}, 0
        reads = []
        # the ways a metric reaches the host (Adam's CPU step counters use item())
        for name in ("__float__", "tolist"):
            real = getattr(torch.Tensor, name)
            monkeypatch.setattr(torch.Tensor, name, lambda t, real=real: reads.append(1) or real(t))
        metrics = ppo_update(batch, loss, optimizer, buffer, cfg)
        monkeypatch.undo()
        return metrics, len(reads)

    expected, _ = update(reference=True)
    metrics, reads = update(reference=False)
    assert metrics == expected  # exact
    assert 0 < reads <= len(metrics)  # per update, not per minibatch (8 minibatches here)


def test_metric_sums_equal_python_float_sums_when_minibatches_name_other_metrics():
    """``MetricSums`` stacks a minibatch's metrics where they are the same names in one
    dtype, and falls back to a sum per name where a minibatch names others or mixes
    dtypes: the means are the per-name Python float sums, bit for bit, either way."""
    from infodist.loop.ppo import MetricSums

    gen = torch.Generator().manual_seed(0)

    def scalars(names, dtype=torch.float32):
        return [(name, torch.randn((), generator=gen, dtype=dtype) * 1e3) for name in names]

    cases = {
        "the same names": [scalars("abc") for _ in range(5)],
        "a name appears": [scalars("ab"), scalars("ab"), scalars("abc"), scalars("abc")],
        "mixed dtypes": [
            [*scalars("ab"), *scalars("c", torch.float64)],
            [*scalars("ab"), *scalars("c", torch.float64)],
        ],
        "negative zero first": [[("a", torch.tensor(-0.0))], [("a", torch.tensor(-0.0))]],
    }
    for case, minibatches in cases.items():
        sums = MetricSums()
        expected: dict[str, float] = {}
        for metrics in minibatches:
            sums.add(metrics)
            for name, value in metrics:
                expected[name] = expected.get(name, 0.0) + float(value)
        means = sums.means()
        reference = {name: total / len(minibatches) for name, total in expected.items()}
        assert means == reference, case
        assert all(math.copysign(1, means[n]) == math.copysign(1, reference[n]) for n in means)
