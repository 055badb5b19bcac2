"""The batched MiniGrid engine: N envs' grids as integer arrays, stepped with array ops.

The arrays are numpy's on the CPU and torch's on other devices (or when the step is
compiled): the code is written once against :mod:`infodist.envs.batched.arrays`, and what
the engine returns is always a torch tensor.

State (on ``device``): ``grid`` ``[N, W + 2p, H + 2p, 3]`` uint8, minigrid's encoding
indexed ``[env, x, y]`` as ``Grid.encode()``, padded with ``p = view - 1`` grey walls;
``contents`` the same shape, what each box holds (type 0: nothing); the agent's flat cell
(``x * stride + y`` in the padded grid), direction, carried object (and a carried box's
contents) and step count. :meth:`BatchedEngine.step` applies ``MiniGridEnv.step`` to every
env at once: only the cell in front of the agent can change, so one gather reads it, a few
``where``s compute its new code and the agent's, and one scatter writes it back. Envs whose
episode ended are reset in the same call from the
:class:`~infodist.envs.batched.layouts.LayoutStream`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from infodist.envs.batched import codes as c
from infodist.envs.batched.arrays import Array, array_ops
from infodist.envs.batched.layouts import Layouts, LayoutStream, PartitionedStream
from infodist.envs.batched.observe import ViewTables, egocentric, full_grid

VIEW_SIZE = 7


@dataclass
class StepResult:
    """One batched step: the terminal/next state's observations and the transition's
    ``reward`` (float32), ``terminated`` and ``truncated`` (bool), all ``[N]``-leading,
    ``reset`` (bool ``[N]``): the envs the engine reset after this step, and ``agent_cell``
    (int64 ``[N]``): the agent's flat padded cell after the step, before any reset. Torch
    tensors from :meth:`BatchedEngine.step`, the engine's own arrays from ``step_raw``."""

    observation: Any
    full: Any | None
    reward: Any
    terminated: Any
    truncated: Any
    reset: Any
    agent_cell: Any

    def map(self, convert: Callable[[Any], Any]) -> StepResult:
        """The same result with every array passed through ``convert``."""
        full = None if self.full is None else convert(self.full)
        return StepResult(
            convert(self.observation),
            full,
            convert(self.reward),
            convert(self.terminated),
            convert(self.truncated),
            convert(self.reset),
            convert(self.agent_cell),
        )


