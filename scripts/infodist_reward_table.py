"""Markdown tables of results/infodist_reward from its JSON lines and the runs' summaries.

python scripts/infodist_reward_table.py > results/infodist_reward/tables.md
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "results" / "infodist_reward"
RUNS = ROOT / "runs" / "infodist_reward"


def ceiling_table() -> list[str]:
    lines = [
        "| proximity obs | input | training data (states) | train MSE | sign | spearman | "
        "argmax-optimal | sign: first room / doorway / later rooms | train s |",
        "|---|---|---|---:|---:|---:|---:|---|---:|",
    ]
    for line in (RESULTS / "ceiling.jsonl").read_text().splitlines():
        d = json.loads(line)
        data = d.get("data", "exact")
        if data == "exact":
            source = f"exact, {d['train_layouts']} layouts"
        else:
            actions = d.get("demo_actions") or "greedy"
            kind = "oracle" if data == "oracle_demos" else f"teacher ({actions})"
            source = f"{d['demos']} {kind} demos"
        lines.append(
            f"| {d['obs']} | {d['input']} | {source} ({d['train_states']:,}) | "
            f"{d['train_mse']:.4f} | {d['sign_agreement']:.3f} | {d['spearman']:.3f} | "
            f"{d['argmax_optimal']:.3f} | {d['sign_agreement_first_room']:.2f} / "
            f"{d['sign_agreement_doorway']:.2f} / {d['sign_agreement_later_rooms']:.2f} | "
            f"{d['train_s']:.0f} |"
        )
    return lines


def summary(variant: str, seed: int) -> dict:
    path = RUNS / variant / f"seed{seed}" / "summary.json"
    return json.loads(path.read_text()) if path.exists() else {}


def curve(variant: str, seed: int) -> list[dict]:
    path = RUNS / variant / f"seed{seed}" / "metrics.csv"
    if not path.exists():
        return []
    with open(path) as handle:
        return [r for r in csv.DictReader(handle) if r.get("analysis/reward_sign_agreement")]


def quality_table() -> list[str]:
    lines = [
        "| variant | seed | sign (f only) | spearman | argmax-optimal | visited sign | "
        "chance sign | sign at 20k / 100k / 200k frames | final greedy success | "
        "frames to 0.9 | frames/s |",
        "|---|---:|---:|---:|---:|---:|---:|---|---:|---:|---:|",
    ]
    path = RESULTS / "quality.jsonl"
    rows = [json.loads(line) for line in path.read_text().splitlines()] if path.exists() else []
    for d in sorted(rows, key=lambda d: (d["variant"], d["train_seed"])):
        s = summary(d["variant"], d["train_seed"])
        points = {
            int(r["frames"]): float(r["analysis/reward_sign_agreement"])
            for r in curve(d["variant"], d["train_seed"])
        }

        def at(frames: int, points: dict[int, float] = points) -> str:
            if not points:
                return "-"
            nearest = min(points, key=lambda f: abs(f - frames))
            return f"{points[nearest]:.2f}"

        lines.append(
            f"| {d['variant']} | {d['train_seed']} | {d['sign_agreement']:.3f} "
            f"({d['f_sign_agreement']:.3f}) | {d['spearman']:.3f} | {d['argmax_optimal']:.3f} | "
            f"{d['visited_sign_agreement']:.3f} | {d['chance_sign_agreement']:.3f} | "
            f"{at(20480)} / {at(102400)} / {at(200000)} | {s.get('final_success', '-')} | "
            f"{s.get('frames_to_threshold', '-')} | {round(s['fps']) if s.get('fps') else '-'} |"
        )
    return lines


def plot_curves(path: Path) -> None:
    """Sign agreement, Spearman and visited sign over frames: a colour per variant, a thin
    line per seed (the hook's 20 fixed layouts, every 20,480 frames)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = (
        ("analysis/reward_sign_agreement", "sign agreement (uniform)"),
        ("analysis/reward_spearman", "Spearman f vs -d (uniform)"),
        ("analysis/reward_visited_sign_agreement", "sign agreement (student's states)"),
    )
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    variants = sorted(p.name for p in RUNS.iterdir() if p.is_dir()) if RUNS.exists() else []
    colours = plt.get_cmap("tab10")
    for v, variant in enumerate(variants):
        for run in sorted((RUNS / variant).glob("seed*")):
            rows = curve(variant, int(run.name[4:]))
            if not rows:
                continue
            frames = [int(r["frames"]) for r in rows]
            for ax, (column, _) in zip(axes, panels, strict=True):
                values = [float(r[column]) if r.get(column) else float("nan") for r in rows]
                label = (
                    variant
                    if run.name == "seed0"
                    or not ax.get_legend_handles_labels()[1]
                    or variant not in ax.get_legend_handles_labels()[1]
                    else None
                )
                ax.plot(frames, values, color=colours(v % 10), lw=1.2, alpha=0.8, label=label)
    for ax, (_, title) in zip(axes, panels, strict=True):
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("frames")
        ax.xaxis.set_major_formatter(lambda x, _: f"{x / 1000:.0f}k")
        ax.grid(alpha=0.3)
    axes[0].axhline(0.5, color="grey", ls=":", lw=1)
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    print("## Ceiling: one ProximityNet regressed on exact delta^d (test: 50 other layouts)\n")
    print("\n".join(ceiling_table()))
    print("\n## Learned rewards at the end of a 200k-frame M1 stage (50 fresh layouts)\n")
    print("\n".join(quality_table()))
    plot_curves(RESULTS / "quality_curves.png")


if __name__ == "__main__":
    main()
