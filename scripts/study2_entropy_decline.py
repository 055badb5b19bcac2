"""The transfer policy's entropy over its first 50k frames, both entropy coefficients (PLAN §7).

    python -m scripts.study2_entropy_decline runs/study2 OUT.csv     (from a machine's runs)
    python -m scripts.study2_entropy_decline OUT.csv                 (the committed table)

The export keeps a run's first-update entropy only (``summary.json``'s ``start``), so the
decline is read from ``metrics.csv`` of the lava runs of sparse and infodist still on the
machine, in both arms (``main``: 0.01, ``robustness``: 0.001). The first form writes their
``ppo/entropy`` rows up to 50k frames to OUT.csv; both forms print, per method and
coefficient, the mean over runs of the first update's entropy, of the updates' in (25k, 50k],
and of their difference.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pandas as pd

ARMS = {"main": 0.01, "robustness": 0.001}
EARLY = 50_000


def collect(runs: Path) -> pd.DataFrame:
    rows = []
    for arm, coef in ARMS.items():
        for method in ("sparse", "infodist"):
            base = runs / arm / "transfers" / method / "multiroom_lava"
            for metrics in sorted(base.glob("r*/seed*/metrics.csv")):
                frame = pd.read_csv(metrics, usecols=["frames", "ppo/entropy"]).dropna()
                frame = frame[frame["frames"] <= EARLY]
                frame.insert(0, "seed", int(metrics.parent.name.removeprefix("seed")))
                frame.insert(0, "replicate", int(metrics.parent.parent.name.removeprefix("r")))
                frame.insert(0, "entropy_coef", coef)
                frame.insert(0, "method", method)
                rows.append(frame)
    return pd.concat(rows, ignore_index=True)


def summarise(table: pd.DataFrame) -> pd.DataFrame:
    per_run = table.groupby(["method", "entropy_coef", "replicate", "seed"])
    first = per_run.apply(lambda r: r.sort_values("frames")["ppo/entropy"].iloc[0])
    late = per_run.apply(lambda r: r[r["frames"] > EARLY / 2]["ppo/entropy"].mean())
    runs = pd.DataFrame({"first_update": first, "25k_to_50k": late})
    runs["decline"] = runs["first_update"] - runs["25k_to_50k"]
    summary = runs.groupby(["method", "entropy_coef"]).mean()
    summary["runs"] = runs.groupby(["method", "entropy_coef"]).size()
    return summary.round(3)


def main(argv: list[str]) -> None:
    if len(argv) == 2:
        table = collect(Path(argv[0]))
        table.to_csv(argv[1], index=False, float_format="%.6g")
    else:
        table = pd.read_csv(argv[0])
    print(summarise(table).to_string())


if __name__ == "__main__":
    main(sys.argv[1:])
