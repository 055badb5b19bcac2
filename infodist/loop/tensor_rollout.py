"""Collection from a batched env with a tensor API, on the env's (and the policy's) device.

``FastRollout`` steps an env's numpy arrays; an env that holds every env's state as tensors
(``infodist.envs.batched``) hands its observations to the policy where they already are, so
this loop never leaves the device: per step one policy call on ``[N, ...]`` observations and
one ``step_tensors``; at the batch's end the per-step tensors are stacked into ``[N, steps]``
ones on the device, one TensorDict per batch. Actions are drawn as ``FastRollout`` draws
them (the exponential race, ``sample_categorical``), from the device's generator. A hook
that acts inside the env (JSRL's roll-in) does so through a :class:`TensorStep`, the
batched counterpart of its env transform.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

import torch
from tensordict import TensorDict

from infodist.loop.models import VALUE_KEY
from infodist.loop.rollout import Rollout, act_and_value, assemble_batch


class TensorEnv(Protocol):
    """What the loop needs of a batched env: ``reset_tensors(mask)`` returns every env's
    current observation entries (fresh ones where ``mask`` holds or an episode just ended),
    ``step_tensors(actions)`` the ``next`` entries, both ``[N, ...]`` tensors on ``device``.
    A tensor once returned is not modified in place afterwards (the loop keeps them until
    the batch is stacked: :class:`StepStack`)."""

    num_envs: int
    device: torch.device

    def reset_tensors(self, mask: torch.Tensor | None = None) -> dict[str, torch.Tensor]: ...

    def step_tensors(self, actions: torch.Tensor) -> dict[str, torch.Tensor]: ...

    def close(self) -> None: ...


class TensorStep(Protocol):
    """What a hook does inside the batched loop, per step: ``flags`` adds entries to the
    frame about to be acted on (collected as root keys), ``act`` may replace the actions the
    env executes (the collected action stays the policy's sample), ``observe`` sees the
    step's ``next`` entries before the done envs' fresh observations."""

    def flags(self, current: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]: ...

    def act(self, frame: dict[str, torch.Tensor], action: torch.Tensor) -> torch.Tensor: ...

    def observe(self, out: dict[str, torch.Tensor]) -> None: ...


class TensorRollout(Rollout):
    """``Rollout`` over a batched env's tensor API, on its device (module docstring)."""

    env: TensorEnv

    def __init__(self, *args, steps: Sequence[TensorStep] = (), **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.tensor_steps = tuple(steps)

    def _frame(self) -> dict[str, torch.Tensor]:
        """The current observation entries and every step's flags on them."""
        frame = dict(self._current)
        for step in self.tensor_steps:
            frame.update(step.flags(frame))
        return frame

    def _reset(self) -> dict[str, torch.Tensor]:
        return self.env.reset_tensors()

    @torch.no_grad()
    def rollout(self) -> TensorDict:
        root, nxt, drawn = StepStack(time_dim=1), StepStack(time_dim=1), StepStack(time_dim=1)
        for _ in range(self.steps):
            frame = self._frame()
            root.add(frame)
            action, log_prob, value = act_and_value(
                self.encoder, self.actor_head, self.critic, frame["observation"]
            )
            if value is not None:
                drawn.add({VALUE_KEY: value})
            drawn.add({"action": action, "log_prob": log_prob})
            executed = action
            for step in self.tensor_steps:
                executed = step.act(frame, executed)
            out = self.env.step_tensors(executed)
            for step in self.tensor_steps:
                step.observe(out)
            nxt.add(out)
            # the env has already reset the done envs: their fresh observations
            self._current = self.env.reset_tensors(out["done"][:, 0])
        policy = drawn.stacked()
        return assemble_batch(
            root.stacked(),
            nxt.stacked(),
            policy["action"],
            policy["log_prob"],
            self.env.device,
            values=policy.get(VALUE_KEY),
        )


class StepStack:
    """A batch's per-step tensors, kept as the env and the policy hand them out and stacked
    along ``time_dim`` once per batch: one stack per key per batch instead of a slice write
    per key per step (~13 writes a step in the default loop). It relies on the
    :class:`TensorEnv` contract: a tensor once returned is never modified in place."""

    def __init__(self, time_dim: int) -> None:
        self.time_dim = time_dim
        self._steps: dict[str, list[torch.Tensor]] = {}

    def add(self, tensors: dict[str, torch.Tensor]) -> None:
        for key, value in tensors.items():
            self._steps.setdefault(key, []).append(value)

    def stacked(self) -> dict[str, torch.Tensor]:
        return {key: torch.stack(values, self.time_dim) for key, values in self._steps.items()}
