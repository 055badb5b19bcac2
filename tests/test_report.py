"""The report tool on a tiny synthetic multirun dir: files, numbers, statistics, errors."""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from PIL import Image

from infodist import report
from infodist.runs import markdown, read, tables, verdicts
from tests.conftest import ROOT, run_module

METHODS = ("infodist", "sparse")
TARGETS = ("multiroom_n3", "multiroom_key")
#: Final success level ``a`` per (method, target, seed). Each transfer run evaluates at
#: frames 2000, 4000, 6000 with success a/3, 2a/3, a: final = a, AUC over its 6000 frames
#: 5a/9 (a/3 held over the first 2000 frames, before its first evaluation).
LEVEL = {
    ("infodist", "multiroom_n3"): (0.8, 0.9),
    ("infodist", "multiroom_key"): (0.6, 0.4),
    ("sparse", "multiroom_n3"): (0.5, 0.7),
    ("sparse", "multiroom_key"): (0.1, 0.3),
}
SOURCE_SUCCESS = (0.7, 0.95)  # source seeds 0 and 1: seed 1 is the one transferred


def write_run(run_dir: Path, summary: dict, rows: list[dict]) -> Path:
    run_dir.mkdir(parents=True)
    (run_dir / "summary.json").write_text(json.dumps(summary))
    columns = list(dict.fromkeys(key for row in rows for key in row))
    with open(run_dir / "metrics.csv", "w", newline="") as handle:
        writer = csv.DictWriter(handle, columns, restval="")
        writer.writeheader()
        writer.writerows(rows)
    return run_dir


def base_summary(method: str, env: str, seed: int, stage: str, success: float) -> dict:
    return {
        "method": method,
        "env": env,
        "seed": seed,
        "stage": stage,
        "frames": 6000,
        "final_success": success,
        "frames_to_threshold": None,
        "wall_time_s": 1.0,
        "fps": 6000.0,
    }


def source_rows(seed: int, analysis: bool = True) -> list[dict]:
    rows = []
    for update in range(1, 6):
        row = {"update": update, "frames": 1000 * update, "time/wall": 0.1 * update}
        if analysis:
            row["analysis/offpath_visits"] = 10 - update + seed
            row["analysis/offpath_visits_running"] = 5.0 + update + seed
            if update % 2:  # the rank is measured on some updates only
                row["analysis/erank"] = 20.0 + update + seed
                row["analysis/srank"] = 10.0 + update + seed
                row["analysis/reward_sign_agreement"] = 0.5 + 0.05 * update
                row["analysis/reward_spearman"] = 0.1 * update
                row["analysis/reward_argmax_optimal"] = 0.3 + 0.05 * update
                row["analysis/reward_visited_sign_agreement"] = 0.6 + 0.05 * update
            row["jsrl/guide_frac"] = 0.3 / update
            row["jsrl/guide_only_success_frac"] = 0.5 / update
            row["jsrl/horizon"] = 10.0 - update
        rows.append(row)
    return rows


def write_source(run_dir: Path, method: str, seed: int, analysis: bool = True) -> Path:
    summary = base_summary(method, "multiroom_n2", seed, "source", SOURCE_SUCCESS[seed])
    return write_run(run_dir, summary, source_rows(seed, analysis))


def transfer_rows(level: float) -> list[dict]:
    rows = []
    for update in range(1, 7):
        row = {"update": update, "frames": 1000 * update, "time/wall": 0.1 * update}
        row["eval/success"] = level * update / 6 if update % 2 == 0 else ""
        rows.append(row)
    return rows


