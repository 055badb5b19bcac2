"""The GIF frames of a policy's episodes (``python -m infodist.visualize`` writes them).

Each frame is minigrid's own full-grid render with the episode, step, action and reward
written below it; the episodes play on the batched engine (drawn with minigrid's renderer,
``infodist.envs.batched.render``) or on the gym env, the same frames pixel for pixel.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch
from PIL import Image, ImageDraw

from infodist.cli import UsageError
from infodist.config import ENV_BACKENDS
from infodist.envs import make_env
from infodist.envs.batched.render import EngineEpisodes
from infodist.loop.checkpoint import load_checkpoint
from infodist.loop.evaluation import episode_seeds
from infodist.loop.models import policy_networks
from infodist.loop.policy import model_from_checkpoint
from infodist.runs.files import CHECKPOINT_NAME, SUMMARY_NAME
from infodist.runs.read import (
    NoRunsError,
    collect_runs,
    gif_name,
    note,
)
from infodist.runs.tables import best_transfer_runs

ACTION_NAMES = ("left", "right", "forward", "pickup", "drop", "toggle", "done")
CAPTION_HEIGHT = 36


def captioned(frame: np.ndarray, lines: list[str], colour: tuple[int, int, int]) -> Image.Image:
    """The render with a caption strip underneath (Pillow's default font)."""
    height, width = frame.shape[:2]
    image = Image.new("RGB", (width, height + CAPTION_HEIGHT), (20, 20, 20))
    image.paste(Image.fromarray(frame), (0, 0))
    draw = ImageDraw.Draw(image)
    for i, line in enumerate(lines):
        draw.text((4, height + 3 + 15 * i), line, fill=colour)
    return image


class ProximityOverlay:
    """``f`` and the informative reward of an InfODist checkpoint's ensemble."""

    def __init__(self, state: dict[str, Any], path: str) -> None:
        from infodist.methods.infodist.checkpoint import load_proximity_model

        learned = load_proximity_model(state, name=path)
        self.full_grid = learned.full_grid
        self.ensemble = learned.ensemble
        self.lam = float(learned.settings.lam)
        self.goal = learned.settings.goal_proximity

    @torch.no_grad()
    def score(self, env: EpisodeEnv, obs: np.ndarray) -> tuple[float, float]:
        view = env.full_image() if self.full_grid else obs
        pred = self.ensemble(torch.as_tensor(np.asarray(view)[None]))
        return float(self.ensemble.proximity_of(pred)[0]), float(
            self.ensemble.uncertainty_of(pred)[0]
        )


class GymEpisodes:
    """Episodes on ``seeds``' layouts (in order) on the gym env, the interface
    ``EngineEpisodes`` offers on the batched engine."""

    def __init__(self, name: str, seeds: list[int], full_obs: bool = False) -> None:
        self.env = make_env(name, full_obs=full_obs, render_mode="rgb_array")
        self.seeds = iter(seeds)
        self.max_steps = self.env.unwrapped.max_steps

    def reset(self) -> np.ndarray:
        return self.env.reset(seed=next(self.seeds))[0]

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool]:
        obs, reward, terminated, truncated, _ = self.env.step(action)
        return obs, float(reward), terminated, truncated

    def full_image(self) -> np.ndarray:
        return self.env.unwrapped.full_image()

    def render(self) -> np.ndarray:
        return self.env.render()

    def close(self) -> None:
        self.env.close()


EpisodeEnv = GymEpisodes | EngineEpisodes


