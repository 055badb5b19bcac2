"""Shared fixtures: configs composed from the real conf/ tree, tiny budgets."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from tensordict import TensorDict

from infodist.config import compose, cpp_compiler

ROOT = Path(__file__).resolve().parent.parent

#: A 1-room task plain PPO learns in 12k frames (the tests assert greedy success >= 0.6).
ONE_ROOM = (
    "env=multiroom_n1",
    "num_envs=8",
    "num_steps=64",
    "minibatch_size=128",
    "epochs=4",
    "total_frames=12288",
    "eval.episodes=100",
)
#: For tests of ``compile_env=true`` on the CPU: torch.compile needs a C++ compiler.
NEEDS_CPP = pytest.mark.skipif(cpp_compiler() is None, reason="no C++ compiler for torch.compile")

#: Overrides that make any job tiny: a couple of PPO iterations, short evaluations.
TINY = (
    "num_envs=4",
    "num_steps=32",
    "minibatch_size=64",
    "epochs=1",
    "total_frames=256",
    "eval.episodes=4",
    "eval.every_frames=0",
    "progress=false",
    "torch_threads=1",
    "raw_fps_frames=0",
)


@pytest.fixture
def make_cfg(tmp_path):
    """``make_cfg(*overrides)`` -> a composed config whose run dir is a fresh temp dir."""

    def _make(*overrides: str, run_dir: Path | None = None):
        run_dir = run_dir or tmp_path / "run"
        return compose([*TINY, f"run_dir={run_dir}", *overrides])

    return _make


def run_module(
    module: str,
    *args: str,
    cwd: Path | None = None,
    timeout: float = 300,
    env: dict[str, str] | None = None,
):
    """Run ``python -m module args`` like a user would; returns the CompletedProcess.
    wandb is disabled unless ``env`` says otherwise."""
    env = {**os.environ, "WANDB_MODE": "disabled", "HYDRA_FULL_ERROR": "0", **(env or {})}
    return subprocess.run(
        [sys.executable, "-m", module, *args],
        cwd=cwd or ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def ppo_minibatch(n: int = 32, seed: int = 0) -> TensorDict:
    """A PPO minibatch of random 7x7 observations with GAE outputs, as losses consume it."""
    g = torch.Generator().manual_seed(seed)
    return TensorDict(
        {
            "observation": torch.randint(0, 11, (n, 7, 7, 3), generator=g, dtype=torch.uint8),
            "action": torch.randint(0, 7, (n,), generator=g),
            "action_log_prob": torch.full((n,), -1.9),
            "advantage": torch.randn(n, 1, generator=g),
            "value_target": torch.randn(n, 1, generator=g),
            "state_value": torch.randn(n, 1, generator=g),
        },
        [n],
    )


def reference_gae(values, next_values, reward, done, terminated, gamma, lmbda):
    """GAE by the textbook recursion over [envs, T] tensors (bootstrap unless terminated)."""
    advantage = torch.zeros_like(reward)
    running = torch.zeros(reward.shape[0])
    for t in reversed(range(reward.shape[1])):
        delta = reward[:, t] + gamma * next_values[:, t] * (~terminated[:, t]) - values[:, t]
        running = delta + gamma * lmbda * (~done[:, t]) * running
        advantage[:, t] = running
    return advantage, advantage + values


def collected_batch(envs: int, steps: int, ends: dict[tuple[int, int], str], seed: int = 1):
    """A batch shaped as collected: ``s'_t`` is ``s_{t+1}`` except at the last step and where
    an episode ended (``ends[(env, t)]`` = ``"terminated"`` or ``"truncated"``: its own last
    observation, then a reset one). Returns the batch and its [envs, steps] tensors."""
    g = torch.Generator().manual_seed(seed)
    obs = torch.randint(0, 11, (envs, steps + 1, 7, 7, 3), generator=g, dtype=torch.uint8)
    next_obs, obs = obs[:, 1:].clone(), obs[:, :-1]
    reward = torch.rand(envs, steps, generator=g)
    terminated = torch.zeros(envs, steps, dtype=torch.bool)
    done = torch.zeros(envs, steps, dtype=torch.bool)
    for (env, t), kind in ends.items():
        done[env, t] = True
        terminated[env, t] = kind == "terminated"
    next_obs[done] = torch.randint(
        0, 11, (int(done.sum()), 7, 7, 3), generator=g, dtype=torch.uint8
    )
    batch = TensorDict(
        {
            "observation": obs,
            "next": {
                "observation": next_obs,
                "reward": reward[..., None],
                "done": done[..., None],
                "terminated": terminated[..., None],
            },
        },
        [envs, steps],
    )
    return batch, obs, next_obs, reward, done, terminated


def critic_values(model, obs: torch.Tensor) -> torch.Tensor:
    """The critic's values of [envs, steps, 7, 7, 3] observations, [envs, steps]."""
    with torch.no_grad():
        flat = TensorDict({"observation": obs.reshape(-1, 7, 7, 3)}, [obs.shape[0] * obs.shape[1]])
        return model.get_value_operator()(flat).get("state_value").reshape(obs.shape[:2])


