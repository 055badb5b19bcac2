"""Greedy evaluation on fresh layouts.

``python -m infodist.evaluate checkpoint=PATH env=NAME episodes=N seed=S`` prints one JSON
line with ``success_rate``, ``mean_return``, ``mean_length`` and ``episodes``.
Episode k always uses layout seed ``episode_seeds(S, N)[k]``, so the numbers do not
depend on how many envs step in lockstep.
"""

from __future__ import annotations

import json
import sys

from infodist.cli import Command, Option, checkpoint_option, description_of, env_option

COMMAND = Command(
    "python -m infodist.evaluate",
    description_of(__doc__),
    [
        checkpoint_option("the checkpoint.pt to evaluate"),
        env_option("env to evaluate on"),
        Option("episodes", int, 200, "greedy episodes (fresh layouts)", minimum=1),
        Option(
            "seed", int, 0, "layout stream: episode k plays episode_seeds(seed, N)[k]", minimum=0
        ),
        Option(
            "num_envs", int, 20, "envs stepped in lockstep (does not change the numbers)", minimum=1
        ),
    ],
)


def main(argv: list[str] | None = None) -> int:
    def body(args: dict[str, str]) -> str:
        # here, after the arguments are parsed: a mistake is refused before torch is imported
        from infodist.loop.checkpoint import load_checkpoint
        from infodist.loop.evaluation import evaluate_greedy
        from infodist.loop.policy import GreedyPolicy, model_from_checkpoint

        episodes, seed, num_envs = args["episodes"], args["seed"], args["num_envs"]
        state = load_checkpoint(args["checkpoint"])
        env_cfg = state["config"]["env"]
        env_name = args.get("env", env_cfg["name"])
        policy = GreedyPolicy(model_from_checkpoint(state))
        result = evaluate_greedy(
            policy.act, env_name, episodes, seed, env_cfg["full_obs"], num_envs
        )
        return json.dumps(result)

    return COMMAND.run(argv, body)


if __name__ == "__main__":
    sys.exit(main())
