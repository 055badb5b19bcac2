"""Training on the batched engine (``env.backend=batched``): it learns, it is deterministic,
it keeps every tensor on the config's device, and what it cannot run yet it refuses by name."""

from __future__ import annotations

import csv
import os

import numpy as np
import pandas as pd
import pytest
import torch
from omegaconf import open_dict

from infodist.config import compose
from infodist.envs import make_batched_env
from infodist.errors import ConfigError
from infodist.loop.build import make_collector
from infodist.loop.population import PopulationTrainer, not_poolable
from infodist.loop.ppo import EpochMinibatches
from infodist.loop.tensor_rollout import TensorRollout
from infodist.loop.trainer import Trainer
from infodist.stages.cache import stage_key
from tests.conftest import NEEDS_CPP, ONE_ROOM

pytestmark = pytest.mark.usefixtures("one_torch_thread")
BATCHED = "env.backend=batched"
#: scripts/gpu_check.sh sets INFODIST_TEST_DEVICE=cuda to run these on a GPU.
DEVICE = os.environ.get("INFODIST_TEST_DEVICE", "cpu")


def rows(run_dir) -> list[dict]:
    with open(run_dir / "metrics.csv", newline="") as handle:
        return [
            {k: v for k, v in r.items() if not k.startswith("time/")}
            for r in csv.DictReader(handle)
        ]


def test_ppo_learns_the_one_room_task_on_the_batched_engine(make_cfg, tmp_path):
    run = make_cfg(*ONE_ROOM, BATCHED, "seed=1", f"device={DEVICE}", run_dir=tmp_path / "r")
    summary = Trainer(run).train()
    assert summary["final_success"] >= 0.6, summary


def test_the_batched_collector_fills_plain_ppo_batches_on_the_configs_device(make_cfg):
    trainer = Trainer(make_cfg(BATCHED, "env=multiroom_n1", f"device={DEVICE}"))
    collector = trainer.make_collector()
    assert isinstance(collector, TensorRollout)
    batch = collector.rollout()
    collector.shutdown()
    device = torch.device(trainer.cfg.device).type
    assert batch.batch_size == torch.Size([4, 32]) and batch.device.type == device
    for key in ("observation", "action", "action_log_prob", ("next", "reward"), ("next", "done")):
        assert batch.get(key).device.type == device, key
    assert all(p.device.type == device for p in trainer.model.parameters())
    state = trainer.optimizer.state_dict()["state"]
    assert all(v.device.type == device for s in state.values() for v in s.values() if v.dim())
    # the critic's V(s_t) of the collected states, for GAE (Rollout's values)
    with torch.no_grad():
        critic = trainer.model.get_value_operator()
        expected = critic(batch.select("observation").clone()).get("state_value")
    torch.testing.assert_close(batch.get("state_value"), expected, rtol=0, atol=1e-6)
    # an episode's end: its next holds the terminal step, the following root a fresh layout
    done = batch.get(("next", "done"))[..., 0]
    lengths = batch.get(("next", "episode_length"))[..., 0]
    assert done.any() and (lengths[done] > 0).all()
    env, step = done.nonzero()[0].tolist()
    if step + 1 < batch.shape[1]:
        assert int(batch.get("episode_length")[env, step + 1, 0]) == 0


def test_a_collected_batch_is_the_envs_transitions_in_step_order(make_cfg):
    """Every step of a batch lands at its own time index: replaying the batch's actions on a
    twin env (same seed) gives its next entries step by step, and each root observation is
    the previous step's next observation unless that step ended an episode."""
    trainer = Trainer(make_cfg(BATCHED, "env=multiroom_n1", f"device={DEVICE}"))
    envs, steps = 4, 32
    env = make_batched_env("multiroom_n1", envs, seed=5, device=DEVICE)
    rollout = TensorRollout(env, trainer.model, envs * steps, envs * steps)
    batch = rollout.rollout()
    twin = make_batched_env("multiroom_n1", envs, seed=5, device=DEVICE)
    current = twin.reset_tensors()
    assert torch.equal(batch.get("observation")[:, 0], current["observation"])
    nxt = batch.get("next")
    for t in range(steps):
        out = twin.step_tensors(batch.get("action")[:, t])
        for key in ("observation", "reward", "done", "episode_length"):
            assert torch.equal(nxt.get(key)[:, t], out[key]), (key, t)
        current = twin.reset_tensors(out["done"][:, 0])
        if t + 1 < steps:
            assert torch.equal(batch.get("observation")[:, t + 1], current["observation"]), t
    done = nxt.get("done")[:, :-1, 0]
    assert done.any() and (~done).any()
    carried = batch.get("observation")[:, 1:][~done]
    assert torch.equal(carried, nxt.get("observation")[:, :-1][~done])


