"""Proximity labels from the student's pooled experience: shortest observed paths to the goal.

The paper labels a successful episode's states by their steps to *that episode's* goal and every
state of a failed episode 0, so a time-out one step short of the goal is labelled as far as a
state never near it, and a detour counts against every state before it. Pooling all episodes
into one graph (a node per distinct observation, an edge per observed transition) and
searching it backwards from the states that reached the goal gives each visited state the
fewest steps to the goal *along transitions the student has actually made*: an upper bound
on the true distance that tightens as experience accumulates, from the student's own data
and goal termination only (like search on the replay buffer, Eysenbach et al. 2019).

It is exact bookkeeping only where an observation identifies the state: the full grid does
(agent cell and heading, doors, carried object); the 7x7 view does not, so the hook accepts
this labelling only with the full-grid proximity.
"""

from __future__ import annotations

from collections import deque
from typing import Any

import numpy as np
import torch


class ExperienceGraph:
    """Up to ``capacity`` distinct states with their observed successors and goal flags."""

    def __init__(self, capacity: int, obs_shape: tuple[int, ...]) -> None:
        if capacity < 1:
            raise ValueError(f"capacity must be positive, got {capacity}")
        self.capacity = capacity
        self.obs = torch.zeros((capacity, *obs_shape), dtype=torch.uint8)
        self._ids: dict[bytes, int] = {}
        self._parents: list[set[int]] = []
        self._goal: set[int] = set()  # states from which one step reached the goal
        self._dist: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self._ids)

    def _node(self, state: torch.Tensor) -> int | None:
        key = state.numpy().tobytes()
        node = self._ids.get(key)
        if node is None and len(self._ids) < self.capacity:
            node = len(self._ids)
            self._ids[key] = node
            self.obs[node] = state
            self._parents.append(set())
        return node

    def add_episode(self, states: torch.Tensor, success: bool) -> None:
        """``states`` = ``s_0 .. s_T`` of a finished episode (the terminal observation last;
        for a success, ``s_T`` is the goal state and ``s_{T-1}`` one step from it)."""
        states = states.to(torch.uint8)
        last = len(states) - 1 if success else len(states)
        nodes = [self._node(s) for s in states[:last]]
        for a, b in zip(nodes[:-1], nodes[1:], strict=True):
            if a is not None and b is not None and a != b:
                self._parents[b].add(a)
        if success and nodes and nodes[-1] is not None:
            self._goal.add(nodes[-1])
        self._dist = None

    def distances(self) -> np.ndarray:
        """Per node, the fewest observed steps to the goal (1 for a state whose next step
        reached it); -1 where no observed path leads there."""
        if self._dist is None:
            dist = np.full(len(self), -1, dtype=np.int64)
            frontier = deque(sorted(self._goal))
            for node in frontier:
                dist[node] = 1
            while frontier:
                node = frontier.popleft()
                for parent in self._parents[node]:
                    if dist[parent] < 0:
                        dist[parent] = dist[node] + 1
                        frontier.append(parent)
            self._dist = dist
        return self._dist

    def counts(self) -> tuple[int, int]:
        """(states with an observed path to the goal, states without)."""
        reached = int((self.distances() >= 0).sum())
        return reached, len(self) - reached

    def sample(self, count: int, reached: bool, delta: float) -> tuple[torch.Tensor, torch.Tensor]:
        """``count`` distinct states (all if fewer) with a path to the goal (targets
        ``delta ** d``, the paper's ``delta ** (T - (t + 1))`` with ``d`` steps to go) or
        without one (targets 0), drawn from torch's global RNG."""
        dist = torch.from_numpy(self.distances())
        pool = torch.nonzero(dist >= 0 if reached else dist < 0).squeeze(1)
        rows = pool[torch.randperm(len(pool))[:count]]
        if reached:
            targets = torch.full((len(rows),), float(delta)).pow(dist[rows].float())
        else:
            targets = torch.zeros(len(rows))
        return self.obs[rows], targets

    def state_dict(self) -> dict[str, Any]:
        size = len(self)
        edges = [(p, c) for c, parents in enumerate(self._parents) for p in sorted(parents)]
        return {
            "obs": self.obs[:size].clone(),
            "edges": torch.tensor(edges, dtype=torch.int64).reshape(-1, 2),
            "goal": torch.tensor(sorted(self._goal), dtype=torch.int64),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        obs = state["obs"]
        self._ids, self._parents, self._goal = {}, [], set()
        for row in obs:
            self._node(row)
        for parent, child in state["edges"].tolist():
            self._parents[child].add(parent)
        self._goal = set(state["goal"].tolist())
        self._dist = None
