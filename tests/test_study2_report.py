"""The compact per-run export and the report on it: the committed fixture reproduces the
committed outputs byte for byte, the export reports as the runs it came from, and every run
the report must not score is refused by name."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pandas as pd
import pytest

from infodist import report
from infodist.runs import export
from infodist.runs.checks import RunsRefused
from infodist.runs.export import ExportCollision
from infodist.runs.provenance import annotate
from infodist.runs.read import collect_runs, split_runs
from infodist.runs.tables import transfer_scores
from tests import study2_fixture as fixture

FIGURES = (
    "transfer.png",
    "transfer_ci.png",
    "improvement.png",
    "visitation.png",
    "feature_rank.png",
)


def files_under(root: Path) -> dict[str, bytes]:
    return {
        p.relative_to(root).as_posix(): p.read_bytes()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


def run_report(runs: Path, out: Path) -> int:
    return report.main([str(runs), "--out", str(out), "--resamples", str(fixture.RESAMPLES)])


@pytest.fixture
def raw(tmp_path) -> Path:
    return fixture.write_raw_study(tmp_path / "raw")


def test_the_committed_fixture_is_the_export_of_its_runs(raw, tmp_path):
    """Regenerate with ``python -m tests.study2_fixture`` when the export's format changes."""
    export.export(raw, tmp_path / "exported")
    assert files_under(tmp_path / "exported") == files_under(fixture.RUNS)
    sizes = sum(len(b) for b in files_under(fixture.RUNS).values())
    assert sizes < 60_000  # 24 transfers and 8 source stages: about 1.2 kB a run
    assert export.main(["--help"]) == 0


def test_the_report_reproduces_the_committed_outputs_byte_for_byte(tmp_path):
    first, second = tmp_path / "first", tmp_path / "second"
    assert run_report(fixture.RUNS, first) == 0
    for name in fixture.REPORT_FILES:
        assert (first / name).read_bytes() == (fixture.REPORT / name).read_bytes(), name
    assert run_report(fixture.RUNS, second) == 0
    assert files_under(first) == files_under(second)
    for name in FIGURES:
        assert (first / name).stat().st_size > 0, name


def test_the_export_reports_exactly_as_the_runs_it_came_from(raw, tmp_path):
    assert run_report(raw, tmp_path / "from_raw") == 0
    assert export.main([str(raw), str(tmp_path / "exported")]) == 0
    assert run_report(tmp_path / "exported", tmp_path / "from_export") == 0
    from_raw, from_export = (
        files_under(tmp_path / "from_raw"),
        files_under(tmp_path / "from_export"),
    )
    del from_raw["results.md"], from_export["results.md"]  # it names the dir it read
    assert from_raw == from_export


def test_what_the_fixture_shows(tmp_path):
    """The numbers the design puts in: replicates as the unit, the NaN run scored, the
    end-of-stage rank read from the record where there is one."""
    assert run_report(fixture.RUNS, tmp_path / "out") == 0
    results = pd.read_csv(tmp_path / "out" / "results.csv").set_index(["method", "target"])
    lava = results.loc[("random", "multiroom_lava")]
    assert (lava["n_replicates"], lava["n_seeds"]) == (2, 4)
    transfer, _ = split_runs(annotate(collect_runs(fixture.RUNS), fixture.RUNS))
    scores = transfer_scores(transfer).set_index(["method", "target", "replicate", "seed"])
    broken = scores.loc[fixture.NAN_RUN]  # its evaluations are NaN: a failure, scored
    assert (broken["auc"], broken["final_success"]) == (0.0, 0.0)
    # replicates that overlap give an interval, so the committed CSVs pin the bootstrap too
    improvement = pd.read_csv(tmp_path / "out" / "improvement.csv").set_index(
        ["method", "baseline", "metric", "target"]
    )
    key = improvement.loc[("infodist", "sparse", "auc", "multiroom_key")]
    assert key["ci_low"] < key["prob_improvement"] == 0.75 < key["ci_high"]
    verdicts = pd.read_csv(tmp_path / "out" / "verdicts.csv")
    rank = verdicts[verdicts["metric"] == "effective rank at the end of the stage"].iloc[0]
    assert (rank["n_replicates_better"], rank["n_replicates_worse"]) == (4, 4)  # source seeds
    assert rank["min_p"] == pytest.approx(1 / 70)
    summary = json.loads(
        (fixture.RUNS / "infodist" / "source" / "seed1" / "summary.json").read_text()
    )
    assert summary["feature_rank_end"]["measured"] == "end of stage (final checkpoint)"
    summary = json.loads(
        (fixture.RUNS / "sparse" / "source" / "seed1" / "summary.json").read_text()
    )
    assert summary["feature_rank_end"]["measured"] == "last logged, at 4096 of 4096 frames"


