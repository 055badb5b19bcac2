"""The batched MiniGrid engine: N envs' grids as integer tensors, stepped with tensor ops.

State (on ``device``): ``grid`` ``[N, W + 2p, H + 2p, 3]`` uint8, minigrid's encoding indexed
``[env, x, y]`` as ``Grid.encode()``, padded with ``p = view - 1`` grey walls; ``contents``
the same shape, what each box holds (type 0: nothing); the agent's flat cell (``x * stride +
y`` in the padded grid), direction, carried object (and a carried box's contents) and step
count. :meth:`BatchedEngine.step` applies ``MiniGridEnv.step`` to every env at once: only the
cell in front of the agent can change, so one gather reads it, a few ``where``s compute its new
code and the agent's, and one scatter writes it back. Envs whose episode ended are reset in the
same call from the :class:`~infodist.envs.batched.layouts.LayoutStream`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from infodist.envs.batched import codes as c
from infodist.envs.batched.layouts import Layouts, LayoutStream, PartitionedStream
from infodist.envs.batched.observe import ViewTables, egocentric, full_grid

VIEW_SIZE = 7


@dataclass
class StepResult:
    """One batched step: the terminal/next state's observations and the transition's
    ``reward`` (float32), ``terminated`` and ``truncated`` (bool), all ``[N]``-leading,
    ``reset`` (bool ``[N]``): the envs the engine reset after this step, and ``agent_cell``
    (int64 ``[N]``): the agent's flat padded cell after the step, before any reset."""

    observation: torch.Tensor
    full: torch.Tensor | None
    reward: torch.Tensor
    terminated: torch.Tensor
    truncated: torch.Tensor
    reset: torch.Tensor
    agent_cell: torch.Tensor


