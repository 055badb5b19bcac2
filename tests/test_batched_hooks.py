"""The hooks that act inside the env run on the batched engine as on the gym envs: JSRL's
roll-in (``BatchedRollIn``, the tensor loop's counterpart of ``JumpStartRollIn``) and the
off-path visit counter (``BatchedMiniGridEnv(offpath_visits=True)``, the counterpart of the
``OffPathVisitCounter`` wrapper)."""

from __future__ import annotations

import csv

import numpy as np
import pytest
import torch
from torchrl.envs import TransformedEnv

from infodist.analysis.visitation import off_path_cells
from infodist.envs import make_batched_env
from infodist.envs.batched import OFFPATH_VISITS_KEY, LayoutStream, layout_seed
from infodist.envs.batched.layouts import layout_env
from infodist.errors import ConfigError
from infodist.loop.build import make_collector
from infodist.loop.hooks import TRAIN_MASK_KEY, TrainingHook
from infodist.loop.models import make_actor_critic, policy_networks
from infodist.loop.tensor_rollout import TensorRollout
from infodist.loop.trainer import Trainer
from infodist.transforms.jump_start import GUIDE_STEP_KEY, BatchedRollIn, JumpStartRollIn

pytestmark = pytest.mark.usefixtures("one_torch_thread")
BATCHED = "env.backend=batched"
FORWARD = 2


def forward_only_model() -> torch.nn.Module:
    """An actor-critic whose policy samples ``forward`` with probability ~1: the same actions
    from TorchRL's sampling and the fast loop's, whatever their random streams."""
    torch.manual_seed(0)
    model = make_actor_critic((7, 7, 3), 7)
    head = policy_networks(model)[1][-1]
    with torch.no_grad():
        head.weight.zero_()
        head.bias.fill_(-50.0)
        head.bias[FORWARD] = 50.0
    return model


def recorded(step):
    """``step`` wrapped to record the actions it is called with."""
    calls: list[torch.Tensor] = []

    def wrapper(value):
        action = value.get("action") if hasattr(value, "get") else value
        calls.append(action.clone())
        return step(value)

    return wrapper, calls


def test_the_batched_roll_in_is_the_transforms_roll_in():
    """Same engine, layouts and learner: the tensor loop with ``BatchedRollIn`` flags the same
    guide steps, executes the same actions and ends with the same horizons as TorchRL's
    rollout through ``JumpStartRollIn`` (the gym path's transform)."""
    guide = make_actor_critic((7, 7, 3), 7).get_policy_operator()  # a real, greedy guide
    learner = forward_only_model()
    steps, n = 100, 4

    reference = make_batched_env("multiroom_n2", n, seed=3)
    reference._step, executed_ref = recorded(reference._step)
    transform = JumpStartRollIn(max_horizon=5, guide=guide)
    transform.horizon = torch.tensor([0, 1, 2, 3])  # below R: every failed episode raises h
    with torch.no_grad():
        ref = TransformedEnv(reference, transform).rollout(
            steps, learner.get_policy_operator(), break_when_any_done=False
        )

    env = make_batched_env("multiroom_n2", n, seed=3)
    env.step_tensors, executed = recorded(env.step_tensors)
    roll_in = JumpStartRollIn(max_horizon=5, guide=guide)
    roll_in.horizon = torch.tensor([0, 1, 2, 3])
    loop = TensorRollout(env, learner, n * steps, n * steps, steps=[BatchedRollIn(roll_in)])
    batch = next(iter(loop))

    guided = batch.get(GUIDE_STEP_KEY).squeeze(-1)
    assert torch.equal(guided, ref.get(GUIDE_STEP_KEY).squeeze(-1))
    assert guided.any() and (~guided).any()
    assert torch.equal(torch.stack(executed, 1), torch.stack(executed_ref, 1))
    assert (batch.get("action")[~guided] == FORWARD).all()  # the learner's own sample
    assert batch.get(("next", "done")).any(), "episodes end, so horizons move"
    assert torch.equal(roll_in.horizon, transform.horizon)
    assert (roll_in.horizon > torch.tensor([0, 1, 2, 3])).all()


