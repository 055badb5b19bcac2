"""study2's driver: refuses an unfrozen plan, another code version or other packages; runs the
plan's steps replicate-major, skipping finished ones, and stops between steps before its
sitting's limit (scripts/study2.py, scripts/study2_design.py)."""

from __future__ import annotations

import importlib.metadata
import json
import shutil
import subprocess
from pathlib import Path

import pytest
import yaml
from hydra.core.override_parser.overrides_parser import OverridesParser
from omegaconf import OmegaConf

from infodist.config import CONF_DIR, compose
from infodist.stages.curriculum import source_config
from scripts import study2
from scripts.study2_cost import BATCHED_SOLO, step_cost
from scripts.study2_design import (
    EASY_TARGETS,
    HARD_SEEDS,
    HARD_TARGETS,
    METHODS,
    REPLICATES,
    SEED_BLOCK,
    SOURCE_ONLY,
    Run,
    Step,
    source_budget,
    source_seeds,
    source_step,
    steps,
    transfer_seeds,
)

FROZEN = "STUDY2_REV={rev}\nBACKEND={backend}\n"


def test_the_driver_refuses_to_start_while_the_plan_is_not_frozen(tmp_path):
    plan = tmp_path / "PLAN.md"
    plan.write_text("# plan\n" + FROZEN.format(rev="TBD", backend="TBD"))
    with pytest.raises(study2.Refused, match="STUDY2_REV, BACKEND still TBD"):
        study2.frozen_values(plan)
    plan.write_text(FROZEN.format(rev="abc123", backend="cuda"))
    with pytest.raises(study2.Refused, match="BACKEND=cuda"):
        study2.frozen_values(plan)
    plan.write_text(FROZEN.format(rev="abc123", backend="batched"))
    assert study2.frozen_values(plan) == {"STUDY2_REV": "abc123", "BACKEND": "batched"}


def test_the_committed_plan_names_its_revision_and_backend_once():
    text = study2.PLAN.read_text()
    if "STUDY2_REV=TBD" in text or "BACKEND=TBD" in text:
        with pytest.raises(study2.Refused, match="TBD"):
            study2.frozen_values()
    else:
        assert study2.frozen_values()["BACKEND"] in study2.BACKENDS


def git(repo: Path, *args: str) -> str:
    done = subprocess.run(["git", *args], cwd=repo, capture_output=True, text=True, check=True)
    return done.stdout.strip()


@pytest.fixture
def repo(tmp_path):
    """A repository with two commits (their hashes as ``repo.first`` / ``repo.second``)."""
    path = tmp_path / "repo"
    path.mkdir()
    git(path, "init", "-q")
    git(path, "config", "user.email", "t@t")
    git(path, "config", "user.name", "t")
    commits = []
    for text in ("one", "two"):
        (path / "file.txt").write_text(text)
        git(path, "add", "file.txt")
        git(path, "commit", "-qm", text)
        commits.append(git(path, "rev-parse", "HEAD"))
    return path, commits


def test_the_training_runs_from_a_worktree_of_the_pinned_revision_only(repo, tmp_path):
    path, (first, second) = repo
    worktree = tmp_path / "wt" / "code"
    assert study2.ensure_worktree(first, worktree, path) == first  # created
    assert (worktree / "file.txt").read_text() == "one"
    assert study2.ensure_worktree(first, worktree, path) == first  # found, same commit
    with pytest.raises(study2.Refused, match="not the plan's STUDY2_REV"):
        study2.ensure_worktree(second, worktree, path)
    (worktree / "file.txt").write_text("edited")
    with pytest.raises(study2.Refused, match="local changes"):
        study2.ensure_worktree(first, worktree, path)


def test_other_package_versions_are_refused_with_the_fix(tmp_path):
    pinned = tmp_path / "constraints.txt"
    pytest_version = importlib.metadata.version("pytest")
    pinned.write_text(f"# python 3.11.7\npytest=={pytest_version}\n")
    study2.check_packages(pinned)
    pinned.write_text("pytest==0.0.1\nno-such-package==1.0\n")
    with pytest.raises(study2.Refused) as info:
        study2.check_packages(pinned)
    message = str(info.value)
    assert f"pytest {pytest_version} (pinned 0.0.1)" in message
    assert "no-such-package missing" in message and "pip install -c" in message