def make_multirun(root: Path) -> Path:
    """DIR with 2 methods x 2 targets x 2 seeds of transfer runs; sources in DIR and a cache.

    infodist: source seed 1 in a cache outside DIR (found via ``source_run`` only), seed 0
    inside DIR. sparse: both inside DIR, seed 1 also referenced through an unnormalised path
    (found twice, must count once).
    """
    multirun, cache = root / "multirun" / "2024-01-01_00-00-00", root / "cache" / "sources"
    sources = {
        "infodist": write_source(cache / "infodist-multiroom_n2-seed1-abc", "infodist", 1),
        "sparse": write_source(multirun / "source" / "sparse" / "seed1", "sparse", 1),
    }
    write_source(multirun / "source" / "infodist" / "seed0", "infodist", 0)
    write_source(multirun / "source" / "sparse" / "seed0", "sparse", 0)
    linked = {
        "infodist": str(sources["infodist"]),
        "sparse": str(sources["sparse"].parent / ".." / "sparse" / "seed1"),
    }
    for (method, target), levels in LEVEL.items():
        for seed, level in enumerate(levels):
            summary = base_summary(method, target, seed, "transfer", level)
            summary.update(
                source_run=linked[method],
                source_seed=1,
                source_success=SOURCE_SUCCESS[1],
                source_env="multiroom_n2",
            )
            write_run(
                multirun / method / target / "default" / f"seed{seed}",
                summary,
                transfer_rows(level),
            )
    return multirun


@pytest.fixture
def multirun(tmp_path) -> Path:
    return make_multirun(tmp_path)


def assert_png(path: Path) -> None:
    assert path.stat().st_size > 0
    with Image.open(path) as image:
        image.verify()
        assert image.format == "PNG"
    with Image.open(path) as image:
        assert min(image.size) > 100


def test_final_success_falls_back_to_summary(tmp_path):
    rows = [{"update": 1, "frames": 1000, "time/wall": 0.1, "eval/success": ""}]
    run_dir = write_run(
        tmp_path / "run", base_summary("sparse", "multiroom_key", 0, "transfer", 0.42), rows
    )
    assert tables.final_success(read.load_run(run_dir)) == pytest.approx(0.42)


# -- the report end to end ----------------------------------------------------------------
def test_sources_found_both_ways_and_deduplicated(multirun):
    transfer, sources = report.split_runs(report.collect_runs(multirun))
    assert len(transfer) == 8
    found = sorted((r.method, r.seed) for r in sources)
    assert found == [("infodist", 0), ("infodist", 1), ("sparse", 0), ("sparse", 1)]


def test_sources_listed_in_sources_json(tmp_path):
    """A ``stage=source`` job leaves only ``sources.json``: its seeds are still found."""
    cache = tmp_path / "cache"
    seeds = [write_source(cache / f"explore-seed{s}", "explore", s) for s in (0, 1)]
    job = tmp_path / "multirun" / "explore" / "multiroom_lava" / "seed0"
    job.mkdir(parents=True)
    listed = [{"seed": i, "run_dir": str(d)} for i, d in enumerate(seeds)]
    (job / "sources.json").write_text(json.dumps({"best": listed[1], "all": listed}))
    _, sources = report.split_runs(report.collect_runs(tmp_path / "multirun"))
    assert sorted(r.seed for r in sources if r.method == "explore") == [0, 1]


