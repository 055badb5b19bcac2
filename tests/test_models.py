"""The im2col encoder is the torch-ac conv stack: same outputs, same gradients."""

from __future__ import annotations

import pytest
import torch

from infodist.loop import models
from infodist.loop.models import ConvEncoder, gather_2x2, im2col_2x2, mlp_head, patches_2x2


@pytest.mark.parametrize("shape", [(7, 7, 3), (13, 13, 3), (9, 9, 3)])
def test_encoder_matches_conv2d_stack(shape):
    torch.manual_seed(0)
    encoder = ConvEncoder(shape)
    # Integer cell values like MiniGrid's (object, colour, state), ties included.
    obs = torch.randint(0, 11, (64, *shape), dtype=torch.uint8)
    fast = encoder(obs)
    reference = encoder.reference_forward(obs)
    assert fast.shape == (64, encoder.out_dim)
    assert torch.allclose(fast, reference, atol=1e-5, rtol=1e-5)


def test_encoder_keeps_leading_batch_dims():
    encoder = ConvEncoder((7, 7, 3))
    obs = torch.randint(0, 11, (4, 5, 7, 7, 3), dtype=torch.uint8)
    assert encoder(obs).shape == (4, 5, encoder.out_dim)
    assert torch.allclose(encoder(obs)[2, 3], encoder(obs[2, 3:4])[0], atol=1e-6)


def test_encoder_gradients_match_conv2d_stack():
    torch.manual_seed(1)
    encoder = ConvEncoder((7, 7, 3))
    head = mlp_head(encoder.out_dim, 7)
    obs = torch.randint(0, 11, (256, 7, 7, 3), dtype=torch.uint8)
    grads = []
    for forward in (encoder.forward, encoder.reference_forward):
        encoder.zero_grad()
        head.zero_grad()
        head(forward(obs)).logsumexp(-1).mean().backward()
        grads.append([p.grad.clone() for p in encoder.parameters()])
    for fast, reference in zip(*grads, strict=True):
        assert fast.abs().sum() > 0
        assert torch.allclose(fast, reference, atol=1e-6, rtol=1e-4)


def test_state_dict_keys_are_the_conv_layers():
    keys = set(ConvEncoder((7, 7, 3)).state_dict())
    assert keys == {f"net.{i}.{p}" for i in (0, 3, 5) for p in ("weight", "bias")}


@pytest.mark.parametrize("size", [(2, 2), (3, 3), (2, 3)])
def test_patches_are_the_four_shifted_maps_in_conv_weight_order(size):
    """im2col of a 2x2 convolution: patch (i, j) holds, per channel, the map at (i, j),
    (i, j+1), (i+1, j), (i+1, j+1), the order of a Conv2d weight's flattened [C, 2, 2];
    the one-patch shortcut of a 2x2 map included."""
    x = torch.randn(5, *size, 4)
    patches = patches_2x2(x)
    h, w = size
    assert patches.shape == (5, h - 1, w - 1, 16)
    for i in range(h - 1):
        for j in range(w - 1):
            expected = x[:, i : i + 2, j : j + 2].permute(0, 3, 1, 2).reshape(5, 16)
            assert torch.equal(patches[:, i, j], expected)


@pytest.mark.parametrize("shape", [(7, 7, 3), (3, 3, 16), (2, 2, 32), (13, 13, 21), (2, 5, 4)])
@pytest.mark.parametrize("dtype", [torch.float32, torch.uint8, torch.int64])
def test_the_gathered_patches_are_the_stacked_slices_exactly(shape, dtype):
    """The encoders' im2col is one ``index_select``; it copies the same cells into the same
    places as the four shifted slices stacked, for the maps and cell codes the encoders see,
    a non-contiguous map and an empty batch."""
    torch.manual_seed(6)
    x = (torch.randn(9, *shape) * 50).to(dtype)
    assert torch.equal(gather_2x2(x), im2col_2x2(x))
    strided = x.transpose(1, 2)  # [N, W, H, C], not contiguous
    assert torch.equal(gather_2x2(strided), im2col_2x2(strided))
    assert gather_2x2(x[:0]).shape == im2col_2x2(x[:0]).shape