def test_same_seed_same_metrics_and_the_seed_matters_on_the_batched_engine(make_cfg, tmp_path):
    """Also with the layouts generated ahead of time in a worker process (b): the same run."""
    for name, workers in (("a", 0), ("b", 1)):
        overrides = (BATCHED, "env=multiroom_n1", f"layout_workers={workers}")
        Trainer(make_cfg(*overrides, run_dir=tmp_path / name)).train()
    assert rows(tmp_path / "a") == rows(tmp_path / "b")
    Trainer(make_cfg(BATCHED, "env=multiroom_n1", "seed=1", run_dir=tmp_path / "c")).train()
    assert rows(tmp_path / "c") != rows(tmp_path / "a")


def test_layout_workers_auto_uses_a_spare_core_on_long_runs_only(monkeypatch):
    import multiprocessing

    from infodist.loop import build
    from infodist.loop.build import LAYOUT_WORKER_MIN_FRAMES, layout_workers

    monkeypatch.setattr(build, "available_cores", lambda: 2)
    long = f"total_frames={LAYOUT_WORKER_MIN_FRAMES}"
    assert layout_workers(compose([long])) == 1  # one torch thread, two cores
    assert layout_workers(compose([long, "torch_threads=2"])) == 0  # no spare core
    assert layout_workers(compose([long, "torch_threads=0"])) == 0  # 0: a thread per core
    assert layout_workers(compose(["total_frames=4096"])) == 0  # a worker costs more
    assert layout_workers(compose(["total_frames=4096", "layout_workers=3"])) == 3
    monkeypatch.setattr(build, "available_cores", lambda: 1)
    assert layout_workers(compose([long])) == 0
    # a job in a launcher's worker process: its sibling jobs hold the other cores
    monkeypatch.setattr(build, "available_cores", lambda: 2)
    monkeypatch.setattr(multiprocessing, "parent_process", lambda: object())
    assert layout_workers(compose([long])) == 0
    # where the layouts are generated never changes what a run computes
    base = "run_dir=/tmp/unused"
    assert stage_key(compose([base, "layout_workers=2"])) == stage_key(compose([base]))


@NEEDS_CPP
def test_a_run_on_the_compiled_engine_is_the_eager_engines_run(make_cfg, tmp_path):
    """``compile_env=true`` changes no number: the same metrics as the eager engine's run."""
    for name, compiled in (("eager", False), ("compiled", True)):
        overrides = (BATCHED, "env=multiroom_n1", f"compile_env={compiled}")
        trainer = Trainer(make_cfg(*overrides, run_dir=tmp_path / name))
        collector = trainer.make_collector()
        assert collector.env.engine.compiled is compiled
        collector.shutdown()
        trainer.train()
    assert rows(tmp_path / "compiled") == rows(tmp_path / "eager")


def test_compile_env_without_a_cpp_compiler_is_refused_in_one_line(make_cfg, monkeypatch):
    monkeypatch.setenv("CXX", "")
    monkeypatch.setenv("PATH", "/nonexistent")
    with pytest.raises(ConfigError, match="needs a C\\+\\+ compiler") as error:
        Trainer(make_cfg(BATCHED, "compile_env=true"))
    assert "\n" not in str(error.value)


def test_a_batched_run_resumes(make_cfg, tmp_path):
    Trainer(make_cfg(BATCHED, "env=multiroom_n1", run_dir=tmp_path / "r")).train()
    resumed = Trainer(
        make_cfg(BATCHED, "env=multiroom_n1", "total_frames=384", run_dir=tmp_path / "r")
    )
    assert resumed.resumed
    summary = resumed.train()
    assert summary["frames"] == 384 and [int(r["update"]) for r in rows(tmp_path / "r")] == [
        1,
        2,
        3,
    ]


