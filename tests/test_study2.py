"""study2's driver: refuses an unfrozen plan, another code version or other packages; runs the
plan's steps replicate-major, skipping finished ones, and stops between steps before its
sitting's limit (scripts/study2.py, scripts/study2_design.py)."""

from __future__ import annotations

import importlib.metadata
import subprocess
from pathlib import Path

import pytest
import yaml
from hydra.core.override_parser.overrides_parser import OverridesParser

from infodist.config import CONF_DIR, compose
from scripts import study2
from scripts.study2_design import (
    EASY_TARGETS,
    HARD_TARGETS,
    METHODS,
    REPLICATES,
    SOURCE_ONLY,
    Run,
    Step,
    steps,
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
        assert cfg.curriculum.source_backend == "gym"
        assert all(cfg.curriculum.transfer_budgets[t] >= 400_000 for t in HARD_TARGETS)


def test_the_steps_are_replicate_major_and_hold_every_run_of_the_plan():
    plan = steps()
    first = [(s.kind, s.replicate, s.target) for s in plan[:7]]
    assert first == [("sources", 0, None)] + [
        ("transfers", 0, t) for t in (*HARD_TARGETS, *EASY_TARGETS)
    ]
    main = [s for s in plan if s.kind != "robustness"]
    assert [s.replicate for s in main] == sorted(s.replicate for s in main)
    assert all(s.kind == "robustness" for s in plan[len(main) :])
    transfers = [r for s in plan if s.kind == "transfers" for r in s.runs]
    assert len(transfers) == len(set(transfers)) == REPLICATES * len(METHODS) * (4 * 2 + 2)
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
    assert "seed=0,1" in transfers and "hydra.launcher.size=9" in transfers
    robust = study2.command(by_kind["robustness", REPLICATES - 1], "gym", tmp_path)
    assert "+curriculum.transfer_ppo.entropy_coef=0.001" in robust
    assert f"hydra.sweep.dir={tmp_path / 'robustness' / 'transfers'}" in robust


def tiny_plan() -> list[Step]:
    return [
        Step("transfers", r, "multiroom_key", (Run("sparse", "multiroom_key", r, r),))
        for r in range(3)
    ]


class FakeClock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def test_a_sitting_stops_between_steps_before_its_limit_and_the_next_one_continues(tmp_path):
    clock, launched = FakeClock(), []

    def launch(step: Step, took: float = 3600.0) -> int:
        clock.now += took
        for run_dir in study2.run_dirs(step, tmp_path):
            run_dir.mkdir(parents=True)
            (run_dir / "summary.json").write_text("{}")
        launched.append(step.replicate)
        return 0

    def sitting(hours: float, run=launch) -> study2.Sitting:
        return study2.Sitting(tiny_plan(), lambda s: 3600.0, run, hours, tmp_path, clock)

    assert sitting(2.5).run() is False  # 2 steps of 1 h fit, the third would end at 3 h
    assert launched == [0, 1]
    assert sitting(2.5).run() is True  # finished steps skipped, the last one runs
    assert launched == [0, 1, 2]


def test_a_sitting_scales_its_estimates_by_how_long_its_steps_took(tmp_path):
    clock, launched = FakeClock(), []

    def slow(step: Step) -> int:  # each step takes twice its estimate
        clock.now += 7200.0
        for run_dir in study2.run_dirs(step, tmp_path):
            run_dir.mkdir(parents=True)
            (run_dir / "summary.json").write_text("{}")
        launched.append(step.replicate)
        return 0

    sitting = study2.Sitting(tiny_plan(), lambda s: 3600.0, slow, 3.5, tmp_path, clock)
    assert sitting.run() is False and launched == [0]  # 2 h spent, the next one needs 2 h


def test_a_step_with_unfinished_runs_stops_the_sitting(tmp_path):
    sitting = study2.Sitting(tiny_plan(), lambda s: 60.0, lambda s: 1, 10.0, tmp_path)
    assert sitting.run() is False
