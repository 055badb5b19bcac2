"""Watch a policy: a GIF of its episodes on fresh layouts.

``python -m infodist.visualize checkpoint=PATH [env=NAME] [episodes=4] [seed=0]
[sample=false] [proximity=false] [fps=6] [backend=batched] out=episodes.gif``; or, for a run set,
``python -m infodist.visualize --best-of DIR [episodes=4] [out=DIR/report/gifs]``: one GIF per
(method, target), ``<method>-<target>.gif``, of its best transferred seed (highest final
success, then fewest frames to the threshold: ``infodist.runs.tables.best_transfer_runs``) on
the target, which ``python -m infodist.report DIR`` links when they are in its ``gifs/``.

Each frame is minigrid's own full-grid render (``render_mode="rgb_array"``, the agent's 7x7
view highlighted as minigrid draws it) with the episode, step, action and reward written
below it; an episode's last frame says success or failure. ``backend=batched`` (the default)
plays the episodes on the batched engine and draws its state with minigrid's renderer
(``infodist.envs.batched.render``), ``backend=gym`` on the gym env: the same frames, pixel for
pixel (``tests/test_batched_render.py``). ``sample=true`` samples actions instead of taking
the argmax. ``proximity=true`` (InfODist checkpoints) adds the learned proximity ``f`` of each
state and the step's informative reward ``f(s') - f(s) - lam U(s')``.
Layouts are the evaluation stream of ``seed`` (``infodist.loop.evaluation.episode_seeds``), so
episode k is the layout ``python -m infodist.evaluate`` scores as its k-th.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

from infodist.cli import Command, Option, UsageError, description_of, env_option
from infodist.config import ENV_BACKENDS
from infodist.runs.read import GIF_DIRNAME, REPORT_DIRNAME

COMMAND = Command(
    "python -m infodist.visualize",
    description_of(__doc__),
    [
        Option("checkpoint", str, help="the checkpoint.pt whose policy plays", metavar="PATH"),
        Option(
            "best_of",
            Path,
            help="instead of checkpoint: a run dir or multirun dir; one GIF of each (method, "
            "target)'s best transferred seed",
            metavar="DIR",
        ),
        Option(
            "out",
            str,
            help="the GIF to write (with best_of: the dir of the GIFs)",
            metavar="PATH",
            default_text=f"required with checkpoint; with best_of DIR/{REPORT_DIRNAME}/"
            f"{GIF_DIRNAME}",
        ),
        env_option("env to play"),
        Option("episodes", int, 4, "episodes per GIF", minimum=1),
        Option("seed", int, 0, "layout stream (and the sampling RNG)", minimum=0),
        Option("sample", bool, False, "sample actions instead of the argmax"),
        Option("proximity", bool, False, "overlay InfODist's learned f and informative reward"),
        Option("fps", int, 6, "frames per second", minimum=1),
        Option(
            "backend",
            str,
            "batched",
            "where the episodes play: the batched engine or the gym env (the same frames)",
            choices=ENV_BACKENDS,
        ),
    ],
)


def main(argv: list[str] | None = None) -> int:
    def body(args: dict[str, Any]) -> str:
        options = {k: args[k] for k in ("seed", "sample", "proximity", "fps", "backend")}
        if "best_of" in args:
            if "checkpoint" in args or "env" in args:
                raise UsageError("best_of=DIR picks its checkpoints and envs: drop checkpoint/env")
        elif "checkpoint" not in args:
            raise UsageError(f"missing checkpoint=PATH (or best_of=DIR); {COMMAND.usage()}")
        elif "out" not in args:
            raise UsageError(f"missing out=PATH (the GIF to write); {COMMAND.usage()}")
        # only now, with the arguments checked: a mistake is refused before torch is imported
        from infodist.episode_gifs import best_of_gifs, write_gif

        if "best_of" in args:
            root = args["best_of"]
            out = Path(args.get("out", root / REPORT_DIRNAME / GIF_DIRNAME))
            written = best_of_gifs(root, out, args["episodes"], **options)
            return "\n".join(f"wrote {path}" for path in written)
        out = write_gif(
            args["checkpoint"], Path(args["out"]), args.get("env"), args["episodes"], **options
        )
        return str(out)

    return COMMAND.run(argv, body)


if __name__ == "__main__":
    sys.exit(main())
