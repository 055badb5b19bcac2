"""Greedy evaluation on fresh layouts.

``python -m infodist.evaluate checkpoint=PATH env=NAME episodes=N seed=S`` prints one JSON
line with ``success_rate``, ``mean_return``, ``mean_length`` and ``episodes``.
Episode k always uses layout seed ``episode_seeds(S, N)[k]``, so the numbers do not
depend on how many envs step in lockstep.
"""

from __future__ import annotations

import json
import sys

from infodist.cli import int_arg, run_command
from infodist.loop.evaluation import evaluate_greedy

USAGE = (
    "usage: python -m infodist.evaluate checkpoint=PATH [env=NAME] [episodes=200] [seed=0]\n"
    "  env defaults to the env the checkpoint was trained on"
)


ALLOWED = ("checkpoint", "env", "episodes", "num_envs", "seed")


def main(argv: list[str] | None = None) -> int:
    from infodist.loop.checkpoint import load_checkpoint
    from infodist.loop.policy import GreedyPolicy, model_from_checkpoint

    def body(args: dict[str, str]) -> str:
        episodes = int_arg(args, "episodes", 200, 1)
        seed = int_arg(args, "seed", 0, 0)
        num_envs = int_arg(args, "num_envs", 20, 1)
        state = load_checkpoint(args["checkpoint"])
        env_cfg = state["config"]["env"]
        env_name = args.get("env", env_cfg["name"])
        policy = GreedyPolicy(model_from_checkpoint(state))
        result = evaluate_greedy(
            policy.act, env_name, episodes, seed, env_cfg["full_obs"], num_envs
        )
        return json.dumps(result)

    return run_command(argv, ALLOWED, USAGE, ("checkpoint",), body)


if __name__ == "__main__":
    sys.exit(main())
