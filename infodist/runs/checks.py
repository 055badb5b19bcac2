"""The runs the report refuses to score, each named with the reason, before any number is made.

* **incomplete**: trained fewer frames than its configured budget, or (a transfer) logged no
  evaluation, so its AUC over the budget is not defined;
* **duplicate**: two runs of one method, target, replicate and seed in one configuration
  (a copied dir, a rerun in another sweep dir): counting both would count one draw twice;
* **mixed configuration**: a method's runs on a target (or its source stages) in more than one
  configuration (``infodist.runs.provenance``): pooled, they would be reported as one cell of
  "n seeds" of something nobody ran. Report each configuration from a dir of its own.

Scoring a failed run as a failure is not a refusal: a NaN evaluation is success 0
(``infodist.runs.read.read_metrics``).
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Sequence

from infodist.errors import InfodistError
from infodist.runs.files import EVAL_SUCCESS
from infodist.runs.provenance import differing_keys
from infodist.runs.read import Run

#: At most this many runs are named per problem; the count says how many there are.
SHOWN = 6


class RunsRefused(InfodistError):
    """Runs that cannot be scored as they are; the message names them and says why."""


def place(run: Run) -> str:
    """The run's cell and unit, as the refusals name it."""
    if run.stage == "transfer":
        return f"{run.method} on {run.env} replicate {run.replicate} seed {run.seed}"
    return f"{run.method} {run.stage} stage seed {run.seed}"


def listed(paths: Sequence[str]) -> str:
    shown = ", ".join(paths[:SHOWN])
    return shown if len(paths) <= SHOWN else f"{shown} and {len(paths) - SHOWN} more"


def incomplete(runs: Sequence[Run]) -> list[str]:
    problems = []
    for run in runs:
        frames, budget = run.summary.get("frames"), run.summary.get("budget")
        if frames is not None and budget is not None and int(frames) < int(budget):
            problems.append(f"{place(run)} trained {frames} of its {budget} frames ({run.path})")
        elif run.stage == "transfer" and (
            EVAL_SUCCESS not in run.metrics or run.metrics[EVAL_SUCCESS].notna().sum() == 0
        ):
            problems.append(f"{place(run)} logged no evaluation ({run.path})")
    return [f"incomplete: {p}" for p in problems]


def cell(run: Run) -> tuple[str, str]:
    return (run.method, run.env if run.stage == "transfer" else run.stage)


def duplicates(runs: Sequence[Run]) -> list[str]:
    groups: dict[tuple, list[Run]] = defaultdict(list)
    for run in runs:
        unit = (*cell(run), run.replicate, str(run.seed), run.summary.get("fingerprint"))
        groups[unit].append(run)
    return [
        f"duplicate: {len(group)} runs of {place(group[0])} in one configuration "
        f"({listed([str(r.path) for r in group])}); keep one"
        for group in groups.values()
        if len(group) > 1
    ]


def mixed_configurations(runs: Sequence[Run]) -> list[str]:
    cells: dict[tuple[str, str], list[Run]] = defaultdict(list)
    for run in runs:
        cells[cell(run)].append(run)
    problems = []
    for (method, where), group in sorted(cells.items()):
        configs: dict[str | None, list[Run]] = defaultdict(list)
        for run in group:
            configs[run.summary.get("fingerprint")].append(run)
        if len(configs) < 2:
            continue
        keys = differing_keys([members[0].summary.get("config") for members in configs.values()])
        parts = [
            f"{fp or 'no recorded config'} ({len(members)} runs: "
            f"{listed([str(r.path) for r in members])})"
            for fp, members in sorted(configs.items(), key=lambda item: str(item[0]))
        ]
        problems.append(
            f"mixed configuration: {method} on {where} has {len(configs)} configurations "
            f"differing in {', '.join(keys) or 'whether a config was recorded'}: "
            f"{'; '.join(parts)}; report each configuration from a dir of its own"
        )
    return problems


def refuse_unscorable(transfer: Sequence[Run], sources: Sequence[Run]) -> None:
    """Raise :class:`RunsRefused` naming every incomplete, duplicate or mixed run."""
    runs = [*transfer, *sources]
    problems = incomplete(runs) + duplicates(runs) + mixed_configurations(runs)
    if problems:
        raise RunsRefused(
            f"{len(problems)} problems with the runs, nothing reported: " + " | ".join(problems)
        )
