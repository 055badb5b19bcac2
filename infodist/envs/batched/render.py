"""minigrid's own frames of the batched engine's envs, and episodes played one at a time.

``env.render()`` (``render_mode="rgb_array"``) draws the grid with minigrid's tiles, the agent's
triangle, and the cells of its 7x7 view highlighted (``MiniGridEnv.get_full_render``). The
engine holds the same state as arrays, so :func:`render_state` draws it with the same code: the
grid decoded with ``Grid.decode`` and drawn by ``Grid.render``; the highlighted cells are those
the agent's egocentric observation saw (a view cell is unseen exactly when its code is type 0,
as ``Grid.encode(vis_mask)`` writes it), mapped to world cells as ``get_full_render`` maps
them. ``tests/test_batched_render.py`` checks the frames pixel for pixel against gym's.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from minigrid.core.constants import DIR_TO_VEC, TILE_PIXELS
from minigrid.core.grid import Grid

from infodist.envs.batched.engine import BatchedEngine
from infodist.envs.batched.layouts import SeedListStream


def highlight_mask(view: np.ndarray, x: int, y: int, direction: int, width: int, height: int):
    """``get_full_render``'s highlight mask ``[W, H]``: the world cells the agent's view
    ``[V, V, 3]`` (its observation: unseen cells zero) shows."""
    size = view.shape[0]
    forward = np.asarray(DIR_TO_VEC[direction])
    right = np.array([-forward[1], forward[0]])
    top_left = np.array([x, y]) + forward * (size - 1) - right * (size // 2)
    i, j = np.nonzero(view[:, :, 0] != 0)  # view cell (i, j) seen
    cells = top_left - np.outer(j, forward) + np.outer(i, right)
    inside = (
        (cells[:, 0] >= 0) & (cells[:, 0] < width) & (cells[:, 1] >= 0) & (cells[:, 1] < height)
    )
    mask = np.zeros((width, height), dtype=bool)
    mask[cells[inside, 0], cells[inside, 1]] = True
    return mask


def render_state(
    grid: np.ndarray,
    x: int,
    y: int,
    direction: int,
    view: np.ndarray,
    tile_size: int = TILE_PIXELS,
) -> np.ndarray:
    """The frame ``env.render()`` draws of a state: ``grid`` ``[W, H, 3]`` (``Grid.encode()``),
    the agent at ``(x, y)`` facing ``direction``, ``view`` its observation (the highlight)."""
    decoded, _ = Grid.decode(np.asarray(grid))
    mask = highlight_mask(view, x, y, direction, decoded.width, decoded.height)
    return decoded.render(tile_size, (x, y), direction, highlight_mask=mask)


class EngineEpisodes:
    """Episodes on ``seeds``' layouts (in order), played one at a time on a one-env engine:
    the gym env's ``reset``/``step``/``render`` for a caller that plays an episode step by
    step (``infodist.visualize``)."""

    def __init__(
        self, name: str, seeds: Sequence[int], full_obs: bool = False, device: str = "cpu"
    ) -> None:
        self.engine = BatchedEngine(SeedListStream(name, list(seeds)), 1, device)
        self.full_obs = full_obs
        self.max_steps = self.engine.max_steps
        self._view: np.ndarray | None = None

    def reset(self) -> np.ndarray:
        """The next layout's first observation."""
        self.engine.reset()
        return self._observe()

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool]:
        """``(observation, reward, terminated, truncated)``; the episode's last state stays
        (no reset). The goal's reward in float64, ``1 - 0.9 t / T``, as minigrid computes it."""
        result = self.engine.step(torch.tensor([action]), reset_done=False)
        terminated, truncated = bool(result.terminated[0]), bool(result.truncated[0])
        reward = 0.0
        if float(result.reward[0]) > 0:
            reward = 1 - 0.9 * (int(self.engine.step_count[0]) / self.max_steps)
        return self._observe(), reward, terminated, truncated

    def _observe(self) -> np.ndarray:
        self._view = self.engine.observe()[0].cpu().numpy()
        return self.full_image() if self.full_obs else self._view

    def full_image(self) -> np.ndarray:
        """``FullyObsWrapper``'s image of the current state."""
        return self.engine.observe_full()[0].cpu().numpy()

    def render(self) -> np.ndarray:
        assert self._view is not None, "render() before reset()"
        x, y = (int(v[0]) for v in self.engine.agent_xy)
        grid = self.engine.inner_grid()[0].cpu().numpy()
        return render_state(grid, x, y, int(self.engine.agent_dir[0]), self._view)

    def close(self) -> None:
        self.engine.layouts.close()