def test_the_pinned_lava_budgets_must_be_decided(tmp_path):
    conf = tmp_path / "conf" / "curriculum"
    conf.mkdir(parents=True)
    budgets = {"multiroom_key": 400000, "multiroom_lava": "TBD"}
    (conf / "study2.yaml").write_text(yaml.safe_dump({"transfer_budgets": budgets}))
    with pytest.raises(study2.Refused, match="multiroom_lava budgets still TBD"):
        study2.pinned_budgets(tmp_path)
    budgets["multiroom_lava"] = 800000
    (conf / "study2.yaml").write_text(yaml.safe_dump({"transfer_budgets": budgets}))
    assert study2.pinned_budgets(tmp_path)["multiroom_lava"] == 800000


def test_an_undecided_budget_stops_any_job_that_composes_it():
    budgets = yaml.safe_load((CONF_DIR / "curriculum" / "study2.yaml").read_text())
    budgets = budgets["transfer_budgets"]
    if "TBD" in budgets.values():
        with pytest.raises(Exception, match="curriculum.transfer_budgets.multiroom"):
            compose(["curriculum=study2", "run_dir=/tmp/unused"])
    else:
        cfg = compose(["curriculum=study2", "run_dir=/tmp/unused"])
        assert cfg.curriculum.source_backend is None
        assert all(cfg.curriculum.transfer_budgets[t] >= 400_000 for t in HARD_TARGETS)


def test_the_steps_are_replicate_major_and_hold_every_run_of_the_plan():
    plan = steps()
    block = [("sources", None)] + [("transfers", t) for t in (*HARD_TARGETS, *EASY_TARGETS)]
    block += [("robustness", "multiroom_lava")]  # while the replicate's sources are cached
    assert [(s.replicate, s.kind, s.target) for s in plan] == [
        (r, kind, target) for r in range(REPLICATES) for kind, target in block
    ]
    transfers = [r for s in plan if s.kind == "transfers" for r in s.runs]
    assert len(transfers) == len(set(transfers)) == REPLICATES * len(METHODS) * (4 * 3 + 2)
    seeds = {(r.replicate, r.seed) for r in transfers}
    assert len({seed for _, seed in seeds}) == len(seeds), "no seed in two replicates"
    sources = {r.method for s in plan if s.kind == "sources" for r in s.runs}
    assert sources == (set(METHODS) - {"random"}) | set(SOURCE_ONLY)


def test_each_step_is_one_multirun_of_the_pinned_code(tmp_path):
    by_kind = {}
    for step in steps()[:8] + steps()[-1:]:
        by_kind.setdefault((step.kind, step.replicate), step)
    parser = OverridesParser.create()
    for step in by_kind.values():
        cmd = study2.command(step, "batched", tmp_path)
        assert cmd[1:4] == ["-m", "infodist.train", "-m"]
        parser.parse_overrides(cmd[4:])  # every override parses as Hydra's
        assert f"curriculum.replicate={step.replicate}" in cmd and "env.backend=batched" in cmd
        assert "curriculum=study2" in cmd
    sources = study2.command(by_kind["sources", 0], "batched", tmp_path)
    assert "stage=source" in sources and "hydra/launcher=local" in sources
    transfers = study2.command(by_kind["transfers", 0], "gym", tmp_path)
    assert "stage=transfer" in transfers and "hydra/launcher=population" in transfers
    assert "seed=0,1,2" in transfers and "hydra.launcher.size=7" in transfers  # 27: 7, 7, 7, 6
    robust = study2.command(by_kind["robustness", REPLICATES - 1], "gym", tmp_path)
    assert "+curriculum.transfer_ppo.entropy_coef=0.001" in robust
    assert f"hydra.sweep.dir={tmp_path / 'robustness' / 'transfers'}" in robust


def tiny_plan() -> list[Step]:
    return [
        Step("transfers", r, "multiroom_key", (Run("sparse", "multiroom_key", r, r),))
        for r in range(3)
    ]


BUDGETS = {"multiroom_key": 400_000, "multiroom_box": 400_000}


