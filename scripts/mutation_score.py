"""Mutation score per module from ``mutmut results --all true`` (``make mutation``).

Killed and timed-out mutants count as caught; survivors and mutants no selected test
reaches count against the score. Prints a markdown table; with ``--triage`` also sorts the
survivors by the kind of change (``mutmut show``): ones that cannot change behaviour here
(an error message's text, an argument equal to its default, ``strict=`` of a zip over
equal-length sequences, the sign of a size-1 axis, a defensive clamp of in-range cell
values) and the rest, listed by function.

    .venv/bin/mutmut results --all true > mutmut-results.txt
    python scripts/mutation_score.py mutmut-results.txt [--triage]
"""

from __future__ import annotations

import re
import subprocess
import sys
from collections import Counter, defaultdict

CAUGHT = ("killed", "timeout")
LINE = re.compile(r"^\s*(?P<name>[\w.ǁ]+)__mutmut_\d+: (?P<status>.+?)\s*$")


def module_of(name: str) -> str:
    """``infodist.runs.scores.x_iqm__mutmut_1`` -> ``infodist/runs/scores.py``."""
    parts = name.split(".")
    while parts and (parts[-1].startswith("x_") or parts[-1].startswith("xǁ")):
        parts.pop()
    return "/".join(parts) + ".py"


#: Kinds of surviving mutant that cannot change what the code computes on its inputs here.
EQUIVALENT = (
    ("message text", re.compile(r"(raise \w+\(|assert .*,|f\"|XX|ValueError\(None\))")),
    ("argument equal to its default", re.compile(r"(dtype=None|device=None|kind=None)|, \)")),
    ("zip strict flag", re.compile(r"strict=")),
    ("sign of a size-1 axis", re.compile(r"squeeze\(\+1\)")),
    ("defensive clamp", re.compile(r"\.clamp\(")),
)


def mutant_diff(mutant: str, mutmut: str) -> str:
    """The mutant's diff, read in-process from ``mutants/`` (``mutmut show`` per survivor,
    the fallback, re-reads every mutant file: minutes per call on this codebase)."""
    try:
        from mutmut.mutation.diff_apply import get_diff_for_mutant

        return get_diff_for_mutant(mutant, path=module_of(mutant))
    except Exception:  # noqa: BLE001 - another mutmut version: ask its CLI
        return subprocess.run([mutmut, "show", mutant], capture_output=True, text=True).stdout


def classify(mutant: str, mutmut: str) -> str:
    diff = mutant_diff(mutant, mutmut)
    changed = [line for line in diff.splitlines() if line.startswith("+ ")]
    for kind, pattern in EQUIVALENT:
        if changed and all(pattern.search(line) for line in changed):
            return kind
    return "other"


def main(path: str, triage: bool = False, mutmut: str = ".venv/bin/mutmut") -> None:
    by_module: dict[str, Counter] = defaultdict(Counter)
    survivors = []
    with open(path) as handle:
        for line in handle:
            match = LINE.match(line)
            if match:
                by_module[module_of(match["name"])][match["status"]] += 1
                if match["status"] == "survived":
                    survivors.append(line.split(":")[0].strip())
    total = Counter()
    print("| module | mutants | killed | survived | no tests | score |")
    print("|---|---:|---:|---:|---:|---:|")
    for module in sorted(by_module):
        counts = by_module[module]
        total.update(counts)
        print(row(module, counts))
    print(row("**all**", total))
    if triage:
        kinds = defaultdict(list)
        for mutant in survivors:
            kinds[classify(mutant, mutmut)].append(mutant)
        print("\n| survivors by kind | count |\n|---|---:|")
        for kind, mutants in sorted(kinds.items(), key=lambda kv: -len(kv[1])):
            print(f"| {kind} | {len(mutants)} |")
        others = Counter(m.rsplit("__mutmut_", 1)[0] for m in kinds.get("other", []))
        print("\n| function with other survivors | count |\n|---|---:|")
        for function, count in others.most_common():
            print(f"| `{function}` | {count} |")


def row(name: str, counts: Counter) -> str:
    checked = sum(v for k, v in counts.items() if k != "not checked")
    caught = sum(counts[k] for k in CAUGHT)
    score = f"{caught / checked:.1%}" if checked else "-"
    return (
        f"| {name} | {checked} | {caught} | {counts['survived']} | {counts['no tests']} | {score} |"
    )


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    main(args[0] if args else "mutmut-results.txt", triage="--triage" in sys.argv)
