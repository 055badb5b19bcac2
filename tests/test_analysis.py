"""Feature rank against hand-computed singular values; the off-path visit counter."""

from __future__ import annotations

import math

import numpy as np
import pytest

from infodist.analysis.feature_rank import effective_rank, singular_values, srank
from infodist.analysis.visitation import INFO_KEY, OffPathVisitCounter, off_path_cells
from infodist.envs import make_env
from infodist.envs.oracle import first_room_cells, shortest_path_cells


def diagonal(values, rows=10):
    """A rows x d matrix whose singular values are exactly ``values``."""
    matrix = np.zeros((rows, len(values)))
    matrix[np.arange(len(values)), np.arange(len(values))] = values
    return matrix


def test_singular_values_of_a_diagonal_matrix():
    np.testing.assert_allclose(singular_values(diagonal([3.0, 1.0, 2.0])), [3.0, 2.0, 1.0])


def test_effective_rank_hand_computed():
    # s = (3, 1): p = (0.75, 0.25); erank = exp(-(0.75 ln 0.75 + 0.25 ln 0.25)) = 1.7548...
    expected = math.exp(-(0.75 * math.log(0.75) + 0.25 * math.log(0.25)))
    assert effective_rank(diagonal([3.0, 1.0])) == pytest.approx(expected)
    assert expected == pytest.approx(1.7548, abs=1e-4)
    # Equal singular values use every direction; a rank-one matrix uses one.
    assert effective_rank(diagonal([2.0] * 8)) == pytest.approx(8.0)
    assert effective_rank(diagonal([5.0, 0.0, 0.0])) == pytest.approx(1.0)


def test_srank_hand_computed():
    # s = (90, 9, 1): cumulative shares 0.90, 0.99, 1.0 -> delta 0.01 needs 2, delta 0.1 needs 1.
    features = diagonal([90.0, 9.0, 1.0])
    assert srank(features, delta=0.01) == 2
    assert srank(features, delta=0.1) == 1
    assert srank(features, delta=0.0) == 3


def test_rank_of_random_features_is_bounded_by_dimension():
    features = np.random.default_rng(0).normal(size=(512, 64))
    assert 1.0 <= effective_rank(features) <= 64.0
    assert srank(features) <= 64


def test_off_path_cells_avoid_the_shortest_path():
    env = make_env("multiroom_n2")
    env.reset(seed=4)
    cells = off_path_cells(env)
    assert cells
    assert set(cells) <= set(first_room_cells(env))
    assert not set(cells) & set(shortest_path_cells(env))


def test_visit_counter_counts_steps_on_the_chosen_cell():
    """A scripted episode: stand on the chosen cell and turn there twice = 2 visits."""
    env = OffPathVisitCounter(make_env("multiroom_n2"))
    _, info = env.reset(seed=4)
    assert info[INFO_KEY] == 0
    base = env.unwrapped
    base.agent_pos = np.array(env.cell)  # teleport next to nothing: stand on the cell
    _, _, _, _, info = env.step(0)  # turn left: still on the cell
    assert info[INFO_KEY] == 1
    _, _, _, _, info = env.step(1)
    assert info[INFO_KEY] == 2
    _, info = env.reset(seed=5)
    assert info[INFO_KEY] == 0


def test_visit_counter_cell_is_seeded():
    a, b = (
        OffPathVisitCounter(make_env("multiroom_n2")),
        OffPathVisitCounter(make_env("multiroom_n2")),
    )
    a.reset(seed=11)
    b.reset(seed=11)
    assert a.cell == b.cell


def test_analysis_hooks_only_observe(make_cfg, tmp_path):
    """Feature rank (with its expert trained on first use) and visitation change no number
    of the training run itself."""
    import csv

    from infodist.loop.trainer import Trainer
    from infodist.stages.cache import prepare

    def metrics(run_dir, *overrides):
        Trainer(prepare(make_cfg("total_frames=512", *overrides, run_dir=run_dir))).train()
        with open(run_dir / "metrics.csv", newline="") as handle:
            return [
                {k: v for k, v in row.items() if not k.startswith(("time/", "analysis/"))}
                for row in csv.DictReader(handle)
            ]

    plain = metrics(tmp_path / "plain")
    observed = metrics(
        tmp_path / "observed",
        "analysis.visitation=true",
        "analysis.feature_rank_every=128",
        "analysis.expert_frames=256",
        "analysis.feature_rank_states=64",
        f"cache_dir={tmp_path / 'cache'}",
    )
    assert observed == plain


def test_the_end_of_stage_rank_is_recorded_with_the_final_checkpoint(make_cfg, tmp_path):
    """The periodic rank is measured before an update, so the last logged one precedes the
    stage's end; the final checkpoint's record is the rank of the model the stage ends with."""
    import json

    from infodist.loop.trainer import Trainer
    from infodist.runs.files import FEATURE_RANK_NAME, read_metrics_rows
    from infodist.stages.cache import prepare

    run_dir = tmp_path / "ranked"
    cfg = prepare(
        make_cfg(
            "total_frames=512",
            "analysis.feature_rank_every=256",
            "analysis.expert_frames=256",
            "analysis.feature_rank_states=64",
            f"cache_dir={tmp_path / 'cache'}",
            run_dir=run_dir,
        )
    )
    summary = Trainer(cfg).train()
    record = json.loads((run_dir / FEATURE_RANK_NAME).read_text())
    logged = [r for r in read_metrics_rows(run_dir) if r.get("analysis/erank")]
    assert int(logged[-1]["frames"]) < summary["frames"] == record["frames"] == 512
    # a trainer on the finished run dir restores the final model: the same rank, measured anew
    again = Trainer(cfg)
    hook = next(h for h in again.method.hooks if hasattr(h, "measure"))
    assert hook.measure(again.ctx) == {k: record[k] for k in ("analysis/erank", "analysis/srank")}
