"""``make study2``: every run of results/study2/PLAN.md, resumable, under one code version.

    python -m scripts.study2            (STUDY2_HOURS=2.5: this sitting's limit)

The study spans several sittings while main keeps changing, so the training never runs from
this checkout: the driver checks the packages against results/study2/constraints.txt, then
runs every ``python -m infodist.train`` multirun from a git worktree of the revision PLAN.md
pins (``STUDY2_REV=``; created at ``.study2/code`` if missing, refused if it is at another
commit or has local changes), on the backend PLAN.md names (``BACKEND=``). It refuses to start
while either is ``TBD``, or while the pinned revision's lava budgets are (the pilot decides
them). The export and the report come from this checkout (``infodist.runs.export``,
``infodist.report``), after the last run.

Steps (``scripts/study2_design.py``) run replicate-major; a finished step is skipped (and the
launchers skip finished runs and resume killed ones from their checkpoints, the stage cache
its stages), so rerunning continues. A sitting stops cleanly *between* steps: a step starts
only if its estimate (``scripts/study2_cost.py``, scaled by how this sitting's steps compared
with theirs) ends before ``STUDY2_HOURS``. Progress after every step: runs done / total and
the CPU-hours the runs so far took.
"""

from __future__ import annotations

import importlib.metadata
import os
import platform
import re
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import yaml
from filelock import FileLock, Timeout

from scripts.study2_cost import step_cost
from scripts.study2_design import (
    ROBUSTNESS_ENTROPY,
    SOURCE_ONLY,
    Step,
    population_size,
    steps,
)
from scripts.study_cpu_time import stage_seconds

ROOT = Path(__file__).resolve().parent.parent
PLAN = ROOT / "results" / "study2" / "PLAN.md"
CONSTRAINTS = ROOT / "results" / "study2" / "constraints.txt"
WORKTREE = ROOT / ".study2" / "code"
RUNS = Path(os.environ.get("STUDY2_RUNS", ROOT / "runs" / "study2"))
PLACEHOLDER = "TBD"
BACKENDS = ("gym", "batched")
#: The env every source job names (stage=source trains only the source env; any target does).
SOURCE_JOB_ENV = "multiroom_key"
SUBDIR_TRANSFER = "${method.name}/${env.name}/r${curriculum.replicate}/seed${seed}"
SUBDIR_SOURCE = "${method.name}/r${curriculum.replicate}"


class Refused(SystemExit):
    """The driver will not start: the message says what to fix."""

    def __init__(self, message: str) -> None:
        super().__init__(f"study2: {message}")


def frozen_values(plan: Path = PLAN) -> dict[str, str]:
    """``STUDY2_REV`` and ``BACKEND`` from PLAN.md's lines ``NAME=value`` (one place)."""
    text = plan.read_text()
    values = {}
    for name in ("STUDY2_REV", "BACKEND"):
        found = re.findall(rf"^{name}=(\S+)\s*$", text, flags=re.MULTILINE)
        if len(found) != 1:
            raise Refused(f"{plan} must hold exactly one line {name}=..., found {len(found)}")
        values[name] = found[0]
    unset = [name for name, value in values.items() if value == PLACEHOLDER]
    if unset:
        raise Refused(
            f"{', '.join(unset)} still {PLACEHOLDER} in {plan}: the plan is not frozen yet "
            "(the lead fills in the revision and the backend once the pilot and the lava A/B "
            "are in)"
        )
    if values["BACKEND"] not in BACKENDS:
        raise Refused(f"BACKEND={values['BACKEND']} in {plan}: must be one of {BACKENDS}")
    return values


def pinned_versions(path: Path = CONSTRAINTS) -> tuple[str | None, dict[str, str]]:
    """(python version of the ``# python X.Y.Z`` line, {package: version}) of ``path``."""
    python, pins = None, {}
    for line in path.read_text().splitlines():
        line = line.strip()
        if match := re.match(r"#\s*python\s+(\S+)", line):
            python = match.group(1)
        elif line and not line.startswith("#"):
            name, _, version = line.partition("==")
            pins[name.strip()] = version.strip()
    return python, pins


def check_packages(path: Path = CONSTRAINTS) -> None:
    """Every pinned package installed at its version, and the same Python minor version."""
    python, pins = pinned_versions(path)
    problems = []
    if python and python.split(".")[:2] != platform.python_version().split(".")[:2]:
        problems.append(f"python {platform.python_version()} (pinned {python})")
    for name, version in sorted(pins.items()):
        try:
            installed = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            problems.append(f"{name} missing (pinned {version})")
            continue
        if installed != version:
            problems.append(f"{name} {installed} (pinned {version})")
    if problems:
        raise Refused(
            f"the installed packages are not {path.name}'s: " + "; ".join(problems) + ". "
            f'Install them with: {sys.executable} -m pip install -c {path} -e ".[dev,sweep,'
            'tensorboard]" (torch from https://download.pytorch.org/whl/cpu)'
        )


