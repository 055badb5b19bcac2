"""GAE with the critic called once per batch, plainly, instead of under ``torch.vmap``.

TorchRL 0.15's ``GAE(value_network=..., shifted=False)`` evaluates the critic under
``torch.vmap`` over a ``[2, ...]`` stack of the batch and its ``next`` states: on CPU the
mapped call costs about twice a plain one. In a collected batch, ``s'_t`` *is* ``s_{t+1}``
unless the episode ended at ``t`` (then ``s'_t`` is its terminal state) or ``t`` is the last
step, so ``V(s'_t)`` is ``V(s_{t+1})`` everywhere else. :class:`CollectedBatchGAE` evaluates
the critic on the batch's states, and on ``s'_t`` only at those ends; then TorchRL's GAE
(``value_network=None``) reads both values off the batch. When a batch does not have that
structure (a hook rewrote an observation, a hand-built batch) the critic runs on every
``s'_t`` instead; either way the values are the critic's on exactly ``s_t`` and ``s'_t``,
equal to the vmapped GAE's up to the float rounding of a matrix product over another number
of rows (``tests/test_advantage.py``).

A batch collected by this project's loops already carries ``V(s_t)`` (``state_value``,
computed beside the policy from the same embedding: ``infodist.loop.rollout.Rollout``), so
the critic runs on the episode ends' ``s'_t`` only: the encoder's pass over the whole batch,
~7% of a default iteration, is gone. The collected values are used only where the batch
shows the structure above; a transform that rewrites observations must drop them.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.objectives.value import GAE

from infodist.loop.models import VALUE_KEY


class CollectedBatchGAE(GAE):
    """TorchRL's ``GAE`` (bootstrapping on ``V(s')``, shifted=False) fed by one critic
    pass over ``s_t`` and the ``s'_t`` that are not ``s_{t+1}`` (module docstring)."""

    def __init__(
        self, critic: TensorDictModuleBase, gamma: float, lmbda: float, run_dims: int = 0
    ) -> None:
        """``run_dims``: leading batch dims the critic maps copy by copy (a stacked
        population's runs: 1), kept whole when it is called on a subset of steps."""
        super().__init__(
            gamma=gamma, lmbda=lmbda, value_network=None, average_gae=False, shifted=False
        )
        # Not a registered submodule: the critic's parameters belong to the model (as with
        # TorchRL's own value_network), so checkpoints and optimisers see them once.
        self.__dict__["critic"] = critic
        self.run_dims = run_dims

    def forward(self, tensordict: TensorDictBase, **kwargs) -> TensorDictBase:  # type: ignore[override]
        with torch.no_grad():
            value, next_value = self._values(tensordict, list(self.critic.in_keys))
        tensordict.set(VALUE_KEY, value)
        tensordict.set(("next", VALUE_KEY), next_value)
        return super().forward(tensordict, **kwargs)

    def _values(self, batch: TensorDictBase, keys: list) -> tuple[torch.Tensor, torch.Tensor]:
        """``V(s_t)`` and ``V(s'_t)`` for every step, from one critic call over the states and
        the ``s'_t`` that are not ``s_{t+1}`` (all of them when the batch does not show it)."""
        r, time = self.run_dims, batch.ndim - 1
        steps = batch.shape[time]
        after = batch.get("next")
        # where s'_t may differ from s_{t+1}: episode ends and the last step
        ends = after.get("done").reshape(batch.shape).clone()
        ends.select(time, steps - 1).fill_(True)
        runs = batch.shape[:r]
        if continues(batch, ends, keys):
            # the steps where any run's episode ended, for all runs (V(s'_t) is right anyway)
            wanted = ends.flatten(0, r - 1).any(0) if r else ends
            where = (slice(None),) * r + wanted.nonzero(as_tuple=True)
            extra = after.select(*keys)[where]
            collected = batch.get(VALUE_KEY, None)
            if collected is not None:
                next_value = collected.roll(-1, dims=time)
                next_value[where] = self.critic(extra).get(VALUE_KEY)
                return collected, next_value
        else:
            where, extra = None, after.select(*keys).reshape(*runs, -1)
        states = batch.select(*keys).reshape(*runs, -1)
        values = self.critic(torch.cat([states, extra], r)).get(VALUE_KEY)
        own, other = values.split([states.shape[r], extra.shape[r]], dim=r)
        value = own.reshape(*batch.shape, -1)
        if where is None:
            return value, other.reshape(*batch.shape, -1)
        next_value = value.roll(-1, dims=time)
        next_value[where] = other
        return value, next_value


def continues(batch: TensorDictBase, ends: torch.Tensor, keys: list) -> bool:
    """Whether every ``next`` entry of ``keys`` at step ``t`` equals the entry at ``t + 1``
    wherever ``ends`` is False (``ends``: bool, the batch's shape, time last)."""
    time = batch.ndim - 1
    steps = batch.shape[time]
    if steps < 2:
        return True
    after = batch.get("next")
    free = ~ends.narrow(time, 0, steps - 1)
    for key in keys:
        now = after.get(key).narrow(time, 0, steps - 1)
        then = batch.get(key).narrow(time, 1, steps - 1)
        same = (now == then).flatten(time + 1).all(-1) if now.ndim > time + 1 else now == then
        if not bool(same[free].all()):
            return False
    return True
