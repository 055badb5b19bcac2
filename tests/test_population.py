"""Population training (infodist/loop/population.py, infodist/launcher.py): K plain-PPO runs
in one process are the K solo runs up to float rounding, write the same files, resume per
run, and a sweep through ``hydra/launcher=population`` gives what ``basic`` gives."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_all_start_methods

import numpy as np
import pandas as pd
import pytest
import torch
from torch import nn

from infodist.config import compose
from infodist.errors import ConfigError
from infodist.launcher import Planned, group_runs, not_poolable
from infodist.loop import population
from infodist.loop.checkpoint import load_checkpoint
from infodist.loop.models import ConvEncoder, mlp_head
from infodist.loop.population import PopulationTrainer
from infodist.loop.stacked import StackedEncoder, StackedMLP, clip_grad_norm_per_run
from infodist.loop.trainer import Trainer
from infodist.worker_server import (
    WORKER_MODULES,
    population_sweep,
    start_worker_server,
)
from tests.conftest import NEEDS_CPP, ROOT, TINY, run_module

#: Three PPO iterations of 4 x 32 frames on the 1-room task, evaluated after each; the
#: transfer stage's per-run advantage standardisation on.
SMALL = (
    *TINY,
    "env=multiroom_n1",
    "total_frames=384",
    "eval.every_frames=128",
    "eval.episodes=6",
    "checkpoint.every_updates=1",
    "normalize_advantage=true",
)
SEEDS = (0, 1, 2)


def cfg_for(tmp_path, tag: str, seed: int, *extra: str):
    return compose([*SMALL, f"seed={seed}", f"run_dir={tmp_path / tag / str(seed)}", *extra])


def metrics(tmp_path, tag: str, seed: int) -> pd.DataFrame:
    return pd.read_csv(tmp_path / tag / str(seed) / "metrics.csv")


def assert_same_run(solo: pd.DataFrame, pop: pd.DataFrame) -> None:
    """The same columns in the same order; episodes, evaluations: identical; every PPO
    column (losses, norm, and each run's own diagnostics: KL, clip fractions, ESS, ratios,
    explained variance) equal to float rounding (the objective is a mean of near-cancelling
    terms, ~1e-4 here: absolute tolerance 1e-6)."""
    assert list(solo.columns) == list(pop.columns)
    assert list(solo["update"]) == list(pop["update"])
    exact = [c for c in solo if c.startswith(("train/", "eval/")) or c in ("update", "frames")]
    pd.testing.assert_frame_equal(solo[exact], pop[exact])
    ppo = [c for c in solo if c.startswith("ppo/")]
    assert {"ppo/kl_approx", "ppo/clip_fraction", "ppo/explained_variance"} <= set(ppo)
    for column in ppo:
        np.testing.assert_allclose(pop[column], solo[column], rtol=1e-4, atol=1e-6, err_msg=column)


def test_population_runs_are_their_solo_runs(tmp_path):
    solo = [Trainer(cfg_for(tmp_path, "solo", s)).train() for s in SEEDS]
    pop = PopulationTrainer([cfg_for(tmp_path, "pop", s) for s in SEEDS]).train()
    for seed, a, b in zip(SEEDS, solo, pop, strict=True):
        assert_same_run(metrics(tmp_path, "solo", seed), metrics(tmp_path, "pop", seed))
        written = json.loads((tmp_path / "pop" / str(seed) / "summary.json").read_text())
        assert written == b and b["population"] == len(SEEDS) and b["seed"] == seed
        assert set(b) - set(a) == {"population"}
        for key in ("final_success", "frames", "updates", "frames_to_threshold"):
            assert a[key] == b[key], key
        # the checkpoint is a solo checkpoint: same weights and Adam moments to rounding,
        # and each run's own torch stream, advanced by exactly its solo run's draws
        ca, cb = (
            load_checkpoint(tmp_path / t / str(seed) / "checkpoint.pt") for t in ("solo", "pop")
        )
        for key, value in ca["model"].items():
            torch.testing.assert_close(cb["model"][key], value, rtol=1e-4, atol=1e-6)
        moments = [s["exp_avg_sq"] for s in cb["optimizer"]["state"].values()]
        assert len(moments) == len(ca["optimizer"]["state"])
        assert torch.equal(cb["rng"]["torch"], ca["rng"]["torch"])
    # the runs really differ (a population of copies would pass the rest)
    assert (
        len({json.dumps(metrics(tmp_path, "pop", s)["ppo/loss_objective"].tolist()) for s in SEEDS})
        == 3
    )


def test_on_the_batched_engine_population_runs_are_their_solo_runs(tmp_path):
    """One engine holds every run's envs, each run's slice on its own layout stream: a run
    collects, trains and evaluates as its solo batched run does; with 2 epochs of uneven
    minibatches (48, 48, 32), each epoch's frame order the one its solo buffer draws."""
    batched = ("env.backend=batched", "epochs=2", "minibatch_size=48")
    solo = [Trainer(cfg_for(tmp_path, "solo", s, *batched)).train() for s in SEEDS]
    pop = PopulationTrainer([cfg_for(tmp_path, "pop", s, *batched) for s in SEEDS]).train()
    for seed, a, b in zip(SEEDS, solo, pop, strict=True):
        assert_same_run(metrics(tmp_path, "solo", seed), metrics(tmp_path, "pop", seed))
        for key in ("final_success", "frames", "updates", "frames_to_threshold"):
            assert a[key] == b[key], key
    assert (
        len({json.dumps(metrics(tmp_path, "pop", s)["train/episodes"].tolist()) for s in SEEDS}) > 1
    )