def git(*args: str, cwd: Path = ROOT) -> str:
    done = subprocess.run(["git", *args], cwd=cwd, capture_output=True, text=True)
    if done.returncode != 0:
        raise Refused(f"git {' '.join(args)} failed: {done.stderr.strip()}")
    return done.stdout.strip()


def ensure_worktree(rev: str, worktree: Path = WORKTREE, repo: Path = ROOT) -> str:
    """The pinned revision's worktree (created if missing); its commit. Refused when it is at
    another commit or holds changes: every run of the study comes from one code version."""
    commit = git("rev-parse", "--verify", f"{rev}^{{commit}}", cwd=repo)
    if not worktree.exists():
        worktree.parent.mkdir(parents=True, exist_ok=True)
        git("worktree", "add", "--detach", str(worktree), commit, cwd=repo)
    head = git("rev-parse", "HEAD", cwd=worktree)
    if head != commit:
        raise Refused(
            f"{worktree} is at {head[:12]}, not the plan's STUDY2_REV {rev} ({commit[:12]}); "
            "the study runs under one code version: move the finished runs aside or fix "
            "STUDY2_REV, never mix"
        )
    changes = git("status", "--porcelain", cwd=worktree)
    if changes:
        raise Refused(
            f"{worktree} has local changes, the runs would not be {commit[:12]}'s:\n{changes}"
        )
    return commit


def pinned_budgets(worktree: Path = WORKTREE) -> dict[str, int]:
    """The transfer budgets of the pinned revision's conf/curriculum/study2.yaml."""
    path = worktree / "conf" / "curriculum" / "study2.yaml"
    if not path.exists():
        raise Refused(f"{path} is missing: STUDY2_REV predates the study2 curriculum")
    budgets = yaml.safe_load(path.read_text())["transfer_budgets"]
    unset = [t for t, b in budgets.items() if b == PLACEHOLDER]
    if unset:
        raise Refused(
            f"{', '.join(unset)} budgets still {PLACEHOLDER} in {path}: run the pilot "
            "(make study2-pilot) and commit its budgets before pinning the revision"
        )
    return {t: int(b) for t, b in budgets.items()}


def check_imports(worktree: Path = WORKTREE) -> None:
    """``python -m`` in the worktree imports the worktree's code, not an editable install's."""
    code = (
        "import infodist, hydra_plugins.infodist_population as p; "
        "print(infodist.__file__, p.__file__)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=worktree, capture_output=True, text=True, check=True
    ).stdout.split()
    outside = [path for path in out if not Path(path).resolve().is_relative_to(worktree.resolve())]
    if outside:
        raise Refused(f"from {worktree}, python imports {outside}: not the pinned code")


def command(step: Step, backend: str, runs: Path = RUNS) -> list[str]:
    """The step's ``python -m infodist.train`` multirun (run from the pinned worktree)."""
    common = [
        sys.executable,
        "-m",
        "infodist.train",
        "-m",
        "curriculum=study2",
        f"curriculum.replicate={step.replicate}",
        f"cache_dir={runs / 'cache'}",
        f"env.backend={backend}",
        "progress=false",
    ]
    methods = ",".join(dict.fromkeys(run.method for run in step.runs))
    seeds = ",".join(str(s) for s in dict.fromkeys(run.seed for run in step.runs))
    if step.kind == "sources":
        return [
            *common,
            "hydra/launcher=local",
            "hydra.launcher.n_jobs=2",
            "stage=source",
            f"env={SOURCE_JOB_ENV}",
            f"seed={step.runs[0].seed}",
            f"method={methods}",
            f"hydra.sweep.dir={runs / 'main' / 'sources'}",
            f"hydra.sweep.subdir={SUBDIR_SOURCE}",
        ]
    where = runs / ("robustness" if step.kind == "robustness" else "main") / "transfers"
    extra = [f"+curriculum.transfer_ppo.entropy_coef={ROBUSTNESS_ENTROPY}"]
    return [
        *common,
        "hydra/launcher=population",
        "hydra.launcher.n_jobs=2",
        f"hydra.launcher.size={population_size(len(step.runs))}",
        "stage=transfer",
        f"env={step.target}",
        f"method={methods}",
        f"seed={seeds}",
        *(extra if step.kind == "robustness" else []),
        f"hydra.sweep.dir={where}",
        f"hydra.sweep.subdir={SUBDIR_TRANSFER}",
    ]