def test_the_backend_is_part_of_a_stage_key_only_away_from_gym():
    """The batched default keys its stages apart; env.backend=gym gives the key the code
    gave before the field existed (its old-behaviour value, infodist.runs.keys)."""
    base = ("run_dir=/tmp/unused",)
    assert stage_key(compose([*base, BATCHED])) == stage_key(compose(list(base)))
    gym = compose([*base, "env.backend=gym"])
    assert stage_key(gym) != stage_key(compose(list(base)))
    with open_dict(gym.env):
        del gym.env["backend"]  # a config from before env.backend existed
    assert stage_key(gym) == stage_key(compose([*base, "env.backend=gym"]))


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (("env.backend=jax",), "env.backend must be one of gym, batched"),
        (("device=gpu0",), "device must be a torch device"),
        (("device=cuda",), "cuda"),
        ((BATCHED, "num_workers=2"), "apply to env.backend=gym"),
        (("env.backend=gym", "compile_env=true"), "compile_env=true compiles the batched"),
    ],
)
def test_bad_backend_or_device_is_refused_in_one_line(make_cfg, overrides, message):
    if overrides == ("device=cuda",) and torch.cuda.is_available():
        pytest.skip("this machine has a CUDA device")
    with pytest.raises(ConfigError, match=message) as error:
        Trainer(make_cfg(*overrides))
    assert "\n" not in str(error.value)


def test_what_the_batched_engine_cannot_run_is_refused_by_name(make_cfg):
    trainer = Trainer(make_cfg(BATCHED, "async_collection=true"))
    with pytest.raises(ConfigError, match="async_collection=true runs the gym envs"):
        make_collector(trainer.parts, 0, 0)
    assert not_poolable(make_cfg(BATCHED)) is None  # populations do run on it


def hashed_actions(obs):
    """A deterministic policy of the observation alone (forward twice as often as a turn):
    on the gym and the batched evaluation alike it solves some episodes and fails others."""
    flat = obs.reshape(len(obs), -1)
    codes = (flat * (np.arange(flat.shape[1]) % 5 + 1)).sum(1) % 4
    return np.where(codes >= 2, 2, codes)


@pytest.mark.parametrize("name", ["multiroom_n1", "multiroom_lava", "multiroom_key"])
def test_batched_evaluation_scores_what_the_gym_evaluation_scores(make_cfg, teacher, name):
    """Same layouts (``episode_seeds``), same dynamics, a greedy policy: every number equal,
    for a trained policy and for one that solves some episodes and fails others."""
    from infodist.loop.evaluation import evaluate_greedy, evaluate_greedy_batched
    from infodist.loop.policy import load_policy

    policy = load_policy(teacher)
    gym = evaluate_greedy(policy.act, name, 60, seed=3, num_envs=20)
    assert evaluate_greedy_batched(policy.act_tensor, name, 60, seed=3, device=DEVICE) == gym

    def hashed_tensor(obs):
        return torch.as_tensor(
            hashed_actions(obs.cpu().numpy().astype(np.int64)), device=obs.device
        )

    gym = evaluate_greedy(lambda o: hashed_actions(o.astype(np.int64)), name, 60, seed=3)
    assert evaluate_greedy_batched(hashed_tensor, name, 60, seed=3, device=DEVICE) == gym
    if name == "multiroom_n1":
        assert 0 < gym["success_rate"] < 1, gym


@pytest.mark.parametrize("full_obs", [False, True])
def test_runs_evaluated_in_one_engine_score_what_each_scores_alone(teacher, full_obs):
    """``evaluate_greedy_batched_runs``: K policies, each on its own seed's layouts, in one
    engine; run k's numbers equal its own evaluation's, for policies that differ (a trained
    one, a hashed one, a constant one) so a run reading another's rows would show."""
    from infodist.loop.evaluation import evaluate_greedy_batched, evaluate_greedy_batched_runs
    from infodist.loop.policy import load_policy

    trained = load_policy(teacher).act_tensor

    def hashed(obs):
        return torch.as_tensor(
            hashed_actions(obs.cpu().numpy().astype(np.int64)), device=obs.device
        )

    def forward(obs):
        return torch.full((len(obs),), 2, device=obs.device)

    acts, seeds, name = [trained, hashed, forward], [3, 8, 5], "multiroom_n1"
    if full_obs:  # the teacher reads the 7x7 view; on the full grid, the two others
        acts = [forward, hashed]
        seeds = seeds[1:]
    together = evaluate_greedy_batched_runs(acts, name, 40, seeds, full_obs, DEVICE)
    alone = [
        evaluate_greedy_batched(act, name, 40, seed, full_obs, DEVICE)
        for act, seed in zip(acts, seeds, strict=True)
    ]
    assert together == alone
    assert len({result["mean_length"] for result in alone}) == len(alone)  # they differ