class BatchedEngine:
    """``num_envs`` envs of one task (its layouts from ``layouts``), on ``device``.

    The state lives in the arrays of ``array_backend`` (``infodist.envs.batched.arrays``:
    ``auto`` holds it in numpy on the CPU, in torch tensors elsewhere or when compiled);
    everything the engine returns is a torch tensor on ``device``.
    """

    def __init__(
        self,
        layouts: LayoutStream | PartitionedStream,
        num_envs: int,
        device: torch.device | str = "cpu",
        view: int = VIEW_SIZE,
        compile: bool = False,
        array_backend: str = "auto",
    ) -> None:
        self.layouts = layouts
        self.num_envs = n = num_envs
        self.device = device = torch.device(device)
        self.ops = ops = array_ops(array_backend, device, compiled=compile)
        self.width, self.height, self.max_steps = layouts.width, layouts.height, layouts.max_steps
        self.pad = pad = view - 1
        self.stride = stride = self.height + 2 * pad
        shape = (n, self.width + 2 * pad, stride, 3)
        self.cells_per_env = shape[1] * shape[2]
        # every env's cells in one flat array, env i's cell c at row i * cells_per_env + c,
        # and one more row (0, 0, 0): where the view takes its unseen cells from
        self.cells = ops.zeros((n * self.cells_per_env + 1, 3), "uint8")
        self.grid = self.cells[:-1].reshape(shape)  # a view sharing storage
        self.grid[:] = ops.constant(c.WALL_CODE, "uint8")
        self.contents = ops.zeros(shape, "uint8")
        self.content_cells = self.contents.reshape(-1, 3)  # a view
        self.agent_cell = ops.zeros((n,), "int64")
        self.agent_dir = ops.zeros((n,), "int64")
        self.carrying = ops.zeros((n, 3), "uint8")
        self.carried_contents = ops.zeros((n, 3), "uint8")
        self.step_count = ops.zeros((n,), "int64")
        # each env's off-path cells (flat padded, -1 padded) when its layouts carry them
        self.offpath: Array | None = None
        self.rows = ops.arange(n)
        self.row_base = self.rows * self.cells_per_env
        self.view = ViewTables(view, stride, ops)
        self.steps = ops.constant(c.direction_steps(stride), "int64")
        self.overlap = ops.constant(c.type_table(c.OVERLAP_TYPES), "bool")
        self.pickup = ops.constant(c.type_table(c.PICKUP_TYPES), "bool")
        self.empty = ops.constant(c.EMPTY_CODE, "uint8")
        self.nothing = ops.zeros((3,), "uint8")
        # compile: the transition and observation (every op but the resets, whose layouts
        # come from numpy) as one torch.compile'd graph: at 16 envs its ~70 small ops cost
        # more in dispatch than in arithmetic (docs/benchmarks.md)
        self.compiled = compile
        self._advance = torch.compile(self.advance, dynamic=False) if compile else self.advance

    # -- state ------------------------------------------------------------------------------
    def load(self, envs: torch.Tensor | np.ndarray, layouts: Layouts) -> None:
        """Put ``layouts`` (one per index in ``envs``) into those envs: a fresh episode."""
        ops, pad = self.ops, self.pad
        envs = ops.index(envs)
        inner = (slice(pad, pad + self.width), slice(pad, pad + self.height))
        self.grid[(envs, *inner)] = ops.from_host(layouts.grid)
        self.contents[(envs, *inner)] = ops.from_host(layouts.contents)
        agent = ops.from_host(layouts.agent)
        self.agent_cell[envs] = (agent[:, 0] + pad) * self.stride + agent[:, 1] + pad
        self.agent_dir[envs] = agent[:, 2]
        self.carrying[envs] = 0
        self.carried_contents[envs] = 0
        self.step_count[envs] = 0
        if layouts.offpath is not None:
            self._load_offpath(envs, ops.from_host(layouts.offpath))

    def _load_offpath(self, envs: Array, cells: Array) -> None:
        """Store the layouts' off-path cells (``x * H + y``) as flat padded cells."""
        if self.offpath is None:
            self.offpath = self.ops.full((self.num_envs, cells.shape[1]), -1, "int64")
        x, y = cells // self.height + self.pad, cells % self.height + self.pad
        self.offpath[envs] = self.ops.where(cells >= 0, x * self.stride + y, -1)

    def reset(self, envs: torch.Tensor | None = None) -> None:
        """Reset ``envs`` (indices; all when None) to the stream's next layouts, in index order."""
        rows = np.arange(self.num_envs) if envs is None else self.ops.index(envs)
        if len(rows):
            host = rows if isinstance(rows, np.ndarray) else rows.cpu().numpy()
            self.load(rows, self.layouts.take_for(host))

    def _out(self, x: Array) -> torch.Tensor:
        """An engine array as a torch tensor on the device (numpy's: sharing its memory)."""
        return self.ops.to_torch(x)

    @property
    def agent_xy(self) -> tuple[torch.Tensor, torch.Tensor]:
        """The agent's ``(x, y)`` in grid coordinates, ``[N]`` each."""
        cell = self.agent_cell
        return self._out(cell // self.stride - self.pad), self._out(cell % self.stride - self.pad)

    def inner_grid(self) -> torch.Tensor:
        """``Grid.encode()`` of every env, ``[N, W, H, 3]`` (a view)."""
        pad = self.pad
        return self._out(self.grid[:, pad : pad + self.width, pad : pad + self.height])

    # -- observations -------------------------------------------------------------------------
    def observe(self, envs: torch.Tensor | None = None) -> torch.Tensor:
        """``gen_obs()["image"]`` of ``envs`` (all when None), ``[k, 7, 7, 3]`` uint8."""
        return self._out(self.observe_raw(None if envs is None else self.ops.index(envs)))

    def observe_raw(self, envs: Array | None = None) -> Array:
        """:meth:`observe` in the engine's own arrays (``envs``: an index array of them)."""
        ops = self.ops
        if envs is None:
            index = self.row_base + self.agent_cell
            return egocentric(ops, self.cells, index, self.agent_dir, self.carrying, self.view)
        index = envs * self.cells_per_env + self.agent_cell[envs]
        dirs, held = self.agent_dir[envs], self.carrying[envs]
        return egocentric(ops, self.cells, index, dirs, held, self.view)

    def observe_full(self, envs: torch.Tensor | None = None) -> torch.Tensor:
        """``FullyObsWrapper``'s image of ``envs`` (all when None), ``[k, W, H, 3]`` uint8."""
        return self._out(self.observe_full_raw(None if envs is None else self.ops.index(envs)))

    def observe_full_raw(self, envs: Array | None = None) -> Array:
        """:meth:`observe_full` in the engine's own arrays."""
        pad = self.pad
        x, y = self.agent_cell // self.stride - pad, self.agent_cell % self.stride - pad
        grid = self.grid[:, pad : pad + self.width, pad : pad + self.height]
        d = self.agent_dir
        if envs is not None:
            grid, x, y, d = grid[envs], x[envs], y[envs], d[envs]
        return full_grid(self.ops, grid, x, y, d)

    # -- dynamics -----------------------------------------------------------------------------
    def step(
        self, actions: torch.Tensor | np.ndarray, full: bool = False, reset_done: bool = True
    ) -> StepResult:
        """``MiniGridEnv.step(actions[i])`` in every env i; then the envs that are done are
        reset to the stream's next layouts (their observations in the result stay the
        terminal ones; :meth:`observe` gives the fresh ones). ``reset_done=False`` leaves
        them in their terminal state (an evaluation that plays one episode per env)."""
        return self.step_raw(self.ops.index(actions), full, reset_done).map(self._out)

    def step_raw(self, actions: Array, full: bool = False, reset_done: bool = True) -> StepResult:
        """:meth:`step` in the engine's own arrays (``actions``: an int64 array of them)."""
        result = self._advance(actions, full)
        if reset_done:
            done = result.reset
            if bool(done.any()):
                self.reset(self.ops.nonzero(done))
        return result

    def advance(self, a: Array, full: bool = False) -> StepResult:
        """:meth:`step_raw` without the resets: every env's transition under int64 actions
        ``a`` and the observations of the states it leads to (``reset`` says which envs are
        done), in the engine's own arrays."""
        ops = self.ops
        self.step_count += 1
        front = self.agent_cell + self.steps[self.agent_dir]
        at = self.row_base + front
        cell = ops.rows(self.cells, at)  # [N, 3] uint8, a copy
        inside = ops.rows(self.content_cells, at)
        codes = ops.int64(cell)
        kind, color, state = codes[:, 0], codes[:, 1], codes[:, 2]
        carrying = self.carrying
        held = ops.int64(carrying[:, 0])
        hands_empty = held == c.NONE

        turn = ops.int64(a == c.RIGHT) - ops.int64(a == c.LEFT)
        self.agent_dir = (self.agent_dir + turn) % 4

        forward = a == c.FORWARD
        is_door = kind == c.DOOR
        can_enter = self.overlap[kind] | (is_door & (state == c.OPEN))
        self.agent_cell = ops.where(forward & can_enter, front, self.agent_cell)
        goal = forward & (kind == c.GOAL)
        terminated = goal | (forward & (kind == c.LAVA))

        pick = (a == c.PICKUP) & self.pickup[kind] & hands_empty
        drop = (a == c.DROP) & (kind == c.EMPTY) & ~hands_empty
        toggle = a == c.TOGGLE
        has_key = (held == c.KEY) & (ops.int64(carrying[:, 1]) == color)
        door_toggle = toggle & is_door & ((state != c.LOCKED) | has_key)
        box_toggle = toggle & (kind == c.BOX)

        new_cell = ops.copy(cell)
        # a toggled door: open -> closed (1), closed or unlocked -> open (0)
        new_cell[:, 2] = ops.where(door_toggle, ops.uint8(cell[:, 2] == c.OPEN), cell[:, 2])
        revealed = ops.where(inside[:, :1] == c.NONE, self.empty, inside)
        new_cell = ops.where(box_toggle[:, None], revealed, new_cell)
        new_cell = ops.where(pick[:, None], self.empty, new_cell)
        new_cell = ops.where(drop[:, None], carrying, new_cell)
        cleared = (pick | box_toggle)[:, None]
        new_inside = ops.where(drop[:, None], self.carried_contents, inside)
        new_inside = ops.where(cleared, self.nothing, new_inside)
        ops.put_rows(self.cells, at, new_cell)
        ops.put_rows(self.content_cells, at, new_inside)
        self.carrying = ops.where(
            pick[:, None], cell, ops.where(drop[:, None], self.nothing, carrying)
        )
        self.carried_contents = ops.where(
            pick[:, None], inside, ops.where(drop[:, None], self.nothing, self.carried_contents)
        )

        progress = ops.float64(self.step_count) / self.max_steps
        reward = ops.float32(ops.where(goal, 1 - 0.9 * progress, 0.0))
        truncated = self.step_count >= self.max_steps
        observation = self.observe_raw()
        full_image = self.observe_full_raw() if full else None
        done = terminated | truncated
        # a copy of the agent's cell: load() writes the reset envs in place
        agent_cell = ops.copy(self.agent_cell)
        return StepResult(observation, full_image, reward, terminated, truncated, done, agent_cell)