def run_dirs(step: Step, runs: Path = RUNS) -> list[Path]:
    """Where the step's finished runs leave their marker (summary.json or sources.json)."""
    if step.kind == "sources":
        return [runs / "main" / "sources" / r.method / f"r{r.replicate}" for r in step.runs]
    where = runs / ("robustness" if step.kind == "robustness" else "main") / "transfers"
    return [where / r.method / r.target / f"r{r.replicate}" / f"seed{r.seed}" for r in step.runs]


def done_runs(step: Step, runs: Path = RUNS) -> int:
    marker = "sources.json" if step.kind == "sources" else "summary.json"
    return sum((d / marker).exists() for d in run_dirs(step, runs))


def cpu_hours(runs: Path = RUNS) -> float:
    """CPU-hours of every finished stage under ``runs`` (cache included), as
    scripts/study_cpu_time.py charges them (a population run: its wall time / K)."""
    return sum(stage_seconds(p.parent) for p in runs.glob("**/summary.json")) / 3600


@dataclass
class Sitting:
    """The time-limited loop over the steps; ``launch`` runs one step's command."""

    plan: Sequence[Step]
    estimate: Callable[[Step], float]
    launch: Callable[[Step], int]
    hours: float
    runs: Path = RUNS
    clock: Callable[[], float] = time.monotonic

    def run(self) -> bool:
        """Runs what fits; True when every step is finished."""
        start, spent, estimated = self.clock(), 0.0, 0.0
        total = sum(len(s.runs) for s in self.plan)
        for step in self.plan:
            if done_runs(step, self.runs) == len(step.runs):
                continue
            scale = max(1.0, spent / estimated) if estimated else 1.0
            guess = self.estimate(step) * scale
            elapsed = self.clock() - start
            if elapsed + guess > self.hours * 3600:
                print(
                    f"study2: stopping before {step.name} (estimated {guess / 3600:.2f} h, "
                    f"{(self.hours * 3600 - elapsed) / 3600:.2f} h left of STUDY2_HOURS="
                    f"{self.hours}); rerun to continue",
                    flush=True,
                )
                return False
            began = self.clock()
            code = self.launch(step)
            spent, estimated = spent + self.clock() - began, estimated + self.estimate(step)
            done = sum(done_runs(s, self.runs) for s in self.plan)
            sitting_h = (self.clock() - start) / 3600
            print(
                f"study2: {step.name} exit {code}; runs done {done} / {total}; CPU-hours so "
                f"far {cpu_hours(self.runs):.2f}; this sitting {sitting_h:.2f} h",
                flush=True,
            )
            if done_runs(step, self.runs) < len(step.runs):
                print(f"study2: {step.name} left runs unfinished; rerun to resume", flush=True)
                return False
        return True


def report(runs: Path = RUNS) -> None:
    """Export and report from this checkout (its code, not the pinned one's)."""
    out = ROOT / "results" / "study2"
    for src, dest in ((runs / "main", out), (runs / "robustness", out / "robustness")):
        for cmd in (
            ["infodist.runs.export", str(src), str(dest / "runs")],
            ["infodist.report", str(dest / "runs"), "--out", str(dest)],
        ):
            subprocess.run([sys.executable, "-m", *cmd], cwd=ROOT, check=True)


def main() -> None:
    values = frozen_values()
    check_packages()
    commit = ensure_worktree(values["STUDY2_REV"])
    budgets = pinned_budgets()
    check_imports()
    backend = values["BACKEND"]
    hours = float(os.environ.get("STUDY2_HOURS", "2.5"))
    RUNS.mkdir(parents=True, exist_ok=True)
    print(f"study2: code {commit[:12]} ({WORKTREE}), backend {backend}, runs {RUNS}", flush=True)
    print(f"study2: source-only methods {SOURCE_ONLY} run their source stages only", flush=True)
    try:
        with FileLock(str(RUNS / ".driver.lock"), timeout=0):
            sitting = Sitting(
                plan=steps(),
                estimate=lambda step: step_cost(step, budgets, backend)[0],
                launch=lambda step: subprocess.run(command(step, backend), cwd=WORKTREE).returncode,
                hours=hours,
            )
            if sitting.run():
                report()
    except Timeout:
        raise Refused(f"another study2 driver holds {RUNS / '.driver.lock'}") from None


if __name__ == "__main__":
    main()