def fake_export(src: Path, dest: Path) -> int:
    """infodist.runs.export's layout from a run tree: DEST/<method>/<target>/r<r>/seed<s> for
    transfers, DEST/<method>/source/seed<s> for each source seed of a source job."""
    for summary in (src / "transfers").glob("*/*/r*/seed*/summary.json"):
        out = dest / summary.parent.relative_to(src / "transfers")
        out.mkdir(parents=True)
        shutil.copy(summary, out / "summary.json")
    for sources in (src / "sources").glob("*/r*/sources.json"):
        method = sources.parent.parent.name
        for entry in json.loads(sources.read_text())["all"]:
            out = dest / method / "source" / f"seed{entry['seed']}"
            out.mkdir(parents=True)
            (out / "summary.json").write_text(json.dumps(entry))
    return 0


def make_sitting(
    tmp_path: Path,
    plan: list[Step],
    launch,
    hours: float,
    estimate: float = 3600.0,
    exporter=fake_export,
    clock=None,
) -> study2.Sitting:
    """A sitting on the fresh machine ``tmp_path / "runs"`` committing ``tmp_path / "results"``."""
    extra = {"clock": clock} if clock else {}
    return study2.Sitting(
        plan=plan,
        estimate=lambda s: estimate,
        launch=launch,
        hours=hours,
        budgets=BUDGETS,
        results=tmp_path / "results",
        exporter=exporter,
        runs=tmp_path / "runs",
        **extra,
    )


def finish(step: Step, runs: Path, final_success: float = 0.9) -> None:
    """What the step's multirun leaves: summaries with the budget's frames, sources.json."""
    for run, run_dir in zip(step.runs, study2.run_dirs(step, runs), strict=True):
        run_dir.mkdir(parents=True, exist_ok=True)
        if step.kind == "sources":
            seeds = [
                {
                    "seed": s,
                    "frames": source_budget(run.method) + 704,
                    "final_success": final_success,
                }
                for s in source_seeds(run.replicate)
            ]
            (run_dir / "sources.json").write_text(json.dumps({"best": seeds[0], "all": seeds}))
        else:
            summary = {"seed": run.seed, "frames": BUDGETS[run.target] + 1_024}
            (run_dir / "summary.json").write_text(json.dumps(summary))


class FakeClock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def test_a_sitting_stops_between_steps_before_its_limit_and_the_next_one_continues(tmp_path):
    clock, launched = FakeClock(), []

    def launch(step: Step, took: float = 3600.0) -> int:
        clock.now += took
        finish(step, tmp_path / "runs")
        launched.append(step.replicate)
        return 0

    def sitting(hours: float, run=launch) -> study2.Sitting:
        return make_sitting(tmp_path, tiny_plan(), run, hours, clock=clock)

    assert sitting(2.5).run() is False  # 2 steps of 1 h fit, the third would end at 3 h
    assert launched == [0, 1]
    assert sitting(2.5).run() is True  # finished steps skipped, the last one runs
    assert launched == [0, 1, 2]


@pytest.mark.parametrize(("hours", "expected"), [(1.5, []), (2.5, ["r0 sources", "r0 key"])])
def test_a_sitting_starts_source_stages_only_if_their_first_transfers_fit(
    tmp_path, hours, expected
):
    """Sources alone would be retrained by the next sitting on a fresh machine: with time for
    one 1-h step the sitting stops before the sources; with time for two it runs both."""
    clock, launched = FakeClock(), []

    def launch(step: Step) -> int:
        clock.now += 3600.0
        finish(step, tmp_path / "runs")
        launched.append(step.name.replace("transfers/multiroom_", ""))
        return 0

    plan = replicate_plan()
    assert make_sitting(tmp_path, plan, launch, hours, clock=clock).run() is False
    assert launched == expected


def test_a_sitting_scales_its_estimates_by_how_long_its_steps_took(tmp_path):
    clock, launched = FakeClock(), []

    def slow(step: Step) -> int:  # each step takes twice its estimate
        clock.now += 7200.0
        finish(step, tmp_path / "runs")
        launched.append(step.replicate)
        return 0

    sitting = make_sitting(tmp_path, tiny_plan(), slow, 3.5, clock=clock)
    assert sitting.run() is False and launched == [0]  # 2 h spent, the next one needs 2 h


def test_a_step_with_unfinished_runs_stops_the_sitting(tmp_path):
    sitting = make_sitting(tmp_path, tiny_plan(), lambda s: 1, 10.0, estimate=60.0)
    assert sitting.run() is False


