"""ITER ("distill"): the phase loss equals its formula, alpha's schedule, the network swaps."""

from __future__ import annotations

import csv

import pytest
import torch
import torch.nn.functional as F
from tensordict import TensorDict

from infodist.loop.checkpoint import load_checkpoint
from infodist.loop.hooks import TrainingHook
from infodist.loop.models import make_actor_critic
from infodist.loop.ppo import PPOConfig, loss_total
from infodist.loop.trainer import Trainer
from infodist.losses.distillation import STUDENT_KEY, make_iter_loss
from infodist.methods.iter import ITERSchedule, distill_alpha, phase_at
from tests.conftest import collected_batch, critic_values, reference_gae

#: 128-frame batches (conftest TINY): phase 0 = updates 1-2, phase 1 = 3-4, phase 2 = 5-6.
SCHEDULE = ("method=distill", "method.initial_frames=256", "method.phase_frames=256")


def raw_forward(model, obs):
    """Logits and value straight from the nn layers, bypassing the TensorDict plumbing."""
    emb = model.module[0].module(obs)
    logits = model.module[1].module[0].module(emb)
    value_head = model.module[2]
    value = value_head.module[1].module(value_head.module[0].module(emb))
    return logits, value


def torch_ac_ppo(model, td, advantage, returns, old_value, ppo: PPOConfig):
    """torch-ac's PPO loss: clipped surrogate + 0.5 clipped L2 value loss - 0.01 entropy."""
    logits, value = raw_forward(model, td["observation"])
    log_probs = F.log_softmax(logits, -1)
    log_prob = log_probs.gather(-1, td["action"].unsqueeze(-1)).squeeze(-1)
    ratio = torch.exp(log_prob - td["action_log_prob"])
    adv = advantage.squeeze(-1)
    clipped = ratio.clamp(1 - ppo.clip_epsilon, 1 + ppo.clip_epsilon)
    policy_loss = -torch.min(ratio * adv, clipped * adv).mean()
    value_clipped = old_value + (value - old_value).clamp(-ppo.clip_epsilon, ppo.clip_epsilon)
    value_loss = torch.max((value - returns) ** 2, (value_clipped - returns) ** 2).mean()
    entropy = -(log_probs.exp() * log_probs).sum(-1).mean()
    return policy_loss + ppo.value_coef * value_loss - ppo.entropy_coef * entropy


def fake_batch(n: int = 64, seed: int = 0) -> TensorDict:
    g = torch.Generator().manual_seed(seed)
    targets = lambda: TensorDict(  # noqa: E731
        {
            "advantage": torch.randn(n, 1, generator=g),
            "value_target": torch.randn(n, 1, generator=g),
            "state_value": torch.randn(n, 1, generator=g),
        },
        [n],
    )
    td = TensorDict(
        {
            "observation": torch.randint(0, 11, (n, 7, 7, 3), generator=g, dtype=torch.uint8),
            "action": torch.randint(0, 7, (n,), generator=g),
            # log-probs near a uniform policy's so that some ratios clip and some do not
            "action_log_prob": -torch.log(torch.tensor(7.0)) + 0.3 * torch.randn(n, generator=g),
        },
        [n],
    )
    td.update(targets())
    td.set(STUDENT_KEY, targets())
    return td


