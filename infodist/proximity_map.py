"""The paper's Fig. 2 from a real learned reward: the proximity f per cell beside the exact one.

``python -m infodist.proximity_map checkpoint=PATH [env=NAME] [layout=0] [seed=0] out=map.png``
draws, for one fresh layout (the ``layout``-th of the reward-quality stream of ``seed``):

* the exact proximity ``delta ** d`` (best over the agent's four headings) and the learned
  ``f`` (best over headings), with the grid's walls, doors and goal;
* ``f`` for each heading (right, down, left, up), one panel each;
* on the learned map, an arrow per cell for the move the learned reward likes best in the
  state of that cell and its best heading (green: an optimal action, red: not).

Each cell shows the state in which the agent first gets there from the start (doors as they
are on the way), the state the paper's figure implies.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from infodist.cli import Command, Option, checkpoint_option, description_of, env_option

if TYPE_CHECKING:
    from infodist.envs.state_graph import StateGraph

COMMAND = Command(
    "python -m infodist.proximity_map",
    description_of(__doc__),
    [
        checkpoint_option("a checkpoint.pt of method=infodist"),
        Option("out", str, help="the PNG to write", required=True, metavar="PNG"),
        env_option("env of the layout"),
        Option("layout", int, 0, "which layout of the reward-quality stream", minimum=0),
        Option("seed", int, 0, "layout stream", minimum=0),
    ],
)
HEADINGS = ("right", "down", "left", "up")
_VEC = ((1, 0), (0, 1), (-1, 0), (0, -1))


def first_states(graph: StateGraph) -> dict[tuple[int, int], int]:
    """(cell, heading) -> index of the state first reached there (terminal states skipped)."""
    out: dict[tuple[int, int], int] = {}
    for i in np.argsort(graph.depth, kind="stable"):
        key = graph.keys[i]
        if not isinstance(key[0], str):
            out.setdefault((key[0], key[1]), int(i))
    return out


def cell_maps(states: dict[tuple[int, int], int], values: np.ndarray, width: int) -> np.ndarray:
    """[4, H, W] value of the first-reached state of each (cell, heading); NaN elsewhere."""
    maps = np.full((4, width, width), np.nan)
    for (cell, heading), i in states.items():
        maps[heading, cell // width, cell % width] = values[i]
    return maps


def draw(
    graph: StateGraph,
    f: np.ndarray,
    u: np.ndarray,
    delta: float,
    lam: float,
    goal_proximity: float | None,
    out: Path,
    title: str,
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from infodist.analysis.reward_quality import GraphScores, exact_proximity

    width = graph.full_obs.shape[1]
    grid = graph.full_obs[0][..., 0].T  # [y, x] object ids of the start state
    states = first_states(graph)
    exact = cell_maps(states, exact_proximity(graph, delta), width)
    learned = cell_maps(states, f, width)
    rewards = GraphScores(graph, f, u).rewards(lam, goal_proximity)

    fig, axes = plt.subplots(2, 3, figsize=(12, 8.4))
    panels = [
        (axes[0, 0], np.nanmax(exact, 0), f"exact proximity {delta}^d (best heading)"),
        (axes[0, 1], np.nanmax(learned, 0), "learned f (best heading) + best move"),
    ]
    panels += [
        (ax, learned[h], f"learned f, heading {HEADINGS[h]}")
        for ax, h in zip([axes[0, 2], *axes[1]], range(4), strict=True)
    ]
    for ax, values, name in panels:
        masked = np.ma.masked_invalid(values)
        image = ax.imshow(masked, cmap="viridis", vmin=0, vmax=1)
        walls = np.ma.masked_where(grid != 2, np.ones_like(grid, dtype=float))
        ax.imshow(walls, cmap="Greys", vmin=0, vmax=1.5)
        for y, x in zip(*np.nonzero(grid == 4), strict=True):
            ax.add_patch(plt.Rectangle((x - 0.5, y - 0.5), 1, 1, fill=False, ec="orange", lw=2))
        for y, x in zip(*np.nonzero(grid == 8), strict=True):
            ax.add_patch(plt.Rectangle((x - 0.5, y - 0.5), 1, 1, fill=False, ec="lime", lw=2))
        ax.set_title(name, fontsize=9)
        ax.set_xticks([])
        ax.set_yticks([])
    fig.colorbar(image, ax=axes, shrink=0.6, label="proximity")
    ax = axes[0, 1]
    for y in range(width):
        for x in range(width):
            cell = y * width + x
            options = [(learned[h, y, x], h) for h in range(4) if (cell, h) in states]
            if not options:
                continue
            _, heading = max(options)
            i = states[(cell, heading)]
            if graph.dist[i] == 0:
                continue
            action = int(np.argmax(rewards[i]))
            nxt = graph.next_state[i, action] if action < 6 else i
            optimal = graph.dist[nxt] == graph.dist[i] - 1
            new_heading = {0: (heading + 3) % 4, 1: (heading + 1) % 4}.get(action, heading)
            dx, dy = _VEC[new_heading]
            scale = 0.35 if action == 2 else 0.2
            ax.arrow(
                x - dx * scale / 2,
                y - dy * scale / 2,
                dx * scale,
                dy * scale,
                head_width=0.18,
                color="limegreen" if optimal else "red",
                length_includes_head=True,
            )
    fig.suptitle(title, fontsize=10)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110, bbox_inches="tight")
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    def body(args: dict[str, str]) -> str:
        # here, after the arguments are parsed: a mistake is refused before torch is imported
        from infodist.analysis.layouts import state_graphs
        from infodist.analysis.reward_probe import horizon_of, score_ensemble
        from infodist.analysis.reward_quality import reward_quality
        from infodist.loop.checkpoint import load_checkpoint
        from infodist.methods.infodist.checkpoint import load_proximity_model

        layout, seed = args["layout"], args["seed"]
        state = load_checkpoint(args["checkpoint"])
        learned = load_proximity_model(state, name=args["checkpoint"])
        env_name = args.get("env", state["config"]["env"]["name"])
        graph = state_graphs(env_name, layout + 1, seed)[layout]
        scored = score_ensemble(learned.ensemble, [graph], learned.full_grid)[0]
        lam, goal = float(learned.settings.lam), learned.settings.goal_proximity
        q = reward_quality([scored], lam, goal, horizon_of(env_name))
        title = (
            f"{env_name}, layout {layout} of seed {seed}; {state.get('frames')} frames; this "
            f"layout: sign agreement {q['sign_agreement']:.2f}, spearman {q['spearman']:.2f}"
        )
        draw(
            graph,
            scored.f,
            scored.u,
            float(learned.settings.delta),
            lam,
            goal,
            Path(args["out"]),
            title,
        )
        return args["out"]

    return COMMAND.run(argv, body)


if __name__ == "__main__":
    sys.exit(main())
