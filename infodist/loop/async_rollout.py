"""Collection overlapped with the update: the next batch is collected by a policy one update old.

Opt-in (``async_collection=true``): it changes the algorithm. A worker process owns the envs
and a copy of the policy networks; while the learner runs PPO on batch ``k`` (collected with
the weights before update ``k - 1``), the worker collects batch ``k + 1`` with the weights
before update ``k``. PPO's ratio then starts at ``pi_new / pi_behaviour`` instead of 1 and the
clip bounds how far each update moves from the behaviour policy (the "policy lag" of
Sample Factory and APPO, here exactly one update). Values for GAE are recomputed by the
learner, so they are never stale. On a machine with a free core the iteration takes about
``max(collect, update)`` instead of their sum (docs/benchmarks.md); in a sweep that already
fills every core it gains nothing.

Deterministic: the worker samples actions from its own torch stream seeded from the run's
seed and update count, and waits for each batch's weights before collecting it. A resume
restarts the worker from the checkpoint's weights (the in-flight batch is discarded, never
counted).
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import traceback
from collections.abc import Iterator
from typing import Any

import numpy as np
import torch
from tensordict import TensorDict

from infodist.errors import ConfigError
from infodist.loop.models import make_actor_critic, policy_networks
from infodist.loop.rollout import FastRollout, steps_envs_in_process

#: Env options the worker rebuilds its ``MiniGridVecEnv`` from (all plain values).
EnvOptions = dict[str, Any]


def async_unsupported(cfg, hooks) -> str | None:
    """Why ``cfg`` cannot collect asynchronously, or None: the worker runs only the fast
    numpy loop on plain envs, so methods that act inside the env stay synchronous."""
    if not steps_envs_in_process(cfg):
        return "it needs fast_rollout=true, pipeline=false and num_workers=1"
    for hook in hooks:
        if hook.env_transforms() or hook.env_wrappers() or hook.env_info_keys():
            return (
                f"{type(hook).__name__} acts inside the env (a roll-in, a wrapper or info "
                "keys), which the collection worker does not run"
            )
    return None


def check_async(cfg, hooks) -> None:
    reason = async_unsupported(cfg, hooks)
    if reason is not None:
        raise ConfigError(
            f"async_collection=true cannot run method={cfg.method.name}: {reason}; "
            "use async_collection=false (the default)"
        )


def policy_weights(model) -> dict[str, np.ndarray]:
    """The acting networks' parameters as numpy copies (cheap to pickle through a pipe)."""
    encoder, head = policy_networks(model)
    weights = {f"encoder.{k}": v for k, v in encoder.state_dict().items()}
    weights.update({f"head.{k}": v for k, v in head.state_dict().items()})
    return {k: v.detach().numpy().copy() for k, v in weights.items()}


def load_policy_weights(model, weights: dict[str, np.ndarray]) -> None:
    encoder, head = policy_networks(model)
    for prefix, module in (("encoder.", encoder), ("head.", head)):
        own = {k.removeprefix(prefix): v for k, v in weights.items() if k.startswith(prefix)}
        module.load_state_dict({k: torch.from_numpy(v) for k, v in own.items()})


def collect_worker(conn, env_options: EnvOptions, obs_shape, num_actions, steps, seed) -> None:
    """The worker's loop: receive weights, collect one batch with them, send it back."""
    from infodist.envs.vector_env import MiniGridVecEnv

    try:
        torch.set_num_threads(1)
        torch.manual_seed(seed)
        env = MiniGridVecEnv(**env_options)
        model = make_actor_critic(tuple(obs_shape), num_actions)
        # the worker holds the policy's weights only: GAE computes the values
        rollout = FastRollout(env, model, env.num_envs * steps, total_frames=0, values=False)
        conn.send(("ready", None))
        while (weights := conn.recv()) is not None:
            load_policy_weights(model, weights)
            root, nxt, actions, log_probs = rollout.arrays()
            conn.send(("batch", (root, nxt, actions.numpy(), log_probs.numpy())))
        env.close()
    except Exception:  # reported to the learner, which raises it with the worker's traceback
        conn.send(("error", traceback.format_exc()))
    finally:
        conn.close()


class AsyncRollout:
    """Iterate over batches like ``FastRollout``; each is collected by the policy as it was
    one update before the learner receives it (the first by the starting weights)."""

    def __init__(
        self,
        env_options: EnvOptions,
        model,
        obs_shape: tuple[int, ...],
        frames_per_batch: int,
        total_frames: int,
        seed: int,
    ) -> None:
        self.model = model
        self.total_frames = total_frames
        self.steps = frames_per_batch // env_options["num_envs"]
        num_actions = policy_networks(model)[1][-1].out_features
        ctx = mp.get_context("spawn")  # no forked copy of the learner's threads and RNGs
        self.conn, child = ctx.Pipe()
        self.process = ctx.Process(
            target=collect_worker,
            args=(child, env_options, obs_shape, num_actions, self.steps, seed),
            daemon=True,
        )
        self.process.start()
        child.close()
        self._receive("ready")

    def _receive(self, expected: str):
        try:
            kind, payload = self.conn.recv()
        except EOFError:
            raise RuntimeError(
                f"the async collection worker died (exit code {self.process.exitcode})"
            ) from None
        if kind == "error":
            raise RuntimeError(f"the async collection worker failed:\n{payload}")
        assert kind == expected, (kind, expected)
        return payload

    def __iter__(self) -> Iterator[TensorDict]:
        collected = 0
        if self.total_frames <= 0:
            return
        self.conn.send(policy_weights(self.model))
        while collected < self.total_frames:
            root, nxt, actions, log_probs = self._receive("batch")
            collected += actions.size
            if collected < self.total_frames:
                # The next batch starts now, with the weights before this batch's update.
                self.conn.send(policy_weights(self.model))
            yield batch_from_arrays(root, nxt, actions, log_probs)

    def shutdown(self) -> None:
        if self.process.is_alive():
            with contextlib.suppress(BrokenPipeError, OSError):
                self.conn.send(None)
            self.process.join(timeout=10)
        if self.process.is_alive():
            self.process.terminate()
        self.conn.close()


def batch_from_arrays(root, nxt, actions, log_probs) -> TensorDict:
    """The ``[num_envs, steps]`` batch ``FastRollout.batch`` builds, from sent arrays."""
    return FastRollout.batch(root, nxt, torch.from_numpy(actions), torch.from_numpy(log_probs))
