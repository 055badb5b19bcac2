"""A stacked population's collection on the batched engine: one engine holds every run's envs.

Run ``k`` owns envs ``[k N, (k + 1) N)`` of one ``BatchedMiniGridEnv`` of ``K N`` envs, whose
layouts come from run ``k``'s own stream (``PartitionedStream``, seeded as the run's solo
engine is), so per step the K runs cost one engine step and one stacked policy call. Each
run's action noise is drawn from its own torch stream with the shape its solo run draws;
a run collects the batch it collects alone (to float rounding of the stacked policy).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from contextlib import AbstractContextManager, ExitStack, contextmanager
from typing import Protocol

import torch
from tensordict import TensorDict

from infodist.envs.batched import PartitionedStream
from infodist.envs.batched.torchrl_env import BatchedMiniGridEnv
from infodist.loop.models import VALUE_KEY
from infodist.loop.rollout import act_and_value, assemble_batch
from infodist.loop.tensor_rollout import StepStack


class TorchStream(Protocol):
    def torch_only(self) -> AbstractContextManager[None]: ...

    def torch_generator(self) -> AbstractContextManager[torch.Generator]: ...


@contextmanager
def action_noise(
    streams: Sequence[TorchStream], race: torch.Tensor
) -> Iterator[Callable[[], None]]:
    """``draw()`` refills ``race[k]`` (the exponential race of the runs' action sampling) from
    run k's torch stream, for the steps of one collection. On the CPU each stream is held as
    a generator of its own for the whole block, which draws the same numbers as swapping it
    into torch's global generator around every draw at a third of the cost (23 against 48 us
    per step of 4 runs; docs/benchmarks.md, session 27). Elsewhere the draws stay under
    ``torch_only``, as before."""
    if race.device.type != "cpu":

        def draw_swapped() -> None:
            for k, stream in enumerate(streams):
                with stream.torch_only():
                    race[k].exponential_()

        yield draw_swapped
        return
    with ExitStack() as held:
        generators = [held.enter_context(stream.torch_generator()) for stream in streams]

        def draw() -> None:
            for k, generator in enumerate(generators):
                race[k].exponential_(generator=generator)

        yield draw


class BatchedPopulationRollout:
    """``rollout()`` -> one ``[N, steps]`` batch per run, collected in lockstep."""

    def __init__(
        self,
        env_name: str,
        seeds: Sequence[int],
        num_envs: int,
        steps: int,
        device: torch.device | str,
        full_obs: bool,
        compile: bool = False,
    ) -> None:
        self.k, self.n, self.steps = len(seeds), num_envs, steps
        layouts = PartitionedStream(env_name, list(seeds), num_envs)
        self.env = BatchedMiniGridEnv(
            env_name,
            self.k * num_envs,
            device=device,
            full_obs=full_obs,
            layouts=layouts,
            compile_step=compile,
        )
        self._current = self.env.reset_tensors()

    def _by_run(self, tensors: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        return {key: value.view(self.k, self.n, *value.shape[1:]) for key, value in tensors.items()}

    @torch.no_grad()
    def rollout(
        self,
        encoder,
        actor_head,
        streams: Sequence[TorchStream],
        num_actions: int,
        critic=None,
    ) -> list[TensorDict]:
        """``critic`` given: each batch also carries ``state_value`` (``Rollout``'s values)."""
        device = self.env.device
        # the env's entries [K * N, steps, ...] (viewed per run once, at the end); the
        # policy's [K, N, steps, ...]
        root, nxt, drawn = StepStack(time_dim=1), StepStack(time_dim=1), StepStack(time_dim=2)
        race = torch.empty(self.k, self.n, num_actions, device=device)
        with action_noise(streams, race) as draw_race:
            for _ in range(self.steps):
                current = self._current
                root.add(current)
                draw_race()
                obs = current["observation"]
                action, log_prob, value = act_and_value(
                    encoder, actor_head, critic, obs.view(self.k, self.n, *obs.shape[1:]), race
                )
                if value is not None:
                    drawn.add({VALUE_KEY: value})
                drawn.add({"action": action, "log_prob": log_prob})
                out = self.env.step_tensors(action.reshape(-1))
                nxt.add(out)
                self._current = self.env.reset_tensors(out["done"][:, 0])
        roots, nexts = self._by_run(root.stacked()), self._by_run(nxt.stacked())
        policy = drawn.stacked()
        return [
            assemble_batch(
                {key: value[k] for key, value in roots.items()},
                {key: value[k] for key, value in nexts.items()},
                policy["action"][k],
                policy["log_prob"][k],
                device,
                values=policy[VALUE_KEY][k] if VALUE_KEY in policy else None,
            )
            for k in range(self.k)
        ]

    def shutdown(self) -> None:
        self.env.close()
