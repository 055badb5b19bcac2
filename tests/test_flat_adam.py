"""FlatAdam: torch's Adam on one flat buffer per group, bit for bit the per-tensor optimiser."""

from __future__ import annotations

import pickle

import pytest
import torch
from tensordict import TensorDict

from infodist.loop.flat_adam import FlatAdam
from infodist.loop.models import make_actor_critic


def _twins(**options) -> tuple[list[torch.nn.Parameter], list[torch.nn.Parameter], dict]:
    torch.manual_seed(0)
    model = make_actor_critic((7, 7, 3), 7)
    ours = [torch.nn.Parameter(p.detach().clone()) for p in model.parameters()]
    theirs = [torch.nn.Parameter(p.detach().clone()) for p in model.parameters()]
    return ours, theirs, {"lr": 1e-3, "eps": 1e-5, "foreach": True, **options}


def _grads(params_pairs, gen: torch.Generator, step: int) -> None:
    """The same random gradients, over eight orders of magnitude, into both sets, with
    exact zeros every few steps (ReLU-dead units)."""
    for ours, theirs in params_pairs:
        scale = 10.0 ** torch.randint(-8, 2, (1,), generator=gen).item()
        grad = torch.randn(ours.shape, generator=gen, dtype=ours.dtype) * scale
        if step % 5 == 0:
            grad[grad.abs() < grad.abs().mean()] = 0.0
        ours.grad, theirs.grad = grad.clone(), grad.clone()


def _step_both(ours, theirs, optimizers, gen: torch.Generator, steps: range) -> None:
    """``steps`` steps of both optimisers on the same fresh gradients."""
    for step in steps:
        _grads(zip(ours, theirs, strict=True), gen, step)
        for optimizer in optimizers:
            optimizer.step()


def _same(ours, theirs, opt_ours, opt_theirs) -> None:
    for p, q in zip(ours, theirs, strict=True):
        assert torch.equal(p, q)
        s, t = opt_ours.state[p], opt_theirs.state[q]
        assert set(s) == set(t)
        for key in t:
            assert torch.equal(s[key], t[key]), key


@pytest.mark.parametrize("options", [{}, {"weight_decay": 0.01}, {"maximize": True}])
def test_flat_adam_steps_are_torch_adams_bit_for_bit(options):
    ours, theirs, kw = _twins(**options)
    opt_ours, opt_theirs = FlatAdam(ours, **kw), torch.optim.Adam(theirs, **kw)
    _step_both(ours, theirs, (opt_ours, opt_theirs), torch.Generator().manual_seed(1), range(200))
    _same(ours, theirs, opt_ours, opt_theirs)
    # it did step on the flat buffer: every parameter is a view of one storage
    assert len({p.untyped_storage().data_ptr() for p in ours}) == 1


def test_flat_adam_state_dicts_load_either_way_and_resume_identically():
    """A FlatAdam checkpoint resumes in torch's Adam and the other way round (each
    parameter keeps its own step counter), and the runs go on bit for bit."""
    ours, theirs, kw = _twins()
    opt_ours, opt_theirs = FlatAdam(ours, **kw), torch.optim.Adam(theirs, **kw)
    gen = torch.Generator().manual_seed(2)
    _step_both(ours, theirs, (opt_ours, opt_theirs), gen, range(5))
    saved_ours = pickle.loads(pickle.dumps(opt_ours.state_dict()))
    saved_theirs = pickle.loads(pickle.dumps(opt_theirs.state_dict()))
    # swap: torch's Adam resumes FlatAdam's state, FlatAdam resumes torch's
    swapped_theirs = torch.optim.Adam(theirs, **kw)
    swapped_theirs.load_state_dict(saved_ours)
    swapped_ours = FlatAdam(ours, **kw)
    swapped_ours.load_state_dict(saved_theirs)
    _step_both(ours, theirs, (swapped_ours, swapped_theirs), gen, range(5, 40))
    _same(ours, theirs, swapped_ours, swapped_theirs)
    assert float(swapped_theirs.state[theirs[0]]["step"]) == 40.0  # not 14 x 35 + 5


