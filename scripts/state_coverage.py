"""Which reachable states does a policy's data ever contain? Prints one JSON line.

The reward-quality metrics weight every state reachable within the horizon alike; a learned
proximity only sees the states its data holds (demonstrations, the student's episodes). This
counts, on fresh layouts, the share of reachable states whose doors are off the route
(``StateGraph.route_doors`` false) and the share of a policy's visits and of its distinct
visited states that are such states, for a uniform-random policy (what a student starts as)
and, with ``--checkpoint``, for a trained student's sampled actions.

    python scripts/state_coverage.py --checkpoint runs/.../checkpoint.pt --layouts 50
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import torch

from infodist.analysis.layouts import state_graphs
from infodist.analysis.reward_probe import policy_visits, random_visits
from infodist.envs.multiroom import STEPS_PER_ROOM
from infodist.envs.registry import SPECS


def coverage(graphs, visits) -> dict[str, float]:
    live = [~g.terminal for g in graphs]
    off = np.concatenate([~g.route_doors[k] for g, k in zip(graphs, live, strict=True)])
    v = np.concatenate([c[k] for c, k in zip(visits, live, strict=True)])
    seen = v > 0
    return {
        "visits_off_route": float(v[off].sum() / max(v.sum(), 1)),
        "distinct_seen": float(seen.mean()),
        "off_route_states_seen": float(seen[off].mean()) if off.any() else float("nan"),
        "route_states_seen": float(seen[~off].mean()),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="multiroom_n2")
    parser.add_argument("--layouts", type=int, default=50)
    parser.add_argument("--episodes", type=int, default=20, help="per layout and policy")
    parser.add_argument("--checkpoint", default=None)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    torch.set_num_threads(1)
    horizon = STEPS_PER_ROOM * SPECS[args.env].rooms
    graphs = state_graphs(args.env, args.layouts, args.seed)
    live = np.concatenate([~g.terminal for g in graphs])
    off = np.concatenate([~g.route_doors[~g.terminal] for g in graphs])
    out = {
        "env": args.env,
        "layouts": args.layouts,
        "episodes": args.episodes,
        "reachable_states": int(live.sum()),
        "off_route_share": float(off.mean()),
    }
    rng = np.random.default_rng(args.seed)
    out.update(
        {
            f"random_{k}": v
            for k, v in coverage(graphs, random_visits(graphs, args.episodes, horizon, rng)).items()
        }
    )
    if args.checkpoint:
        from infodist.loop.checkpoint import load_checkpoint
        from infodist.loop.policy import model_from_checkpoint

        state = load_checkpoint(args.checkpoint)
        model = model_from_checkpoint(state)
        generator = torch.Generator().manual_seed(args.seed)
        with torch.no_grad():
            visits, _ = policy_visits(
                model, graphs, args.episodes, horizon, state["config"]["env"]["full_obs"], generator
            )
        out.update({f"student_{k}": v for k, v in coverage(graphs, visits).items()})
    print(json.dumps({k: round(v, 4) if isinstance(v, float) else v for k, v in out.items()}))


if __name__ == "__main__":
    main()
