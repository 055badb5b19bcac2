"""``make study2``: every run of results/study2/PLAN.md, resumable, under one code version.

    python -m scripts.study2            (STUDY2_HOURS=2.5: this sitting's limit)

The study spans several sittings while main keeps changing, so the training never runs from
this checkout: the driver checks the packages against results/study2/constraints.txt, then
runs every ``python -m infodist.train`` multirun from a git worktree of the revision PLAN.md
pins (``STUDY2_REV=``; created at ``.study2/code`` if missing, refused if it is at another
commit or has local changes), on the backend PLAN.md names (``BACKEND=``), source stages
included (one backend for the whole study). It refuses to start while either is ``TBD``, or
while the pinned revision's lava budgets are (the pilot decides them).

Steps (``scripts/study2_design.py``) run replicate-major. Each sitting starts on a fresh
machine: only what is committed survives, not runs/ or the stage cache. So a step is done
when its runs are in runs/study2 *or* in the committed export results/study2/runs
(``infodist.runs.export``'s layout; a transfer counts when its summary's frames reach its
budget, a source job when its 3 source seeds' summaries reach theirs). After every finished
step the driver exports that step's runs (the whole export into a temporary directory, then
that step's run directories copied over: the committed ones are replaced, never merged) and
prints a line telling the operator to commit results/study2/runs. A step that is pending while
its replicate's source stages are exported but not in this machine's cache first retrains
those sources: deterministic (same seed, same config, same numbers), and checked: a retrained
source whose summary differs from the exported one stops the sitting. The launchers skip
finished runs and resume killed ones from their checkpoints, the stage cache its stages, so
rerunning continues. A sitting stops cleanly *between* steps: a step (with the sources it
retrains) starts only if its estimate (``scripts/study2_cost.py``, scaled by how this
sitting's steps compared with theirs) ends before ``STUDY2_HOURS``. Progress after every step:
runs done / total and the CPU-hours the runs on this machine took. A sources step is priced
with the first transfers that use it: sources a sitting cannot also use are retrained by the
next one on a fresh machine, so it stops before them. The report comes from this
checkout (``infodist.report``, reading only the export), after the last step.
"""

from __future__ import annotations

import importlib.metadata
import json
import math
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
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
    SOURCE_ORDER,
    Run,
    Step,
    population_size,
    source_budget,
    source_seeds,
    source_step,
    steps,
)
from scripts.study_cpu_time import stage_seconds

ROOT = Path(__file__).resolve().parent.parent
PLAN = ROOT / "results" / "study2" / "PLAN.md"
CONSTRAINTS = ROOT / "results" / "study2" / "constraints.txt"
WORKTREE = ROOT / ".study2" / "code"
RUNS = Path(os.environ.get("STUDY2_RUNS", ROOT / "runs" / "study2"))
#: What each session commits: the export of the main runs (``RESULTS / "runs"``) and of the
#: robustness runs (``RESULTS / "robustness" / "runs"``), and the reports beside them.
RESULTS = ROOT / "results" / "study2"
#: Summary keys a retrained source must reproduce exactly (its exported twin's).
SAME_SOURCE_KEYS = ("frames", "final_success", "final_return", "frames_to_threshold")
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
    where = runs / group(step) / "transfers"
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


def group(step: Step) -> str:
    """The run tree a step's runs belong to: ``main`` or ``robustness``."""
    return "robustness" if step.kind == "robustness" else "main"


def run_dirs(step: Step, runs: Path = RUNS) -> list[Path]:
    """Where the step's finished runs leave their marker (summary.json or sources.json)."""
    if step.kind == "sources":
        return [runs / "main" / "sources" / r.method / f"r{r.replicate}" for r in step.runs]
    where = runs / group(step) / "transfers"
    return [where / r.method / r.target / f"r{r.replicate}" / f"seed{r.seed}" for r in step.runs]


def done_runs(step: Step, runs: Path = RUNS) -> int:
    """The step's runs finished on this machine (runs/study2)."""
    marker = "sources.json" if step.kind == "sources" else "summary.json"
    return sum((d / marker).exists() for d in run_dirs(step, runs))


def export_root(step: Step, results: Path = RESULTS) -> Path:
    """The committed export a step's runs go to (``infodist.runs.export``'s DEST)."""
    return results / "runs" if group(step) == "main" else results / "robustness" / "runs"


def exported_dirs(run: Run, dest: Path) -> list[Path]:
    """Every exported run directory ``run`` stands for: a transfer's DEST/<method>/<target>/
    r<replicate>/seed<seed>; a source job's DEST/<method>/source/seed<s>, one for each of its
    replicate's source seeds."""
    if run.target is None:
        return [
            dest / run.method / "source" / f"seed{seed}" for seed in source_seeds(run.replicate)
        ]
    return [dest / run.method / run.target / f"r{run.replicate}" / f"seed{run.seed}"]