def episode_frames(
    env: EpisodeEnv,
    model,
    episode: int,
    sample: bool,
    generator: torch.Generator,
    overlay: ProximityOverlay | None,
) -> list[Image.Image]:
    encoder, actor = policy_networks(model)
    obs = env.reset()
    f, _ = overlay.score(env, obs) if overlay else (0.0, 0.0)
    frames = [captioned(env.render(), [f"episode {episode}  step 0", ""], (230, 230, 230))]
    total = 0.0
    for step in range(1, env.max_steps + 1):
        with torch.no_grad():
            logits = actor(encoder(torch.as_tensor(np.asarray(obs)[None])))[0]
        if sample:
            action = int(torch.multinomial(logits.softmax(-1), 1, generator=generator))
        else:
            action = int(logits.argmax())
        obs, reward, terminated, truncated = env.step(action)
        total += reward
        line = f"episode {episode}  step {step}  {ACTION_NAMES[action]}  reward {reward:.2f}"
        detail = ""
        if overlay:
            f_next, u_next = overlay.score(env, obs)
            if terminated and reward > 0 and overlay.goal is not None:
                f_next = float(overlay.goal)
            informative = f_next - f - overlay.lam * u_next
            detail = f"f {f_next:.2f}  informative reward {informative:+.3f}"
            f = f_next
        colour = (230, 230, 230)
        if terminated or truncated:
            success = terminated and reward > 0
            detail = f"{'SUCCESS' if success else 'FAILURE'}  return {total:.2f}  {detail}"
            colour = (120, 230, 120) if success else (240, 110, 110)
        frames.append(captioned(env.render(), [line, detail], colour))
        if terminated or truncated:
            break
    return frames


def gif_frames(
    checkpoint: str,
    env_name: str | None = None,
    episodes: int = 4,
    seed: int = 0,
    sample: bool = False,
    proximity: bool = False,
    fps: int = 6,
    backend: str = "batched",
) -> list[Image.Image]:
    """The frames of :func:`write_gif`'s GIF."""
    if backend not in ENV_BACKENDS:
        raise UsageError(f"backend must be one of {', '.join(ENV_BACKENDS)}, got {backend!r}")
    state = load_checkpoint(checkpoint)
    cfg = state["config"]
    env_name = env_name or cfg["env"]["name"]
    model = model_from_checkpoint(state)
    overlay = ProximityOverlay(state, checkpoint) if proximity else None
    seeds = episode_seeds(seed, episodes)
    play = EngineEpisodes if backend == "batched" else GymEpisodes
    env = play(env_name, seeds, full_obs=cfg["env"]["full_obs"])
    generator = torch.Generator().manual_seed(seed)
    frames: list[Image.Image] = []
    try:
        for k in range(episodes):
            frames += episode_frames(env, model, k, sample, generator, overlay)
            frames += [frames[-1]] * max(1, fps // 2)  # hold the outcome for half a second
    finally:
        env.close()
    return frames


def write_gif(
    checkpoint: str, out: Path, env_name: str | None = None, episodes: int = 4, **options: Any
) -> Path:
    """A GIF of ``episodes`` episodes of the checkpoint's policy (``options``: those of
    :func:`gif_frames`)."""
    frames = gif_frames(checkpoint, env_name, episodes, **options)
    fps = options.get("fps", 6)
    out.parent.mkdir(parents=True, exist_ok=True)
    frames[0].save(out, save_all=True, append_images=frames[1:], duration=int(1000 / fps), loop=0)
    return out


def best_of_gifs(root: Path, out: Path, episodes: int, **options: Any) -> list[Path]:
    """``out/<method>-<target>.gif`` for each (method, target) under ``root``: its best
    transferred seed's policy on the target (``write_gif``'s ``options``: seed, sample, ...)."""
    runs = collect_runs(root)
    if not runs:
        raise NoRunsError(f"no runs ({SUMMARY_NAME}) found under {root}")
    written = []
    for (method, env), run in best_transfer_runs(runs).items():
        checkpoint = run.path / CHECKPOINT_NAME
        if not checkpoint.exists():
            note(f"{method} on {env}: seed {run.seed} has no {CHECKPOINT_NAME}, skipping its GIF")
            continue
        written.append(
            write_gif(str(checkpoint), out / gif_name(method, env), env, episodes, **options)
        )
    return written