def test_the_cached_cell_index_serves_autograd_after_inference_mode():
    """The gather's index is cached on first use (here, a collection step's, in inference
    mode); made there it would be an inference tensor, which autograd cannot save for the
    backward of a later ``gather_2x2`` under gradient."""
    models._patch_cells.cache_clear()  # so the inference-mode call below makes the index
    x = torch.randn(3, 4, 6, 5)
    with torch.inference_mode():
        patches_2x2(x)
    upstream = torch.randn(3, 3, 5, 20)
    _, grad = value_and_grad(gather_2x2, x, upstream)
    assert torch.equal(grad, value_and_grad(im2col_2x2, x, upstream)[1])


def value_and_grad(patches, x: torch.Tensor, upstream: torch.Tensor):
    """``patches(x)`` and the gradient ``upstream`` sends back to ``x``."""
    leaf = x.clone().requires_grad_(True)
    out = patches(leaf)
    out.backward(upstream)
    return out.detach(), leaf.grad


def test_a_one_patch_map_gets_its_gradient_back_contiguous():
    """The one-patch im2col is a transpose; its backward hands the map's gradient back as a
    contiguous map (autograd's is a transposed view, which the encoders' ReLU before it
    steps through ~20x slower), the same values as autograd's."""
    torch.manual_seed(2)
    x = torch.randn(6, 2, 2, 8)
    upstream = torch.randn(6, 1, 1, 32)
    fast, fast_grad = value_and_grad(patches_2x2, x, upstream)
    plain, plain_grad = value_and_grad(im2col_2x2, x, upstream)
    assert torch.equal(fast, plain)
    assert torch.equal(fast_grad, plain_grad)
    # as the op before receives it (a leaf's .grad would be a contiguous copy either way)
    received = [
        torch.autograd.grad(patches(leaf), leaf, upstream)[0]
        for patches, leaf in ((patches_2x2, x.requires_grad_()), (im2col_2x2, x))
    ]
    assert received[0].is_contiguous() and not received[1].is_contiguous()


@pytest.mark.parametrize(
    "shape", [(64, 2, 2, 16), (64, 3, 3, 16), (32, 6, 6, 16), (32, 5, 5, 32), (8, 3, 4, 5)]
)
def test_patches_backward_is_autograds_of_the_four_slices_bit_for_bit(shape):
    """``patches_2x2``'s hand-written backward adds the four offsets' gradients in the
    order autograd adds the four slices' (and transposes one patch back): the same
    gradient exactly, not just closely."""
    torch.manual_seed(4)
    n, h, w, c = shape
    for scale in (1e-3, 1.0, 1e3):
        x = torch.randn(shape)
        upstream = torch.randn(n, h - 1, w - 1, 4 * c) * scale
        fast, fast_grad = value_and_grad(patches_2x2, x, upstream)
        plain, plain_grad = value_and_grad(im2col_2x2, x, upstream)
        assert torch.equal(fast, plain)
        assert torch.equal(fast_grad, plain_grad)


def test_patches_run_under_torch_func_transforms():
    """The hand-written backward is an ``autograd.Function``: ``torch.vmap`` and
    ``torch.func.grad`` of the patches still give autograd's values and gradients."""
    torch.manual_seed(5)
    x = torch.randn(4, 3, 5, 5, 6)

    def loss(patches):
        return lambda maps: patches(maps).square().sum()

    assert torch.equal(torch.vmap(patches_2x2)(x), torch.vmap(im2col_2x2)(x))
    fast = torch.vmap(torch.func.grad(loss(patches_2x2)))(x)
    assert torch.equal(fast, torch.vmap(torch.func.grad(loss(im2col_2x2)))(x))
