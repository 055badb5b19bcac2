"""How informative an InfODist checkpoint's learned reward is, on fresh layouts, exactly.

``python -m infodist.reward_quality checkpoint=PATH [env=multiroom_n2] [layouts=50] [seed=0]
[episodes=4]`` prints one JSON line: ``spearman``, ``sign_agreement`` and ``argmax_optimal``
(``infodist.analysis.reward_quality`` defines them) of the reward ``f(s') - f(s) - lam U(s')``,
the same for the ``f`` term alone (``f_*``), split by room (``*_first_room``, ``*_doorway``,
``*_later_rooms``), weighted by the student's own sampled episodes (``visited_*``), and all of
it for the run's freshly initialised ensemble (``chance_*``), the line a learned reward must
clear.
"""

from __future__ import annotations

import json
import sys
from typing import Any

from infodist.cli import Command, Option, checkpoint_option, description_of, env_option

COMMAND = Command(
    "python -m infodist.reward_quality",
    description_of(__doc__),
    [
        checkpoint_option("a checkpoint.pt of method=infodist"),
        env_option("env whose layouts are scored"),
        Option("layouts", int, 50, "fresh layouts, every state of each enumerated", minimum=1),
        Option("seed", int, 0, "layout stream", minimum=0),
        Option(
            "episodes", int, 4, "student episodes per layout for the visited_* scores", minimum=0
        ),
    ],
)


def measure_checkpoint(
    path: str, env_name: str | None, layouts: int, seed: int, episodes: int
) -> dict[str, Any]:
    # here, not at the top: the command refuses bad arguments before torch is imported
    from infodist.analysis.reward_probe import RewardQualityProbe
    from infodist.loop.checkpoint import load_checkpoint
    from infodist.loop.policy import model_from_checkpoint
    from infodist.methods.infodist.checkpoint import load_proximity_model, new_ensemble

    state = load_checkpoint(path)
    cfg = state["config"]
    learned = load_proximity_model(state, name=path)
    s = learned.settings
    lam, goal, discount = float(s.lam), s.goal_proximity, float(s.shaping_discount)
    env_name = env_name or cfg["env"]["name"]
    probe = RewardQualityProbe(
        env_name, layouts, seed, learned.full_grid, bool(cfg["env"]["full_obs"]), episodes
    )
    model = model_from_checkpoint(state)
    result: dict[str, Any] = {
        "checkpoint": path,
        "env": env_name,
        "layouts": layouts,
        "seed": seed,
        "frames": state.get("frames"),
        "states": sum(len(g) for g in probe.graphs),
    }
    result.update(probe.measure(learned.ensemble, lam, goal, model, discount))
    # The chance line: the run's own initial ensemble (the hook's seed offset).
    fresh = new_ensemble(s, learned.obs_shape, learned.seed)
    chance = probe.measure(fresh, lam, goal, model, discount)
    result.update({f"chance_{k}": v for k, v in chance.items()})
    return result


def main(argv: list[str] | None = None) -> int:
    def body(args: dict[str, str]) -> str:
        result = measure_checkpoint(
            args["checkpoint"],
            args.get("env"),
            args["layouts"],
            args["seed"],
            args["episodes"],
        )
        return json.dumps(
            {k: round(v, 4) if isinstance(v, float) else v for k, v in result.items()}
        )

    return COMMAND.run(argv, body)


if __name__ == "__main__":
    sys.exit(main())