# -- refusals -------------------------------------------------------------------------------
def job(
    raw: Path,
    method: str = "sparse",
    target: str = "multiroom_lava",
    replicate: int = 0,
    seed: int = 0,
) -> Path:
    return raw / method / target / f"replicate={replicate}" / f"seed{seed}"


def refusal(raw: Path, tmp_path: Path, capsys) -> str:
    assert run_report(raw, tmp_path / "out") == 2
    assert not (tmp_path / "out").exists()  # nothing reported
    with pytest.raises(RunsRefused) as refused:
        report.make_report(raw, tmp_path / "again", n_resamples=10)
    assert str(refused.value).replace("\n", " ") in capsys.readouterr().err
    return str(refused.value)


def test_a_run_short_of_its_budget_is_refused(raw, tmp_path, capsys):
    summary_path = job(raw) / "summary.json"
    summary = json.loads(summary_path.read_text())
    summary_path.write_text(json.dumps({**summary, "frames": 6144}))
    message = refusal(raw, tmp_path, capsys)
    assert (
        "incomplete: sparse on multiroom_lava replicate 0 seed 0 trained 6144 of its 8192"
        in message
    )
    assert str(job(raw).resolve()) in message


def test_a_transfer_without_evaluations_is_refused(raw, tmp_path, capsys):
    metrics = pd.read_csv(job(raw, seed=1) / "metrics.csv")
    metrics.drop(columns=["eval/success", "eval/return", "eval/length"]).to_csv(
        job(raw, seed=1) / "metrics.csv", index=False
    )
    message = refusal(raw, tmp_path, capsys)
    assert "incomplete: sparse on multiroom_lava replicate 0 seed 1 logged no evaluation" in message


def test_a_duplicate_run_is_refused(raw, tmp_path, capsys):
    copy = raw / "rerun" / "sparse" / "multiroom_lava" / "seed0"
    shutil.copytree(job(raw), copy)
    message = refusal(raw, tmp_path, capsys)
    assert "duplicate: 2 runs of sparse on multiroom_lava replicate 0 seed 0" in message
    assert str(copy.resolve()) in message
    with pytest.raises(ExportCollision, match="sparse/multiroom_lava/r0/seed0"):
        export.export(raw, tmp_path / "exported")


def test_a_cell_mixing_configurations_is_refused(raw, tmp_path, capsys):
    """The issue's new user: a second lava transfer of the same method and seed with another
    advantage normalisation was reported as one cell of "2 seeds"."""
    other = raw / "tried" / "sparse" / "multiroom_lava" / "seed0"
    shutil.copytree(job(raw), other)
    config = other / ".hydra" / "config.yaml"
    config.write_text(
        config.read_text().replace("normalize_advantage: true", "normalize_advantage: false")
    )
    message = refusal(raw, tmp_path, capsys)
    assert "mixed configuration: sparse on multiroom_lava has 2 configurations" in message
    assert "differing in curriculum.transfer_ppo.normalize_advantage:" in message
    assert "duplicate" not in message
    with pytest.raises(ExportCollision):
        export.export(raw, tmp_path / "exported")


def test_a_run_without_a_recorded_config_cannot_join_a_configured_cell(raw, tmp_path, capsys):
    shutil.rmtree(job(raw, "infodist", "multiroom_key", 1, 1) / ".hydra")
    message = refusal(raw, tmp_path, capsys)
    assert "mixed configuration: infodist on multiroom_key" in message
    assert "no recorded config (1 runs:" in message


def test_source_stages_mixing_configurations_are_refused(raw, tmp_path, capsys):
    """A source seed listed by jobs of another source configuration (here: more frames) is
    a cell of its own configuration, not pooled with its replicate's other seeds."""
    for target in fixture.TARGETS:
        for seed in range(fixture.SEEDS):
            config = job(raw, "sparse", target, 1, seed) / ".hydra" / "config.yaml"
            config.write_text(
                config.read_text().replace("source_frames: 4096", "source_frames: 2048")
            )
    message = refusal(raw, tmp_path, capsys)
    assert "mixed configuration: sparse on source has 2 configurations" in message
    assert "curriculum.source_frames" in message


def test_entropy_decline_is_the_first_update_minus_the_mean_over_25k_to_50k():
    import pandas as pd

    from scripts.study2_entropy_decline import summarise

    rows = [
        ("infodist", 0.001, 7, 21, frames, entropy)
        for frames, entropy in ((2048, 1.5), (20480, 1.3), (30720, 1.1), (49152, 0.9))
    ] + [("sparse", 0.01, 7, 21, 2048, 1.0), ("sparse", 0.01, 7, 21, 40960, 1.0)]
    table = pd.DataFrame(
        rows, columns=["method", "entropy_coef", "replicate", "seed", "frames", "ppo/entropy"]
    )
    summary = summarise(table)
    assert summary.loc[("infodist", 0.001), "decline"] == 0.5  # 1.5 - mean(1.1, 0.9)
    assert summary.loc[("sparse", 0.01), "decline"] == 0.0
