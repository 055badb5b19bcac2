"""Render one layout of every curriculum env to docs/envs/<name>.png with minigrid's renderer.

Usage: python -m scripts.render_envs [--seed 6] [--out docs/envs]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from PIL import Image

from infodist.envs import ENV_NAMES, make_env


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=6, help="layout seed")
    parser.add_argument("--out", type=Path, default=Path("docs/envs"), help="output folder")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    for name in ENV_NAMES:
        env = make_env(name, render_mode="rgb_array")
        env.reset(seed=args.seed)
        path = args.out / f"{name}.png"
        Image.fromarray(env.render()).save(path)
        print(path)


if __name__ == "__main__":
    main()