def test_report_files_and_numbers(multirun, tmp_path):
    out = tmp_path / "out"
    assert report.main([str(multirun), "--out", str(out)]) == 0
    for name in report.OUTPUT_NAMES:
        assert (out / name).is_file(), name
    for name in ("transfer.png", "visitation.png", "feature_rank.png", "reward_quality.png"):
        assert_png(out / name)

    table = pd.read_csv(out / "results.csv")
    assert list(table.columns) == list(tables.CSV_COLUMNS)
    assert list(zip(table["method"], table["target"], strict=True)) == [
        ("infodist", "multiroom_n3"),
        ("infodist", "multiroom_key"),
        ("infodist", "all"),
        ("infodist", "hard"),  # multiroom_key alone: the hard-target aggregate
        ("sparse", "multiroom_n3"),
        ("sparse", "multiroom_key"),
        ("sparse", "all"),
        ("sparse", "hard"),
    ]
    row = table.set_index(["method", "target"])
    n3 = row.loc[("infodist", "multiroom_n3")]
    assert n3["n_seeds"] == 2
    assert (n3["final_success_mean"], n3["final_success_min"], n3["final_success_max"]) == (
        pytest.approx(0.85),
        pytest.approx(0.8),
        pytest.approx(0.9),
    )
    # seed 1 (a = 0.3): success 0.1 held to frame 2000, then 0.1, 0.2, 0.3 at 2000, 4000,
    # 6000 -> (0.1 * 2000 + (0.15 + 0.25) * 2000) / 6000 = 5 * 0.3 / 9 (AUC over the budget,
    # not over the 4000 evaluated frames); seed 0 (a = 0.1) gives 5 * 0.1 / 9
    assert row.loc[("sparse", "multiroom_key"), "auc_max"] == pytest.approx(5 * 0.3 / 9, abs=1e-6)
    assert row.loc[("sparse", "multiroom_key"), "auc_min"] == pytest.approx(5 * 0.1 / 9, abs=1e-6)
    assert n3["auc_mean"] == pytest.approx(5 / 9 * 0.85, abs=1e-6)

    agg = row.loc[("infodist", "all")]
    assert (agg["n_targets"], agg["n_replicates"], agg["n_seeds"]) == (2, 1, 4)
    # the mean of the per-target IQMs (n3 0.85, key 0.5): no target trimmed away, where the
    # IQM of the pooled 0.4, 0.6, 0.8, 0.9 would cut key's worst run and n3's best
    assert agg["final_success_iqm"] == pytest.approx((0.85 + 0.5) / 2)
    assert agg["auc_iqm"] == pytest.approx(5 / 9 * 0.675, abs=1e-6)
    for metric in ("final_success", "auc"):
        assert agg[f"{metric}_iqm_ci_low"] <= agg[f"{metric}_iqm"] <= agg[f"{metric}_iqm_ci_high"]
    assert n3["final_success_iqm"] == pytest.approx(0.85)  # one replicate: its seeds' mean

    improvement = pd.read_csv(out / "improvement.csv")
    assert list(improvement.columns) == list(tables.IMPROVEMENT_COLUMNS)
    ours = improvement[improvement["method"] == "infodist"].set_index(["metric", "target"])
    # infodist's one replicate beats sparse's on both targets, in every resample of seeds
    assert ours.loc[
        ("final_success", "all"), ["prob_improvement", "ci_low", "ci_high"]
    ].tolist() == [1, 1, 1]
    assert ours.loc[("auc", "all"), "n_targets"] == 2
    # nobody reached 0.9 anywhere: no target can tell the methods apart on frames, so none
    # enters (each would add a P of exactly 0.5 and dilute the mean)
    assert "frames_to_threshold" not in set(improvement["metric"])
    theirs = improvement[improvement["method"] == "sparse"].set_index(["metric", "target"])
    assert theirs.loc[("auc", "all"), "prob_improvement"] == 0

    claims = pd.read_csv(out / "verdicts.csv")
    assert list(claims.columns) == list(verdicts.VERDICT_COLUMNS)
    assert list(dict.fromkeys(claims["claim"])) == [c.text for c in verdicts.CLAIMS]
    # one replicate per method (no replicate field: all replicate 0): 1 v 1, p >= 1/2
    assert set(claims["verdict"]) == {verdicts.UNDECIDED}
    vs_sparse = claims[(claims["worse"] == "sparse") & (claims["metric"] == verdicts.AUC.label)]
    assert vs_sparse[["effect", "p_value", "p_value_reverse", "min_p"]].iloc[0].tolist() == [
        1,
        0.5,
        1,
        0.5,
    ]

    md = (out / "results.md").read_text()
    assert "## Verdicts, claim by claim" in md
    assert "| sparse | 1.00 [1.00, 1.00] | 1.00 [1.00, 1.00] |" in md
    assert "0.850 [0.80, 0.90] (2)" in md
    assert "| infodist | multiroom_n2 | 1 | 0.950 | 0: 0.700, 1: 0.950 |" in md

    again = tmp_path / "again"
    assert report.main([str(multirun), "--out", str(again)]) == 0
    assert (again / "results.csv").read_text() == (out / "results.csv").read_text()


def test_cli_writes_default_report_dir(multirun):
    proc = run_module("infodist.report", str(multirun), timeout=120)
    assert proc.returncode == 0, proc.stderr
    for name in report.OUTPUT_NAMES:
        assert (multirun / "report" / name).is_file(), name
    assert_png(multirun / "report" / "transfer.png")
    # a later report must not read an earlier one's dir as runs
    (multirun / "report" / "summary.json").write_text("{}")
    assert all("report" not in p.parts for p in read.find_summaries(multirun))