class BatchedEngine:
    """``num_envs`` envs of one task (its layouts from ``layouts``), on ``device``."""

    def __init__(
        self,
        layouts: LayoutStream | PartitionedStream,
        num_envs: int,
        device: torch.device | str = "cpu",
        view: int = VIEW_SIZE,
        compile: bool = False,
    ) -> None:
        self.layouts = layouts
        self.num_envs = n = num_envs
        self.device = device = torch.device(device)
        self.width, self.height, self.max_steps = layouts.width, layouts.height, layouts.max_steps
        self.pad = pad = view - 1
        self.stride = stride = self.height + 2 * pad
        shape = (n, self.width + 2 * pad, stride, 3)
        self.cells_per_env = shape[1] * shape[2]
        # every env's cells in one flat array, env i's cell c at row i * cells_per_env + c,
        # and one more row (0, 0, 0): where the view takes its unseen cells from
        self.cells = torch.zeros(n * self.cells_per_env + 1, 3, dtype=torch.uint8, device=device)
        self.grid = self.cells[:-1].view(shape)  # a view sharing storage
        self.grid[:] = torch.tensor(c.WALL_CODE, dtype=torch.uint8, device=device)
        self.contents = torch.zeros(shape, dtype=torch.uint8, device=device)
        self.content_cells = self.contents.view(-1, 3)
        self.agent_cell = torch.zeros(n, dtype=torch.int64, device=device)
        self.agent_dir = torch.zeros(n, dtype=torch.int64, device=device)
        self.carrying = torch.zeros(n, 3, dtype=torch.uint8, device=device)
        self.carried_contents = torch.zeros(n, 3, dtype=torch.uint8, device=device)
        self.step_count = torch.zeros(n, dtype=torch.int64, device=device)
        # each env's off-path cells (flat padded, -1 padded) when its layouts carry them
        self.offpath: torch.Tensor | None = None
        self.rows = torch.arange(n, device=device)
        self.row_base = self.rows * self.cells_per_env
        self.view = ViewTables(view, stride, device)
        self.steps = c.direction_steps(stride, device)
        self.overlap = c.type_table(c.OVERLAP_TYPES, device)
        self.pickup = c.type_table(c.PICKUP_TYPES, device)
        self.empty = torch.tensor(c.EMPTY_CODE, dtype=torch.uint8, device=device)
        self.nothing = torch.zeros(3, dtype=torch.uint8, device=device)
        # compile: the transition and observation (every op but the resets, whose layouts
        # come from numpy) as one torch.compile'd graph: at 16 envs its ~70 small ops cost
        # more in dispatch than in arithmetic (docs/benchmarks.md)
        self.compiled = compile
        self._advance = torch.compile(self.advance, dynamic=False) if compile else self.advance

    # -- state ------------------------------------------------------------------------------
    def load(self, envs: torch.Tensor, layouts: Layouts) -> None:
        """Put ``layouts`` (one per index in ``envs``) into those envs: a fresh episode."""
        d, pad = self.device, self.pad
        envs = envs.to(d)
        inner = (slice(pad, pad + self.width), slice(pad, pad + self.height))
        self.grid[(envs, *inner)] = torch.from_numpy(layouts.grid).to(d)
        self.contents[(envs, *inner)] = torch.from_numpy(layouts.contents).to(d)
        agent = torch.from_numpy(layouts.agent).to(d)
        self.agent_cell[envs] = (agent[:, 0] + pad) * self.stride + agent[:, 1] + pad
        self.agent_dir[envs] = agent[:, 2]
        self.carrying[envs] = 0
        self.carried_contents[envs] = 0
        self.step_count[envs] = 0
        if layouts.offpath is not None:
            self._load_offpath(envs, torch.from_numpy(layouts.offpath).to(d))

    def _load_offpath(self, envs: torch.Tensor, cells: torch.Tensor) -> None:
        """Store the layouts' off-path cells (``x * H + y``) as flat padded cells."""
        if self.offpath is None:
            shape = (self.num_envs, cells.shape[1])
            self.offpath = torch.full(shape, -1, dtype=torch.int64, device=self.device)
        x, y = cells // self.height + self.pad, cells % self.height + self.pad
        self.offpath[envs] = torch.where(cells >= 0, x * self.stride + y, -1)

    def reset(self, envs: torch.Tensor | None = None) -> None:
        """Reset ``envs`` (indices; all when None) to the stream's next layouts, in index order."""
        if envs is None:
            envs = self.rows
        envs = envs.to(self.device)
        if len(envs):
            self.load(envs, self.layouts.take_for(envs.cpu().numpy()))

    @property
    def agent_xy(self) -> tuple[torch.Tensor, torch.Tensor]:
        """The agent's ``(x, y)`` in grid coordinates, ``[N]`` each."""
        return self.agent_cell // self.stride - self.pad, self.agent_cell % self.stride - self.pad

    def inner_grid(self) -> torch.Tensor:
        """``Grid.encode()`` of every env, ``[N, W, H, 3]`` (a view)."""
        pad = self.pad
        return self.grid[:, pad : pad + self.width, pad : pad + self.height]

    # -- observations -------------------------------------------------------------------------
    def observe(self, envs: torch.Tensor | None = None) -> torch.Tensor:
        """``gen_obs()["image"]`` of ``envs`` (all when None), ``[k, 7, 7, 3]`` uint8."""
        if envs is None:
            index = self.row_base + self.agent_cell
            return egocentric(self.cells, index, self.agent_dir, self.carrying, self.view)
        index = envs * self.cells_per_env + self.agent_cell[envs]
        return egocentric(self.cells, index, self.agent_dir[envs], self.carrying[envs], self.view)

    def observe_full(self, envs: torch.Tensor | None = None) -> torch.Tensor:
        """``FullyObsWrapper``'s image of ``envs`` (all when None), ``[k, W, H, 3]`` uint8."""
        x, y = self.agent_xy
        grid, d = self.inner_grid(), self.agent_dir
        if envs is not None:
            grid, x, y, d = grid[envs], x[envs], y[envs], d[envs]
        return full_grid(grid, x, y, d)

    # -- dynamics -----------------------------------------------------------------------------
    def step(
        self, actions: torch.Tensor | np.ndarray, full: bool = False, reset_done: bool = True
    ) -> StepResult:
        """``MiniGridEnv.step(actions[i])`` in every env i; then the envs that are done are
        reset to the stream's next layouts (their observations in the result stay the
        terminal ones; :meth:`observe` gives the fresh ones). ``reset_done=False`` leaves
        them in their terminal state (an evaluation that plays one episode per env)."""
        a = torch.as_tensor(actions, device=self.device).long()
        result = self._advance(a, full)
        if reset_done:
            self.reset(result.reset.nonzero().view(-1))
        return result

    def advance(self, a: torch.Tensor, full: bool = False) -> StepResult:
        """:meth:`step` without the resets: every env's transition under int64 actions
        ``a`` and the observations of the states it leads to (``reset`` says which envs are
        done)."""
        self.step_count += 1
        front = self.agent_cell + self.steps[self.agent_dir]
        at = self.row_base + front
        cell = self.cells.index_select(0, at)  # [N, 3] uint8, a copy
        inside = self.content_cells.index_select(0, at)
        kind, color, state = cell.long().unbind(-1)
        carrying = self.carrying
        held = carrying[:, 0].long()
        hands_empty = held == c.NONE

        turn = (a == c.RIGHT).long() - (a == c.LEFT).long()
        self.agent_dir = (self.agent_dir + turn) % 4

        forward = a == c.FORWARD
        is_door = kind == c.DOOR
        can_enter = self.overlap[kind] | (is_door & (state == c.OPEN))
        self.agent_cell = torch.where(forward & can_enter, front, self.agent_cell)
        goal = forward & (kind == c.GOAL)
        terminated = goal | (forward & (kind == c.LAVA))

        pick = (a == c.PICKUP) & self.pickup[kind] & hands_empty
        drop = (a == c.DROP) & (kind == c.EMPTY) & ~hands_empty
        toggle = a == c.TOGGLE
        has_key = (held == c.KEY) & (carrying[:, 1].long() == color)
        door_toggle = toggle & is_door & ((state != c.LOCKED) | has_key)
        box_toggle = toggle & (kind == c.BOX)

        new_cell = cell.clone()
        # a toggled door: open -> closed (1), closed or unlocked -> open (0)
        new_cell[:, 2] = torch.where(door_toggle, cell[:, 2] == c.OPEN, cell[:, 2])
        revealed = torch.where(inside[:, :1] == c.NONE, self.empty, inside)
        new_cell = torch.where(box_toggle[:, None], revealed, new_cell)
        new_cell = torch.where(pick[:, None], self.empty, new_cell)
        new_cell = torch.where(drop[:, None], carrying, new_cell)
        cleared = (pick | box_toggle)[:, None]
        new_inside = torch.where(drop[:, None], self.carried_contents, inside)
        new_inside = torch.where(cleared, self.nothing, new_inside)
        self.cells.index_copy_(0, at, new_cell)
        self.content_cells.index_copy_(0, at, new_inside)
        self.carrying = torch.where(pick[:, None], cell, torch.where(drop[:, None], 0, carrying))
        self.carried_contents = torch.where(
            pick[:, None], inside, torch.where(drop[:, None], 0, self.carried_contents)
        )

        progress = self.step_count.to(torch.float64) / self.max_steps
        reward = torch.where(goal, 1 - 0.9 * progress, 0.0).to(torch.float32)
        truncated = self.step_count >= self.max_steps
        observation = self.observe()
        full_image = self.observe_full() if full else None
        done = terminated | truncated
        agent_cell = self.agent_cell.clone()  # load() writes the reset envs in place
        return StepResult(observation, full_image, reward, terminated, truncated, done, agent_cell)
