"""The fast collection loop gives exactly the Collector's batch for the same seed."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from infodist.loop.rollout import sample_categorical
from infodist.loop.trainer import Trainer


def collect(
    make_cfg, fast: bool, batches: int = 3, workers: int = 1, envs: int = 6, pipeline=False
):
    cfg = make_cfg(
        "env.backend=gym",  # the gym backend's collection paths
        f"fast_rollout={str(fast).lower()}",
        f"num_envs={envs}",
        "num_steps=40",
        f"total_frames={envs * 120}",
        f"num_workers={workers}",
        f"pipeline={str(pipeline).lower()}",
        "analysis.visitation=true",
    )
    trainer = Trainer(cfg)
    collector = trainer.make_collector()
    out = []
    for i, batch in enumerate(collector):
        out.append(batch)
        if i + 1 == batches:
            break
    collector.shutdown()
    return out, type(collector).__name__


@pytest.mark.parametrize("shape", [(16, 7), (3, 5, 7), (1, 2)])
def test_sample_categorical_draws_what_categorical_draws(shape):
    """Same RNG stream, same actions and log-probs as ``Categorical.sample``/``log_prob``."""
    logits = torch.randn(*shape) * 3
    for seed in range(20):
        torch.manual_seed(seed)
        dist = torch.distributions.Categorical(logits=logits)
        expected = dist.sample()
        expected_log_prob = dist.log_prob(expected)
        torch.manual_seed(seed)
        action, log_prob = sample_categorical(logits)
        assert torch.equal(action, expected)
        assert torch.equal(log_prob, expected_log_prob)


def assert_same_batches(fast, plain, atol: float = 0.0) -> None:
    dones = 0
    for a, b in zip(fast, plain, strict=True):
        keys = set(a.keys(include_nested=True, leaves_only=True))
        # the fast loops also carry the critic's V(s_t) from collection (Rollout's values),
        # which TorchRL's Collector (an actor-only policy) leaves to GAE
        keys -= {"state_value"} - set(b.keys())
        assert keys <= set(b.keys(include_nested=True, leaves_only=True))
        for key in keys:
            tol = atol if a.get(key).is_floating_point() else 0.0
            torch.testing.assert_close(a.get(key), b.get(key), rtol=0, atol=tol, msg=str(key))
        dones += int(a.get(("next", "done")).sum())
    assert dones > 0, "the batches must cover episode ends and resets"


@pytest.mark.parametrize("env", ["multiroom_n1", "multiroom_lava"])
def test_fast_and_plain_paths_give_the_same_batches(make_cfg, env):
    fast, fast_kind = collect(lambda *o: make_cfg(*o, f"env={env}"), True)
    plain, plain_kind = collect(lambda *o: make_cfg(*o, f"env={env}"), False)
    assert (fast_kind, plain_kind) == ("FastRollout", "Collector")
    assert_same_batches(fast, plain)


@pytest.mark.parametrize(
    ("envs", "workers", "pipeline", "atol", "kind"),
    [
        (16, 1, True, 0.0, "PipelinedRollout"),
        (12, 2, True, 1e-6, "PipelinedRollout"),
        (6, 2, False, 0.0, "FastRollout"),
    ],
)
def test_env_workers_give_the_same_batches(make_cfg, envs, workers, pipeline, atol, kind):
    """Env worker processes, pipelined or not, change nothing about the data.

    Pipelined, each shard's actions are computed on its rows alone: bit for bit the batched
    policy when shards have a multiple of 8 rows (the default 16 envs in 2 shards; MKL's GEMM
    then computes each row as in the full batch); with 3-row shards the log-probs may differ
    in the last bit. The actions are the same draws either way.
    """
    cfg = lambda *o: make_cfg(*o, "env=multiroom_n1")  # noqa: E731
    workers_run, workers_kind = collect(cfg, True, workers=workers, envs=envs, pipeline=pipeline)
    single, single_kind = collect(cfg, True, envs=envs)
    assert (workers_kind, single_kind) == (kind, "FastRollout")
    assert "offpath_visits" in workers_run[0].get("next").keys()  # noqa: SIM118
    assert_same_batches(workers_run, single, atol)
    plain, _ = collect(cfg, False, workers=workers, envs=envs, pipeline=pipeline)
    assert_same_batches(workers_run, plain, atol)


def test_pipelined_raw_rate_steps_every_shard():
    from infodist.envs.vector_env import make_gym_vector_env, random_action_rate

    vec = make_gym_vector_env("multiroom_n1", 4, 1, pipeline=True)
    assert vec.shards == [(0, 2), (2, 4)]
    waits = {0: [], 1: []}
    wait = vec.step_shard_wait

    def recording_wait(shard):
        out = wait(shard)
        waits[shard].append(np.array(out[0], copy=True))  # the shard's observations
        return out

    vec.step_shard_wait = recording_wait
    assert random_action_rate(vec, 400, pipelined=True) > 0
    assert vec.closed
    # 400 frames over 4 envs: 100 lockstep rounds, each shard stepped in every one (+1 drain)
    assert [len(waits[0]), len(waits[1])] == [101, 101]
    for shard, observations in waits.items():
        assert all(o.shape[0] == 2 for o in observations)
        changed = sum(
            not np.array_equal(a, b)
            for a, b in zip(observations[:-1], observations[1:], strict=True)
        )
        assert changed >= 50, f"shard {shard}'s envs did not move"


@pytest.mark.parametrize(
    "variant",
    [
        ("fast_rollout=false",),
        # 16 envs in two shards of 8: the pipelined policy is bit for bit the batched one.
        ("pipeline=true", "num_envs=16", "num_steps=16"),
    ],
)
def test_fast_path_keeps_the_learning_curve(make_cfg, tmp_path, variant):
    """Speed work must not change learning: identical metrics with either collection path."""
    rows = []
    shape = [o for o in variant if o.startswith(("num_envs", "num_steps"))]
    for name, overrides in (("default", shape), ("variant", list(variant))):
        run_dir = tmp_path / name
        cfg = make_cfg("env.backend=gym", *overrides, "total_frames=512", run_dir=run_dir)
        Trainer(cfg).train()
        text = (run_dir / "metrics.csv").read_text().splitlines()
        header = text[0].split(",")
        keep = [i for i, name in enumerate(header) if not name.startswith("time/")]
        rows.append([[line.split(",")[i] for i in keep] for line in text])
    assert len(rows[0]) >= 3  # header + at least two updates
    if "pipeline=true" not in variant:
        assert rows[0] == rows[1]  # the same batched computation: bit for bit on any CPU
        return
    # Shard-wise policy GEMMs equal the batched ones bit for bit with MKL on 8-row shards;
    # other BLAS libraries may round the last bit differently, so compare within rounding.
    assert rows[0][0] == rows[1][0]
    for a, b in zip(rows[0][1:], rows[1][1:], strict=True):
        np.testing.assert_allclose(
            [float(x) if x else np.nan for x in a],
            [float(x) if x else np.nan for x in b],
            rtol=1e-4,
            atol=1e-6,
        )


@pytest.mark.parametrize(
    ("workers", "pipeline"), [(1, False), (2, True)], ids=["FastRollout", "PipelinedRollout"]
)
def test_the_fast_loops_collect_the_critics_values_of_the_states(make_cfg, workers, pipeline):
    """V(s_t) written while collecting is the model's critic on the batch's states (to the
    rounding of another row count): what GAE reads instead of its own pass."""
    cfg = make_cfg(
        "env.backend=gym",
        "env=multiroom_n1",
        "num_envs=6",
        "num_steps=40",
        "total_frames=480",
        f"num_workers={workers}",
        f"pipeline={str(pipeline).lower()}",
    )
    trainer = Trainer(cfg)
    collector = trainer.make_collector()
    batch = next(iter(collector))
    collector.shutdown()
    with torch.no_grad():
        critic = trainer.model.get_value_operator()
        expected = critic(batch.select("observation").clone()).get("state_value")
    assert batch.get("state_value").shape == (6, 40, 1)
    torch.testing.assert_close(batch.get("state_value"), expected, rtol=0, atol=1e-6)