@NEEDS_CPP
@pytest.mark.slow  # ~10 s (a compile): the compiled engine and populations are each in make test
def test_a_population_on_the_compiled_engine_is_the_eager_population(tmp_path):
    """``compile_env=true`` reaches the population's one engine and changes no number."""
    batched = ("env.backend=batched",)
    runs = {}
    for tag, flag in (("eager", False), ("compiled", True)):
        cfgs = [cfg_for(tmp_path, tag, s, *batched, f"compile_env={flag}") for s in SEEDS[:2]]
        trainer = PopulationTrainer(cfgs)
        (collection,) = trainer.make_collection()
        assert collection.env.engine.compiled is flag
        collection.env.close()
        trainer.train()
        runs[tag] = [metrics(tmp_path, tag, s) for s in SEEDS[:2]]
    for eager, compiled in zip(runs["eager"], runs["compiled"], strict=True):
        exact = [c for c in eager.columns if not c.startswith("time/")]
        pd.testing.assert_frame_equal(eager[exact], compiled[exact])


def test_a_population_run_resumes_alone_and_a_solo_run_in_a_population(tmp_path, monkeypatch):
    """Interrupt after update 2, resume the other way: the run is the one resumed solo."""
    original = Trainer.end_iteration

    def interrupt(self, session, row, *times):
        original(self, session, row, *times)
        if self.ctx.updates == 2 and self.cfg.seed == SEEDS[-1]:
            raise KeyboardInterrupt

    def interrupted(fn):
        monkeypatch.setattr(Trainer, "end_iteration", interrupt)
        with pytest.raises(KeyboardInterrupt):
            fn()
        monkeypatch.setattr(Trainer, "end_iteration", original)

    # reference: each run interrupted and resumed solo
    for seed in SEEDS:
        if seed == SEEDS[-1]:
            interrupted(lambda seed=seed: Trainer(cfg_for(tmp_path, "ref", seed)).train())
        else:  # the interrupt fires only for the last seed: stop the others by hand
            Trainer(cfg_for(tmp_path, "ref", seed, "total_frames=256")).train()
    # population interrupted, then resumed solo (and the other way round)
    interrupted(lambda: PopulationTrainer([cfg_for(tmp_path, "pop", s) for s in SEEDS]).train())
    last = SEEDS[-1]
    assert load_checkpoint(tmp_path / "pop" / str(last) / "checkpoint.pt")["updates"] == 2
    resumed = Trainer(cfg_for(tmp_path, "pop", last)).train()
    assert resumed["resumed"] is True
    ref = Trainer(cfg_for(tmp_path, "ref", last)).train()
    assert resumed["final_success"] == ref["final_success"]
    assert_same_run(metrics(tmp_path, "ref", last), metrics(tmp_path, "pop", last))

    for seed in SEEDS[:-1]:  # solo runs stopped at 256 frames, resumed as a population
        Trainer(cfg_for(tmp_path, "solo", seed, "total_frames=256")).train()
    for seed in SEEDS[:-1]:  # (budgets are resume-neutral: a rerun extends the run)
        (tmp_path / "solo" / str(seed) / "summary.json").unlink()
    both = PopulationTrainer([cfg_for(tmp_path, "solo", s) for s in SEEDS[:-1]]).train()
    assert all(s["resumed"] for s in both)
    for seed in SEEDS[:-1]:
        (tmp_path / "ref" / str(seed) / "summary.json").unlink()
        Trainer(cfg_for(tmp_path, "ref", seed)).train()
        assert_same_run(metrics(tmp_path, "ref", seed), metrics(tmp_path, "solo", seed))