def test_a_population_evaluates_its_runs_in_one_engine(tmp_path, monkeypatch):
    """A batched population's periodic evaluations are one call for all runs (not one per
    run), and every run's evaluation columns are those its solo run logs."""
    from infodist.loop import evaluation, trainer
    from tests.test_population import cfg_for

    calls = []
    together = evaluation.evaluate_greedy_batched_runs

    def counted(acts, *args, **kwargs):
        calls.append(len(acts))
        return together(acts, *args, **kwargs)

    monkeypatch.setattr(trainer, "evaluate_greedy_batched_runs", counted)
    seeds = (0, 1, 2)
    PopulationTrainer([cfg_for(tmp_path, "pop", s, BATCHED) for s in seeds]).train()
    assert calls == [3, 3, 3]  # evaluations at 128, 256 and 384 frames; the final reuses 384
    for seed in seeds:
        Trainer(cfg_for(tmp_path, "solo", seed, BATCHED)).train()
        columns = ["eval/success", "eval/return", "eval/length"]
        pop = pd.read_csv(tmp_path / "pop" / str(seed) / "metrics.csv")[columns]
        solo = pd.read_csv(tmp_path / "solo" / str(seed) / "metrics.csv")[columns]
        assert pop.equals(solo)


def test_a_batched_runs_ceiling_is_timed_on_the_engine(make_cfg, monkeypatch):
    """raw_env_fps of a batched run is the engine's random-action rate, not a gym twin's."""
    from infodist.loop import run_io

    def no_gym(*args, **kwargs):
        raise AssertionError("a batched run timed a gym vector env")

    monkeypatch.setattr(run_io, "make_gym_vector_env", no_gym)
    assert run_io.raw_env_rate(make_cfg(BATCHED, "raw_fps_frames=512")) > 0
    with pytest.raises(AssertionError, match="gym vector env"):
        run_io.raw_env_rate(make_cfg("env.backend=gym", "raw_fps_frames=512"))


def test_layout_workers_need_no_main_guard_in_a_users_script(tmp_path):
    """A researcher's script that trains at top level (no ``if __name__ == "__main__"``) must
    not break when the layouts come from a worker (a spawned worker re-runs the script)."""
    import subprocess
    import sys

    script = tmp_path / "train_here.py"
    script.write_text(
        "from infodist.envs.batched.layouts import LayoutStream\n"
        "stream = LayoutStream('multiroom_n2', 0, workers=1)\n"
        "print(len(stream.take(130)))\n"
        "stream.close()\n"
    )
    done = subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0 and done.stdout.strip() == "130", done.stderr[-2000:]


@pytest.mark.parametrize(("rewrites", "kept"), [(False, True), (True, False)])
def test_collected_values_reach_gae_unless_a_transform_replaced_the_observations(
    make_cfg, monkeypatch, rewrites, kept
):
    """A batch transform that hands back other observations makes the collected V(s_t)
    stale: the trainer drops them and GAE runs the critic on the new states."""
    trainer = Trainer(make_cfg(BATCHED, "env=multiroom_n1"))
    collector = trainer.make_collector()
    batch = collector.rollout()
    collector.shutdown()
    assert "state_value" in batch.keys()  # noqa: SIM118

    def transform(td):
        if rewrites:
            td.set("observation", td.get("observation").clone())
        return td

    trainer.method.batch_transforms.append(transform)
    seen = []
    forward = type(trainer.gae).forward

    def recording(self, td, **kwargs):
        seen.append("state_value" in td.keys())  # noqa: SIM118
        return forward(self, td, **kwargs)

    monkeypatch.setattr(type(trainer.gae), "forward", recording)
    trainer.iteration(batch, EpochMinibatches(trainer.cfg.minibatch_size))
    assert seen == [kept]