def test_only_source_runs(tmp_path, capsys):
    write_source(tmp_path / "runs" / "a", "infodist", 0)
    single = write_source(tmp_path / "runs" / "b", "sparse", 1)
    summary = json.loads((single / "summary.json").read_text())
    (single / "summary.json").write_text(json.dumps({**summary, "stage": "single"}))
    out = tmp_path / "out"
    assert report.main([str(tmp_path / "runs"), "--out", str(out)]) == 0
    assert_png(out / "visitation.png")
    assert_png(out / "feature_rank.png")
    assert not (out / "transfer.png").exists() and not (out / "results.csv").exists()
    md = (out / "results.md").read_text()
    assert "No transfer runs found" in md
    assert "| sparse | multiroom_n2 | 1 | 0.950 |" in md
    assert "no transfer runs" in capsys.readouterr().out


def test_no_source_metrics_skips_figures(tmp_path, capsys):
    runs = tmp_path / "runs"
    source = write_source(runs / "src", "sparse", 0, analysis=False)
    summary = base_summary("sparse", "multiroom_lava", 0, "transfer", 0.5)
    summary.update(
        source_run=str(source), source_seed=0, source_success=0.7, source_env="multiroom_n2"
    )
    write_run(runs / "t", summary, transfer_rows(0.5))
    random = base_summary("random", "multiroom_lava", 0, "transfer", float("nan"))
    random.update(source_run=None, source_seed=None, source_success=None, source_env=None)
    nan = {"update": 1, "frames": 1000, "time/wall": 0.1, "eval/success": "nan"}
    write_run(runs / "r", random, [nan])
    out = tmp_path / "out"
    assert report.main([str(runs), "--out", str(out)]) == 0
    assert_png(out / "transfer.png")
    assert not (out / "visitation.png").exists() and not (out / "feature_rank.png").exists()
    printed = capsys.readouterr().out
    assert "skipping visitation.png" in printed and "skipping feature_rank.png" in printed
    # a run whose evaluations are NaN is scored as a failure, not dropped
    table = pd.read_csv(out / "results.csv").set_index(["method", "target"])
    assert table.loc[("random", "multiroom_lava"), "final_success_mean"] == 0.0
    assert table.loc[("random", "multiroom_lava"), "auc_mean"] == 0.0
    assert table.loc[("random", "multiroom_lava"), "n_seeds"] == 1
    assert "not numbers: scored as success 0" in printed


def test_no_runs_is_a_clean_error(tmp_path, capsys):
    empty = tmp_path / "empty"
    empty.mkdir()
    assert report.main([str(empty)]) == 2
    err = capsys.readouterr().err
    assert str(empty) in err and err.count("\n") == 1
    assert not (empty / "report").exists()
    proc = run_module("infodist.report", str(tmp_path / "missing"), timeout=120)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert str(tmp_path / "missing") in proc.stderr


def test_report_outputs_name_no_absolute_run_paths(multirun, tmp_path, monkeypatch):
    """Reports are committed and read elsewhere: no file names the machine's paths."""
    out = tmp_path / "out"
    monkeypatch.chdir(tmp_path)
    assert report.main([str(multirun), "--out", str(out)]) == 0
    absolute = str(multirun.resolve())
    for path in out.iterdir():
        if path.suffix in (".md", ".csv"):
            text = path.read_text()
            assert absolute not in text and str(tmp_path.resolve()) not in text, path.name
    assert (
        f"Runs under `{multirun.relative_to(tmp_path).as_posix()}`"
        in (out / "results.md").read_text()
    )
    monkeypatch.chdir("/")  # the runs are outside the working directory: their last parts
    assert report.main([str(multirun), "--out", str(out)]) == 0
    text = (out / "results.md").read_text()
    assert absolute.lstrip("/") not in text and "Runs under `" in text