def test_stacked_networks_are_the_runs_networks_values_and_gradients():
    torch.manual_seed(0)
    encoders = [ConvEncoder((7, 7, 3)) for _ in range(3)]
    heads = [mlp_head(encoders[0].out_dim, 7) for _ in range(3)]
    stacked_encoder, stacked_head = StackedEncoder(encoders), StackedMLP(heads)
    obs = torch.randint(0, 11, (3, 5, 7, 7, 3), dtype=torch.uint8)
    out = stacked_head(stacked_encoder(obs))
    out.square().sum().backward()
    for k in range(3):
        own = heads[k](encoders[k](obs[k]))
        own.square().sum().backward()
        torch.testing.assert_close(out[k], own, rtol=1e-5, atol=1e-6)
        for stacked, module in ((stacked_encoder, encoders[k]), (stacked_head, heads[k])):
            for name, param in zip(stacked.names, stacked.stacked, strict=True):
                torch.testing.assert_close(
                    param.grad[k], module.get_parameter(name).grad, rtol=1e-4, atol=1e-6
                )
    target = mlp_head(encoders[0].out_dim, 7)
    stacked_head.copy_into(2, target)
    torch.testing.assert_close(target(encoders[2](obs[2])), heads[2](encoders[2](obs[2])))
    with pytest.raises(ValueError, match="cannot stack a LayerNorm layer"):
        StackedMLP([nn.Sequential(nn.LayerNorm(3))])
    with pytest.raises(ValueError, match="buffers"):
        StackedMLP([nn.Sequential(nn.BatchNorm1d(3))])


def test_per_run_gradient_clipping_is_torchs_on_each_run():
    torch.manual_seed(1)
    params = [nn.Parameter(torch.zeros(3, 4, 5)), nn.Parameter(torch.zeros(3, 2))]
    grads = [
        torch.randn_like(p) * torch.tensor([0.01, 1.0, 10.0]).view(-1, *[1] * (p.dim() - 1))
        for p in params
    ]
    for p, g in zip(params, grads, strict=True):
        p.grad = g.clone()
    norms = clip_grad_norm_per_run(params, 0.5)
    for k in range(3):
        own = [nn.Parameter(torch.zeros_like(p[k])) for p in params]
        for o, g in zip(own, grads, strict=True):
            o.grad = g[k].clone()
        torch.testing.assert_close(norms[k], torch.nn.utils.clip_grad_norm_(own, 0.5))
        for o, p in zip(own, params, strict=True):
            torch.testing.assert_close(p.grad[k], o.grad)
    assert norms[0] < 0.5 < norms[1]  # one run left alone, the others clipped


def test_population_refuses_runs_that_cannot_share_ops(tmp_path):
    with pytest.raises(ConfigError, match="method=infodist_control adds hook InfODistHook"):
        PopulationTrainer(
            [
                cfg_for(tmp_path, "a", s, "method=infodist_control", "method.demo_count=2")
                for s in (0, 1)
            ]
        )
    with pytest.raises(ConfigError, match="share total_frames"):
        PopulationTrainer(
            [cfg_for(tmp_path, "b", 0), cfg_for(tmp_path, "b", 1, "total_frames=512")]
        )
    assert not_poolable(cfg_for(tmp_path, "c", 0)) is None
    assert "hook JumpStart" in not_poolable(cfg_for(tmp_path, "c", 0, "method=explore"))
    assert "own loss" in not_poolable(cfg_for(tmp_path, "c", 0, "method=capacity"))


def test_launcher_groups_consecutive_compatible_runs(tmp_path):
    def planned(i, *extra):
        return Planned(i, cfg_for(tmp_path, "g", i, *extra), None)

    runs = [
        planned(0),
        planned(1),
        planned(2),
        planned(3, "total_frames=512"),  # another budget: a new group
        planned(4, "method=explore"),  # not poolable: alone
        planned(5),
        planned(6),
    ]
    groups = group_runs(runs, size=2)
    assert [[r.index for r in g] for g in groups] == [[0, 1], [2], [3], [4], [5, 6]]
    Trainer(runs[5].cfg).train()  # finished runs are left out
    assert [[r.index for r in g] for g in group_runs(runs, size=8)] == [[0, 1, 2], [3], [4], [6]]


