"""Mutation score per module from ``mutmut results --all true`` (``make mutation``).

Killed and timed-out mutants count as caught; survivors and mutants no selected test
reaches count against the score. Prints a markdown table.

    .venv/bin/mutmut results --all true > mutmut-results.txt
    python scripts/mutation_score.py mutmut-results.txt
"""

from __future__ import annotations

import re
import sys
from collections import Counter, defaultdict

CAUGHT = ("killed", "timeout")
LINE = re.compile(r"^\s*(?P<name>[\w.ǁ]+)__mutmut_\d+: (?P<status>.+?)\s*$")


def module_of(name: str) -> str:
    """``infodist.proximity.xǁProximityNetǁforward`` -> ``infodist/proximity.py``."""
    parts = name.split(".")
    while parts and (parts[-1].startswith("x_") or parts[-1].startswith("xǁ")):
        parts.pop()
    return "/".join(parts) + ".py"


def main(path: str) -> None:
    by_module: dict[str, Counter] = defaultdict(Counter)
    with open(path) as handle:
        for line in handle:
            match = LINE.match(line)
            if match:
                by_module[module_of(match["name"])][match["status"]] += 1
    total = Counter()
    print("| module | mutants | killed | survived | no tests | score |")
    print("|---|---:|---:|---:|---:|---:|")
    for module in sorted(by_module):
        counts = by_module[module]
        total.update(counts)
        print(row(module, counts))
    print(row("**all**", total))


def row(name: str, counts: Counter) -> str:
    checked = sum(v for k, v in counts.items() if k != "not checked")
    caught = sum(counts[k] for k in CAUGHT)
    score = f"{caught / checked:.1%}" if checked else "-"
    return (
        f"| {name} | {checked} | {caught} | {counts['survived']} | {counts['no tests']} | {score} |"
    )


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "mutmut-results.txt")
