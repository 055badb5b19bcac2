"""Fitting InfODist's proximity ensemble: pre-training on demonstrations, then online rounds
on the student's own states (the paper's loss, or bootstrapped transitions).

:class:`ProximityTrainer` owns the ensemble's optimiser, the demonstrations and the student's
labelled states (success and failure buffers, or the experience graph, and the transition
buffer of ``proximity_loss=bootstrap``). It knows no TorchRL batch and no training loop:
``infodist.methods.infodist.hook`` feeds it episodes and calls its rounds.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict

from infodist.loop.flat_adam import FlatAdam
from infodist.methods.infodist.buffers import StateBuffer, TransitionBuffer
from infodist.methods.infodist.demonstrations import demonstration_targets
from infodist.methods.infodist.ensemble import ProximityEnsemble
from infodist.methods.infodist.episodes import Episode
from infodist.methods.infodist.experience_graph import ExperienceGraph
from infodist.methods.infodist.losses import ensemble_mse, expectile_loss, members_mse, paired_mse
from infodist.methods.infodist.settings import InfODistSettings
from infodist.methods.infodist.targets import (
    bootstrap_targets,
    failure_targets,
    hindsight_targets,
    proximity_targets,
)


def make_proximity_optimizer(ensemble: ProximityEnsemble, lr: float = 1e-3) -> torch.optim.Adam:
    # foreach on one flat buffer (FlatAdam): the same update bit for bit as the per-tensor
    # loop, in far fewer kernels for the ensemble's K x 10 parameter tensors.
    return FlatAdam(ensemble.parameters(), lr=lr, foreach=True)


class ProximityTrainer:
    """The ensemble's optimiser, demonstrations and student buffers, and its training rounds."""

    def __init__(
        self,
        settings: InfODistSettings,
        ensemble: ProximityEnsemble,
        obs_shape: tuple[int, int, int],
    ) -> None:
        s = settings
        self.settings = s
        self.ensemble = ensemble
        self.optimizer = make_proximity_optimizer(ensemble, s.proximity_lr)
        graph = s.student_labels == "graph"
        self.graph = ExperienceGraph(s.buffer_size, obs_shape) if graph else None
        self.success_buffer = StateBuffer(1 if graph else s.buffer_size, obs_shape)
        self.failure_buffer = StateBuffer(1 if graph else s.buffer_size, obs_shape)
        self.transitions = (
            TransitionBuffer(s.buffer_size, obs_shape) if s.proximity_loss == "bootstrap" else None
        )
        self.demos: TensorDict | None = None
        self.demo_targets: torch.Tensor | None = None

    def set_demonstrations(self, demos: TensorDict) -> None:
        """The expert states pre-training fits and every online round mixes in."""
        self.demos = demos
        self.demo_targets = demonstration_targets(demos, self.settings.delta)

    def _step(self, loss: torch.Tensor) -> None:
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self.optimizer.step()

    def pretrain(self) -> float:
        """``pretrain_epochs`` passes over the demonstrations; returns the last epoch's loss."""
        assert self.demos is not None and self.demo_targets is not None
        obs = self.demos.get("observation")
        epoch_loss = float("nan")
        for _ in range(self.settings.pretrain_epochs):
            order = torch.randperm(len(obs))
            losses = []
            for rows in order.split(self.settings.proximity_batch_size):
                loss = ensemble_mse(self.ensemble, obs[rows], self.demo_targets[rows])
                self._step(loss)
                losses.append(loss.item())
            epoch_loss = sum(losses) / len(losses)
        return epoch_loss

    def add_episode(self, episode: Episode) -> None:
        """A finished student episode: a success with its discounted targets, a failure with
        0 (or, with graph labels, into the experience graph; with the bootstrapped loss, its
        transitions too)."""
        length = len(episode.states)
        if self.graph is not None:
            self.graph.add_episode(episode.states, episode.success)
            return
        if self.transitions is not None:
            self.transitions.add_episode(episode.states, episode.success, episode.terminated)
        if episode.success and self.settings.success_labels == "hindsight":
            self.success_buffer.add(
                episode.states, hindsight_targets(episode.states, self.settings.delta)
            )
        elif episode.success:
            self.success_buffer.add(episode.states, proximity_targets(length, self.settings.delta))
        else:
            self.failure_buffer.add(episode.states, failure_targets(length))

    def student_counts(self) -> tuple[int, int]:
        """How many of the student's states carry a proximity target, and how many a 0."""
        if self.graph is not None:
            return self.graph.counts()
        return len(self.success_buffer), len(self.failure_buffer)

    def sample_student(self, count: int, success: bool) -> tuple[torch.Tensor, torch.Tensor]:
        """``count`` of the student's states with their targets: from a success (or, with
        graph labels, with an observed path to the goal) or from a failure (none)."""
        if self.graph is not None:
            return self.graph.sample(count, reached=success, delta=self.settings.delta)
        buffer = self.success_buffer if success else self.failure_buffer
        return buffer.sample(count)

    def sample_success(self, count: int) -> tuple[torch.Tensor, torch.Tensor]:
        """Student successes and demonstrations mixed ``agent_success_fraction`` : rest.

        Demonstrations fill whatever the student's buffer cannot (all of it at first).
        """
        assert self.demos is not None and self.demo_targets is not None
        from_agent = min(
            round(count * self.settings.agent_success_fraction), self.student_counts()[0]
        )
        agent_obs, agent_targets = self.sample_student(from_agent, success=True)
        from_demos = count - len(agent_obs)
        if from_demos <= len(self.demo_targets):
            rows = torch.randperm(len(self.demo_targets))[:from_demos]
        else:
            rows = torch.randint(len(self.demo_targets), (from_demos,))
        obs = torch.cat([agent_obs, self.demos.get("observation")[rows]])
        return obs, torch.cat([agent_targets, self.demo_targets[rows]])

    def update_proximity(self) -> dict[str, float]:
        """One online round: fresh success and failure samples, ``proximity_epochs`` passes."""
        if self.transitions is not None:
            return self.update_bootstrapped()
        success_obs, success_targets = self.sample_success(self.settings.proximity_samples)
        failure_obs, failure_targets_ = self.sample_student(
            self.settings.proximity_samples, success=False
        )

        def pair_loss(s_rows: torch.Tensor, f_rows: torch.Tensor):
            return paired_mse(
                self.ensemble,
                (success_obs[s_rows], success_targets[s_rows]),
                (failure_obs[f_rows], failure_targets_[f_rows]),
            )

        return self._paired_rounds(len(success_obs), len(failure_obs), pair_loss, "failure")

    def update_bootstrapped(self) -> dict[str, float]:
        """``proximity_loss=bootstrap``: successes and demonstrations regress to their
        discounted targets, the student's transitions to ``delta`` times the proximity of the
        state that followed (an upper expectile), instead of failures to 0."""
        assert self.transitions is not None
        success_obs, success_targets = self.sample_success(self.settings.proximity_samples)
        obs, next_obs, kinds = self.transitions.sample(self.settings.proximity_samples)
        goal = 1.0 if self.settings.goal_proximity is None else float(self.settings.goal_proximity)

        def pair_loss(s_rows: torch.Tensor, t_rows: torch.Tensor):
            targets = bootstrap_targets(
                self.ensemble, next_obs[t_rows], kinds[t_rows], self.settings.delta, goal
            )
            predictions = self.ensemble(torch.cat([success_obs[s_rows], obs[t_rows]]))
            split = len(s_rows)
            success_loss = members_mse(predictions[:, :split], success_targets[s_rows])
            bootstrap_loss = expectile_loss(
                predictions[:, split:], targets, self.settings.expectile
            )
            return success_loss, bootstrap_loss, predictions

        metrics = self._paired_rounds(
            len(success_obs), len(obs), pair_loss, "bootstrap", f_name="student"
        )
        metrics["proximity/transitions"] = len(self.transitions)
        return metrics

    def _paired_rounds(
        self, n_success: int, n_other: int, pair_loss, other: str, f_name: str | None = None
    ) -> dict[str, float]:
        """``proximity_epochs`` passes over paired minibatches of the round's success samples
        and its other samples (failures, or the student's transitions); ``pair_loss(s_rows,
        o_rows)`` gives both losses and the ensemble's predictions on the two, successes
        first. Logs the per-step mean losses and the mean proximity given to each side."""
        totals = {"loss": 0.0, "loss_success": 0.0, f"loss_{other}": 0.0}
        f_success, f_other = [], []
        steps = 0
        for _ in range(self.settings.proximity_epochs):
            success_rows = torch.randperm(n_success).split(self.settings.proximity_batch_size)
            other_rows = torch.randperm(n_other).split(self.settings.proximity_batch_size)
            for s_rows, o_rows in zip(success_rows, other_rows, strict=False):
                success_loss, other_loss, predictions = pair_loss(s_rows, o_rows)
                self._step(success_loss + other_loss)
                f = ProximityEnsemble.proximity_of(predictions.detach())
                f_success.append(f[: len(s_rows)])
                f_other.append(f[len(s_rows) :])
                totals["loss_success"] += success_loss.item()
                totals[f"loss_{other}"] += other_loss.item()
                totals["loss"] += success_loss.item() + other_loss.item()
                steps += 1
        metrics = {f"proximity/{k}": v / max(steps, 1) for k, v in totals.items()}
        # The mean proximity the ensemble gave the round's samples, as it trained on them.
        metrics["proximity/f_success"] = float(torch.cat(f_success).mean())
        metrics[f"proximity/f_{f_name or other}"] = float(torch.cat(f_other).mean())
        return metrics