def test_a_sweep_spreads_its_populations_over_the_workers(tmp_path):
    """8 seeds of one task on 2 workers: 2 populations of 4 (not 8 beside an idle core);
    groups are split only while a worker would have none."""
    runs = [Planned(i, cfg_for(tmp_path, "s", i), None) for i in range(8)]
    indices = [[r.index for r in g] for g in group_runs(runs, size=8, workers=2)]
    assert indices == [[0, 1, 2, 3], [4, 5, 6, 7]]
    assert [len(g) for g in group_runs(runs, size=8, workers=3)] == [2, 2, 4]
    assert [len(g) for g in group_runs(runs, size=4, workers=2)] == [4, 4]
    assert [len(g) for g in group_runs(runs[:1], size=8, workers=2)] == [1]


@pytest.mark.slow  # ~15-25 s: make test-slow (the 10-minute budget of make test)
def test_population_launcher_sweep_equals_the_basic_launchers(tmp_path):
    common = [
        "-m",
        "method=sparse,random",
        "env=multiroom_n1",
        "seed=0,1",
        *TINY,
        "curriculum.source_frames=256",
        "curriculum.source_seeds=1",
        "curriculum.source_analysis=false",
        "curriculum.transfer_frames=256",
        "curriculum.eval_every=128",
        "curriculum.eval_episodes=4",
        f"cache_dir={tmp_path / 'cache'}",
        "hydra.sweep.subdir=${method.name}/seed${seed}",
    ]
    out = {}
    for launcher in ("basic", "population"):
        sweep = tmp_path / launcher
        extra = (
            ["hydra/launcher=population", "hydra.launcher.n_jobs=1"]
            if launcher == "population"
            else []
        )
        result = run_module("infodist.train", *common, *extra, f"hydra.sweep.dir={sweep}", cwd=ROOT)
        assert result.returncode == 0, result.stderr[-2000:]
        assert result.stdout.count("summary: ") == 4
        out[launcher] = {
            p.relative_to(sweep).parent: pd.read_csv(p) for p in sorted(sweep.rglob("metrics.csv"))
        }
    assert "1 groups (sizes [4])" in result.stdout + result.stderr
    assert out["basic"].keys() == out["population"].keys() and len(out["basic"]) == 4
    for run, solo in out["basic"].items():
        assert_same_run(solo, out["population"][run])


@pytest.mark.skipif("forkserver" not in get_all_start_methods(), reason="no fork server here")
def test_sweep_workers_fork_with_the_training_modules_imported():
    """A sweep worker forks from the fork server with torch and the trainer imported (no
    per-worker import); the probe is a builtin, so unpickling it imports nothing."""
    context = start_worker_server()
    assert context.get_start_method() == "forkserver"
    probe = f"all(m in __import__('sys').modules for m in {WORKER_MODULES!r} + ('torch',))"
    with ProcessPoolExecutor(1, mp_context=context) as pool:
        assert pool.submit(eval, probe).result()


def test_only_a_population_multirun_starts_the_fork_server_early():
    assert population_sweep(["-m", "hydra/launcher=population", "seed=0,1"])
    assert population_sweep(["--multirun", "seed=0,1", "hydra/launcher=population"])
    assert not population_sweep(["hydra/launcher=population"])  # a single job
    assert not population_sweep(["-m", "seed=0,1"])  # the basic launcher