def test_the_transfer_seeds_of_replicate_r_are_3r_to_3r_plus_2_and_no_other_replicates():
    assert HARD_SEEDS == 3 and SEED_BLOCK == 3
    for r in range(REPLICATES):
        for target in HARD_TARGETS:
            assert transfer_seeds(r, target) == [3 * r, 3 * r + 1, 3 * r + 2]
        for target in EASY_TARGETS:
            assert transfer_seeds(r, target) == [3 * r]
        assert source_seeds(r) == [3 * r, 3 * r + 1, 3 * r + 2]
    by_replicate = {}
    for step in steps():
        if step.kind == "transfers":
            by_replicate.setdefault(step.replicate, set()).update(r.seed for r in step.runs)
    assert by_replicate == {r: {3 * r, 3 * r + 1, 3 * r + 2} for r in range(REPLICATES)}
    assert transfer_seeds(2, HARD_TARGETS[0], hard_seeds=2) == [6, 7]  # the fallback: a subset
    study = yaml.safe_load((CONF_DIR / "curriculum" / "study.yaml").read_text())
    assert study["source_seeds"] == SEED_BLOCK  # curriculum.replicate's seeds are these too


def test_study2_pins_no_source_backend_the_sources_follow_the_job():
    """One backend for the whole study: study2.yaml over study.yaml leaves
    curriculum.source_backend null, so a study2 job's source stages run on its env.backend.
    (study2.yaml itself cannot compose while its lava budgets are TBD.)"""
    curriculum = CONF_DIR / "curriculum"
    own = OmegaConf.load(curriculum / "study2.yaml")
    assert OmegaConf.to_container(own)["defaults"] == ["study", "_self_"]
    del own["defaults"]
    merged = OmegaConf.merge(OmegaConf.load(curriculum / "study.yaml"), own)
    chosen = merged.source_backend
    assert chosen is None
    for backend in ("gym", "batched"):
        cfg = compose(
            ["env=multiroom_key", f"env.backend={backend}", "run_dir=/tmp/unused"]
            + [f"curriculum.source_backend={'null' if chosen is None else chosen}"]
        )
        assert source_config(cfg, 0).env.backend == backend


def recording(runs: Path, launched: list[str]):
    """A launch that finishes a step's runs in ``runs`` and records the step's name."""

    def launch(step: Step) -> int:
        finish(step, runs)
        launched.append(step.name)
        return 0

    return launch


def two_steps() -> list[Step]:
    """Replicate 0's transfers on key (two runs), then replicate 1's."""
    return [
        Step(
            "transfers",
            r,
            "multiroom_key",
            tuple(Run(m, "multiroom_key", r, 3 * r) for m in ("random", "capacity")),
        )
        for r in range(2)
    ]


def commit_export(tmp_path: Path, plan: list[Step]) -> None:
    """An earlier session's committed export of ``plan``'s runs (its runs/ since lost)."""
    earlier = tmp_path / "earlier"
    for step in plan:
        finish(step, earlier)
        assert study2.export_step(step, fake_export, earlier, tmp_path / "results")
    shutil.rmtree(earlier)


def test_a_step_whose_runs_are_all_in_the_export_is_skipped_on_a_fresh_machine(tmp_path):
    plan, launched = two_steps(), []
    commit_export(tmp_path, plan[:1])
    assert not (tmp_path / "runs").exists()  # a fresh machine: nothing trained here

    launch = recording(tmp_path / "runs", launched)
    assert make_sitting(tmp_path, plan, launch, 10.0).run() is True
    assert launched == ["r1 transfers/multiroom_key"]


@pytest.mark.parametrize("short", ["missing", "frames below the budget"])
def test_a_step_with_one_run_missing_from_the_export_is_run_again(tmp_path, short):
    plan, launched = two_steps(), []
    commit_export(tmp_path, plan)
    run_dir = study2.exported_dirs(plan[0].runs[1], tmp_path / "results" / "runs")[0]
    if short == "missing":
        shutil.rmtree(run_dir)
    else:
        (run_dir / "summary.json").write_text(json.dumps({"frames": BUDGETS["multiroom_key"] - 1}))

    launch = recording(tmp_path / "runs", launched)
    assert make_sitting(tmp_path, plan, launch, 10.0).run() is True
    assert launched == ["r0 transfers/multiroom_key"]
    assert study2.exported_runs(plan[0], BUDGETS, tmp_path / "results") == 2  # exported again