def test_iter_loss_equals_its_formula():
    """PPO(T) + PPO(S) + alpha [KL(sg pi_T || pi_S) + 0.5 (sg V_T - V_S)^2] on a small batch."""
    torch.manual_seed(0)
    ppo = PPOConfig()
    model = make_actor_critic((7, 7, 3), 7)
    loss = make_iter_loss(model, ppo)
    loss.distilling.fill_(True)
    loss.alpha.fill_(0.3)
    td = fake_batch()
    out = loss(td)

    teacher, student = model, loss.student_model
    s = td[STUDENT_KEY]
    logits_t, value_t = raw_forward(teacher, td["observation"])
    logits_s, value_s = raw_forward(student, td["observation"])
    p_t = F.softmax(logits_t, -1)
    kl = (p_t * (F.log_softmax(logits_t, -1) - F.log_softmax(logits_s, -1))).sum(-1).mean()
    distill = kl + 0.5 * ((value_t - value_s) ** 2).mean()
    expected = (
        torch_ac_ppo(teacher, td, td["advantage"], td["value_target"], td["state_value"], ppo)
        + torch_ac_ppo(student, td, s["advantage"], s["value_target"], s["state_value"], ppo)
        + 0.3 * distill
    )
    torch.testing.assert_close(loss_total(out), expected, rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(out["distill_kl"], kl.detach(), rtol=1e-5, atol=1e-7)

    # stopgrad: the distillation term moves only the student
    loss.zero_grad()
    out["loss_distill"].backward()
    assert all(p.grad is None or not p.grad.any() for p in teacher.parameters())
    assert any(p.grad is not None and p.grad.any() for p in student.parameters())


def test_outside_distillation_the_loss_is_plain_ppo():
    torch.manual_seed(0)
    model = make_actor_critic((7, 7, 3), 7)
    loss = make_iter_loss(model, PPOConfig())
    out = loss(fake_batch())
    assert {k for k in out.keys(True, True) if k.startswith("loss_")} == {
        "loss_objective",
        "loss_critic",
        "loss_entropy",
    }


def test_alpha_schedule():
    """Initial RL phase (alpha 0), then alpha 1 -> 0 linearly inside each phase."""
    assert [phase_at(f, 40_000, 40_000) for f in (0, 39_999, 40_000, 79_999, 80_000)] == [
        0,
        0,
        1,
        1,
        2,
    ]
    assert distill_alpha(0, 40_000, 40_000) == 0.0
    assert distill_alpha(39_999, 40_000, 40_000) == 0.0
    assert distill_alpha(40_000, 40_000, 40_000) == 1.0
    assert distill_alpha(60_000, 40_000, 40_000) == 0.5
    assert distill_alpha(70_000, 40_000, 40_000) == 0.25
    assert distill_alpha(80_000, 40_000, 40_000) == 1.0
    assert distill_alpha(50, 0, 100) == 0.5


class Probe(TrainingHook):
    """Snapshots taken before ITER's hook acts: at an iteration's start and before its swap."""

    def __init__(self, loss, optimizer):
        self.loss, self.optimizer = loss, optimizer
        self.start, self.end = [], []

    def _snapshot(self, ctx):
        return {
            "frames": ctx.frames,
            "model": {k: v.clone() for k, v in ctx.model.state_dict().items()},
            "student": {k: v.clone() for k, v in self.loss.student_model.state_dict().items()},
            "opt_state": len(self.optimizer.state),
            "distilling": bool(self.loss.distilling),
        }

    def before_update(self, batch, ctx):
        self.start.append(self._snapshot(ctx))
        return {}

    def after_update(self, batch, ctx):
        self.end.append(self._snapshot(ctx))
        return {}


def same(a: dict, b: dict) -> bool:
    return all(torch.equal(a[k], b[k]) for k in a)


@pytest.fixture
def distill_run(make_cfg):
    trainer = Trainer(make_cfg(*SCHEDULE, "total_frames=768"))
    probe = Probe(trainer.loss_module, trainer.optimizer)
    trainer.method.hooks.insert(0, probe)  # runs before the schedule at every hook point
    summary = trainer.train()
    return trainer, probe, summary


def test_student_is_reinitialised_and_promoted_at_each_phase_start(distill_run):
    trainer, probe, summary = distill_run
    start, end = probe.start, probe.end
    assert [s["frames"] for s in start] == [0, 128, 256, 384, 512, 640]
    assert [s["distilling"] for s in start] == [False, False, True, True, True, True]
    for i in (2, 4):  # first iterations of phases 1 and 2
        assert end[i - 1]["opt_state"] > 0 and start[i]["opt_state"] == 0, "optimiser not reset"
        fresh, old = start[i]["student"], end[i - 1]["student"]
        assert not any(torch.equal(fresh[k], old[k]) for k in fresh), "student not re-initialised"
    # Phase 1: the phase-0 learner goes on as the teacher; phase 2: the phase-1 student does.
    assert same(start[2]["model"], end[1]["model"])
    assert same(start[4]["model"], end[3]["student"])
    assert not same(start[4]["model"], end[3]["model"])
    # The budget ends on a phase boundary: the final network is the last phase's student.
    assert same(trainer.model.state_dict(), end[5]["student"])
    assert summary["frames"] == 768


def test_metrics_log_the_schedule(distill_run):
    trainer, _, _ = distill_run
    with open(trainer.run_dir / "metrics.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert [float(r["iter/alpha"]) for r in rows] == [0.0, 0.0, 1.0, 0.5, 1.0, 0.5]
    assert rows[-1]["ppo/loss_distill"] and rows[-1]["ppo/loss_student_objective"]


def test_checkpoint_holds_the_student_and_resume_continues(make_cfg, tmp_path):
    run_dir = tmp_path / "run"
    first = Trainer(make_cfg(*SCHEDULE, "total_frames=384", run_dir=run_dir))
    first.train()
    state = load_checkpoint(run_dir / "checkpoint.pt")
    student = first.loss_module.student_model.state_dict()
    assert same(student, {k: state["loss"][f"student_model.{k}"] for k in student})
    assert state["hooks"][0] == {"phase": 1}

    resumed = Trainer(make_cfg(*SCHEDULE, "total_frames=640", run_dir=run_dir))
    assert resumed.resumed
    assert same(student, resumed.loss_module.student_model.state_dict())
    assert isinstance(resumed.method.hooks[0], ITERSchedule)
    assert resumed.method.hooks[0].phase == 1 and bool(resumed.loss_module.distilling)
    summary = resumed.train()
    assert summary["resumed"] and summary["frames"] == 640
    assert load_checkpoint(run_dir / "checkpoint.pt")["hooks"][0] == {"phase": 2}


def test_student_targets_are_gae_with_the_students_own_critic():
    """rl-iter: the student learns from the teacher's data with advantages of *its* critic."""
    torch.manual_seed(0)
    teacher = make_actor_critic((7, 7, 3), 7)
    loss = make_iter_loss(teacher, PPOConfig(gamma=0.9, gae_lambda=0.8))
    ends = {(0, 3): "terminated", (1, 6): "truncated", (2, 9): "terminated"}
    batch, obs, next_obs, reward, done, terminated = collected_batch(3, 10, ends)
    loss.student_targets(batch)
    student = loss.student_model

    def gae(model):
        values = critic_values(model, obs), critic_values(model, next_obs)
        return reference_gae(*values, reward, done, terminated, 0.9, 0.8)

    advantage, target = gae(student)
    got = batch.get(STUDENT_KEY)
    torch.testing.assert_close(got.get("advantage").squeeze(-1), advantage)
    torch.testing.assert_close(got.get("value_target").squeeze(-1), target)
    teacher_advantage, _ = gae(teacher)
    assert not torch.allclose(teacher_advantage, advantage, atol=1e-3), "critics must differ"