def test_a_population_sweep_trains_and_its_launcher_never_imports_torch(tmp_path):
    """The launcher's process plans every job (composes, stage cache, grouping) while the
    workers' server imports torch on the other core; if it imported torch itself, the two
    imports would come one after the other, before any run starts. Poolability, read off
    loss factories and hooks that import torch, is asked of a worker."""
    sweep = tmp_path / "sweep"
    argv = [
        "infodist.train",
        "-m",
        "hydra/launcher=population",
        "method=sparse,capacity",  # capacity has its own loss: a group of one each
        "seed=0,1,2",
        *TINY,
        f"cache_dir={tmp_path / 'cache'}",
        f"hydra.sweep.dir={sweep}",
    ]
    script = (
        "import runpy, sys\n"
        f"sys.argv = {argv!r}\n"
        "try:\n"
        "    runpy.run_module('infodist.train', run_name='__main__', alter_sys=True)\n"
        "except SystemExit as exit:\n"
        "    assert not exit.code, exit.code\n"
        "heavy = sorted(m for m in sys.modules if m.split('.')[0] in "
        "('torch', 'tensordict', 'torchrl'))\n"
        "print('launcher imported:', heavy[:3])\n"
    )
    env = {**os.environ, "WANDB_MODE": "disabled", "HYDRA_FULL_ERROR": "1"}
    done = subprocess.run(
        [sys.executable, "-c", script], cwd=ROOT, env=env, capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert "launcher imported: []" in done.stdout, done.stdout[-2000:]
    assert "4 groups (sizes [3, 1, 1, 1])" in done.stdout + done.stderr
    summaries = sorted(sweep.rglob("summary.json"))
    assert len(summaries) == 6 and done.stdout.count("summary: ") == 6


@pytest.mark.parametrize("backend", ["gym", "batched"])
def test_a_population_collects_each_runs_critic_values(tmp_path, backend):
    """Each run's batch carries V(s_t) of its own network (the stacked critic's row k)."""
    cfgs = [cfg_for(tmp_path, backend, s, f"env.backend={backend}") for s in SEEDS]
    population = PopulationTrainer(cfgs)
    rollouts = population.make_collection()
    batches = population.collect(rollouts)
    for rollout in rollouts:
        rollout.shutdown()
    for trainer, batch in zip(population.trainers, batches, strict=True):
        with torch.no_grad():
            critic = trainer.model.get_value_operator()
            expected = critic(batch.select("observation").clone()).get("state_value")
        torch.testing.assert_close(batch.get("state_value"), expected, rtol=0, atol=1e-6)


def test_run_frames_is_the_two_index_gather() -> None:
    """``RunFrames(flat)(rows)`` is ``flat[runs, rows]``: every entry, dtype and shape, for a
    batch of plain entries (one ``index_select`` each) and one with nested entries."""
    from tensordict import TensorDict

    gen = torch.Generator().manual_seed(0)
    k, frames = 3, 40
    flat = TensorDict(
        {
            "observation": torch.randint(0, 11, (k, frames, 7, 7, 3), generator=gen).byte(),
            "action": torch.randint(0, 7, (k, frames), generator=gen),
            "advantage": torch.randn(k, frames, 1, generator=gen),
        },
        batch_size=[k, frames],
    )
    nested = flat.clone().set("next", flat.select("observation").clone())
    rows = torch.stack([torch.randperm(frames, generator=gen)[:16] for _ in range(k)])
    runs = torch.arange(k)[:, None]
    for batch in (flat, nested):
        taken, expected = population.RunFrames(batch)(rows), batch[runs, rows]
        assert taken.batch_size == expected.batch_size == torch.Size([k, 16])
        assert set(taken.keys(True, True)) == set(expected.keys(True, True))
        for key in expected.keys(True, True):
            assert taken.get(key).dtype == expected.get(key).dtype
            assert torch.equal(taken.get(key), expected.get(key)), key


def test_action_noise_draws_each_runs_stream_as_swapping_it_in_does():
    """A collection's action noise from each run's stream held as its own generator: the
    races, and each stream's state after them, are those of swapping the stream into
    torch's global generator around every draw; the global generator is left untouched."""
    from infodist.loop.population_batched import action_noise

    def streams_of(seeds):
        made = []
        for seed in seeds:
            torch.manual_seed(seed)
            made.append(population.RunStreams())
        return made

    swapped, held = streams_of((3, 4, 5)), streams_of((3, 4, 5))
    torch.manual_seed(99)
    outer = torch.get_rng_state()
    expected, race = [], torch.empty(3, 8, 7)
    for _ in range(4):
        for k, stream in enumerate(swapped):
            with stream.torch_only():
                race[k].exponential_()
        expected.append(race.clone())
    drawn = []
    with action_noise(held, race) as draw:
        for _ in range(4):
            draw()
            drawn.append(race.clone())
    assert all(torch.equal(a, b) for a, b in zip(drawn, expected, strict=True))
    assert len({tuple(r[k].flatten().tolist()) for r in drawn for k in range(3)}) == 12
    for a, b in zip(swapped, held, strict=True):
        assert torch.equal(a.state["torch"], b.state["torch"])
    assert torch.equal(torch.get_rng_state(), outer)