def test_flat_adam_follows_whatever_writes_its_state_or_parameters():
    """A cleared state (ITER), moments written from outside (a population syncing a run),
    a parameter's data reassigned, a missing gradient: each step still equals torch's."""
    ours, theirs, kw = _twins()
    opt_ours, opt_theirs = FlatAdam(ours, **kw), torch.optim.Adam(theirs, **kw)
    gen = torch.Generator().manual_seed(3)

    def both_step(*steps: int) -> None:
        _step_both(ours, theirs, (opt_ours, opt_theirs), gen, range(steps[0], steps[-1] + 1))

    both_step(0, 2)
    opt_ours.state.clear()
    opt_theirs.state.clear()
    both_step(3, 5)
    for p, q in zip(ours, theirs, strict=True):
        moments = {"exp_avg": torch.rand(p.shape, generator=gen)}
        moments["exp_avg_sq"] = torch.rand(p.shape, generator=gen)
        opt_ours.state[p] = {
            "step": torch.tensor(9.0),
            **{k: v.clone() for k, v in moments.items()},
        }
        opt_theirs.state[q] = {"step": torch.tensor(9.0), **moments}
    both_step(6)
    new = torch.randn(ours[3].shape, generator=gen)
    ours[3].data, theirs[3].data = new.clone(), new.clone()
    both_step(7)
    _grads(zip(ours, theirs, strict=True), gen, 8)
    ours[5].grad = theirs[5].grad = None  # torch's Adam skips it, and so must this one
    opt_ours.step()
    opt_theirs.step()
    both_step(9, 11)  # steps now differ per parameter: per tensor from here
    _same(ours, theirs, opt_ours, opt_theirs)


@pytest.mark.parametrize("case", ["amsgrad", "mixed dtypes"])
def test_flat_adam_leaves_per_tensor_groups_to_torch(case):
    """A group with amsgrad, or with parameters of two dtypes, is stepped by torch's Adam."""
    ours, theirs, kw = _twins(**({"amsgrad": True} if case == "amsgrad" else {}))
    if case == "mixed dtypes":
        extra = torch.randn(5, dtype=torch.float64)
        ours.append(torch.nn.Parameter(extra.clone()))
        theirs.append(torch.nn.Parameter(extra.clone()))
    opt_ours, opt_theirs = FlatAdam(ours, **kw), torch.optim.Adam(theirs, **kw)
    _step_both(ours, theirs, (opt_ours, opt_theirs), torch.Generator().manual_seed(4), range(10))
    _same(ours, theirs, opt_ours, opt_theirs)
    assert len({p.untyped_storage().data_ptr() for p in ours}) == len(ours)


def test_flat_adam_trains_a_network_as_torch_adam_does_bit_for_bit():
    """The parameters, as views of the flat buffer, feed the network's matrix products.
    Each view starts on a 64-byte boundary, as its own allocation would: MKL rounds
    differently on operands at other offsets, rarely (packed views changed a default
    training's losses from its 289th step; this loop's 200 steps did not show it), so the
    alignment is asserted as such."""
    torch.manual_seed(0)
    models = [make_actor_critic((7, 7, 3), 7) for _ in range(2)]
    models[1].load_state_dict(models[0].state_dict())
    opts = [
        torch.optim.Adam(models[0].parameters(), lr=1e-3, foreach=True),
        FlatAdam(models[1].parameters(), lr=1e-3, foreach=True),
    ]
    gen = torch.Generator().manual_seed(5)
    for _ in range(200):
        obs = torch.randint(0, 11, (256, 7, 7, 3), generator=gen, dtype=torch.uint8)
        target = torch.randn(256, 1, generator=gen)
        for model, opt in zip(models, opts, strict=True):
            opt.zero_grad(set_to_none=True)
            td = model(TensorDict({"observation": obs}, [256]))
            loss = (td["state_value"] - target).pow(2).mean() - td["logits"].logsumexp(-1).mean()
            loss.backward()
            opt.step()
    assert all(p.data_ptr() % 64 == 0 for p in models[1].parameters())
    for p, q in zip(models[0].parameters(), models[1].parameters(), strict=True):
        assert torch.equal(p, q)


def test_flat_adam_lays_each_parameter_out_where_its_own_allocation_would_start():
    """64-byte boundaries on the CPU, 512 on other devices (meta stands in for CUDA here);
    zeros between the views."""
    from infodist.loop.flat_adam import _Layout

    for device, boundary in (("cpu", 64), ("meta", 512)):
        params = [torch.zeros(shape, device=device) for shape in ((3, 5), (7,), (1,), (64, 64))]
        layout = _Layout(params)
        assert all(start * 4 % boundary == 0 for start in layout.starts), device
        assert layout.starts == sorted(layout.starts)
        assert layout.size >= layout.starts[-1] + params[-1].numel()
    cpu = [torch.full((3, 5), 1.0), torch.full((7,), 2.0)]
    flat = _Layout(cpu).flatten(cpu)
    assert flat.tolist() == [1.0] * 15 + [0.0] + [2.0] * 7 + [0.0] * 9