@pytest.fixture(scope="module")
def one_torch_thread():
    """Small convs on a shared 2-core machine: a second thread only adds contention."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def train_then_resume(make_cfg, run_dir: Path, *overrides: str, frames: int = 384) -> dict:
    """Train a tiny run, then extend it to ``frames`` from its checkpoint; returns the
    resumed run's summary after checking it really resumed."""
    from infodist.loop.trainer import Trainer

    Trainer(make_cfg(*overrides, run_dir=run_dir)).train()
    resumed = Trainer(make_cfg(*overrides, f"total_frames={frames}", run_dir=run_dir))
    assert resumed.resumed
    summary = resumed.train()
    assert summary["resumed"] and summary["frames"] == frames
    return summary


def fake_infodist_checkpoint(
    path: Path, proximity_obs: str = "policy", proximity_input: str = "raw"
):
    """An InfODist-shaped checkpoint (random 7x7 policy, 2-member ensemble) for the commands
    that read one (reward_quality, proximity_map, visualize, visualize --best-of)."""
    from infodist.envs.vector_env import NUM_ACTIONS
    from infodist.loop.models import make_actor_critic
    from infodist.methods.infodist.ensemble import ProximityEnsemble

    torch.manual_seed(0)
    model = make_actor_critic((7, 7, 3), NUM_ACTIONS)
    shape = (13, 13, 3) if proximity_obs == "full" else (7, 7, 3)
    ensemble = ProximityEnsemble(shape, 2, proximity_input)
    method = {
        "name": "infodist",
        "ensemble_size": 2,
        "lam": 0.01,
        "goal_proximity": 1.0,
        "delta": 0.95,
        "proximity_obs": proximity_obs,
        "proximity_input": proximity_input,
    }
    state = {
        "model": model.state_dict(),
        "hooks": [{"ensemble": ensemble.state_dict()}],
        "obs_shape": [7, 7, 3],
        "frames": 0,
        "config": {"seed": 0, "method": method, "env": {"name": "multiroom_n2", "full_obs": False}},
    }
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    torch.save(state, path)
    return path


@pytest.fixture(scope="module")
def teacher(tmp_path_factory):
    """A 256-frame plain-PPO checkpoint on the one-room task: a real trained policy whose
    sampled actions still solve some episodes (InfODist's teacher, JSRL's guide)."""
    from infodist.loop.trainer import Trainer
    from infodist.runs.files import CHECKPOINT_NAME

    run_dir = tmp_path_factory.mktemp("teacher")
    Trainer(compose([*TINY, f"run_dir={run_dir}", "env=multiroom_n1"])).train()
    return run_dir / CHECKPOINT_NAME