def test_best_transfer_runs_rank_final_success_then_frames_to_threshold(multirun, tmp_path):
    best = tables.best_transfer_runs(read.collect_runs(multirun))
    assert {key: run.seed for key, run in best.items()} == {
        ("infodist", "multiroom_key"): 0,  # 0.6 beats 0.4
        ("infodist", "multiroom_n3"): 1,  # 0.9 beats 0.8
        ("sparse", "multiroom_key"): 1,
        ("sparse", "multiroom_n3"): 1,
    }
    assert list(best) == sorted(best)  # (method, target) order, source runs left out
    # a tie on final success goes to the fewer frames to the threshold; never reached is last
    runs = tmp_path / "tie"
    for seed, frames in enumerate((None, 5000, 3000, 4000)):
        summary = base_summary("sparse", "multiroom_n3", seed, "transfer", 0.5)
        write_run(runs / f"seed{seed}", {**summary, "frames_to_threshold": frames}, [])
    (only,) = tables.best_transfer_runs(read.collect_runs(runs)).values()
    assert only.seed == 2


def test_report_links_the_gifs_it_finds_and_imports_no_training_code(multirun, tmp_path):
    """The report reads files only: the GIFs are written by ``infodist.visualize --best-of``
    and only linked; importing and running the report loads no loop, method or checkpoint."""
    out = tmp_path / "out"
    (out / read.GIF_DIRNAME).mkdir(parents=True)
    (out / read.GIF_DIRNAME / read.gif_name("sparse", "multiroom_key")).write_bytes(b"GIF89a")
    script = (
        "import sys\n"
        "from infodist import report\n"
        f"assert report.main([{str(multirun)!r}, '--out', {str(out)!r}]) == 0\n"
        "bad = sorted(m for m in sys.modules if m.startswith(('infodist.loop', "
        "'infodist.methods', 'infodist.visualize', 'infodist.stages', 'torch')))\n"
        "assert not bad, bad\n"
    )
    proc = subprocess.run([sys.executable, "-c", script], cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    md = (out / "results.md").read_text()
    assert "- [sparse-multiroom_key.gif](gifs/sparse-multiroom_key.gif)" in md
    assert "visualize --best-of" in md


def test_mean_ci_band_brackets_the_mean_within_the_seeds_range():
    from infodist.runs.figures import envelope, mean_ci

    x = np.array([0.0, 1.0, 2.0])
    curves = [(x, np.array([0.0, 0.2, 0.4])), (x, np.array([0.2, 0.6, 1.0])), (x[:2], np.ones(2))]
    grid, mean, low, high = mean_ci(curves, n_resamples=400, seed=0)
    _, env_mean, env_low, env_high = envelope(curves)
    np.testing.assert_allclose(mean, env_mean)
    assert np.all(env_low <= low) and np.all(low <= mean) and np.all(mean <= high)
    assert np.all(high <= env_high)
    assert high[1] - low[1] > 0.1  # three seeds that disagree: a wide band
    # at x = 2 only two curves remain: resampled means are 0.4, 0.7 or 1.0
    assert (mean[2], low[2], high[2]) == (pytest.approx(0.7), 0.4, 1.0)
    again = mean_ci(curves, n_resamples=400, seed=0)
    np.testing.assert_array_equal(again[2], low)
    # identical seeds: no spread, the band is the line
    same = mean_ci([(x, np.full(3, 0.5))] * 4, n_resamples=50)
    np.testing.assert_array_equal(same[2], same[3])


def test_start_entropy_is_the_first_updates_entropy_per_method_and_target():
    def run(method, env, seed, entropies):
        metrics = pd.DataFrame({"frames": [0.0, 2048.0, 4096.0], "ppo/entropy": entropies})
        summary = {"method": method, "env": env, "seed": seed, "stage": "transfer"}
        return read.Run(path=Path("."), summary=summary, metrics=metrics)

    table = tables.start_table(
        [
            run("sparse", "multiroom_key", 0, [np.nan, 1.0, 0.5]),  # eval-only row first
            run("sparse", "multiroom_key", 1, [np.nan, 1.4, 0.2]),
            run("infodist", "multiroom_key", 0, [np.nan, 1.8, 1.0]),
        ],
        tables.ENTROPY_KEY,
    )
    assert list(table["method"]) == ["infodist", "sparse"]  # the report's method order
    row = table.set_index("method").loc["sparse"]
    assert (row["mean"], row["min"], row["max"], row["count"]) == (pytest.approx(1.2), 1.0, 1.4, 2)


def test_early_training_success_averages_only_the_first_frames():
    metrics = pd.DataFrame(
        {"frames": [0.0, 20_000.0, 40_000.0, 60_000.0], "train/success": [np.nan, 0.1, 0.3, 0.9]}
    )
    run = read.Run(path=Path("."), summary={"method": "sparse", "env": "e"}, metrics=metrics)
    assert tables.start_value(run, "train/success", until_frames=50_000) == pytest.approx(0.2)
    assert tables.start_value(run, "train/success") == pytest.approx(0.1)
    assert math.isnan(tables.start_value(run, "train/success", until_frames=10_000))
    names = [name for name, _, _ in tables.START_METRICS]
    assert names == ["entropy", "zero_shot_success", "early_train_success", "early_train_length"]


def test_mixed_targets_get_a_hard_target_aggregate_too():
    rows = [
        {"method": m, "target": t, "seed": s, "final_success": v, "auc": v, "path": "."}
        for m, base in (("infodist", 0.6), ("sparse", 0.4))
        for t, easy in (("multiroom_n3", 0.3), ("multiroom_key", 0.0), ("multiroom_lava", 0.0))
        for s, v in ((0, base + easy), (1, base + easy + 0.05))
    ]
    scores = pd.DataFrame(rows).assign(frames_to_threshold=math.inf)
    table = tables.results_table(scores, n_resamples=50).set_index(["method", "target"])
    hard = table.loc[("sparse", tables.HARD_AGGREGATE)]
    assert (hard["n_targets"], hard["n_seeds"]) == (2, 4)
    assert hard["auc_mean"] == pytest.approx(0.425)  # n3's easy 0.7 / 0.75 left out
    assert table.loc[("sparse", tables.AGGREGATE_TARGET), "n_targets"] == 3
    # only hard targets: no second aggregate
    only_hard = tables.results_table(scores[scores["target"] != "multiroom_n3"], n_resamples=50)
    assert tables.HARD_AGGREGATE not in set(only_hard["target"])


def test_frames_to_threshold_per_target_is_a_median_with_the_seeds_that_reached_it():
    """The second primary metric: median over seeds, ``inf`` (never) once half never reach 0.9."""
    frames = {"infodist": [10_000.0, math.inf, 30_000.0], "sparse": [math.inf, math.inf, 5_000.0]}
    rows = [
        {"method": m, "target": "multiroom_key", "seed": s, "final_success": 0.5, "auc": 0.5}
        | {"frames_to_threshold": f, "path": "."}
        for m, values in frames.items()
        for s, f in enumerate(values)
    ]
    table = tables.results_table(pd.DataFrame(rows), n_resamples=20).set_index(["method", "target"])
    ours = table.loc[("infodist", "multiroom_key")]
    assert ours["frames_to_threshold_median"] == 30_000
    assert (ours["frames_to_threshold_min"], ours["frames_to_threshold_reached"]) == (10_000, 2)
    theirs = table.loc[("sparse", "multiroom_key")]
    assert math.isinf(theirs["frames_to_threshold_median"])
    assert theirs["frames_to_threshold_reached"] == 1
    lines = markdown.transfer_markdown(table.reset_index())
    assert "| infodist | 30k [10k, never] (2/3) |" in lines
    assert "| sparse | never [5k, never] (1/3) |" in lines


def test_missing_source_runs_are_one_note_counted_once_per_resolved_path(tmp_path, capsys):
    found = tmp_path / "source" / "seed0"
    found.mkdir(parents=True)
    (found / "summary.json").write_text(json.dumps({"method": "sparse", "stage": "source"}))
    (found / "metrics.csv").write_text("frames,eval/success\n0,0.5\n")
    gone = [tmp_path / "source" / f"seed{s}" for s in (1, 2, 3, 4)]
    # every transfer of one source names it by its own relative path: one missing run
    again = tmp_path / "multiroom_lava" / "r0" / "seed1" / ".." / ".." / ".." / "source" / "seed1"
    runs = read.load_runs([found, *gone, again])
    assert [r.path for r in runs] == [found.resolve()]
    notes = capsys.readouterr().out.strip().splitlines()
    assert len(notes) == 1
    assert notes[0].startswith("[report] 4 source runs not found")
    assert notes[0].endswith("and 1 more")
