"""``WordStream`` draws what ``Generator.integers`` draws and leaves the generator as numpy
would: the same values, then the same state, after any mix of draws and ranges."""

from __future__ import annotations

import random

import numpy as np
import pytest

from infodist.envs.rng_words import WordStream

#: Range sizes: single values (no draw), the layouts' small ranges, and ranges where numpy's
#: rejection step fires often (2**31 + 1 rejects almost half of the words).
SIZES = (1, 2, 3, 4, 5, 7, 13, 1000, 2**31 + 1, 2**32 - 1)


def pair(seed: int) -> tuple[np.random.Generator, np.random.Generator]:
    return np.random.default_rng(seed), np.random.default_rng(seed)


@pytest.mark.parametrize("held", [0, 1])
def test_draws_and_state_equal_numpys(held: int) -> None:
    """``held``: the generator starts with a split draw's high half kept (an odd number of
    32-bit words used before), which numpy hands out first."""
    rng = random.Random(held)
    for trial in range(400):
        ours, numpys = pair(trial)
        for _ in range(held):
            assert ours.integers(0, 5) == numpys.integers(0, 5)
        assert ours.bit_generator.state["has_uint32"] == held
        stream = WordStream(ours)
        for _ in range(rng.choice([0, 1, 2, 3, 31, 32, 33, 120])):
            low, size = rng.choice([0, 1, -3]), rng.choice(SIZES)
            assert stream.integers(low, low + size) == numpys.integers(low, low + size)
        stream.sync()
        assert ours.bit_generator.state == numpys.bit_generator.state, trial
        # and the generator goes on as numpy's: every kind of draw after the stream
        assert ours.integers(0, 9) == numpys.integers(0, 9)
        assert ours.choice(9, 3, replace=False).tolist() == numpys.choice(9, 3, False).tolist()
        assert ours.random() == numpys.random()


def test_a_single_value_draws_nothing() -> None:
    ours, numpys = pair(4)
    with WordStream(ours) as stream:
        assert [stream.below(1) for _ in range(5)] == [0] * 5
    assert ours.bit_generator.state == numpys.bit_generator.state


def test_leaving_the_block_syncs_even_on_error() -> None:
    ours, numpys = pair(5)
    with pytest.raises(KeyError), WordStream(ours) as stream:
        stream.below(6)
        raise KeyError("stop")
    numpys.integers(0, 6)
    assert ours.bit_generator.state == numpys.bit_generator.state


def test_bad_ranges_and_generators_are_refused() -> None:
    stream = WordStream(np.random.default_rng(0))
    for n in (0, -2, 2**32):
        with pytest.raises(ValueError, match="1 <= n < 2\\*\\*32"):
            stream.below(n)
    with pytest.raises(TypeError, match="PCG64"):
        WordStream(np.random.Generator(np.random.MT19937(0)))