class BatchProbe(TrainingHook):
    def __init__(self) -> None:
        self.batches = []

    def on_collected(self, batch, ctx):
        self.batches.append(batch.clone())
        return {}


def test_explore_trains_on_the_batched_engine_with_guide_steps_masked(make_cfg, teacher):
    trainer = Trainer(make_cfg(BATCHED, "method=explore", f"method.guide={teacher}"))
    probe = BatchProbe()
    trainer.method.hooks.append(probe)  # after JumpStart's on_collected: sees the mask
    summary = trainer.train()
    assert summary["frames"] > 0 and probe.batches
    for batch in probe.batches:
        guided = batch.get(GUIDE_STEP_KEY).squeeze(-1)
        assert guided.any() and (~guided).any()
        assert torch.equal(batch.get(TRAIN_MASK_KEY), ~guided)


def test_a_hook_with_env_transforms_and_no_batched_counterpart_is_refused(make_cfg):
    class GymOnly(TrainingHook):
        def env_transforms(self):
            return [JumpStartRollIn(3)]

    trainer = Trainer(make_cfg(BATCHED))
    trainer.method.hooks.append(GymOnly())
    with pytest.raises(ConfigError, match="GymOnly adds env transforms"):
        make_collector(trainer.parts, 0, 0)


@pytest.mark.parametrize("name", ["multiroom_n2", "multiroom_lava", "multiroom_key"])
def test_the_streams_off_path_cells_are_the_oracles(name):
    stream = LayoutStream(name, seed=5, offpath=True)
    layouts = stream.take(12)
    env = layout_env(name)
    for k in range(12):
        env.reset(seed=layout_seed(5, k))
        cells = [(int(v) // env.height, int(v) % env.height) for v in layouts.offpath[k] if v >= 0]
        assert cells == off_path_cells(env)


def test_off_path_visits_count_as_the_gym_counter_counts():
    """Lockstep with gym twins on the engine's layouts: each episode's counted cell is one of
    its layout's off-path cells, and the running count is the twin's visits to that cell."""
    name, n, steps = "multiroom_n2", 6, 300
    env = make_batched_env(name, n, seed=2, offpath_visits=True)
    twins = [layout_env(name) for _ in range(n)]
    next_layout = 0

    def start(i: int) -> tuple[int, int]:
        nonlocal next_layout
        twins[i].reset(seed=layout_seed(2, next_layout))
        next_layout += 1
        cell = int(env._visit_cell[i])
        stride, pad = env.engine.stride, env.engine.pad
        xy = (cell // stride - pad, cell % stride - pad)
        assert xy in off_path_cells(twins[i])
        return xy

    out = env.reset_arrays()
    cells = [start(i) for i in range(n)]
    visits = [0] * n
    assert (out[OFFPATH_VISITS_KEY] == 0).all()
    rng, seen = np.random.default_rng(0), 0
    for _ in range(steps):
        actions = rng.integers(0, 3, n)  # turns and forward: the agent wanders its room
        out = env.step_arrays(actions)
        for i, twin in enumerate(twins):
            twin.step(int(actions[i]))
            visits[i] += tuple(map(int, twin.agent_pos)) == cells[i]
            assert out[OFFPATH_VISITS_KEY][i, 0] == visits[i]
        seen += sum(visits)
        fresh = env.reset_arrays(out["done"][:, 0])
        for i in np.flatnonzero(out["done"][:, 0]):
            cells[i], visits[i] = start(int(i)), 0
            assert fresh[OFFPATH_VISITS_KEY][i, 0] == 0
    assert seen > 0, "some visits were counted"


def test_the_source_stages_visit_counter_runs_on_the_batched_engine(make_cfg):
    run = make_cfg(BATCHED, "analysis.visitation=true")
    Trainer(run).train()
    with open(f"{run.run_dir}/metrics.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    logged = [r["analysis/offpath_visits_running"] for r in rows]
    assert any(v != "" for v in logged)