def test_each_finished_step_is_exported_at_once_with_its_runs(tmp_path, capsys):
    plan, events = two_steps(), []
    results = tmp_path / "results" / "runs"
    committed = results / "sparse" / "multiroom_box" / "r5" / "seed15"  # another step's
    committed.mkdir(parents=True)
    (committed / "summary.json").write_text('{"frames": 1}')
    stray = Step("transfers", 7, "multiroom_key", (Run("sparse", "multiroom_key", 7, 21),))
    finish(stray, tmp_path / "runs")  # on this machine, in no step of this plan

    def launch(step: Step) -> int:
        finish(step, tmp_path / "runs")
        events.append(("launch", step.name))
        return 0

    def exporter(src: Path, dest: Path) -> int:
        events.append(("export", src))
        return fake_export(src, dest)

    assert make_sitting(tmp_path, plan, launch, 10.0, exporter=exporter).run() is True
    main = tmp_path / "runs" / "main"
    assert events == [
        ("launch", plan[0].name),
        ("export", main),
        ("launch", plan[1].name),
        ("export", main),
    ]
    for step in plan:
        for run in step.runs:
            assert study2.exported_dirs(run, results)[0].is_dir()
    assert committed.is_dir() and (committed / "summary.json").read_text() == '{"frames": 1}'
    assert not study2.exported_dirs(stray.runs[0], results)[0].exists()  # only steps' runs
    assert capsys.readouterr().out.count(f"commit it now (git add {results}") == 2


def test_a_failed_or_incomplete_export_stops_the_sitting(tmp_path):
    plan = two_steps()

    def launch(step: Step) -> int:
        finish(step, tmp_path / "runs")
        return 0

    assert make_sitting(tmp_path, plan, launch, 10.0, exporter=lambda s, d: 1).run() is False
    assert make_sitting(tmp_path, plan, launch, 10.0, exporter=lambda s, d: 0).run() is False
    # r0's runs are finished here: the next sitting exports them without training them again.
    launched = []

    def again(step: Step) -> int:
        launched.append(step.name)
        return launch(step)

    assert make_sitting(tmp_path, plan, again, 10.0).run() is True
    assert launched == [plan[1].name]
    assert study2.exported_runs(plan[0], BUDGETS, tmp_path / "results") == 2


def replicate_plan() -> list[Step]:
    """Replicate 0: its source step (sparse), its transfers on key and on box."""
    transfers = [
        Step("transfers", 0, t, tuple(Run(m, t, 0, 0) for m in ("sparse", "random")))
        for t in ("multiroom_key", "multiroom_box")
    ]
    return [Step("sources", 0, None, (Run("sparse", None, 0, 0),)), *transfers]


@pytest.mark.parametrize("same", [True, False])
def test_a_fresh_machine_retrains_the_exported_sources_a_pending_step_needs(tmp_path, same):
    """Sources and key are exported, box is pending: the fresh machine trains the sparse
    source again (once), checks it against the export, then box; a retrained source that
    differs from the exported one stops the sitting before any transfer starts from it."""
    plan, launched = replicate_plan(), []
    commit_export(tmp_path, plan[:2])

    def launch(step: Step) -> int:
        finish(step, tmp_path / "runs", final_success=0.9 if same else 0.8)
        launched.append((step.name, [r.method for r in step.runs]))
        return 0

    assert make_sitting(tmp_path, plan, launch, 10.0).run() is same
    expected = [("r0 sources", ["sparse"]), ("r0 transfers/multiroom_box", ["sparse", "random"])]
    assert launched == (expected if same else expected[:1])


def test_source_stages_are_priced_on_the_studys_backend():
    """One backend for the whole study: a batched study's source stages at the batched solo
    rate (1.15x gym, plus the batched engine's cheaper evaluations), not at gym's."""
    sources = steps()[0]
    gym = step_cost(sources, {}, "gym")
    batched = step_cost(sources, {}, "batched")
    assert gym[2] == batched[2]  # the same frames
    assert batched[1] < gym[1] / BATCHED_SOLO
    subset = source_step(0, ["sparse"])
    assert step_cost(subset, {}, "batched")[1] < batched[1] / 5  # only the jobs it holds