def run_budget(run: Run, budgets: dict[str, int]) -> int | None:
    """The frames a finished run reached at least: a source seed's source budget, a
    transfer's target budget (None: unknown target, never counted as exported)."""
    return source_budget(run.method) if run.target is None else budgets.get(run.target)


def summary_frames(run_dir: Path) -> int | None:
    """The frames a run's summary.json reports (None: no readable summary)."""
    try:
        return int(json.loads((run_dir / "summary.json").read_text())["frames"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def exported_runs(step: Step, budgets: dict[str, int], results: Path = RESULTS) -> int:
    """The step's runs already in the committed export: every summary a run stands for
    present, its frames reaching the run's budget."""
    dest, count = export_root(step, results), 0
    for run in step.runs:
        budget = run_budget(run, budgets)
        frames = [summary_frames(d) for d in exported_dirs(run, dest)]
        count += budget is not None and all(f is not None and f >= budget for f in frames)
    return count


def run_export(src: Path, dest: Path) -> int:
    """``python -m infodist.runs.export SRC DEST`` from this checkout; its exit status."""
    cmd = [sys.executable, "-m", "infodist.runs.export", str(src), str(dest)]
    return subprocess.run(cmd, cwd=ROOT).returncode


def export_step(
    step: Step,
    exporter: Callable[[Path, Path], int],
    runs: Path = RUNS,
    results: Path = RESULTS,
) -> bool:
    """Exports a finished step's runs into the committed export: ``exporter`` (the export
    CLI) writes the whole run tree into a temporary directory, then each of this step's run
    directories replaces its committed copy. Nothing else there is touched, so the result is
    the same whether the export CLI is incremental or not. False (with a message) when the
    export failed or left some of the step's runs out."""
    dest = export_root(step, results)
    with tempfile.TemporaryDirectory(prefix="study2-export-") as parent:
        tmp = Path(parent) / "runs"  # not there yet, as a first export's DEST
        code = exporter(runs / group(step), tmp)
        if code != 0:
            print(f"study2: the export of {step.name} failed (exit {code}); rerun", flush=True)
            return False
        missing = []
        for run in step.runs:
            for run_dir in exported_dirs(run, dest):
                fresh = tmp / run_dir.relative_to(dest)
                if not (fresh / "summary.json").exists():
                    missing.append(str(run_dir.relative_to(dest)))
                    continue
                if run_dir.exists():
                    shutil.rmtree(run_dir)
                run_dir.parent.mkdir(parents=True, exist_ok=True)
                shutil.copytree(fresh, run_dir)
    if missing:
        print(
            f"study2: the export left out {len(missing)} run(s) of {step.name}: "
            f"{', '.join(missing[:5])}; stopping",
            flush=True,
        )
        return False
    print(
        f"study2: {step.name} exported to {dest}; commit it now (git add {dest} && git "
        "commit): runs/ does not survive this machine",
        flush=True,
    )
    return True


def sources_to_retrain(
    step: Step, budgets: dict[str, int], runs: Path = RUNS, results: Path = RESULTS
) -> Step | None:
    """The source jobs a pending step needs that were skipped as exported and so are not on
    this machine (runs/study2, its cache): the step's methods with a source stage, or None."""
    if step.kind == "sources":
        return None
    methods = {run.method for run in step.runs}
    needed = source_step(step.replicate, [m for m in SOURCE_ORDER if m in methods])
    here = done_runs(needed, runs) == len(needed.runs)
    if here or exported_runs(needed, budgets, results) < len(needed.runs):
        return None
    return needed


def same_value(ours: object, theirs: object) -> bool:
    """Equal, numbers to 1e-4 (the compact export may round what it copies)."""
    if isinstance(ours, int | float) and isinstance(theirs, int | float):
        return math.isclose(ours, theirs, rel_tol=1e-6, abs_tol=1e-4)
    return ours == theirs


def retrained_like_exported(step: Step, runs: Path = RUNS, results: Path = RESULTS) -> bool:
    """Retrained sources reproduce the exported ones: each source seed's summary (from the
    job's sources.json) matches the export's on ``SAME_SOURCE_KEYS`` (those both hold)."""
    dest, differ = export_root(step, results), []
    for run, run_dir in zip(step.runs, run_dirs(step, runs), strict=True):
        local = json.loads((run_dir / "sources.json").read_text())["all"]
        by_seed = {int(summary["seed"]): summary for summary in local}
        for exported_dir in exported_dirs(run, dest):
            seed = int(exported_dir.name.removeprefix("seed"))
            if seed not in by_seed:
                differ.append(f"{run.method} seed {seed} not retrained")
                continue
            theirs = json.loads((exported_dir / "summary.json").read_text())
            ours = by_seed[seed]
            for key in SAME_SOURCE_KEYS:
                if key in theirs and key in ours and not same_value(ours[key], theirs[key]):
                    differ.append(f"{run.method} seed {seed} {key} {ours[key]} != {theirs[key]}")
    if differ:
        print(
            f"study2: the retrained {step.name} differ from the export ({'; '.join(differ[:5])}"
            "): the replicate's next transfers would start from other sources; stopping",
            flush=True,
        )
    return not differ


def cpu_hours(runs: Path = RUNS) -> float:
    """CPU-hours of every finished stage under ``runs`` (cache included), as
    scripts/study_cpu_time.py charges them (a population run: its wall time / K)."""
    return sum(stage_seconds(p.parent) for p in runs.glob("**/summary.json")) / 3600


@dataclass
class Sitting:
    """The time-limited loop over the steps; ``launch`` runs one step's command, ``exporter``
    the export CLI (``run_export``) into a directory, ``budgets`` the transfer budgets."""

    plan: Sequence[Step]
    estimate: Callable[[Step], float]
    launch: Callable[[Step], int]
    hours: float
    budgets: dict[str, int]
    results: Path
    exporter: Callable[[Path, Path], int]
    runs: Path = RUNS
    clock: Callable[[], float] = time.monotonic

    def first_use(self, step: Step) -> list[Step]:
        """For a sources step, its replicate's next pending step: source stages alone would be
        trained again by the next sitting on a fresh machine (their cache is not committed,
        ``sources_to_retrain``), so a sitting starts them only if the first transfers that
        use them fit too. Empty for any other step."""
        if step.kind != "sources":
            return []
        for later in self.plan[self.plan.index(step) + 1 :]:
            if later.replicate != step.replicate:
                break
            if exported_runs(later, self.budgets, self.results) < len(later.runs):
                return [later]
        return []

    def finished(self, step: Step) -> int:
        """The step's runs done here or already in the export."""
        local = done_runs(step, self.runs)
        return max(local, exported_runs(step, self.budgets, self.results))

    def run(self) -> bool:
        """Runs what fits; True when every step is finished and exported."""
        start, spent, estimated = self.clock(), 0.0, 0.0
        total = sum(len(s.runs) for s in self.plan)
        for step in self.plan:
            if exported_runs(step, self.budgets, self.results) == len(step.runs):
                continue
            if done_runs(step, self.runs) == len(step.runs):  # finished, not yet exported
                if not export_step(step, self.exporter, self.runs, self.results):
                    return False
                continue
            retrain = sources_to_retrain(step, self.budgets, self.runs, self.results)
            todo = [retrain, step] if retrain else [step]
            scale = max(1.0, spent / estimated) if estimated else 1.0
            priced = [*todo, *self.first_use(step)]
            guess = sum(self.estimate(s) for s in priced) * scale
            elapsed = self.clock() - start
            if elapsed + guess > self.hours * 3600:
                print(
                    f"study2: stopping before {step.name} (estimated {guess / 3600:.2f} h, "
                    f"{(self.hours * 3600 - elapsed) / 3600:.2f} h left of STUDY2_HOURS="
                    f"{self.hours}); rerun to continue",
                    flush=True,
                )
                return False
            for part in todo:
                if part is retrain:
                    print(
                        f"study2: retraining {part.name} (exported, not in this machine's "
                        f"cache; {step.name} needs them)",
                        flush=True,
                    )
                began = self.clock()
                code = self.launch(part)
                spent, estimated = spent + self.clock() - began, estimated + self.estimate(part)
                done = sum(self.finished(s) for s in self.plan)
                sitting_h = (self.clock() - start) / 3600
                print(
                    f"study2: {part.name} exit {code}; runs done {done} / {total}; CPU-hours "
                    f"on this machine {cpu_hours(self.runs):.2f}; this sitting {sitting_h:.2f} h",
                    flush=True,
                )
                if done_runs(part, self.runs) < len(part.runs):
                    print(f"study2: {part.name} left runs unfinished; rerun to resume", flush=True)
                    return False
                if part is retrain and not retrained_like_exported(part, self.runs, self.results):
                    return False
            if not export_step(step, self.exporter, self.runs, self.results):
                return False
        return True


def report(results: Path = RESULTS) -> None:
    """The report from this checkout (its code, not the pinned one's), reading only the
    committed export: every step was exported when it finished."""
    for out in (results, results / "robustness"):
        cmd = [sys.executable, "-m", "infodist.report", str(out / "runs"), "--out", str(out)]
        subprocess.run(cmd, cwd=ROOT, check=True)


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
                budgets=budgets,
                results=RESULTS,
                exporter=run_export,
            )
            if sitting.run():
                report()
    except Timeout:
        raise Refused(f"another study2 driver holds {RUNS / '.driver.lock'}") from None


if __name__ == "__main__":
    main()
